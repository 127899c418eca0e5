// closure_eval (closures.hpp) without allocations: the scratch it works in, owned by the
// caller (one per thread / per run), sized on first use and reused. The one
// implementation of the closures' phi, K and gamma that the batched kernels
// (closure_terms, track_positions) and the simulator's loop (simulator.cpp) share.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/multibody/data.hpp>

#include "closures.hpp"

namespace pd {

struct ClosureScratch {
  pinocchio::Data::Matrix6x dJ;             // J_a - J_b (6, nv)
  Eigen::Matrix<double, 3, Eigen::Dynamic> lin;  // subspace closures: d/dt of R_a^T d (3, nv)
  Eigen::Matrix<double, 6, Eigen::Dynamic> de;   // subspace closures: d/dt of e (dim, nv)
  pinocchio::Data::Matrix6x Ja, Jb;         // loops_eval: the two frames' Jacobians (6, nv)
};

// As closure_eval of closures.hpp, working in s (no heap allocation once s is sized).
// Each of res, K, gamma only when not null; f's velocities are read by kinds 2, 4, 5
// only (closure_reads_velocity).
void closure_eval(const ClosureSpec& c, const FramePair& f, double* res, Eigen::MatrixXd* K,
                  int row, double* gamma, ClosureScratch& s);

// At the joint placements and Jacobians in data (computeJointJacobians done): every
// closure's two frame placements (into data.oMf) and LOCAL_WORLD_ALIGNED Jacobians,
// then phi into res (m,) and K into rows [row, row + m) of K (each when not null), m
// the closures' rows. Returns m.
int loops_eval(const pinocchio::Model& model, pinocchio::Data& data,
               const std::vector<ClosureSpec>& loops, double* res, Eigen::MatrixXd* K, int row,
               ClosureScratch& s);

// The task's rotation coordinates (model.rotation_coordinates): roll, pitch, yaw of
// Rr = R_ref^T R into rpy and E(rpy)^-1 into Ei (rpy rates = Ei R_ref^T omega); false
// at gimbal lock (|cos pitch| < gimbal_cos, GIMBAL_LOCK_COS; Ei is then not written).
bool rpy_rates(const Eigen::Matrix3d& Rr, Eigen::Vector3d& rpy, Eigen::Matrix3d& Ei,
               double gimbal_cos = 1e-6);
// Their drift E^-1 (R_ref^T omega_dot - E_dot rpy_dot) at the frame's angular velocity
// w and classical angular acceleration acc_w at a = 0 (world axes).
Eigen::Vector3d rpy_drift(const Eigen::Matrix3d& Rref, const Eigen::Vector3d& rpy,
                          const Eigen::Matrix3d& Ei, const Eigen::Vector3d& w,
                          const Eigen::Vector3d& acc_w);

// Whether the drift gamma of this closure kind reads the frames' velocities.
inline bool closure_reads_velocity(int kind) {
  return kind == kRevolute || kind == kUniversal || kind == kPrismatic;
}

}  // namespace pd
