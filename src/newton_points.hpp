// Batched Newton inverse kinematics of independent task points (the workspace map's
// kernel): every point from its own start, the same iteration as
// kinematics.solvers._newton. See newton_points.cpp.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "kernels.hpp"

namespace pd {

// A copy of a pinocchio::Model (from its text serialisation) for the point solves.
class PointNewton {
 public:
  explicit PointNewton(const std::string& serialized);
  ~PointNewton();
  PointNewton(const PointNewton&) = delete;
  PointNewton& operator=(const PointNewton&) = delete;

  int nq() const;
  int nv() const;

  // For every point k: Newton on [phi(q); x(q) - X[k]] = 0 from Q0[k] (n, nq), for
  // loops of the kinds of ClosureSpec and a one-frame task (model.tasks.TaskMap: rows
  // 0..2 the origin, 3..5 roll, pitch, yaw of R_ref^T R with R_ref = reference, 3x3
  // row-major; roll and yaw errors wrapped). Each iteration evaluates the residual r and the Jacobian
  // J = [K; J_task]; it stops when |r| < tol or after max_iter steps; a step is
  // -J^-1 r (LU when square and regular, else the SVD least-squares solution), scaled
  // down to length 0.5 when longer, applied with pinocchio::integrate.
  // Out: Q (n, nq) the last iterate, res (n,) its residual norm, A (n, rows, nv) its J
  // (row-major), iterations (n,): -1 where an iterate reached gimbal lock (|cos pitch| <
  // 1e-6; that point stops there, its outputs undefined).
  void solve(std::int64_t n, const double* Q0, const double* X,
             const std::vector<ClosureSpec>& loops, const TaskSpec& task,
             const double* reference, double tol, int max_iter, double* Q, double* res,
             double* A, int* iterations, int threads);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pd
