// Loop-closure and task mathematics at one configuration (see closures.hpp). Each
// case is the formula of its Python module in parallel_dyn/model/closures/ (named
// beside it), which tests/test_closure_kernels.py compares it with, and with finite
// differences.
#include "closures.hpp"
#include "closure_eval.hpp"
#include "parallel.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <thread>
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
  ClosureScratch s;
  closure_eval(c, f, res, K, row, gamma, s);
}

void closure_eval(const ClosureSpec& c, const FramePair& f, double* res, Eigen::MatrixXd* K,
                  int row, double* gamma, ClosureScratch& s) {
  const Vec3 pa = f.Ma->translation(), pb = f.Mb->translation();
  const Mat3& Ra = f.Ma->rotation();
  const Mat3& Rb = f.Mb->rotation();
  const Vec3 dp = pa - pb;  // p_a - p_b
  const int rows = closure_rows(c);
  Eigen::Map<Eigen::VectorXd> phi(res, res ? rows : 0), gam(gamma, gamma ? rows : 0);
  Matrix6x& dJ = s.dJ;
  if (K) dJ.noalias() = *f.Ja - *f.Jb;
  Eigen::Matrix<double, 6, 1> da = Eigen::Matrix<double, 6, 1>::Zero();
  if (gamma) da = *f.acc_a - *f.acc_b;
  switch (c.kind) {
    case kPlanarPoint: {  // planar_point.py: S = [E^T, 0]
      const Eigen::Map<const Eigen::Matrix<double, 3, 2, Eigen::RowMajor>> E(c.E);
      if (res) phi.noalias() = E.transpose() * dp;
      if (K) K->middleRows(row, 2).noalias() = E.transpose().lazyProduct(dJ.topRows<3>());
      if (gamma) gam.noalias() = E.transpose() * da.head<3>();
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
        W.col(1).setZero();
        k_axes = 1;
      }
      const Vec3 ua = Ra * u;
      const Eigen::Matrix<double, 3, 2> Wb = Rb * W;
      if (res) {
        phi.head<3>() = dp;
        for (int k = 0; k < k_axes; ++k) phi(3 + k) = Wb.col(k).dot(ua);
      }
      if (K) {
        K->middleRows(row, 3) = dJ.topRows<3>();
        for (int k = 0; k < k_axes; ++k) {
          const Vec3 r = ua.cross(Vec3(Wb.col(k)));
          K->row(row + 3 + k).noalias() = r.transpose() * dJ.bottomRows<3>();
        }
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
      const Eigen::Map<const Eigen::Matrix<double, 3, 2, Eigen::RowMajor>> E(c.B);
      const Eigen::Matrix<double, 3, 2> Ea = Ra * E;
      if (res) {
        phi(0) = Ea.col(0).dot(dp);
        phi(1) = Ea.col(1).dot(dp);
        phi.tail<3>() = pinocchio::log3(Mat3(Ra * Rb.transpose()));
      }
      if (K) {
        for (int k = 0; k < 2; ++k) {
          const Vec3 e = Ea.col(k);
          const Vec3 lever = e.cross(dp);
          K->row(row + k).noalias() = e.transpose() * dJ.topRows<3>();
          K->row(row + k).noalias() += lever.transpose() * f.Ja->bottomRows<3>();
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
      const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                          Eigen::RowMajor>> E(c.B, dim, c.r);
      const Vec3 d = -dp;  // p_b - p_a
      Mat3 Rrel;
      if (frame) Rrel = Ra.transpose() * Rb;
      if (res) {
        Eigen::Matrix<double, 6, 1> e;
        e.head<3>() = Ra.transpose() * d;
        if (frame) e.tail<3>() = pinocchio::log3(Rrel);
        phi.noalias() = E.transpose() * e.head(dim);
      }
      if (K) {
        const Matrix6x& Ja = *f.Ja;
        const Matrix6x& Jb = *f.Jb;
        const Eigen::Index nv = Ja.cols();
        // d/dt R_a^T d = R_a^T (d_dot + d x w_a)
        s.lin.resize(3, nv);
        s.de.resize(6, nv);
        for (Eigen::Index x = 0; x < nv; ++x)
          s.lin.col(x) = Jb.col(x).head<3>() - Ja.col(x).head<3>() +
                         d.cross(Vec3(Ja.col(x).tail<3>()));
        s.de.topRows<3>().noalias() = Ra.transpose() * s.lin;
        if (frame) {
          Mat3 Jl;
          pinocchio::Jlog3(Rrel, Jl);
          const Mat3 JlRbT = Jl * Rb.transpose();
          s.de.bottomRows<3>().noalias() = JlRbT * (Jb.bottomRows<3>() - Ja.bottomRows<3>());
        }
        K->middleRows(row, c.r).noalias() = E.transpose().lazyProduct(s.de.topRows(dim));
      }
      if (gamma) {  // on the manifold (d = 0, R_a = R_b, K v = 0)
        Eigen::Matrix<double, 6, 1> g;
        const Eigen::Matrix<double, 6, 1> dba = -da;  // acc_b - acc_a
        g.head<3>() = Ra.transpose() * dba.head<3>();
        if (frame) g.tail<3>() = Rb.transpose() * dba.tail<3>();
        gam.noalias() = E.transpose() * g.head(dim);
      }
      break;
    }
    default:
      closure_rows(c);  // throws
  }
}

void closure_wrench_map(const ClosureSpec& c, const pinocchio::SE3& Ma, const pinocchio::SE3& Mb,
                        Eigen::Matrix<double, 6, Eigen::Dynamic>& W) {
  const int rows = closure_rows(c);
  W.setZero(6, rows);
  const Mat3& Ra = Ma.rotation();
  switch (c.kind) {
    case kPlanarPoint:  // planar_point.py: S^T = [E; 0]
      W.topRows<3>() = Eigen::Map<const Eigen::Matrix<double, 3, 2, Eigen::RowMajor>>(c.E);
      break;
    case kPoint:  // point.py: the force alone
      W.topRows<3>().setIdentity();
      break;
    case kFrame:  // frame.py: S^T = I
      W.setIdentity();
      break;
    case kRevolute:
    case kUniversal: {  // axes.py: the force and a moment about each u_a x w_k
      W.block<3, 3>(0, 0).setIdentity();
      const Vec3 ua = c.kind == kRevolute ? Vec3(Ra.col(2)) : Vec3(Ra * Vec3(c.B[0], c.B[1], c.B[2]));
      if (c.kind == kRevolute) {
        W.block<3, 1>(3, 3) = ua.cross(Vec3(Mb.rotation().col(0)));
        W.block<3, 1>(3, 4) = ua.cross(Vec3(Mb.rotation().col(1)));
      } else {
        W.block<3, 1>(3, 3) = ua.cross(Vec3(Mb.rotation() * Vec3(c.B[3], c.B[4], c.B[5])));
      }
      break;
    }
    case kPrismatic: {  // prismatic.py: E lam at B's origin (moment e_i x d), the moment
      const Eigen::Map<const Eigen::Matrix<double, 3, 2, Eigen::RowMajor>> E(c.B);
      const Eigen::Matrix<double, 3, 2> Ea = Ra * E;
      const Vec3 d = Ma.translation() - Mb.translation();
      W.block<3, 2>(0, 0) = Ea;
      for (int k = 0; k < 2; ++k) W.block<3, 1>(3, k) = Vec3(Ea.col(k)).cross(d);
      W.block<3, 3>(3, 2).setIdentity();
      break;
    }
    case kSubspacePoint:
    case kSubspaceFrame: {  // subspace.py: -R_a E (each 3-row half of E for a frame)
      const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                          Eigen::RowMajor>> E(c.B, c.kind == kSubspacePoint ? 3 : 6,
                                                              c.r);
      W.topRows<3>().noalias() = -Ra * E.topRows<3>();
      if (c.kind == kSubspaceFrame) W.bottomRows<3>().noalias() = -Ra * E.bottomRows<3>();
      break;
    }
    default:
      break;  // closure_rows threw
  }
}

int loops_eval(const pinocchio::Model& model, pinocchio::Data& data,
               const std::vector<ClosureSpec>& loops, double* res, Eigen::MatrixXd* K, int row,
               ClosureScratch& s) {
  if (s.Ja.cols() != model.nv) {
    s.Ja = Matrix6x::Zero(6, model.nv);
    s.Jb = Matrix6x::Zero(6, model.nv);
  }
  int m = 0;
  for (const auto& c : loops) {
    const auto fa = static_cast<pinocchio::FrameIndex>(c.frame_a);
    const auto fb = static_cast<pinocchio::FrameIndex>(c.frame_b);
    const pinocchio::SE3& Ma = pinocchio::updateFramePlacement(model, data, fa);
    const pinocchio::SE3& Mb = pinocchio::updateFramePlacement(model, data, fb);
    FramePair f{&Ma, &Mb};
    if (K) {
      s.Ja.setZero();
      s.Jb.setZero();
      pinocchio::getFrameJacobian(model, data, fa, pinocchio::LOCAL_WORLD_ALIGNED, s.Ja);
      pinocchio::getFrameJacobian(model, data, fb, pinocchio::LOCAL_WORLD_ALIGNED, s.Jb);
      f.Ja = &s.Ja;
      f.Jb = &s.Jb;
    }
    closure_eval(c, f, res ? res + m : nullptr, K, row + m, nullptr, s);
    m += closure_rows(c);
  }
  return m;
}

// rotation_coordinates.rpy_from_matrix, inverse_rpy_jacobian
bool rpy_rates(const Mat3& Rr, Vec3& rpy, Mat3& Ei, double gimbal_cos) {
  rpy << std::atan2(Rr(2, 1), Rr(2, 2)), std::atan2(-Rr(2, 0), std::hypot(Rr(0, 0), Rr(1, 0))),
      std::atan2(Rr(1, 0), Rr(0, 0));
  const double cp = std::cos(rpy(1));
  if (std::abs(cp) < gimbal_cos) return false;
  const double tp = std::tan(rpy(1)), cy = std::cos(rpy(2)), sy = std::sin(rpy(2));
  Ei << cy / cp, sy / cp, 0.0, -sy, cy, 0.0, cy * tp, sy * tp, 1.0;
  return true;
}

Vec3 rpy_drift(const Mat3& Rref, const Vec3& rpy, const Mat3& Ei, const Vec3& w,
               const Vec3& acc_w) {
  const Vec3 rd = Ei * (Rref.transpose() * w);
  const double cp = std::cos(rpy(1)), sp = std::sin(rpy(1)), cy = std::cos(rpy(2)),
               sy = std::sin(rpy(2)), dp = rd(1), dy = rd(2);
  Mat3 D = Mat3::Zero();
  D(0, 0) = -sy * cp * dy - cy * sp * dp;
  D(0, 1) = -cy * dy;
  D(1, 0) = cy * cp * dy - sy * sp * dp;
  D(1, 1) = -sy * dy;
  D(2, 0) = -cp * dp;
  return Ei * (Rref.transpose() * acc_w - D * rd);
}

int task_rows(const std::vector<TaskPart>& parts) {
  int n = 0;
  for (const auto& p : parts) n += static_cast<int>(p.rows.size());
  return n;
}

bool part_has_rotation(const TaskPart& part) {
  for (int r : part.rows)
    if (r >= 3) return true;
  return false;
}

bool part_drift(const TaskPart& part, const Mat3& R, const Eigen::Matrix<double, 6, 1>& acc,
                const Vec3& w, Eigen::Matrix<double, 6, 1>& d, double gimbal_cos) {
  d.setZero();
  d.head<3>() = acc.head<3>();
  if (!part_has_rotation(part)) return true;
  const Eigen::Map<const RowMat3> Rref(part.reference);
  Mat3 Ei;
  Vec3 rpy;
  if (!rpy_rates(Mat3(Rref.transpose() * R), rpy, Ei, gimbal_cos)) return false;
  d.tail<3>() = rpy_drift(Rref, rpy, Ei, w, acc.tail<3>());  // model/tasks.py drift_batch
  return true;
}

bool task_eval(const pinocchio::Model& model, pinocchio::Data& data,
               const std::vector<TaskPart>& parts, const double* target, double* err,
               Eigen::MatrixXd* J, int row, Matrix6x& work, double gimbal_cos) {
  int i = 0;
  for (const auto& part : parts) {  // model/tasks.py TaskMap.error_batch, jacobian_batch
    const auto fid = static_cast<pinocchio::FrameIndex>(part.frame);
    const pinocchio::SE3& M = pinocchio::updateFramePlacement(model, data, fid);
    const bool has_rot = part_has_rotation(part);
    Eigen::Matrix<double, 6, 1> value = Eigen::Matrix<double, 6, 1>::Zero();
    value.head<3>() = M.translation();
    Mat3 Ei = Mat3::Zero();
    const Eigen::Map<const RowMat3> Rref(part.reference);
    if (has_rot) {  // rotation_coordinates.rpy_from_matrix, inverse_rpy_jacobian
      Vec3 rpy;
      if (!rpy_rates(Mat3(Rref.transpose() * M.rotation()), rpy, Ei, gimbal_cos)) return false;
      value.tail<3>() = rpy;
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

namespace {
pinocchio::SE3 placement(const double* p, const double* R, std::int64_t ki) {
  pinocchio::SE3 M = pinocchio::SE3::Identity();
  M.translation() = Eigen::Map<const Vec3>(p + ki * 3);
  if (R) M.rotation() = Eigen::Map<const RowMat3>(R + ki * 9);
  return M;
}
}  // namespace

void closure_terms(std::int64_t n, int F, int nv, const std::vector<ClosureSpec>& loops,
                   const double* p, const double* R, const double* J, const double* acc,
                   const double* vel, double* phi, double* K, double* gamma, int threads) {
  int m = 0;
  for (const auto& c : loops) {
    m += closure_rows(c);
    if (c.frame_a < 0 || c.frame_a >= F || c.frame_b < 0 || c.frame_b >= F)
      throw std::invalid_argument("closure frame column out of range [0, " +
                                  std::to_string(F) + ")");
  }
  if (K && !J) throw std::invalid_argument("K needs the frames' Jacobians");
  if (gamma && (!acc || !vel)) throw std::invalid_argument("gamma needs acc and vel");
  using CMat6X = Eigen::Map<const Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>>;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  for_chunks(n, threads, [&](std::int64_t b, std::int64_t e) {
    Matrix6x Ja(6, nv), Jb(6, nv);
    Eigen::MatrixXd Kk(m, nv);
    ClosureScratch cs;
    Vec6 aa, ab, va, vb;
    for (std::int64_t k = b; k < e; ++k) {
      int row = 0;
      for (const auto& c : loops) {
        const std::int64_t ia = k * F + c.frame_a, ib = k * F + c.frame_b;
        const pinocchio::SE3 Ma = placement(p, R, ia), Mb = placement(p, R, ib);
        FramePair fp{&Ma, &Mb};
        if (K) {
          Ja = CMat6X(J + ia * 6 * nv, 6, nv);
          Jb = CMat6X(J + ib * 6 * nv, 6, nv);
          fp.Ja = &Ja;
          fp.Jb = &Jb;
        }
        if (gamma) {
          aa = Eigen::Map<const Vec6>(acc + ia * 6);
          ab = Eigen::Map<const Vec6>(acc + ib * 6);
          va = Eigen::Map<const Vec6>(vel + ia * 6);
          vb = Eigen::Map<const Vec6>(vel + ib * 6);
          fp.acc_a = &aa;
          fp.acc_b = &ab;
          fp.vel_a = &va;
          fp.vel_b = &vb;
        }
        closure_eval(c, fp, phi ? phi + k * m + row : nullptr, K ? &Kk : nullptr, row,
                     gamma ? gamma + k * m + row : nullptr, cs);
        row += closure_rows(c);
      }
      if (K)
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
            K + k * m * nv, m, nv) = Kk;
    }
  });
}

bool task_terms(std::int64_t n, int F, int nv, const std::vector<TaskPart>& parts,
                const double* R, const double* J, const double* acc, const double* vel,
                double* Jt, double* dt, int threads) {
  const int nt = task_rows(parts);
  bool any_rot = false;
  for (const auto& part : parts) {
    if (part.frame < 0 || part.frame >= F)
      throw std::invalid_argument("task frame column out of range [0, " + std::to_string(F) +
                                  ")");
    for (int r : part.rows) {
      if (r < 0 || r > 5) throw std::invalid_argument("task row out of [0, 6)");
      any_rot = any_rot || r >= 3;
    }
  }
  if (any_rot && !R) throw std::invalid_argument("rotation coordinates need R");
  if (Jt && !J) throw std::invalid_argument("the task Jacobian needs J");
  if (dt && (!acc || !vel)) throw std::invalid_argument("the task drift needs acc and vel");
  std::vector<char> bad(static_cast<std::size_t>(std::max<std::int64_t>(n, 0)), 0);
  using CMat6X = Eigen::Map<const Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>>;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  for_chunks(n, threads, [&](std::int64_t b, std::int64_t e) {
    Eigen::MatrixXd Jk(nt, nv);
    Matrix6x Jf(6, nv);
    for (std::int64_t k = b; k < e && !bad[k]; ++k) {
      int i = 0;
      for (const auto& part : parts) {  // model/tasks.py jacobian_batch, drift_batch
        const std::int64_t ki = k * F + part.frame;
        const bool has_rot = part_has_rotation(part);
        const Eigen::Map<const RowMat3> Rref(part.reference);
        const Mat3 Rk = has_rot ? Mat3(Eigen::Map<const RowMat3>(R + ki * 9)) : Mat3::Identity();
        Mat3 Ei;
        Vec3 rpy;
        Vec6 d = Vec6::Zero();
        if ((has_rot && !rpy_rates(Mat3(Rref.transpose() * Rk), rpy, Ei)) ||
            (dt && !part_drift(part, Rk, Eigen::Map<const Vec6>(acc + ki * 6),
                               Eigen::Map<const Vec6>(vel + ki * 6).tail<3>(), d))) {
          bad[k] = 1;
          break;
        }
        if (Jt) {
          Jf = CMat6X(J + ki * 6 * nv, 6, nv);
          if (has_rot) Jf.bottomRows<3>() = (Ei * Rref.transpose()) * Jf.bottomRows<3>();
        }
        for (int r : part.rows) {
          if (Jt) Jk.row(i) = Jf.row(r);
          if (dt) dt[k * nt + i] = d(r);
          ++i;
        }
      }
      if (Jt && !bad[k])
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
            Jt + k * nt * nv, nt, nv) = Jk;
    }
  });
  for (char c : bad)
    if (c) return false;
  return true;
}

}  // namespace pd
