// nanobind bindings of the control-rate API's one-sample step (controller.hpp):
// parallel_dyn.kernels._core.Controller, registered by bind_controller(), which
// module.cpp calls. The GIL stays held during a step (one object, one thread).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "closure_spec.hpp"
#include "controller.hpp"

namespace pd {

namespace nb = nanobind;
using namespace nb::literals;
using In = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<double, nb::c_contig, nb::device::cpu>;

namespace {
void need(const char* name, std::size_t size, std::size_t want) {
  if (size != want)
    throw std::invalid_argument(std::string(name) + " has " + std::to_string(size) +
                                " values, expected " + std::to_string(want));
}
}  // namespace

void bind_controller(nb::module_& m) {
  nb::class_<Controller>(m, "Controller",
                         "One-sample inverse dynamics, prepared once (controller.hpp).")
      .def("__init__",
           [](Controller* self, const std::string& serialized, In gravity, std::vector<int> kinds,
              std::vector<std::int64_t> frames_a, std::vector<std::int64_t> frames_b, In E,
              std::vector<int> r, In B, std::vector<PartTuple> parts,
              std::vector<std::int64_t> iv, std::vector<std::int64_t> joints, In sign,
              int objective, std::vector<int> passive, std::vector<double> lower,
              std::vector<double> upper, double tol, int max_iter, double power_eps,
              double power_floor, double gimbal_cos, double joint_tol, In q0) {
             const std::size_t c = kinds.size();
             need("gravity", gravity.size(), 6);
             need("E", E.size(), 6 * c);
             need("B", B.size(), 36 * c);
             ControllerSpec spec;  // closure_spec.hpp: the one reading of both formats
             spec.loops = closure_specs(kinds, frames_a, frames_b, E.data(), r, B.data());
             spec.task = task_parts(parts);
             spec.iv = iv;
             spec.joints = joints;
             spec.sign.assign(sign.data(), sign.data() + sign.size());
             spec.objective = objective;
             spec.passive = passive;
             spec.lower = lower;
             spec.upper = upper;
             spec.tol = tol;
             spec.max_iter = max_iter;
             spec.power_eps = power_eps;
             spec.power_floor = power_floor;
             spec.gimbal_cos = gimbal_cos;
             spec.joint_tol = joint_tol;
             new (self) Controller(serialized, gravity.data(), std::move(spec), nullptr);
             if (q0.size() != static_cast<std::size_t>(self->nq())) {
               const std::size_t got = q0.size(), want = self->nq();
               self->~Controller();
               need("q0", got, want);
             }
             self->reset(q0.data());
           },
           "serialized"_a, "gravity"_a, "kinds"_a, "frames_a"_a, "frames_b"_a, "E"_a, "r"_a,
           "B"_a, "parts"_a, "iv"_a, "joints"_a, "sign"_a,
           "objective"_a, "passive"_a, "lower"_a, "upper"_a, "tol"_a, "max_iter"_a,
           "power_eps"_a, "power_floor"_a, "gimbal_cos"_a, "joint_tol"_a, "q0"_a)
      .def_prop_ro("nq", &Controller::nq)
      .def_prop_ro("nv", &Controller::nv)
      .def_prop_ro("m", &Controller::m)
      .def_prop_ro("d", &Controller::d)
      .def_prop_ro("na", &Controller::na)
      .def_prop_ro("nj", &Controller::nj)
      .def_prop_ro("r", &Controller::r)
      .def_prop_ro("residual", &Controller::residual)
      .def_prop_ro("sigma", &Controller::sigma)
      .def_prop_ro("norm_N", &Controller::norm_N)
      .def_prop_ro("iterations", &Controller::iterations)
      .def("set_outputs",
           [](Controller& s, Out q, Out v, Out a, Out tau, Out lam, Out w, Out tau_p, Out Z,
              Out Hs, Out gs, Out lo, Out hi) {
             const std::size_t nq = s.nq(), nv = s.nv(), na = s.na(), r = s.r();
             need("q", q.size(), nq);
             need("v", v.size(), nv);
             need("a", a.size(), nv);
             need("tau", tau.size(), na);
             need("lam", lam.size(), s.m());
             need("wrench", w.size(), 6 * s.nj());
             need("tau_p", tau_p.size(), na);
             need("Z", Z.size(), na * r);
             need("Hs", Hs.size(), r * r);
             need("gs", gs.size(), r);
             need("lo", lo.size(), na);
             need("hi", hi.size(), na);
             s.set_outputs(q.data(), v.data(), a.data(), tau.data(), lam.data(), w.data(),
                           tau_p.data(), Z.data(), Hs.data(), gs.data(), lo.data(), hi.data());
           },
           "q"_a.noconvert(), "v"_a.noconvert(), "a"_a.noconvert(), "tau"_a.noconvert(),
           "lam"_a.noconvert(), "wrench"_a.noconvert(), "tau_p"_a.noconvert(),
           "Z"_a.noconvert(), "Hs"_a.noconvert(), "gs"_a.noconvert(), "lo"_a.noconvert(),
           "hi"_a.noconvert(),
           "The caller's output arrays (kept alive by the caller, written by every step).")
      .def("from_task",
           [](Controller& s, In x, In xd, In xdd) {
             const std::size_t n = s.d();
             if (x.size() != n || xd.size() != n || xdd.size() != n)
               throw std::invalid_argument("x, xd and xdd must have " + std::to_string(n) +
                                           " values each");
             return s.from_task(x.data(), xd.data(), xdd.data());
           },
           "x"_a, "xd"_a, "xdd"_a, "One tick from task coordinates; a status code.")
      .def("from_joints",
           [](Controller& s, In q, In v, In a) {
             if (q.size() != static_cast<std::size_t>(s.nq()) ||
                 v.size() != static_cast<std::size_t>(s.nv()) ||
                 a.size() != static_cast<std::size_t>(s.nv()))
               throw std::invalid_argument("q, v, a must have nq, nv, nv values");
             return s.from_joints(q.data(), v.data(), a.data());
           },
           "q"_a, "v"_a, "a"_a, "One tick from a joint motion; a status code.")
      .def("finish",
           [](Controller& s, In xi) {
             need("xi", xi.size(), s.r());
             s.finish(xi.data());
           },
           "xi"_a, "tau = tau_p + Z xi and its loop forces and wrenches.")
      .def("polish",
           [](Controller& s, In x, In z) {
             need("x", x.size(), s.r());
             need("z", z.size(), s.na());
             return s.polish(x.data(), z.data());
           },
           "x"_a, "z"_a,
           "The exact solution on the active set of ProxSuite's (x, z) after kNeedsQP: "
           "True (and the outputs written) when it is a KKT point of the bounded QP.")
      .def("reset",
           [](Controller& s, In q) {
             need("q", q.size(), s.nq());
             s.reset(q.data());
           },
           "q"_a, "The next Newton start; forgets the det A sign.")
      .def("undo", &Controller::undo,
           "The Newton start back to what it was before the last successful step.");
}

}  // namespace pd
