// Loop-closure and task mathematics at one configuration (see closures.hpp). Each
// case is the formula of its Python module in parallel_dyn/model/closures/ (named
// beside it), which tests/test_closure_kernels.py compares it with, and with finite
// differences.
#include "closures.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/spatial/explog.hpp>

namespace pd {

namespace {
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Matrix6x = pinocchio::Data::Matrix6x;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

// E (dim x r) of a subspace closure, from B (row-major)
Eigen::MatrixXd basis(const ClosureSpec& c, int dim) {
  Eigen::MatrixXd E(dim, c.r);
  for (int i = 0; i < dim; ++i)
    for (int j = 0; j < c.r; ++j) E(i, j) = c.B[i * c.r + j];
  return E;
}

constexpr double kGimbalLockCos = 1e-6;  // model.rotation_coordinates.GIMBAL_LOCK_COS

double wrap(double a) { return std::atan2(std::sin(a), std::cos(a)); }
}  // namespace

int closure_rows(const ClosureSpec& c) {
  switch (c.kind) {
    case kPlanarPoint: return 2;
    case kPoint: return 3;
    case kRevolute: return 5;
    case kFrame: return 6;
    case kUniversal: return 4;
    case kPrismatic: return 5;
    case kSubspacePoint:
    case kSubspaceFrame: {
      const int dim = c.kind == kSubspacePoint ? 3 : 6;
      if (c.r < 1 || c.r > dim)
        throw std::invalid_argument("a subspace closure has 1 to " + std::to_string(dim) +
                                    " rows, got " + std::to_string(c.r));
      return c.r;
    }
    default:
      throw std::invalid_argument("unknown closure kind " + std::to_string(c.kind) +
                                  " (valid: 0 to " + std::to_string(kClosureKinds - 1) + ")");
  }
}

void closure_eval(const ClosureSpec& c, const FramePair& f, double* res, Eigen::MatrixXd* K,
                  int row, double* gamma) {
  const Vec3 pa = f.Ma->translation(), pb = f.Mb->translation();
  const Mat3 Ra = f.Ma->rotation(), Rb = f.Mb->rotation();
  const Vec3 dp = pa - pb;  // p_a - p_b
  const int rows = closure_rows(c);
  Eigen::Map<Eigen::VectorXd> phi(res, res ? rows : 0), gam(gamma, gamma ? rows : 0);
  Matrix6x dJ;
  if (K) dJ = *f.Ja - *f.Jb;
  Eigen::Matrix<double, 6, 1> da = Eigen::Matrix<double, 6, 1>::Zero();
  if (gamma) da = *f.acc_a - *f.acc_b;
  switch (c.kind) {
    case kPlanarPoint: {  // planar_point.py: S = [E^T, 0]
      const Eigen::Map<const Eigen::Matrix<double, 3, 2, Eigen::RowMajor>> E(c.E);
      if (res) phi = E.transpose() * dp;
      if (K) K->middleRows(row, 2) = E.transpose() * dJ.topRows<3>();
      if (gamma) gam = E.transpose() * da.head<3>();
      break;
    }
    case kPoint:  // point.py
      if (res) phi = dp;
      if (K) K->middleRows(row, 3) = dJ.topRows<3>();
      if (gamma) gam = da.head<3>();
      break;
    case kFrame:  // frame.py
      if (res) {
        phi.head<3>() = dp;
        phi.tail<3>() = pinocchio::log3(Mat3(Ra * Rb.transpose()));
      }
      if (K) K->middleRows(row, 6) = dJ;
      if (gamma) gam = da;
      break;
    case kRevolute:
    case kUniversal: {  // axes.py: u in A, the w_k in B
      Vec3 u(0, 0, 1);
      Eigen::Matrix<double, 3, 2> W;
      int k_axes = 2;
      if (c.kind == kRevolute) {
        W << 1, 0, 0, 1, 0, 0;
      } else {
        u = Vec3(c.B[0], c.B[1], c.B[2]);
        W.col(0) = Vec3(c.B[3], c.B[4], c.B[5]);
        k_axes = 1;
      }
      const Vec3 ua = Ra * u;
      Eigen::Matrix<double, 3, 2> Wb = Rb * W;
      if (res) {
        phi.head<3>() = dp;
        for (int k = 0; k < k_axes; ++k) phi(3 + k) = Wb.col(k).dot(ua);
      }
      if (K) {
        K->middleRows(row, 3) = dJ.topRows<3>();
        for (int k = 0; k < k_axes; ++k)
          K->row(row + 3 + k) = ua.cross(Vec3(Wb.col(k))).transpose() * dJ.bottomRows<3>();
      }
      if (gamma) {
        const Vec3 wa = f.vel_a->tail<3>(), wb = f.vel_b->tail<3>();
        const Vec3 wr = wa - wb, dua = wa.cross(ua);
        gam.head<3>() = da.head<3>();
        for (int k = 0; k < k_axes; ++k) {
          const Vec3 e = Wb.col(k), de = wb.cross(e);
          gam(3 + k) = ua.cross(e).dot(da.tail<3>()) + (dua.cross(e) + ua.cross(de)).dot(wr);
        }
      }
      break;
    }
    case kPrismatic: {  // prismatic.py (along_axes with d = p_a - p_b)
      Eigen::Matrix<double, 3, 2> E;
      E << c.B[0], c.B[1], c.B[2], c.B[3], c.B[4], c.B[5];
      const Eigen::Matrix<double, 3, 2> Ea = Ra * E;
      if (res) {
        phi.head<2>() = Ea.transpose() * dp;
        phi.tail<3>() = pinocchio::log3(Mat3(Ra * Rb.transpose()));
      }
      if (K) {
        for (int k = 0; k < 2; ++k) {
          const Vec3 e = Ea.col(k);
          K->row(row + k) = e.transpose() * dJ.topRows<3>() +
                            e.cross(dp).transpose() * f.Ja->bottomRows<3>();
        }
        K->middleRows(row + 2, 3) = dJ.bottomRows<3>();
      }
      if (gamma) {
        const Vec3 wa = f.vel_a->tail<3>();
        const Vec3 dd = f.vel_a->head<3>() - f.vel_b->head<3>();
        const Vec3 acc_wa = f.acc_a->tail<3>();
        for (int k = 0; k < 2; ++k) {
          const Vec3 e = Ea.col(k), de = wa.cross(e);
          gam(k) = de.dot(dd) + e.dot(da.head<3>()) + (de.cross(dp) + e.cross(dd)).dot(wa) +
                   e.cross(dp).dot(acc_wa);
        }
        gam.tail<3>() = da.tail<3>();
      }
      break;
    }
    case kSubspacePoint:
    case kSubspaceFrame: {  // subspace.py: e = [R_a^T (p_b - p_a); log3(R_a^T R_b)]
      const bool frame = c.kind == kSubspaceFrame;
      const int dim = frame ? 6 : 3;
      const Eigen::MatrixXd E = basis(c, dim);
      const Vec3 d = -dp;  // p_b - p_a
      Mat3 Rrel;
      if (frame) Rrel = Ra.transpose() * Rb;
      if (res) {
        Eigen::VectorXd e(dim);
        e.head<3>() = Ra.transpose() * d;
        if (frame) e.tail<3>() = pinocchio::log3(Rrel);
        phi = E.transpose() * e;
      }
      if (K) {
        const Matrix6x& Ja = *f.Ja;
        const Matrix6x& Jb = *f.Jb;
        const Eigen::Index nv = Ja.cols();
        Eigen::MatrixXd de(dim, nv);
        // d/dt R_a^T d = R_a^T (d_dot + d x w_a)
        Eigen::Matrix<double, 3, Eigen::Dynamic> lin = Jb.topRows<3>() - Ja.topRows<3>();
        for (Eigen::Index x = 0; x < nv; ++x)
          lin.col(x) += d.cross(Vec3(Ja.block<3, 1>(3, x)));
        de.topRows<3>() = Ra.transpose() * lin;
        if (frame) {
          Mat3 Jl;
          pinocchio::Jlog3(Rrel, Jl);
          de.bottomRows<3>() = (Jl * Rb.transpose()) * (Jb.bottomRows<3>() - Ja.bottomRows<3>());
        }
        K->middleRows(row, c.r) = E.transpose() * de;
      }
      if (gamma) {  // on the manifold (d = 0, R_a = R_b, K v = 0)
        Eigen::VectorXd g(dim);
        const Eigen::Matrix<double, 6, 1> dba = -da;  // acc_b - acc_a
        g.head<3>() = Ra.transpose() * dba.head<3>();
        if (frame) g.tail<3>() = Rb.transpose() * dba.tail<3>();
        gam = E.transpose() * g;
      }
      break;
    }
    default:
      closure_rows(c);  // throws
  }
}

int task_rows(const std::vector<TaskPart>& parts) {
  int n = 0;
  for (const auto& p : parts) n += static_cast<int>(p.rows.size());
  return n;
}

bool task_eval(const pinocchio::Model& model, pinocchio::Data& data,
               const std::vector<TaskPart>& parts, const double* target, double* err,
               Eigen::MatrixXd* J, int row, Matrix6x& work) {
  int i = 0;
  for (const auto& part : parts) {  // model/tasks.py TaskMap.error_batch, jacobian_batch
    const auto fid = static_cast<pinocchio::FrameIndex>(part.frame);
    const pinocchio::SE3& M = pinocchio::updateFramePlacement(model, data, fid);
    bool has_rot = false;
    for (int r : part.rows) has_rot = has_rot || r >= 3;
    Eigen::Matrix<double, 6, 1> value = Eigen::Matrix<double, 6, 1>::Zero();
    value.head<3>() = M.translation();
    Mat3 Ei = Mat3::Zero();
    const Eigen::Map<const RowMat3> Rref(part.reference);
    if (has_rot) {  // rotation_coordinates.rpy_from_matrix, inverse_rpy_jacobian
      const Mat3 R = Rref.transpose() * M.rotation();
      const double roll = std::atan2(R(2, 1), R(2, 2));
      const double pitch = std::atan2(-R(2, 0), std::hypot(R(0, 0), R(1, 0)));
      const double yaw = std::atan2(R(1, 0), R(0, 0));
      value.tail<3>() << roll, pitch, yaw;
      const double cp = std::cos(pitch);
      if (std::abs(cp) < kGimbalLockCos) return false;
      const double tp = std::tan(pitch), cy = std::cos(yaw), sy = std::sin(yaw);
      Ei << cy / cp, sy / cp, 0.0, -sy, cy, 0.0, cy * tp, sy * tp, 1.0;
    }
    if (J) {
      work.setZero();
      pinocchio::getFrameJacobian(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED, work);
    }
    Eigen::Matrix<double, 3, Eigen::Dynamic> rot;
    if (J && has_rot) rot = (Ei * Rref.transpose()) * work.bottomRows<3>();
    for (int r : part.rows) {
      double e = value(r) - target[i];
      if (r == 3 || r == 5) e = wrap(e);  // roll and yaw are periodic
      err[i] = e;
      if (J) {
        if (r < 3)
          J->row(row + i) = work.row(r);
        else
          J->row(row + i) = rot.row(r - 3);
      }
      ++i;
    }
  }
  return true;
}

}  // namespace pd
