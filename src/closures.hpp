// Loop-closure and task mathematics of parallel_dyn at one configuration, for every
// closure type of parallel_dyn.model.closures and both task types of
// parallel_dyn.model.tasks (TaskMap, MultiFrameTask): the C++ twin of their *_batch
// methods, the same formulas in the same conventions (world axes, SI):
//   residual phi (rows,), Jacobian K (rows, nv) with phi_dot = K v, drift gamma = K_dot v.
// Inputs are the two frames' placements, LOCAL_WORLD_ALIGNED Jacobians, classical
// accelerations (linear, angular) at a = 0 and velocities (linear, angular).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/spatial/se3.hpp>

#include "kernels.hpp"

namespace pd {

// ClosureSpec kinds beyond kernels.hpp's 0-3, and what their field B holds:
//   4 universal (4 rows: [p_a - p_b; (R_a u).(R_b w)]): B = u (frame A's axes), w (frame B's);
//   5 prismatic (5 rows: [(R_a E)^T (p_a - p_b); log3(R_a R_b^T)]): B = E (3 x 2, row-major,
//     frame A's axes, the plane normal to the slider's axis);
//   6 subspace of a point (r rows: E^T R_a^T (p_b - p_a)): B = E (3 x r, row-major), r = ClosureSpec::r;
//   7 subspace of a frame (r rows: E^T [R_a^T (p_b - p_a); log3(R_a^T R_b)]): B = E (6 x r).
enum ClosureKind : int {
  kPlanarPoint = 0, kPoint = 1, kRevolute = 2, kFrame = 3,
  kUniversal = 4, kPrismatic = 5, kSubspacePoint = 6, kSubspaceFrame = 7,
};
constexpr int kClosureKinds = 8;

// Rows of a closure (throws std::invalid_argument on an unknown kind or a bad r).
int closure_rows(const ClosureSpec& c);

// The two frames of a closure at one configuration (what closure_eval reads).
struct FramePair {
  const pinocchio::SE3* Ma;
  const pinocchio::SE3* Mb;
  const pinocchio::Data::Matrix6x* Ja = nullptr;  // for K
  const pinocchio::Data::Matrix6x* Jb = nullptr;
  const Eigen::Matrix<double, 6, 1>* acc_a = nullptr;  // for gamma (with the velocities)
  const Eigen::Matrix<double, 6, 1>* acc_b = nullptr;
  const Eigen::Matrix<double, 6, 1>* vel_a = nullptr;  // (linear, angular)
  const Eigen::Matrix<double, 6, 1>* vel_b = nullptr;
};

// phi (rows,) into res, K into rows [row, row + rows) of K, gamma (rows,) into gamma;
// each only when not null (K needs f.Ja, f.Jb; gamma f.acc_*, f.vel_*).
void closure_eval(const ClosureSpec& c, const FramePair& f, double* res, Eigen::MatrixXd* K,
                  int row, double* gamma);

// The wrench map W (6, rows) at the frames' placements: lam -> (force [N], torque
// about frame A's origin [N*m]) on body a, world axes (LoopClosure.wrench_map_batch).
void closure_wrench_map(const ClosureSpec& c, const pinocchio::SE3& Ma, const pinocchio::SE3& Mb,
                        Eigen::Matrix<double, 6, Eigen::Dynamic>& W);

// Task coordinates of the frames of a task (TaskSpec::parts): x, y, z, then roll,
// pitch, yaw of R_ref^T R (R = Rz(yaw) Ry(pitch) Rx(roll)). The error is value - target
// with roll and yaw wrapped to (-pi, pi]; the Jacobian rows of the angles are
// E(rpy)^-1 R_ref^T J_angular. Returns false at gimbal lock (|cos pitch| < 1e-6), as
// model.rotation_coordinates.inverse_rpy_jacobian raises there.
int task_rows(const std::vector<TaskPart>& parts);
// Whether a part has rotation rows (roll, pitch, yaw).
bool part_has_rotation(const TaskPart& part);
// One part's task drift d (6,) (x, y, z rows: the classical acceleration's linear part;
// roll, pitch, yaw rows: E^-1 (R_ref^T omega_dot - E_dot rpy_dot)) at the frame's
// rotation R, classical acceleration acc (linear, angular) at a = 0 and angular
// velocity w (world axes); false at gimbal lock (d then not written).
bool part_drift(const TaskPart& part, const Eigen::Matrix3d& R,
                const Eigen::Matrix<double, 6, 1>& acc, const Eigen::Vector3d& w,
                Eigen::Matrix<double, 6, 1>& d, double gimbal_cos = 1e-6);
// At the placements and joint Jacobians in data (computeJointJacobians done): the
// error against target (task_rows,) into err and the Jacobian into rows [row, row +
// task_rows) of J (when not null).
bool task_eval(const pinocchio::Model& model, pinocchio::Data& data,
               const std::vector<TaskPart>& parts, const double* target, double* err,
               Eigen::MatrixXd* J, int row, pinocchio::Data::Matrix6x& work,
               double gimbal_cos = 1e-6);

}  // namespace pd

namespace pd {

// The closures' rows from a frame batch (model.frames.FrameBatch, no model needed):
// for every sample k, with the closures' frame_a / frame_b (and the parts' frame) read
// as column indices into the batch's F frames: p (n, F, 3), R (n, F, 3, 3) (may be null
// when no closure needs rotations: identity), J (n, F, 6, nv) for K, acc (n, F, 6) and
// vel (n, F, 6) (linear, angular) for gamma. Out (each may be null): phi (n, m),
// K (n, m, nv), gamma (n, m).
void closure_terms(std::int64_t n, int F, int nv, const std::vector<ClosureSpec>& loops,
                   const double* p, const double* R, const double* J, const double* acc,
                   const double* vel, double* phi, double* K, double* gamma, int threads);

// The task's Jacobian Jt (n, nt, nv) (from R and J) and drift dt (n, nt) (from R, acc
// and vel), each may be null, as model.tasks computes them. Returns false when a sample
// is at gimbal lock (outputs then incomplete).
bool task_terms(std::int64_t n, int F, int nv, const std::vector<TaskPart>& parts,
                const double* R, const double* J, const double* acc, const double* vel,
                double* Jt, double* dt, int threads);

}  // namespace pd
