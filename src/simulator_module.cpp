// nanobind bindings of the simulator's compiled loop (simulator.hpp):
// parallel_dyn.kernels._core.Simulator, registered by module.cpp. Arrays are
// C-contiguous float64; outputs are allocated by the caller
// (parallel_dyn.simulation.compiled_loop) and filled in place; the GIL is released
// while the loop runs.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "closure_spec.hpp"
#include "simulator.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using In = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<double, nb::c_contig, nb::device::cpu>;

void need(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

nb::dict status_dict(const pd::SimStatus& st) {
  nb::dict d;
  d["code"] = st.code;
  d["t"] = st.t;
  d["value"] = st.value;
  d["steps"] = st.steps;
  d["evaluations"] = st.evaluations;
  return d;
}

}  // namespace

void pd_bind_simulator(nb::module_& m) {
  nb::class_<pd::Simulator>(
      m, "Simulator",
      "The constrained simulator's RK4 loop with projection, in C++ (simulator.hpp).")
      .def(
          "__init__",
          [](pd::Simulator* self, const std::string& serialized, std::vector<int> kinds,
             std::vector<std::int64_t> frames_a, std::vector<std::int64_t> frames_b, In E,
             std::vector<int> r, In B, std::vector<std::int64_t> iv, double position_tol,
             double max_drift, double max_speed, int max_newton) {
            // the closures as kernels.compiled.closure_spec describes them (closures.hpp)
            const std::size_t n = kinds.size();
            need(E.ndim() == 3 && E.shape(0) == n && E.shape(1) == 3 && E.shape(2) == 2,
                 "E must have shape (c, 3, 2)");
            need(B.ndim() == 2 && B.shape(0) == n && B.shape(1) == 36,
                 "B must have shape (c, 36)");
            std::vector<pd::ClosureSpec> loops =
                pd::closure_specs(kinds, frames_a, frames_b, E.data(), r, B.data());
            pd::SimSettings s{position_tol, max_drift, max_speed, max_newton};
            new (self) pd::Simulator(serialized, std::move(loops), std::move(iv), s);
          },
          "serialized"_a, "kinds"_a, "frames_a"_a, "frames_b"_a, "E"_a, "r"_a, "B"_a, "iv"_a,
          "position_tol"_a, "max_drift"_a, "max_speed"_a, "max_newton"_a)
      .def_prop_ro("nq", &pd::Simulator::nq)
      .def_prop_ro("nv", &pd::Simulator::nv)
      .def_prop_ro("rows", &pd::Simulator::rows)
      .def_prop_ro("n_act", &pd::Simulator::n_act)
      .def(
          "set_gravity",
          [](pd::Simulator& self, In g) {
            need(g.ndim() == 1 && g.shape(0) == 6, "gravity must have shape (6,)");
            self.set_gravity(g.data());
          },
          "gravity"_a)
      .def(
          "run",
          [](const pd::Simulator& self, In q0, In v0, In times, double dt, In knots, In coef,
             Out Q, Out V) {
            const std::int64_t nq = self.nq(), nv = self.nv();
            need(q0.ndim() == 1 && static_cast<std::int64_t>(q0.shape(0)) == nq,
                 "q0 must have shape (nq,)");
            need(v0.ndim() == 1 && static_cast<std::int64_t>(v0.shape(0)) == nv,
                 "v0 must have shape (nv,)");
            need(times.ndim() == 1 && times.shape(0) >= 1, "times must have shape (n,), n >= 1");
            const std::int64_t n = times.shape(0);
            need(knots.ndim() == 1 && knots.shape(0) >= 2, "knots must have shape (nk,), nk >= 2");
            const std::int64_t nk = knots.shape(0);
            need(coef.ndim() == 3 && static_cast<std::int64_t>(coef.shape(0)) == nk - 1 &&
                     coef.shape(1) == 4,
                 "coef must have shape (nk - 1, 4, n_act)");
            need(Q.ndim() == 2 && static_cast<std::int64_t>(Q.shape(0)) == n &&
                     static_cast<std::int64_t>(Q.shape(1)) == nq,
                 "Q must have shape (n, nq)");
            need(V.ndim() == 2 && static_cast<std::int64_t>(V.shape(0)) == n &&
                     static_cast<std::int64_t>(V.shape(1)) == nv,
                 "V must have shape (n, nv)");
            need(dt > 0, "dt must be positive");
            need(static_cast<int>(coef.shape(2)) == self.n_act(),
                 "coef must have one column per actuated joint");
            pd::SimTorques T{knots.data(), nk, coef.data(), static_cast<int>(coef.shape(2))};
            const double *q = q0.data(), *v = v0.data(), *tt = times.data();
            double *QQ = Q.data(), *VV = V.data();
            pd::SimStatus st;
            {
              nb::gil_scoped_release release;
              st = self.run(q, v, tt, n, dt, T, QQ, VV);
            }
            return status_dict(st);
          },
          "q0"_a, "v0"_a, "times"_a, "dt"_a, "knots"_a, "coef"_a, "Q"_a.noconvert(),
          "V"_a.noconvert(),
          "Integrate, recording at `times`: a dict (code, t, value, steps, evaluations).")
      .def(
          "acceleration",
          [](const pd::Simulator& self, In q, In v, In tau, Out a) {
            need(q.ndim() == 1 && static_cast<int>(q.shape(0)) == self.nq(), "q: shape (nq,)");
            need(v.ndim() == 1 && static_cast<int>(v.shape(0)) == self.nv(), "v: shape (nv,)");
            need(a.ndim() == 1 && static_cast<int>(a.shape(0)) == self.nv(), "a: shape (nv,)");
            need(tau.ndim() == 1 && static_cast<int>(tau.shape(0)) == self.n_act(),
                 "tau: shape (n_act,)");
            self.acceleration(q.data(), v.data(), tau.data(), a.data());
          },
          "q"_a, "v"_a, "tau"_a, "a"_a.noconvert(), "The constrained acceleration, into a.")
      .def(
          "project",
          [](const pd::Simulator& self, Out q, Out v) {
            need(q.ndim() == 1 && static_cast<int>(q.shape(0)) == self.nq(), "q: shape (nq,)");
            need(v.ndim() == 1 && static_cast<int>(v.shape(0)) == self.nv(), "v: shape (nv,)");
            return status_dict(self.project(q.data(), v.data()));
          },
          "q"_a.noconvert(), "v"_a.noconvert(), "One projection of (q, v) in place.");
}
