// Batched Newton inverse kinematics of independent task points (see newton_points.hpp).
#include "newton_points.hpp"

#include "closure_eval.hpp"
#include "parallel.hpp"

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
#include "model_io.hpp"
#include <pinocchio/spatial.hpp>

namespace pd {

namespace {
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using RowMatX = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;


// The residual [phi(q); x(q) - x] and its Jacobian [K; J_task] at q: the closures' and
// the task's mathematics of closures.cpp (closure_eval, task_eval).
class Evaluator {
 public:
  Evaluator(const Model& model, const std::vector<ClosureSpec>& loops, const TaskSpec& task,
            const double* reference, int rows)
      : model_(model), data_(model), loops_(loops), r(rows), J(rows, model.nv),
        Ja_(6, model.nv) {
    TaskPart part{task.frame, task.rows, {}};
    std::copy(reference, reference + 9, part.reference);
    parts_.push_back(part);
  }

  void operator()(const Eigen::VectorXd& q, const double* x) {
    pinocchio::computeJointJacobians(model_, data_, q);
    const int row = loops_eval(model_, data_, loops_, r.data(), &J, 0, cs_);
    // model.tasks.TaskMap: roll, pitch, yaw of R_ref^T R (false at gimbal lock)
    gimbal = !task_eval(model_, data_, parts_, x, r.data() + row, &J, row, Ja_);
  }

  bool gimbal = false;  // the last evaluation was at gimbal lock (pitch +-pi/2)

  const Model& model_;
  Data data_;
  const std::vector<ClosureSpec>& loops_;
  Eigen::VectorXd r;
  Eigen::MatrixXd J;

 private:
  std::vector<TaskPart> parts_;
  Data::Matrix6x Ja_;  // the task frame's Jacobian
  ClosureScratch cs_;
};
}  // namespace

struct PointNewton::Impl {
  Model model;
};

PointNewton::PointNewton(const std::string& serialized) : impl_(new Impl) {
  load_model(serialized, impl_->model);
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
    for (auto f : {c.frame_a, c.frame_b})
      if (f < 0 || f >= static_cast<std::int64_t>(model.nframes))
        throw std::invalid_argument("frame id out of range");
    m += closure_rows(c);  // throws on an unknown kind (closures.hpp)
  }
  if (task.frame < 0 || task.frame >= static_cast<std::int64_t>(model.nframes))
    throw std::invalid_argument("task frame id out of range");
  for (int t : task.rows)
    if (t < 0 || t > 5) throw std::invalid_argument("task rows must be in 0..5");
  const int rows = m + nt;

  auto run = [&](std::int64_t b, std::int64_t e) {
    Evaluator eval(model, loops, task, reference, rows);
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

  for_chunks(n, threads, run);
}

}  // namespace pd
