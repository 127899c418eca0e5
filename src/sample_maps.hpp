// The one-sample steps of inverse dynamics that the batched kernels (kernels.cpp's
// projection and joint_wrench_maps) and the controller's step (controller.cpp) both
// run: written once here, the same operations in the same order on both paths.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>

namespace pd {

// Work matrices of project_sample (sized on first use, reused).
struct ProjectionWork {
  Eigen::MatrixXd KKt, Kiv;
  Eigen::VectorXd Kb;
  Eigen::PartialPivLU<Eigen::MatrixXd> luK;
};

// With G = A^-1 [0; I_d] (nv, d), the loop Jacobian K (m, nv), b = rnea (nv) and the
// actuated velocity indices iv (na): N = G[iv]^T (d, na), r = G^T b (d), and when
// m > 0 the loop forces lam = lam0 + Lam tau: lam0 = (K K^T)^-1 K b (m),
// Lam = -(K K^T)^-1 K[:, iv] (m, na).
template <class KT>
void project_sample(const Eigen::MatrixXd& G, const Eigen::MatrixBase<KT>& K,
                    const Eigen::VectorXd& b, const std::vector<std::int64_t>& iv,
                    Eigen::MatrixXd& N, Eigen::VectorXd& r, Eigen::VectorXd& lam0,
                    Eigen::MatrixXd& Lam, ProjectionWork& w) {
  const int na = static_cast<int>(iv.size());
  N.resize(G.cols(), na);
  for (int a = 0; a < na; ++a) N.col(a) = G.row(iv[a]).transpose();
  r.noalias() = G.transpose() * b;
  if (K.rows() == 0) return;
  w.KKt.noalias() = K * K.transpose();
  w.luK.compute(w.KKt);
  w.Kb.noalias() = K * b;
  lam0.noalias() = w.luK.solve(w.Kb);
  w.Kiv.resize(K.rows(), na);
  for (int a = 0; a < na; ++a) w.Kiv.col(a) = K.col(iv[a]);
  Lam.noalias() = w.luK.solve(w.Kiv);
  Lam = -Lam;
}

// The reaction wrench at one joint, affine in the torques: w = w0 + W tau (w0 (6),
// W (6, na); force, moment about the joint's origin, world axes, parent to child).
// R (3, 3, either storage order: the product is then each caller's own), pj: the
// joint's placement; f: its RNEA wrench (linear, angular) in its frame;
// Wl (6, m): the loops' wrench maps by rows; pa: frame a's origin of row l at pa + 3 l;
// sign (m): +1 / -1 / 0 (which body of the row's loop is below the joint); lam0 (m),
// Lam (m, na): the loop forces' map.
template <class RT, class WlT, class LamT, class W0T, class WT>
void joint_wrench_sample(const Eigen::MatrixBase<RT>& R, const Eigen::Vector3d& pj,
                         const Eigen::Matrix<double, 6, 1>& f, const Eigen::MatrixBase<WlT>& Wl,
                         const double* pa, const double* sign, const double* lam0,
                         const Eigen::MatrixBase<LamT>& Lam, const Eigen::MatrixBase<W0T>& w0_,
                         const Eigen::MatrixBase<WT>& W_) {
  using Vec3 = Eigen::Vector3d;
  auto& w = const_cast<Eigen::MatrixBase<W0T>&>(w0_);  // (Eigen's idiom for a block output)
  auto& W = const_cast<Eigen::MatrixBase<WT>&>(W_);
  w.template head<3>() = R * f.head<3>();
  w.template tail<3>() = R * f.tail<3>();
  W.setZero();
  Eigen::Matrix<double, 6, 1> c;
  for (Eigen::Index l = 0; l < Wl.cols(); ++l) {
    const double sg = sign[l];
    if (sg == 0.0) continue;  // neither or both bodies below the joint
    const Vec3 lin = Wl.col(l).template head<3>();
    const Vec3 arm = Eigen::Map<const Vec3>(pa + 3 * l) - pj;
    c.head<3>() = sg * lin;
    c.tail<3>() = sg * (Vec3(Wl.col(l).template tail<3>()) + arm.cross(lin));
    w -= c * lam0[l];
    W.noalias() -= c * Lam.row(l);
  }
}

}  // namespace pd
