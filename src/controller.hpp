// The one-sample inverse-dynamics step of parallel_dyn's control-rate API
// (parallel_dyn.dynamics.controller): everything prepared once, every buffer
// allocated once, one call per controller tick. No Python types here; the bindings
// are bind_controller() in controller.cpp, called from module.cpp.
//
// One object is one model copy with one pinocchio::Data: it is not safe to call from
// two threads at once (the bindings keep the GIL held during a step, so Python
// threads are serialised; C++ callers must not share one object).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "kernels.hpp"

namespace pd {

// What the controller computes, fixed at construction.
struct ControllerSpec {
  std::vector<ClosureSpec> loops;      // every kind of closures.hpp (closure_specs)
  std::vector<TaskPart> task;          // the task's frames (closures.hpp), n_task rows in all
  std::vector<std::int64_t> iv;        // velocity indices of the actuated joints (na)
  std::vector<std::int64_t> joints;    // joints whose wrenches are computed (J)
  std::vector<double> sign;            // (J, m) row-major: +1 / -1 / 0 (kernels.hpp)
  int objective = 0;                   // 0: H = I; 1: min-force; 2: min-power
  std::vector<int> passive;            // min-force: indices into joints
  std::vector<double> lower, upper;    // (na) bounds [N*m] (+-1e20 for none), or empty
  double tol = 1e-12;                  // Newton residual tolerance [m, rad]
  double joint_tol = 1e-9;             // from_joints' loop tolerance (tolerances.JOINT_MOTION_TOL)
  int max_iter = 30;
  double power_eps = 1e-6, power_floor = 1e-12;
  double gimbal_cos = 1e-6;
};

// Status of a step (the Python side turns the failures into library errors).
enum ControllerStatus : int {
  kOk = 0,
  kNeedsQP = 1,       // the unconstrained optimum violates a bound: the caller solves the QP
  kNoConvergence = 2, // Newton did not reach tol (residual in residual())
  kTypeII = 3,        // N is rank deficient (smallest singular value in sigma())
  kGimbal = 4,        // a task frame's pitch is at +-pi/2 from its R_ref
  kTypeI = 5,         // det [K; J_task] changed sign since the previous tick
  kInfeasible = 6,    // a set without redundancy whose torques violate a bound
  kSingularQP = 7,    // the reduced Hessian is not positive definite: the caller solves the QP
  kNonFinite = 8,     // the torques or wrenches are not finite (NaN or infinite input)
  kLoopsOpen = 9,     // from_joints: |phi(q)| or |K v| / (1 + |v|) above joint_tol
};

class Controller {
 public:
  Controller(const std::string& serialized, const double* gravity6, ControllerSpec spec,
             const double* q0);
  ~Controller();
  Controller(const Controller&) = delete;
  Controller& operator=(const Controller&) = delete;

  int nq() const;
  int nv() const;
  int m() const;
  int d() const;
  int na() const;
  int nj() const;
  int r() const;  // na - d: dimension of the reduced QP

  // The caller's output arrays (C-contiguous float64, kept alive by the caller):
  // q (nq), v, a (nv), tau (na), lam (m), wrench (J, 6), tau_p (na), Z (na, r),
  // Hs (r, r), gs (r), lo, hi (na): the reduced QP (scaled) for the caller's solver.
  void set_outputs(double* q, double* v, double* a, double* tau, double* lam, double* wrench,
                   double* tau_p, double* Z, double* Hs, double* gs, double* lo, double* hi);

  // One tick from task coordinates: Newton from the previous solution, velocities,
  // accelerations, then dynamics(). Returns a ControllerStatus.
  int from_task(const double* x, const double* xd, const double* xdd);
  // One tick from a joint motion that satisfies the loops (|phi(q)| and |K v| / (1 + |v|)
  // at most joint_tol, else kLoopsOpen).
  int from_joints(const double* q, const double* v, const double* a);
  // tau = tau_p + Z xi, then the loop forces and wrenches of tau (after kNeedsQP).
  void finish(const double* xi);
  // After kNeedsQP / kSingularQP: the exact solution of the reduced QP on the active
  // set of the caller's approximate solution (x (r), multipliers z (na), > 0 where an
  // upper bound is active): one KKT solve. True, with the outputs written, when it is
  // a KKT point of the bounded QP (every bound met, multipliers of the right sign).
  bool polish(const double* x, const double* z);
  // The start of the next Newton solve (and forget the det A sign).
  void reset(const double* q);
  // The next start back to the one before the last step (which the caller rejected:
  // its bound QP turned out infeasible).
  void undo();

  double residual() const;  // last Newton residual norm
  double sigma() const;     // smallest singular value of N
  double norm_N() const;    // Frobenius norm of N
  int iterations() const;   // Newton iterations of the last from_task

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pd
