// The headers compiled once per build and put first in every C++ file of the kernels
// except the nanobind bindings and singular.cpp (CMakeLists.txt: target_precompile_headers): Eigen's
// decompositions and the Pinocchio headers that closures, controller, kernels,
// newton_points and simulator include, about 13 s of parsing per file otherwise.
// Each source still includes what it uses; this file only saves the compiler the work.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "eigen_instances.hpp"

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>
#include <pinocchio/spatial/explog.hpp>
