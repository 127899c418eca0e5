// Batched Pinocchio kernels of parallel_dyn: every function runs one Pinocchio
// computation per sample over a batch of samples, reads the results the Python
// reference implementation reads, and writes them into caller-owned row-major
// arrays. No Python types here (see module.cpp for the bindings).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <pinocchio/multibody/fwd.hpp>

namespace pd {

// One loop closure (model.closures.LoopClosure): kind 0 planar_point (2 rows,
// E^T (p_a - p_b), E 3x2 row-major), 1 point (3), 2 revolute (5: point + the axis z_a
// orthogonal to x_b, y_b), 3 frame (6: point + log3(R_a R_b^T)).
// Kinds 4-7 (universal, prismatic, subspace of a point, of a frame) and their fields
// r, B: see closures.hpp.
struct ClosureSpec {
  int kind;
  std::int64_t frame_a, frame_b;
  double E[6];
  int r = 0;
  double B[36] = {};
};

// One frame of a task (closures.hpp): rows of [p; roll, pitch, yaw of R_ref^T R] and
// R_ref (row-major).
struct TaskPart {
  std::int64_t frame;
  std::vector<int> rows;
  double reference[9];
};

// A task: its parts, one per frame (model.tasks.TaskMap / MultiFrameTask: rows of
// [p; roll, pitch, yaw of R_ref^T R], see closures.hpp). track_positions reads the
// parts only; frame and rows are the one-frame form newton_points reads.
struct TaskSpec {
  std::int64_t frame;
  std::vector<int> rows;
  std::vector<TaskPart> parts = {};
};

// A copy of a pinocchio::Model (made from its text serialisation) with a pool of
// pinocchio::Data, one per thread in use. Safe to call from several threads at once.
class CoreModel {
 public:
  explicit CoreModel(const std::string& serialized);
  ~CoreModel();
  CoreModel(const CoreModel&) = delete;
  CoreModel& operator=(const CoreModel&) = delete;

  int nq() const;
  int nv() const;
  int njoints() const;
  int nframes() const;
  // The model's gravity as (linear, angular), 6 values [m/s^2, rad/s^2].
  void set_gravity(const double* g6);
  std::string name() const;

  // For every sample k of Q (n, nq): placements of the frames (p (n, F, 3) [m],
  // R (n, F, 3, 3), may be null) after computeJointJacobians (or forwardKinematics
  // when J is null), and their LOCAL_WORLD_ALIGNED Jacobians J (n, F, 6, nv).
  void frame_placements(std::int64_t n, const double* Q, const std::vector<std::int64_t>& frames,
                        double* p, double* R, double* J, int threads);

  // For every sample of (Q, V): forwardKinematics(q, v, 0), then per frame the
  // classical LOCAL_WORLD_ALIGNED acceleration acc (n, F, 6) (linear, angular), the
  // angular velocity w (n, F, 3) and the linear velocity of the origin vl (n, F, 3)
  // (both may be null).
  void frame_bias(std::int64_t n, const double* Q, const double* V,
                  const std::vector<std::int64_t>& frames, double* acc, double* w, double* vl,
                  int threads);

  // Generic Newton position solve along a task trajectory (kinematics.solvers.track
  // without a closed form), for loops of the kinds below and a one-frame task map.
  // Sample 0 starts from q_guess, sample 1 from q[0], later ones from the Lagrange
  // extrapolation of the last three solutions at t[k] (in the tangent space at the
  // last). Each sample: Newton on [phi(q); x(q) - x_k] until the norm is below tol
  // (at most max_iter steps, steps longer than 0.5 scaled down to 0.5).
  // Returns the number of samples solved: n, or the index of the first sample that
  // did not converge (its residual in *res_fail).
  std::int64_t track_positions(std::int64_t n, const double* t, const double* X, int n_task,
                               const double* q_guess, const std::vector<ClosureSpec>& loops,
                               const TaskSpec& task, double tol, int max_iter, double* Q,
                               int* iterations, double* res_fail);

  // For every sample of (Q, V, A): b = rnea(q, v, a) (n, nv); for the chosen joints
  // the joint wrench data.f (n, J, 6) (linear, angular, in the joint frame) and the
  // joint placement oMi: R (n, J, 3, 3), p (n, J, 3).
  void rnea(std::int64_t n, const double* Q, const double* V, const double* A,
            const std::vector<std::int64_t>& joints, double* b, double* f, double* R,
            double* p, int threads);

  // For kernels in other files: fn(model, data, begin, end) over [0, n) in contiguous
  // chunks (threads as the kernels above), each with its own pinocchio::Data.
  using ChunkFn = std::function<void(const pinocchio::Model&, pinocchio::Data&, std::int64_t,
                                     std::int64_t)>;
  void for_chunks(std::int64_t n, int threads, const ChunkFn& fn);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The loop projection of inverse dynamics, per sample (no model needed). With
// A = [K; J_task] (n, m + d, nv), b = rnea (n, nv) and the actuated velocity
// indices iv (na):
//   G = A^-1 [0; I_d] (n, nv, d) (LU with partial pivoting when A is square, else the
//       minimum-norm least-squares solution through an SVD pseudo-inverse),
//   N = G[iv]^T (n, d, na), r = G^T b (n, d),
//   lam0 = (K K^T)^-1 K b (n, m), Lam = -(K K^T)^-1 K[:, iv] (n, m, na),
//   sigma = the smallest singular value of N (n,).
// With G_given, G is an input (the caller solved A G = [0; I] with the LU factors the
// tracking kept, kinematics.solvers.track_motion) and no LU of A is computed here.
void projection(std::int64_t n, int m, int d, int nv, const double* A, const double* b,
                const std::vector<std::int64_t>& iv, double* G, double* N, double* r,
                double* lam0, double* Lam, double* sigma, int threads, bool G_given = false);

// Reaction wrenches at J joints, affine in the torques: w = w0 + W tau, per sample.
// f (n, J, 6): RNEA's joint wrenches in the joint frames; Rj (n, J, 3, 3), pj (n, J, 3):
// joint placements; Wl (n, 6, m): loop wrench maps by rows; pa (n, m, 3): frame a's
// origin per row; sign (J, m): +1 / -1 / 0 (which body of the row's loop is below
// the joint); lam0 (n, m), Lam (n, m, na). Out: w0 (n, J, 6), W (n, J, 6, na).
void joint_wrench_maps(std::int64_t n, int J, int m, int na, const double* f, const double* Rj,
                       const double* pj, const double* Wl, const double* pa, const double* sign,
                       const double* lam0, const double* Lam, double* w0, double* W,
                       int threads);

// The number of hardware threads (at least 1).
int hardware_threads();

}  // namespace pd
