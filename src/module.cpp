// nanobind bindings of the batched kernels: parallel_dyn.kernels._core.
//
// Inputs and outputs are C-contiguous float64 NumPy arrays; outputs are allocated
// by the caller (parallel_dyn.kernels.compiled) and filled in place, so nothing
// per sample crosses into Python. The GIL is released while a batch runs.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/vector.h>
#include <nanobind/stl/tuple.h>

#include <cstdint>
#include <initializer_list>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "closures.hpp"
#include "closure_spec.hpp"
#include "kernels.hpp"
#include "singular.hpp"
#include "distribution.hpp"
#include "lu.hpp"
#include "newton_points.hpp"

namespace nb = nanobind;
using namespace nb::literals;

void pd_bind_simulator(nb::module_& m);  // simulator_module.cpp: the compiled simulation loop
void pd_bind_csv(nb::module_& m);  // csv_format.cpp: the CSV text of a table

namespace {

using In = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<double, nb::c_contig, nb::device::cpu>;

std::string shape_str(std::size_t ndim, const std::int64_t* shape) {
  std::string s = "(";
  for (std::size_t i = 0; i < ndim; ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + (ndim == 1 ? ",)" : ")");
}

template <class Arr>
void check_shape(const char* name, const Arr& a, std::initializer_list<std::int64_t> want) {
  bool ok = a.ndim() == want.size();
  std::size_t i = 0;
  for (auto w : want) {
    if (!ok) break;
    ok = static_cast<std::int64_t>(a.shape(i++)) == w;
  }
  if (!ok) {
    std::vector<std::int64_t> got(a.ndim()), exp(want);
    for (std::size_t k = 0; k < a.ndim(); ++k) got[k] = static_cast<std::int64_t>(a.shape(k));
    throw std::invalid_argument(std::string(name) + " has shape " +
                                shape_str(got.size(), got.data()) + ", expected " +
                                shape_str(exp.size(), exp.data()));
  }
}

double* opt(std::optional<Out>& a) { return a ? a->data() : nullptr; }

}  // namespace

// The control-rate API's one-sample step (controller.cpp, bound in controller_bind.cpp).
namespace pd {
void bind_controller(nb::module_& m);
}

NB_MODULE(_core, m) {
  m.doc() = "Batched Pinocchio kernels of parallel_dyn (C++, GIL released).";
  m.attr("pinocchio_version") = PD_PINOCCHIO_VERSION;
  m.def("hardware_threads", &pd::hardware_threads, "Hardware threads of this machine.");
  pd_bind_simulator(m);
  pd_bind_csv(m);  // report.tables.write_csv's formatter (csv_format.cpp)
  pd::bind_controller(m);  // the control-rate API (controller_bind.cpp)

  m.def("projection",
        [](In A, In b, int m, std::vector<std::int64_t> iv, Out G, Out N, Out r, Out lam0,
           Out Lam, Out sigma, int threads, bool G_given) {
          if (A.ndim() != 3) throw std::invalid_argument("A must have shape (n, m + d, nv)");
          const std::int64_t n = A.shape(0), rows = A.shape(1), nv = A.shape(2),
                             na = iv.size(), d = rows - m;
          if (m < 0 || d < 0) throw std::invalid_argument("m must be within [0, A.shape[1]]");
          check_shape("b", b, {n, nv});
          check_shape("G", G, {n, nv, d});
          check_shape("N", N, {n, d, na});
          check_shape("r", r, {n, d});
          check_shape("lam0", lam0, {n, m});
          check_shape("Lam", Lam, {n, m, na});
          check_shape("sigma", sigma, {n});
          const double *a = A.data(), *bb = b.data();
          double *g = G.data(), *nn = N.data(), *rr = r.data(), *l0 = lam0.data(),
                 *l = Lam.data(), *sg = sigma.data();
          nb::gil_scoped_release release;
          pd::projection(n, m, static_cast<int>(d), static_cast<int>(nv), a, bb, iv, g, nn, rr,
                         l0, l, sg, threads, G_given);
        },
        "A"_a, "b"_a, "m"_a, "iv"_a, "G"_a.noconvert(), "N"_a.noconvert(), "r"_a.noconvert(),
        "lam0"_a.noconvert(), "Lam"_a.noconvert(), "sigma"_a.noconvert(), "threads"_a = 1,
        "G_given"_a = false,
        "The loop projection of inverse dynamics (see kernels.hpp).");

  // -- the workspace map's point solves (newton_points.hpp) --------------------------------
  nb::class_<pd::PointNewton>(m, "PointNewton",
                              "Newton inverse kinematics of independent task points.")
      .def(nb::init<const std::string&>(), "serialized"_a)
      .def("solve",
           [](pd::PointNewton& self, In Q0, In X, std::vector<int> kinds,
              std::vector<std::int64_t> frames_a, std::vector<std::int64_t> frames_b, In E,
              std::vector<int> r, In B,
              std::int64_t task_frame, std::vector<int> task_rows, In reference, double tol,
              int max_iter, Out Q, Out res, Out A,
              nb::ndarray<int, nb::c_contig, nb::device::cpu> its, int threads) {
             const std::int64_t n = Q0.ndim() == 2 ? Q0.shape(0) : -1, c = kinds.size();
             const std::int64_t nt = task_rows.size();
             check_shape("E", E, {c, 3, 2});
             check_shape("B", B, {c, 36});
             std::int64_t rows = 0;
             const std::vector<pd::ClosureSpec> loops =
                 pd::closure_specs(kinds, frames_a, frames_b, E.data(), r, B.data(), &rows);
             rows += nt;
             check_shape("Q0", Q0, {n, self.nq()});
             check_shape("X", X, {n, nt});
             check_shape("Q", Q, {n, self.nq()});
             check_shape("res", res, {n});
             check_shape("A", A, {n, rows, self.nv()});
             check_shape("iterations", its, {n});
             check_shape("reference", reference, {3, 3});
             pd::TaskSpec task{task_frame, task_rows};
             const double *q0 = Q0.data(), *xx = X.data(), *ref = reference.data();
             double *qq = Q.data(), *rr = res.data(), *aa = A.data();
             int* it = its.data();
             nb::gil_scoped_release release;
             self.solve(n, q0, xx, loops, task, ref, tol, max_iter, qq, rr, aa, it, threads);
           },
           "Q0"_a, "X"_a, "kinds"_a, "frames_a"_a, "frames_b"_a, "E"_a, "r"_a, "B"_a,
           "task_frame"_a,
           "task_rows"_a, "reference"_a, "tol"_a, "max_iter"_a, "Q"_a.noconvert(),
           "res"_a.noconvert(),
           "A"_a.noconvert(), "iterations"_a.noconvert(), "threads"_a = 1,
           "Newton from each start to each task point (see newton_points.hpp).");

  m.def("joint_wrench_maps",
        [](In f, In Rj, In pj, In Wl, In pa, In sign, In lam0, In Lam, Out w0, Out W,
           int threads) {
          if (f.ndim() != 3 || Wl.ndim() != 3 || Lam.ndim() != 3)
            throw std::invalid_argument("f, Wl and Lam must have 3 dimensions");
          const std::int64_t n = f.shape(0), J = f.shape(1), m = Wl.shape(2), na = Lam.shape(2);
          check_shape("f", f, {n, J, 6});
          check_shape("Rj", Rj, {n, J, 3, 3});
          check_shape("pj", pj, {n, J, 3});
          check_shape("Wl", Wl, {n, 6, m});
          check_shape("pa", pa, {n, m, 3});
          check_shape("sign", sign, {J, m});
          check_shape("lam0", lam0, {n, m});
          check_shape("Lam", Lam, {n, m, na});
          check_shape("w0", w0, {n, J, 6});
          check_shape("W", W, {n, J, 6, na});
          const double *ff = f.data(), *rr = Rj.data(), *pp = pj.data(), *wl = Wl.data(),
                       *aa = pa.data(), *sg = sign.data(), *l0 = lam0.data(), *ll = Lam.data();
          double *o0 = w0.data(), *oo = W.data();
          nb::gil_scoped_release release;
          pd::joint_wrench_maps(n, static_cast<int>(J), static_cast<int>(m),
                                static_cast<int>(na), ff, rr, pp, wl, aa, sg, l0, ll, o0, oo,
                                threads);
        },
        "f"_a, "Rj"_a, "pj"_a, "Wl"_a, "pa"_a, "sign"_a, "lam0"_a, "Lam"_a, "w0"_a.noconvert(),
        "W"_a.noconvert(), "threads"_a = 1, "Reaction-wrench maps at joints (see kernels.hpp).");

  m.def("lu_solve",
        [](In A, In rhs, Out x, std::optional<Out> det, int threads) {
          if (A.ndim() != 3 || rhs.ndim() != 3)
            throw std::invalid_argument("A must have shape (n, r, r), rhs (n, r, p)");
          const std::int64_t n = A.shape(0), r = A.shape(1), p = rhs.shape(2);
          check_shape("A", A, {n, r, r});
          check_shape("rhs", rhs, {n, r, p});
          check_shape("x", x, {n, r, p});
          if (det) check_shape("det", *det, {n});
          const double *a = A.data(), *b = rhs.data();
          double *xx = x.data(), *dd = opt(det);
          nb::gil_scoped_release release;
          return pd::lu_solve(n, static_cast<int>(r), static_cast<int>(p), a, b, xx, dd, threads);
        },
        "A"_a, "rhs"_a, "x"_a.noconvert(), "det"_a.noconvert().none(), "threads"_a = 1,
        "Square LU solves (and determinants); False when a matrix is exactly singular.");

  // ---- distribution kernels (src/distribution.cpp) ----
  m.def("distribution_reduce",
        [](In N, In r, In H, In g, Out tau_p, Out Z, Out Hr, Out gr, Out P, int threads) {
          if (N.ndim() != 3) throw std::invalid_argument("N must have shape (n, dof, na)");
          const std::int64_t n = N.shape(0), dof = N.shape(1), na = N.shape(2), nr = na - dof;
          if (nr < 0) throw std::invalid_argument("N must have at least as many columns as rows");
          check_shape("r", r, {n, dof});
          check_shape("H", H, {n, na, na});
          check_shape("g", g, {n, na});
          check_shape("tau_p", tau_p, {n, na});
          check_shape("Z", Z, {n, na, nr});
          check_shape("Hr", Hr, {n, nr, nr});
          check_shape("gr", gr, {n, nr});
          check_shape("P", P, {n, dof, na});
          const double *nn = N.data(), *rr = r.data(), *hh = H.data(), *gg = g.data();
          double *tp = tau_p.data(), *zz = Z.data(), *hr = Hr.data(), *gq = gr.data(),
                 *pp = P.data();
          nb::gil_scoped_release release;
          pd::distribution_reduce(n, static_cast<int>(dof), static_cast<int>(na), nn, rr, hh, gg,
                                  tp, zz, hr, gq, pp, threads);
        },
        "N"_a, "r"_a, "H"_a, "g"_a, "tau_p"_a.noconvert(), "Z"_a.noconvert(), "Hr"_a.noconvert(),
        "gr"_a.noconvert(), "P"_a.noconvert(), "threads"_a = 1,
        "The distribution's elimination of N tau = r (see distribution.hpp).");
  m.def("distribution_free",
        [](In tau_p, In Z, In Hr, In gr, In H, In g, In P, Out tau, Out y,
           nb::ndarray<std::uint8_t, nb::c_contig, nb::device::cpu> ok, int threads) {
          if (Z.ndim() != 3) throw std::invalid_argument("Z must have shape (n, na, nr)");
          const std::int64_t n = Z.shape(0), na = Z.shape(1), nr = Z.shape(2), dof = na - nr;
          check_shape("tau_p", tau_p, {n, na});
          check_shape("Hr", Hr, {n, nr, nr});
          check_shape("gr", gr, {n, nr});
          check_shape("H", H, {n, na, na});
          check_shape("g", g, {n, na});
          check_shape("P", P, {n, dof, na});
          check_shape("tau", tau, {n, na});
          check_shape("y", y, {n, dof});
          check_shape("ok", ok, {n});
          const double *tp = tau_p.data(), *zz = Z.data(), *hr = Hr.data(), *gq = gr.data(),
                       *hh = H.data(), *gg = g.data(), *pp = P.data();
          double *tt = tau.data(), *yy = y.data();
          std::uint8_t* o = ok.data();
          nb::gil_scoped_release release;
          pd::distribution_free(n, static_cast<int>(dof), static_cast<int>(na), tp, zz, hr, gq,
                                hh, gg, pp, tt, yy, o, threads);
        },
        "tau_p"_a, "Z"_a, "Hr"_a, "gr"_a, "H"_a, "g"_a, "P"_a, "tau"_a.noconvert(),
        "y"_a.noconvert(), "ok"_a.noconvert(), "threads"_a = 1,
        "Closed-form distribution of the samples with no active limit (see distribution.hpp).");
  m.def("gram",
        [](In D, In F0, Out H, Out g, int threads) {
          if (D.ndim() != 3) throw std::invalid_argument("D must have shape (n, m, na)");
          const std::int64_t n = D.shape(0), mm = D.shape(1), na = D.shape(2);
          check_shape("F0", F0, {n, mm});
          check_shape("H", H, {n, na, na});
          check_shape("g", g, {n, na});
          const double *dd = D.data(), *ff = F0.data();
          double *hh = H.data(), *gg = g.data();
          nb::gil_scoped_release release;
          pd::gram(n, static_cast<int>(mm), static_cast<int>(na), dd, ff, hh, gg, threads);
        },
        "D"_a, "F0"_a, "H"_a.noconvert(), "g"_a.noconvert(), "threads"_a = 1,
        "H = D^T D and g = D^T F0 per sample (see distribution.hpp).");
  m.def("lu_factor",
        [](In A, Out LU, nb::ndarray<int, nb::c_contig, nb::device::cpu> perm,
           std::optional<Out> det, int threads) {
          if (A.ndim() != 3) throw std::invalid_argument("A must have shape (n, r, r)");
          const std::int64_t n = A.shape(0), r = A.shape(1);
          check_shape("A", A, {n, r, r});
          check_shape("LU", LU, {n, r * r});
          check_shape("perm", perm, {n, r});
          if (det) check_shape("det", *det, {n});
          const double* a = A.data();
          double *lu = LU.data(), *dd = opt(det);
          int* pp = perm.data();
          nb::gil_scoped_release release;
          return pd::lu_factor(n, static_cast<int>(r), a, lu, pp, dd, threads);
        },
        "A"_a, "LU"_a.noconvert(), "perm"_a.noconvert(), "det"_a.noconvert().none(),
        "threads"_a = 1, "LU factors of square matrices; False when one is exactly singular.");
  m.def("lu_solve_factored",
        [](In LU, nb::ndarray<const int, nb::c_contig, nb::device::cpu> perm, In rhs, Out x,
           int threads) {
          if (rhs.ndim() != 3) throw std::invalid_argument("rhs must have shape (n, r, p)");
          const std::int64_t n = rhs.shape(0), r = rhs.shape(1), p = rhs.shape(2);
          check_shape("LU", LU, {n, r * r});
          check_shape("perm", perm, {n, r});
          check_shape("x", x, {n, r, p});
          const double *lu = LU.data(), *b = rhs.data();
          const int* pp = perm.data();
          double* xx = x.data();
          nb::gil_scoped_release release;
          pd::lu_solve_factored(n, static_cast<int>(r), static_cast<int>(p), lu, pp, b, xx,
                                threads);
        },
        "LU"_a, "perm"_a, "rhs"_a, "x"_a.noconvert(), "threads"_a = 1,
        "Solves with the factors of lu_factor.");
  // ---- end distribution kernels ----

  nb::class_<pd::CoreModel>(m, "CoreModel",
                            "A C++ copy of a pin.Model (from model.saveToString()).")
      .def(nb::init<const std::string&>(), "serialized"_a)
      .def_prop_ro("nq", &pd::CoreModel::nq)
      .def_prop_ro("nv", &pd::CoreModel::nv)
      .def_prop_ro("njoints", &pd::CoreModel::njoints)
      .def_prop_ro("nframes", &pd::CoreModel::nframes)
      .def_prop_ro("name", &pd::CoreModel::name)
      .def("set_gravity",
           [](pd::CoreModel& self, In g) {
             check_shape("gravity", g, {6});
             self.set_gravity(g.data());
           }, "gravity"_a, "Set the gravity (linear, angular), shape (6,).")
      .def("frame_placements",
           [](pd::CoreModel& self, In Q, std::vector<std::int64_t> frames, Out p,
              std::optional<Out> R, std::optional<Out> J, int threads) {
             const std::int64_t n = Q.ndim() == 2 ? Q.shape(0) : -1, F = frames.size();
             check_shape("Q", Q, {n, self.nq()});
             check_shape("p", p, {n, F, 3});
             if (R) check_shape("R", *R, {n, F, 3, 3});
             if (J) check_shape("J", *J, {n, F, 6, self.nv()});
             const double* q = Q.data();
             double *pp = p.data(), *rr = opt(R), *jj = opt(J);
             nb::gil_scoped_release release;
             self.frame_placements(n, q, frames, pp, rr, jj, threads);
           },
           "Q"_a, "frames"_a, "p"_a.noconvert(), "R"_a.noconvert().none(),
           "J"_a.noconvert().none(), "threads"_a = 1)
      .def("frame_bias",
           [](pd::CoreModel& self, In Q, In V, std::vector<std::int64_t> frames, Out acc,
              std::optional<Out> w, std::optional<Out> vl, int threads) {
             const std::int64_t n = Q.ndim() == 2 ? Q.shape(0) : -1, F = frames.size();
             check_shape("Q", Q, {n, self.nq()});
             check_shape("V", V, {n, self.nv()});
             check_shape("acc", acc, {n, F, 6});
             if (w) check_shape("w", *w, {n, F, 3});
             if (vl) check_shape("vl", *vl, {n, F, 3});
             const double *q = Q.data(), *v = V.data();
             double *aa = acc.data(), *ww = opt(w), *vv = opt(vl);
             nb::gil_scoped_release release;
             self.frame_bias(n, q, v, frames, aa, ww, vv, threads);
           },
           "Q"_a, "V"_a, "frames"_a, "acc"_a.noconvert(), "w"_a.noconvert().none(),
           "vl"_a.noconvert().none(), "threads"_a = 1)
      .def("rnea",
           [](pd::CoreModel& self, In Q, In V, In A, std::vector<std::int64_t> joints, Out b,
              Out f, Out R, Out p, int threads) {
             const std::int64_t n = Q.ndim() == 2 ? Q.shape(0) : -1, J = joints.size();
             check_shape("Q", Q, {n, self.nq()});
             check_shape("V", V, {n, self.nv()});
             check_shape("A", A, {n, self.nv()});
             check_shape("b", b, {n, self.nv()});
             check_shape("f", f, {n, J, 6});
             check_shape("R", R, {n, J, 3, 3});
             check_shape("p", p, {n, J, 3});
             const double *q = Q.data(), *v = V.data(), *a = A.data();
             double *bb = b.data(), *ff = f.data(), *rr = R.data(), *pp = p.data();
             nb::gil_scoped_release release;
             self.rnea(n, q, v, a, joints, bb, ff, rr, pp, threads);
           },
           "Q"_a, "V"_a, "A"_a, "joints"_a, "b"_a.noconvert(), "f"_a.noconvert(),
           "R"_a.noconvert(), "p"_a.noconvert(), "threads"_a = 1);

  // -- every closure type and task type (closures.hpp) --------------------------------
  m.attr("closure_kinds") = pd::kClosureKinds;
  m.def("track_closures",
        [](pd::CoreModel& self, In t, In X, In q_guess, std::vector<int> kinds,
           std::vector<std::int64_t> frames_a, std::vector<std::int64_t> frames_b, In E,
           std::vector<int> r, In B,
           std::vector<pd::PartTuple> parts,
           double tol, int max_iter, Out Q, nb::ndarray<int, nb::c_contig, nb::device::cpu> iterations) {
          const std::int64_t n = t.ndim() == 1 ? t.shape(0) : -1, c = kinds.size();
          pd::TaskSpec task{-1, {}, pd::task_parts(parts)};
          if (task.parts.empty()) throw std::invalid_argument("the task has no frame");
          task.frame = task.parts[0].frame;
          const std::int64_t nt = pd::task_rows(task.parts);
          check_shape("t", t, {n});
          check_shape("X", X, {n, nt});
          check_shape("q_guess", q_guess, {self.nq()});
          check_shape("E", E, {c, 3, 2});
          check_shape("B", B, {c, 36});
          check_shape("Q", Q, {n, self.nq()});
          check_shape("iterations", iterations, {n});
          const std::vector<pd::ClosureSpec> loops =
              pd::closure_specs(kinds, frames_a, frames_b, E.data(), r, B.data());
          const double *tt = t.data(), *xx = X.data(), *qg = q_guess.data();
          double* qq = Q.data();
          int* its = iterations.data();
          double res_fail = 0.0;
          std::int64_t solved;
          {
            nb::gil_scoped_release release;
            solved = self.track_positions(n, tt, xx, static_cast<int>(nt), qg, loops, task, tol,
                                          max_iter, qq, its, &res_fail);
          }
          return nb::make_tuple(solved, res_fail);
        },
        "core"_a, "t"_a, "X"_a, "q_guess"_a, "kinds"_a, "frames_a"_a, "frames_b"_a, "E"_a,
        "r"_a, "B"_a, "parts"_a, "tol"_a, "max_iter"_a, "Q"_a.noconvert(),
        "iterations"_a.noconvert(),
        "Newton positions along a task trajectory for every closure kind and a task of "
        "(frame, rows, R_ref) parts: (samples solved, residual of the first failure).");

  m.def("closure_terms",
        [](std::vector<int> kinds, std::vector<std::int64_t> cols_a, std::vector<std::int64_t> cols_b,
           In E, std::vector<int> r, In B, In p, std::optional<In> R, std::optional<In> J,
           std::optional<In> acc, std::optional<In> vel, std::optional<Out> phi,
           std::optional<Out> K, std::optional<Out> gamma, int threads) {
          const std::int64_t c = kinds.size();
          if (p.ndim() != 3) throw std::invalid_argument("p must have shape (n, F, 3)");
          const std::int64_t n = p.shape(0), F = p.shape(1);
          const std::int64_t nv = J ? (J->ndim() == 4 ? J->shape(3) : -1) : 0;
          check_shape("p", p, {n, F, 3});
          if (R) check_shape("R", *R, {n, F, 3, 3});
          if (J) check_shape("J", *J, {n, F, 6, nv});
          if (acc) check_shape("acc", *acc, {n, F, 6});
          if (vel) check_shape("vel", *vel, {n, F, 6});
          check_shape("E", E, {c, 3, 2});
          check_shape("B", B, {c, 36});
          std::int64_t rows = 0;
          const std::vector<pd::ClosureSpec> loops =
              pd::closure_specs(kinds, cols_a, cols_b, E.data(), r, B.data(), &rows);
          if (phi) check_shape("phi", *phi, {n, rows});
          if (K) check_shape("K", *K, {n, rows, nv});
          if (gamma) check_shape("gamma", *gamma, {n, rows});
          const double *pp = p.data(), *rr = R ? R->data() : nullptr, *jj = J ? J->data() : nullptr,
                       *aa = acc ? acc->data() : nullptr, *vv = vel ? vel->data() : nullptr;
          double *ph = opt(phi), *kk = opt(K), *gg = opt(gamma);
          nb::gil_scoped_release release;
          pd::closure_terms(n, static_cast<int>(F), static_cast<int>(nv), loops, pp, rr, jj, aa, vv,
                            ph, kk, gg, threads);
        },
        "kinds"_a, "cols_a"_a, "cols_b"_a, "E"_a, "r"_a, "B"_a, "p"_a, "R"_a.none(), "J"_a.none(),
        "acc"_a.none(), "vel"_a.none(), "phi"_a.noconvert().none(), "K"_a.noconvert().none(),
        "gamma"_a.noconvert().none(), "threads"_a = 1,
        "Loop residuals, Jacobians and drifts of every closure kind from a frame batch.");

  m.def("task_terms",
        [](std::vector<pd::PartTuple> parts,
           std::optional<In> R, std::optional<In> J, std::optional<In> acc, std::optional<In> vel,
           std::optional<Out> Jt, std::optional<Out> dt, std::int64_t n, std::int64_t F,
           std::int64_t nv, int threads) {
          const std::vector<pd::TaskPart> ps = pd::task_parts(parts);
          const std::int64_t nt = pd::task_rows(ps);
          if (R) check_shape("R", *R, {n, F, 3, 3});
          if (J) check_shape("J", *J, {n, F, 6, nv});
          if (acc) check_shape("acc", *acc, {n, F, 6});
          if (vel) check_shape("vel", *vel, {n, F, 6});
          if (Jt) check_shape("Jt", *Jt, {n, nt, nv});
          if (dt) check_shape("dt", *dt, {n, nt});
          const double *rr = R ? R->data() : nullptr, *jj = J ? J->data() : nullptr,
                       *aa = acc ? acc->data() : nullptr, *vv = vel ? vel->data() : nullptr;
          double *jt = opt(Jt), *d = opt(dt);
          nb::gil_scoped_release release;
          return pd::task_terms(n, static_cast<int>(F), static_cast<int>(nv), ps, rr, jj, aa, vv,
                                jt, d, threads);
        },
        "parts"_a, "R"_a.none(), "J"_a.none(), "acc"_a.none(), "vel"_a.none(),
        "Jt"_a.noconvert().none(), "dt"_a.noconvert().none(), "n"_a, "F"_a, "nv"_a,
        "threads"_a = 1,
        "Task Jacobians and drifts from a frame batch; False at gimbal lock.");

  m.def("path_screen",
        [](In A, int m, std::vector<std::int64_t> iv, Out bound_I, std::optional<Out> det_I,
           Out bound_II, Out det_II, int threads) {
          if (A.ndim() != 3) throw std::invalid_argument("A must have shape (n, m + d, nv)");
          const std::int64_t n = A.shape(0), rows = A.shape(1), nv = A.shape(2), d = rows - m;
          if (m < 0 || d < 0) throw std::invalid_argument("m must be within [0, A.shape[1]]");
          check_shape("bound_I", bound_I, {n});
          if (det_I) check_shape("det_I", *det_I, {n});
          check_shape("bound_II", bound_II, {n});
          check_shape("det_II", det_II, {n});
          const double* a = A.data();
          double *b1 = bound_I.data(), *d1 = opt(det_I), *b2 = bound_II.data(),
                 *d2 = det_II.data();
          nb::gil_scoped_release release;
          pd::path_screen(n, m, static_cast<int>(d), static_cast<int>(nv), a, iv, b1, d1, b2,
                          d2, threads);
        },
        "A"_a, "m"_a, "iv"_a, "bound_I"_a.noconvert(), "det_I"_a.noconvert().none(),
        "bound_II"_a.noconvert(), "det_II"_a.noconvert(), "threads"_a = 1,
        "The singular-path screen of every sample (see singular.hpp).");
  m.def("inverse_condition",
        [](In M, Out out, int threads) {
          if (M.ndim() != 3) throw std::invalid_argument("M must have shape (n, r, c)");
          const std::int64_t n = M.shape(0), r = M.shape(1), c = M.shape(2);
          check_shape("out", out, {n});
          const double* mm = M.data();
          double* o = out.data();
          nb::gil_scoped_release release;
          pd::inverse_condition_batch(n, static_cast<int>(r), static_cast<int>(c), mm, o,
                                      threads);
        },
        "M"_a, "out"_a.noconvert(), "threads"_a = 1,
        "sigma_min / sigma_max of every matrix (one-sided Jacobi, see singular.hpp).");

  m.def("smallest_singular_value",
        [](In N) {
          if (N.ndim() != 2) throw std::invalid_argument("N must have shape (r, c)");
          Eigen::MatrixXd M(N.shape(0), N.shape(1));
          for (std::size_t i = 0; i < N.shape(0); ++i)
            for (std::size_t j = 0; j < N.shape(1); ++j) M(i, j) = N.data()[i * N.shape(1) + j];
          pd::SingularWork work;
          return pd::smallest_singular_value(M, work);
        },
        "N"_a, "The min(r, c)-th singular value of N (singular.hpp; for tests).");
}
