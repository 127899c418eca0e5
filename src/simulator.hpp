// The constrained simulator's integration loop in C++ (parallel_dyn.simulation.engine's
// ClosedLoopSimulator, method 'rk4', dynamics 'kkt'): the same scheme, step by step,
// so that the compiled loop and the Python one agree to rounding.
//
// Per step of length h: classical RK4 on (q, v), configurations moved by
// pinocchio::integrate, stage slopes of non-commutative joints mapped through
// dIntegrate (RKMK); each evaluation forwardKinematics(q, v, 0) +
// computeJointJacobians + the closure frames, the loops' K and gamma, then
// pinocchio::forwardDynamics(q, v, tau, K, gamma, 0) (the KKT solve); the drift
// check, the position / velocity projection of ClosedLoopSimulator.project, the
// non-finite and speed checks; the state recorded at the output times. No Python
// types here (bindings: simulator_module.cpp).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "kernels.hpp"  // ClosureSpec (its kinds: closures.hpp)

namespace pd {

struct SimSettings {
  double position_tol = 1e-14;  // projection tolerance on max |phi| [m, rad]
  double max_drift = 1e-6;      // largest loop opening accepted in one step [m, rad]
  double max_speed = 1e6;       // a joint speed above this is a divergence
  int max_newton = 10;          // projection iterations before giving up
};

// Piecewise cubic torques (simulation.torques.TorqueTable): on [knots[i], knots[i+1])
// tau = c0 + x (c1 + x (c2 + x c3)), x = t - knots[i], coef (nk - 1, 4, na) row-major.
struct SimTorques {
  const double* knots = nullptr;
  std::int64_t nk = 0;
  const double* coef = nullptr;
  int na = 0;
};

// What a run did: code 0 completed, 1 non-finite state, 2 loops opened by more than
// max_drift (value: the opening), 3 projection did not converge (value: the residual),
// 4 speed above max_speed; t: the time of the failing step's end [s].
struct SimStatus {
  int code = 0;
  double t = 0.0, value = 0.0;
  std::int64_t steps = 0, evaluations = 0;
};

class Simulator {
 public:
  // serialized: pin.Model.saveToString(); iv: velocity indices of the actuated joints.
  Simulator(const std::string& serialized, std::vector<ClosureSpec> loops,
            std::vector<std::int64_t> iv, SimSettings settings);
  ~Simulator();
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  int nq() const;
  int nv() const;
  int rows() const;
  int n_act() const;
  // The model's gravity (linear, angular) [m/s^2, rad/s^2]; not during a run.
  void set_gravity(const double* g6);

  // From the projected state (q0, v0) at times[0], integrate to times[n_times - 1] with
  // steps of at most dt [s] (each output interval split in equal steps), writing the
  // state at every output time into Q (n_times, nq), V (n_times, nv). On a failure the
  // rows after the last completed record are not written.
  SimStatus run(const double* q0, const double* v0, const double* times, std::int64_t n_times,
                double dt, const SimTorques& torques, double* Q, double* V) const;

  // The constrained acceleration a (nv) at (q, v) under the actuated torques tau (na).
  void acceleration(const double* q, const double* v, const double* tau, double* a) const;

  // One projection (ClosedLoopSimulator.project, max_residual = max_drift) of (q, v) in
  // place; returns the status (code 0, 2 or 3; value = the residual before).
  SimStatus project(double* q, double* v) const;

  struct Impl;  // the model, the loops, the settings (simulator.cpp)

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace pd
