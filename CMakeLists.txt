# The compiled kernels of parallel_dyn (parallel_dyn.kernels._core), built by
# scikit-build-core against the Pinocchio of the `pin` wheel (its CMake config is
# under the wheel's cmeel prefix), with nanobind.
#
# The package must install and run without them: where a C++ compiler, the Python
# development headers, nanobind or Pinocchio's CMake config is missing, this file
# prints one warning naming what is missing, records it in
# parallel_dyn/kernels/_core_status.txt and builds nothing; parallel_dyn then runs
# on its Python kernels.
cmake_minimum_required(VERSION 3.18...3.31)
project(parallel_dyn_core LANGUAGES NONE)

set(PD_KERNELS_DIR "parallel_dyn/kernels")
# An in-source build is scikit-build-core's editable "inplace" mode: the module is
# written beside the Python sources instead of being installed into a wheel.
if(CMAKE_BINARY_DIR STREQUAL CMAKE_SOURCE_DIR)
  set(PD_INPLACE ON)
else()
  set(PD_INPLACE OFF)
endif()

function(pd_write_status text)
  if(PD_INPLACE)
    file(WRITE "${CMAKE_SOURCE_DIR}/${PD_KERNELS_DIR}/_core_status.txt" "${text}\n")
  else()
    file(WRITE "${CMAKE_BINARY_DIR}/_core_status.txt" "${text}\n")
    install(FILES "${CMAKE_BINARY_DIR}/_core_status.txt" DESTINATION ${PD_KERNELS_DIR})
  endif()
endfunction()

# Give up on the compiled kernels (not on the installation): one warning, one status.
macro(pd_skip what)
  message(WARNING
    "parallel_dyn: the compiled kernels are not built: ${what}. "
    "The package installs and runs on its Python kernels (same results, slower).")
  pd_write_status("not built: ${what}")
  return()
endmacro()

include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  pd_skip("no C++ compiler found (install g++ or clang++, or set CXX)")
endif()
enable_language(CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module)
if(NOT Python_Development.Module_FOUND)
  pd_skip("no Python development headers (Python.h) for ${Python_EXECUTABLE}")
endif()

find_package(nanobind CONFIG QUIET)
if(NOT nanobind_FOUND)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                  OUTPUT_VARIABLE _nb_dir OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(_nb_dir)
    find_package(nanobind CONFIG QUIET PATHS "${_nb_dir}" NO_DEFAULT_PATH)
  endif()
endif()
if(NOT nanobind_FOUND)
  pd_skip("nanobind not found (pip install nanobind)")
endif()

# The cmeel prefix of the pin wheel (and of cmeel-eigen, cmeel-urdfdom-headers):
# <site-packages>/cmeel.prefix, for every site-packages of the build environment.
set(_cmeel_prefixes "")
foreach(_p IN LISTS CMAKE_PREFIX_PATH)
  if(IS_DIRECTORY "${_p}/cmeel.prefix")
    list(APPEND _cmeel_prefixes "${_p}/cmeel.prefix")
  endif()
endforeach()
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import os, sys; print(';'.join(p for p in (os.path.join(d, 'cmeel.prefix') for d in sys.path if d) if os.path.isdir(p)))"
  OUTPUT_VARIABLE _cmeel_py OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
list(APPEND _cmeel_prefixes ${_cmeel_py})
list(REMOVE_DUPLICATES _cmeel_prefixes)
list(PREPEND CMAKE_PREFIX_PATH ${_cmeel_prefixes})

set(Boost_NO_WARN_NEW_VERSIONS ON)  # CMake's FindBoost on the wheel's newer Boost
find_package(pinocchio CONFIG QUIET)
if(NOT pinocchio_FOUND)
  pd_skip("Pinocchio's CMake config was not found (searched the cmeel prefixes "
          "'${_cmeel_prefixes}'; it needs the pin wheel, cmeel-eigen, "
          "cmeel-urdfdom-headers==3.0.0 and an OpenMP runtime)")
endif()
message(STATUS "parallel_dyn: Pinocchio ${pinocchio_VERSION} from ${pinocchio_DIR}")

# NOMINSIZE: nanobind would build the whole module, kernels included, with -Os
# every C++ source of src/ (one file per kernel family; module.cpp holds the bindings)
file(GLOB PD_CORE_SOURCES CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/src/*.cpp")
nanobind_add_module(_core NB_STATIC NOMINSIZE ${PD_CORE_SOURCES})
target_include_directories(_core PRIVATE src)
target_link_libraries(_core PRIVATE pinocchio::pinocchio)
target_compile_definitions(_core PRIVATE PD_PINOCCHIO_VERSION="${pinocchio_VERSION}")
find_package(Threads REQUIRED)
target_link_libraries(_core PRIVATE Threads::Threads)

# Compile time (docs/benchmarks.md, "Build"): the Eigen and Pinocchio headers are parsed
# once into a precompiled header put first in every kernel source (precompiled.hpp, with
# eigen_instances.hpp's extern templates: the decompositions are compiled once, in
# eigen_instances.cpp); the bindings include nanobind (Python.h) first and go without it.
# Configure with -DCMAKE_DISABLE_PRECOMPILE_HEADERS=ON to build without it (slower only).
target_precompile_headers(_core PRIVATE "${CMAKE_SOURCE_DIR}/src/precompiled.hpp")
set_source_files_properties(
  "${CMAKE_SOURCE_DIR}/src/module.cpp" "${CMAKE_SOURCE_DIR}/src/controller_bind.cpp"
  "${CMAKE_SOURCE_DIR}/src/simulator_module.cpp"
  "${CMAKE_SOURCE_DIR}/src/singular.cpp"  # Eigen/Core only: loading the PCH would double it
  PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
# Ninja runs cores + 2 jobs by default: on a small machine that is 2 more compilers of up
# to 2 GB each for no gain in time (compiling is CPU-bound). At most one compiler per core
# (CMAKE_BUILD_PARALLEL_LEVEL=1 still lowers it to one).
if(CMAKE_GENERATOR MATCHES "Ninja")
  cmake_host_system_information(RESULT _pd_cores QUERY NUMBER_OF_LOGICAL_CORES)
  if(_pd_cores LESS 1)
    set(_pd_cores 1)
  endif()
  set_property(GLOBAL APPEND PROPERTY JOB_POOLS pd_compile=${_pd_cores})
  set_property(TARGET _core PROPERTY JOB_POOL_COMPILE pd_compile)
  if(TARGET nanobind-static)
    set_property(TARGET nanobind-static PROPERTY JOB_POOL_COMPILE pd_compile)
  endif()
endif()

# Installed beside pinocchio in site-packages, the module finds the wheel's
# libraries through this RPATH (<site-packages>/parallel_dyn/kernels -> ../../cmeel.prefix/lib);
# parallel_dyn.kernels imports pinocchio first in any case, so the libpinocchio
# already loaded by the pin module (same SONAME) is the one used.
set_target_properties(_core PROPERTIES
  INSTALL_RPATH "$ORIGIN/../../cmeel.prefix/lib"
  BUILD_WITH_INSTALL_RPATH ON)

if(PD_INPLACE)
  set_target_properties(_core PROPERTIES
    LIBRARY_OUTPUT_DIRECTORY "${CMAKE_SOURCE_DIR}/${PD_KERNELS_DIR}")
  if(TARGET nanobind-static)  # keep the source tree's root clean
    set_target_properties(nanobind-static PROPERTIES
      ARCHIVE_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/CMakeFiles")
  endif()
else()
  install(TARGETS _core LIBRARY DESTINATION ${PD_KERNELS_DIR})
endif()
pd_write_status("built against Pinocchio ${pinocchio_VERSION}")
