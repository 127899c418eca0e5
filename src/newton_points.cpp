// Batched Newton inverse kinematics of independent task points (see newton_points.hpp).
#include "newton_points.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <stdexcept>
#include <thread>

#include <Eigen/LU>
#include <Eigen/SVD>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>
#include <pinocchio/spatial.hpp>

namespace pd {

namespace {
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using RowMatX = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

const int kRows[4] = {2, 3, 5, 6};  // rows of each ClosureSpec kind
constexpr std::int64_t kMinChunk = 16;  // points per thread below which one thread is used
// model.rotation_coordinates.GIMBAL_LOCK_COS: |cos pitch| below which E is singular.
constexpr double kGimbalLockCos = 1e-6;

// The residual [phi(q); p(q)[rows] - x] and its Jacobian [K; J_task] at q.
class Evaluator {
 public:
  Evaluator(const Model& model, const std::vector<ClosureSpec>& loops, const TaskSpec& task,
            const Eigen::Matrix3d& reference, int rows)
      : model_(model), data_(model), loops_(loops), task_(task), r(rows),
        J(rows, model.nv), Rref_(reference), Ja_(6, model.nv), Jb_(6, model.nv) {
    for (int t : task.rows) has_rot_ = has_rot_ || t >= 3;
  }

  void operator()(const Eigen::VectorXd& q, const double* x) {
    pinocchio::computeJointJacobians(model_, data_, q);
    int row = 0;
    for (const auto& c : loops_) {
      const auto fa = static_cast<pinocchio::FrameIndex>(c.frame_a);
      const auto fb = static_cast<pinocchio::FrameIndex>(c.frame_b);
      const pinocchio::SE3 Ma = pinocchio::updateFramePlacement(model_, data_, fa);
      const pinocchio::SE3 Mb = pinocchio::updateFramePlacement(model_, data_, fb);
      Ja_.setZero();
      Jb_.setZero();
      pinocchio::getFrameJacobian(model_, data_, fa, pinocchio::LOCAL_WORLD_ALIGNED, Ja_);
      pinocchio::getFrameJacobian(model_, data_, fb, pinocchio::LOCAL_WORLD_ALIGNED, Jb_);
      const Eigen::Vector3d dp = Ma.translation() - Mb.translation();
      const Data::Matrix6x dJ = Ja_ - Jb_;
      switch (c.kind) {
        case 0: {  // planar point: E^T (p_a - p_b)
          const Eigen::Map<const Eigen::Matrix<double, 3, 2, Eigen::RowMajor>> E(c.E);
          r.segment<2>(row) = E.transpose() * dp;
          J.middleRows(row, 2) = E.transpose() * dJ.topRows<3>();
          break;
        }
        case 1:  // point
          r.segment<3>(row) = dp;
          J.middleRows(row, 3) = dJ.topRows<3>();
          break;
        case 2: {  // revolute: point + z_a orthogonal to x_b, y_b
          const Eigen::Vector3d za = Ma.rotation().col(2);
          const Eigen::Vector3d xb = Mb.rotation().col(0), yb = Mb.rotation().col(1);
          r.segment<3>(row) = dp;
          r(row + 3) = xb.dot(za);
          r(row + 4) = yb.dot(za);
          Eigen::Matrix<double, 2, 3> rot;
          rot.row(0) = za.cross(xb).transpose();
          rot.row(1) = za.cross(yb).transpose();
          J.middleRows(row, 3) = dJ.topRows<3>();
          J.middleRows(row + 3, 2) = rot * dJ.bottomRows<3>();
          break;
        }
        default:  // frame: point + log3(R_a R_b^T)
          r.segment<3>(row) = dp;
          r.segment<3>(row + 3) =
              pinocchio::log3(Eigen::Matrix3d(Ma.rotation() * Mb.rotation().transpose()));
          J.middleRows(row, 6) = dJ;
      }
      row += kRows[c.kind];
    }
    const auto ft = static_cast<pinocchio::FrameIndex>(task_.frame);
    const pinocchio::SE3 Mt = pinocchio::updateFramePlacement(model_, data_, ft);
    Ja_.setZero();
    pinocchio::getFrameJacobian(model_, data_, ft, pinocchio::LOCAL_WORLD_ALIGNED, Ja_);
    Eigen::Vector3d rpy = Eigen::Vector3d::Zero();
    Eigen::Matrix<double, 3, Eigen::Dynamic> Jrot;
    gimbal = false;
    if (has_rot_) {  // model.tasks.TaskMap: roll, pitch, yaw of R_ref^T R, rates E^-1 R_ref^T w
      const Eigen::Matrix3d Rr = Rref_.transpose() * Mt.rotation();
      rpy(0) = std::atan2(Rr(2, 1), Rr(2, 2));
      rpy(1) = std::atan2(-Rr(2, 0), std::hypot(Rr(0, 0), Rr(1, 0)));
      rpy(2) = std::atan2(Rr(1, 0), Rr(0, 0));
      const double cp = std::cos(rpy(1)), tp = std::tan(rpy(1));
      const double cy = std::cos(rpy(2)), sy = std::sin(rpy(2));
      gimbal = std::abs(cp) < kGimbalLockCos;
      Eigen::Matrix3d Ei = Eigen::Matrix3d::Zero();
      Ei(0, 0) = cy / cp;
      Ei(0, 1) = sy / cp;
      Ei(1, 0) = -sy;
      Ei(1, 1) = cy;
      Ei(2, 0) = cy * tp;
      Ei(2, 1) = sy * tp;
      Ei(2, 2) = 1.0;
      Jrot = Ei * (Rref_.transpose() * Ja_.bottomRows<3>());
    }
    for (std::size_t i = 0; i < task_.rows.size(); ++i) {
      const int t = task_.rows[i], ri = row + static_cast<int>(i);
      if (t < 3) {
        r(ri) = Mt.translation()(t) - x[i];
        J.row(ri) = Ja_.row(t);
      } else {
        double e = rpy(t - 3) - x[i];
        if (t != 4) e = std::atan2(std::sin(e), std::cos(e));  // roll and yaw wrap
        r(ri) = e;
        J.row(ri) = Jrot.row(t - 3);
      }
    }
  }

  bool gimbal = false;  // the last evaluation was at gimbal lock (pitch +-pi/2)

  const Model& model_;
  Data data_;
  const std::vector<ClosureSpec>& loops_;
  const TaskSpec& task_;
  Eigen::VectorXd r;
  Eigen::MatrixXd J;

 private:
  Eigen::Matrix3d Rref_;
  bool has_rot_ = false;
  Data::Matrix6x Ja_, Jb_;
};
}  // namespace

struct PointNewton::Impl {
  Model model;
};

PointNewton::PointNewton(const std::string& serialized) : impl_(new Impl) {
  impl_->model.loadFromString(serialized);
}
PointNewton::~PointNewton() = default;
int PointNewton::nq() const { return impl_->model.nq; }
int PointNewton::nv() const { return impl_->model.nv; }

void PointNewton::solve(std::int64_t n, const double* Q0, const double* X,
                        const std::vector<ClosureSpec>& loops, const TaskSpec& task,
                        const double* reference, double tol, int max_iter, double* Q,
                        double* res, double* A, int* iterations, int threads) {
  const Model& model = impl_->model;
  const int nq = model.nq, nv = model.nv, nt = static_cast<int>(task.rows.size());
  int m = 0;
  for (const auto& c : loops) {
    if (c.kind < 0 || c.kind > 3) throw std::invalid_argument("unknown closure kind");
    for (auto f : {c.frame_a, c.frame_b})
      if (f < 0 || f >= static_cast<std::int64_t>(model.nframes))
        throw std::invalid_argument("frame id out of range");
    m += kRows[c.kind];
  }
  if (task.frame < 0 || task.frame >= static_cast<std::int64_t>(model.nframes))
    throw std::invalid_argument("task frame id out of range");
  for (int t : task.rows)
    if (t < 0 || t > 5) throw std::invalid_argument("task rows must be in 0..5");
  const Eigen::Matrix3d Rref =
      Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(reference);
  const int rows = m + nt;

  auto run = [&](std::int64_t b, std::int64_t e) {
    Evaluator eval(model, loops, task, Rref, rows);
    Eigen::VectorXd q(nq), dq(nv);
    for (std::int64_t k = b; k < e; ++k) {
      q = Eigen::Map<const Eigen::VectorXd>(Q0 + k * nq, nq);
      const double* x = X + k * nt;
      double rn = 0.0;
      int it = 0;
      bool gimbal = false;
      for (it = 0; it <= max_iter; ++it) {
        eval(q, x);
        if (eval.gimbal) {  // the Python solver raises TaskSingularityError here
          gimbal = true;
          break;
        }
        rn = eval.r.norm();
        if (rn < tol || it == max_iter) break;
        bool done = false;
        if (rows == nv) {
          Eigen::PartialPivLU<Eigen::MatrixXd> lu(eval.J);
          bool singular = false;
          for (int i = 0; i < nv; ++i) singular = singular || lu.matrixLU()(i, i) == 0.0;
          if (!singular) {
            dq = -lu.solve(eval.r);
            done = true;
          }
        }
        if (!done) {
          Eigen::JacobiSVD<Eigen::MatrixXd> svd(eval.J, Eigen::ComputeThinU | Eigen::ComputeThinV);
          svd.setThreshold(std::numeric_limits<double>::epsilon() * std::max(rows, nv));
          dq = -svd.solve(eval.r);
        }
        const double len = dq.norm();
        if (len > 0.5) dq *= 0.5 / len;  // keep Newton near the branch it started on
        q = pinocchio::integrate(model, q, dq);
      }
      Eigen::Map<Eigen::VectorXd>(Q + k * nq, nq) = q;
      res[k] = rn;
      Eigen::Map<RowMatX>(A + k * rows * nv, rows, nv) = eval.J;
      iterations[k] = gimbal ? -1 : it;
    }
  };

  const std::int64_t t =
      std::max<std::int64_t>(1, std::min<std::int64_t>(threads, n / kMinChunk));
  if (t <= 1) {
    run(0, n);
    return;
  }
  std::vector<std::exception_ptr> errors(t);
  std::vector<std::thread> workers;
  const std::int64_t chunk = (n + t - 1) / t;
  for (std::int64_t i = 0; i < t; ++i) {
    const std::int64_t b = i * chunk, e = std::min(n, b + chunk);
    workers.emplace_back([&, i, b, e] {
      try {
        if (b < e) run(b, e);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    });
  }
  for (auto& w : workers) w.join();
  for (auto& err : errors)
    if (err) std::rethrow_exception(err);
}

}  // namespace pd
