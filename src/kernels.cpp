// Batched Pinocchio kernels (see kernels.hpp).
#include "kernels.hpp"
#include "sample_maps.hpp"
#include "closures.hpp"
#include "closure_eval.hpp"
#include "parallel.hpp"
#include "singular.hpp"

#include <algorithm>
#include <exception>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <thread>

#include <Eigen/LU>
#include <Eigen/SVD>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/spatial.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include "model_io.hpp"

namespace pd {

using Model = pinocchio::Model;
using Data = pinocchio::Data;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using RowMat6X = Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>;
using CVec = Eigen::Map<const Eigen::VectorXd>;
using Vec = Eigen::Map<Eigen::VectorXd>;

namespace {
}  // namespace

struct CoreModel::Impl {
  Model model;
  std::mutex mutex;
  std::vector<std::unique_ptr<Data>> pool;

  std::unique_ptr<Data> take() {
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (!pool.empty()) {
        auto d = std::move(pool.back());
        pool.pop_back();
        return d;
      }
    }
    return std::make_unique<Data>(model);
  }
  void give(std::unique_ptr<Data> d) {
    std::lock_guard<std::mutex> lock(mutex);
    pool.push_back(std::move(d));
  }

  // fn(begin, end, data) over [0, n) in chunks, each chunk with its own Data.
  template <class Fn>
  void parallel_for(std::int64_t n, int threads, Fn&& fn) {
    if (n <= 0) return;
    std::vector<std::unique_ptr<Data>> datas;
    for (std::int64_t i = 0; i < chunk_count(n, threads); ++i) datas.push_back(take());
    try {
      parallel_chunks(n, threads, [&](std::int64_t i, std::int64_t b, std::int64_t e) {
        fn(b, e, *datas[i]);
      });
    } catch (...) {
      for (auto& d : datas) give(std::move(d));
      throw;
    }
    for (auto& d : datas) give(std::move(d));
  }

  void check_frames(const std::vector<std::int64_t>& frames) const {
    for (auto f : frames)
      if (f < 0 || f >= static_cast<std::int64_t>(model.nframes))
        throw std::invalid_argument("frame id " + std::to_string(f) + " out of range [0, " +
                                    std::to_string(model.nframes) + ")");
  }
  void check_joints(const std::vector<std::int64_t>& joints) const {
    for (auto j : joints)
      if (j < 0 || j >= static_cast<std::int64_t>(model.njoints))
        throw std::invalid_argument("joint id " + std::to_string(j) + " out of range [0, " +
                                    std::to_string(model.njoints) + ")");
  }
};

CoreModel::CoreModel(const std::string& serialized) : impl_(new Impl) {
  load_model(serialized, impl_->model);
}
CoreModel::~CoreModel() = default;

int CoreModel::nq() const { return impl_->model.nq; }
int CoreModel::nv() const { return impl_->model.nv; }
int CoreModel::njoints() const { return impl_->model.njoints; }
int CoreModel::nframes() const { return static_cast<int>(impl_->model.nframes); }
std::string CoreModel::name() const { return impl_->model.name; }

void CoreModel::for_chunks(std::int64_t n, int threads, const ChunkFn& fn) {
  const Model& model = impl_->model;
  impl_->parallel_for(n, threads, [&](std::int64_t b, std::int64_t e, Data& data) {
    fn(model, data, b, e);
  });
}

void CoreModel::set_gravity(const double* g6) {
  // Called between batches only (the Python side holds the GIL and one lock).
  impl_->model.gravity.linear() = Eigen::Map<const Eigen::Vector3d>(g6);
  impl_->model.gravity.angular() = Eigen::Map<const Eigen::Vector3d>(g6 + 3);
}

void CoreModel::frame_placements(std::int64_t n, const double* Q,
                                 const std::vector<std::int64_t>& frames, double* p, double* R,
                                 double* J, int threads) {
  impl_->check_frames(frames);
  const Model& model = impl_->model;
  const std::int64_t F = static_cast<std::int64_t>(frames.size());
  const int nq = model.nq, nv = model.nv;
  impl_->parallel_for(n, threads, [&](std::int64_t b, std::int64_t e, Data& data) {
    pinocchio::Data::Matrix6x Jf(6, nv);
    for (std::int64_t k = b; k < e; ++k) {
      CVec q(Q + k * nq, nq);
      if (J)
        pinocchio::computeJointJacobians(model, data, q);
      else
        pinocchio::forwardKinematics(model, data, q);
      for (std::int64_t i = 0; i < F; ++i) {
        const auto fid = static_cast<pinocchio::FrameIndex>(frames[i]);
        const pinocchio::SE3& M = pinocchio::updateFramePlacement(model, data, fid);
        const std::int64_t ki = k * F + i;
        Eigen::Map<Eigen::Vector3d>(p + ki * 3) = M.translation();
        if (R) Eigen::Map<RowMat3>(R + ki * 9) = M.rotation();
        if (J) {
          Jf.setZero();
          pinocchio::getFrameJacobian(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED, Jf);
          Eigen::Map<RowMat6X>(J + ki * 6 * nv, 6, nv) = Jf;
        }
      }
    }
  });
}

void CoreModel::frame_bias(std::int64_t n, const double* Q, const double* V,
                           const std::vector<std::int64_t>& frames, double* acc, double* w,
                           double* vl, int threads) {
  impl_->check_frames(frames);
  const Model& model = impl_->model;
  const std::int64_t F = static_cast<std::int64_t>(frames.size());
  const int nq = model.nq, nv = model.nv;
  impl_->parallel_for(n, threads, [&](std::int64_t b, std::int64_t e, Data& data) {
    const Eigen::VectorXd zero = Eigen::VectorXd::Zero(nv);
    for (std::int64_t k = b; k < e; ++k) {
      pinocchio::forwardKinematics(model, data, CVec(Q + k * nq, nq), CVec(V + k * nv, nv), zero);
      for (std::int64_t i = 0; i < F; ++i) {
        const auto fid = static_cast<pinocchio::FrameIndex>(frames[i]);
        const std::int64_t ki = k * F + i;
        const pinocchio::Motion a = pinocchio::getFrameClassicalAcceleration(
            model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED);
        Eigen::Map<Eigen::Matrix<double, 6, 1>>(acc + ki * 6) = a.toVector();
        if (w || vl) {
          const pinocchio::Motion vf =
              pinocchio::getFrameVelocity(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED);
          if (w) Eigen::Map<Eigen::Vector3d>(w + ki * 3) = vf.angular();
          if (vl) Eigen::Map<Eigen::Vector3d>(vl + ki * 3) = vf.linear();
        }
      }
    }
  });
}

std::int64_t CoreModel::track_positions(std::int64_t n, const double* t, const double* X,
                                        int n_task, const double* q_guess,
                                        const std::vector<ClosureSpec>& loops,
                                        const TaskSpec& task, double tol, int max_iter,
                                        double* Q, int* iterations, double* res_fail) {
  const Model& model = impl_->model;
  const int nq = model.nq, nv = model.nv;
  std::vector<std::int64_t> frames;
  int m = 0;
  for (const auto& c : loops) {
    frames.push_back(c.frame_a);
    frames.push_back(c.frame_b);
    m += closure_rows(c);  // throws on an unknown kind (closures.hpp)
  }
  for (const auto& part : task.parts) frames.push_back(part.frame);
  impl_->check_frames(frames);
  if (task.parts.empty())
    throw std::invalid_argument("the task has no parts (model.tasks' frames and rows)");
  const int task_n = task_rows(task.parts);
  if (task_n != n_task)
    throw std::invalid_argument("the task has " + std::to_string(task_n) +
                                " rows, X has " + std::to_string(n_task) + " columns");
  for (const auto& part : task.parts)
    for (int r : part.rows)
      if (r < 0 || r > 5) throw std::invalid_argument("task row out of [0, 6)");
  bool gimbal_lock = false;
  const int rows = m + n_task;
  auto d = impl_->take();
  Data& data = *d;
  Eigen::VectorXd q(nq), res_v(rows), dq(nv);
  Eigen::MatrixXd Jac(rows, nv);
  Data::Matrix6x Ja(6, nv);  // the task frame's Jacobian
  ClosureScratch cs;
  std::int64_t solved = n;
  *res_fail = 0.0;

  // residual and Jacobian at q (kinematics of q computed here)
  auto evaluate = [&](const Eigen::VectorXd& qk, const double* xk) {
    pinocchio::computeJointJacobians(model, data, qk);
    loops_eval(model, data, loops, res_v.data(), &Jac, 0, cs);  // closures.cpp
    // the tasks of model.tasks (closures.cpp)
    gimbal_lock = !task_eval(model, data, task.parts, xk, res_v.data() + m, &Jac, m, Ja);
  };

  for (std::int64_t k = 0; k < n; ++k) {
    // the start: the guess, the previous solution, or the extrapolation of the last 3
    if (k == 0) {
      q = Eigen::Map<const Eigen::VectorXd>(q_guess, nq);
    } else if (k == 1) {
      q = Eigen::Map<const Eigen::VectorXd>(Q, nq);
    } else {
      const std::int64_t k0 = std::max<std::int64_t>(k - 3, 0);
      const int cnt = static_cast<int>(k - k0);
      const Eigen::Map<const Eigen::VectorXd> qlast(Q + (k - 1) * nq, nq);
      Eigen::VectorXd step = Eigen::VectorXd::Zero(nv);
      for (int i = 0; i < cnt; ++i) {
        double L = 1.0;
        for (int j = 0; j < cnt; ++j)
          if (j != i) L *= (t[k] - t[k0 + j]) / (t[k0 + i] - t[k0 + j]);
        const Eigen::Map<const Eigen::VectorXd> qi(Q + (k0 + i) * nq, nq);
        step += L * pinocchio::difference(model, qlast, qi);
      }
      q = pinocchio::integrate(model, qlast, step);
    }
    double res = 0.0;
    int it = 0;
    for (it = 0; it <= max_iter; ++it) {
      evaluate(q, X + k * n_task);
      res = gimbal_lock ? std::numeric_limits<double>::infinity() : res_v.norm();
      if (gimbal_lock) break;
      if (res < tol || it == max_iter) break;
      if (rows == nv) {
        Eigen::PartialPivLU<Eigen::MatrixXd> lu(Jac);
        bool singular = false;
        for (int i = 0; i < nv; ++i) singular = singular || lu.matrixLU()(i, i) == 0.0;
        if (!singular) {
          dq = -lu.solve(res_v);
        } else {
          Eigen::JacobiSVD<Eigen::MatrixXd> svd(Jac, Eigen::ComputeThinU | Eigen::ComputeThinV);
          svd.setThreshold(std::numeric_limits<double>::epsilon() * std::max(rows, nv));
          dq = -svd.solve(res_v);
        }
      } else {
        Eigen::JacobiSVD<Eigen::MatrixXd> svd(Jac, Eigen::ComputeThinU | Eigen::ComputeThinV);
        svd.setThreshold(std::numeric_limits<double>::epsilon() * std::max(rows, nv));
        dq = -svd.solve(res_v);
      }
      const double len = dq.norm();
      if (len > 0.5) dq *= 0.5 / len;  // keep Newton near the branch it started on
      q = pinocchio::integrate(model, q, dq);
    }
    Eigen::Map<Eigen::VectorXd>(Q + k * nq, nq) = q;
    iterations[k] = it;
    if (!(res < tol)) {
      solved = k;
      *res_fail = res;
      break;
    }
  }
  impl_->give(std::move(d));
  return solved;
}

void CoreModel::rnea(std::int64_t n, const double* Q, const double* V, const double* A,
                     const std::vector<std::int64_t>& joints, double* b, double* f, double* R,
                     double* p, int threads) {
  impl_->check_joints(joints);
  const Model& model = impl_->model;
  const std::int64_t nj = static_cast<std::int64_t>(joints.size());
  const int nq = model.nq, nv = model.nv;
  impl_->parallel_for(n, threads, [&](std::int64_t s, std::int64_t e, Data& data) {
    for (std::int64_t k = s; k < e; ++k) {
      CVec q(Q + k * nq, nq);
      Vec(b + k * nv, nv) =
          pinocchio::rnea(model, data, q, CVec(V + k * nv, nv), CVec(A + k * nv, nv));
      if (nj == 0) continue;
      // rnea works in local frames: compose the world placements from its liMi, the
      // products forwardKinematics(q) would make (same factors, same order)
      for (pinocchio::JointIndex i = 1; i < static_cast<pinocchio::JointIndex>(model.njoints);
           ++i) {
        const pinocchio::JointIndex parent = model.parents[i];
        if (parent > 0)
          data.oMi[i] = data.oMi[parent] * data.liMi[i];
        else
          data.oMi[i] = data.liMi[i];
      }
      for (std::int64_t i = 0; i < nj; ++i) {
        const auto j = static_cast<pinocchio::JointIndex>(joints[i]);
        const std::int64_t ki = k * nj + i;
        if (f) Eigen::Map<Eigen::Matrix<double, 6, 1>>(f + ki * 6) = data.f[j].toVector();
        if (R) Eigen::Map<RowMat3>(R + ki * 9) = data.oMi[j].rotation();
        if (p) Eigen::Map<Eigen::Vector3d>(p + ki * 3) = data.oMi[j].translation();
      }
    }
  });
}

void projection(std::int64_t n, int m, int d, int nv, const double* A, const double* b,
                const std::vector<std::int64_t>& iv, double* G, double* N, double* r,
                double* lam0, double* Lam, double* sigma, int threads, bool G_given) {
  using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using CRowMap = Eigen::Map<const RowMat>;
  using RowMap = Eigen::Map<RowMat>;
  const int rows = m + d;
  const int na = static_cast<int>(iv.size());
  for (auto i : iv)
    if (i < 0 || i >= nv)
      throw std::invalid_argument("actuated velocity index " + std::to_string(i) +
                                  " out of range [0, " + std::to_string(nv) + ")");
  parallel_chunks(n, threads, [&](std::int64_t, std::int64_t s, std::int64_t e) {
    // every work matrix allocated once per chunk, not per sample
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(rows, d);
    rhs.bottomRows(d).setIdentity();
    Eigen::MatrixXd Ak(rows, nv), Gk(nv, d), Nk(d, na), Lk(m, na);
    Eigen::VectorXd bk(nv), rk(d), lk(m), inv;
    Eigen::PartialPivLU<Eigen::MatrixXd> luA(rows == nv && !G_given ? rows : 0);
    ProjectionWork work;
    Eigen::JacobiSVD<Eigen::MatrixXd> svdA;
    SingularWork svd_work;
    for (std::int64_t k = s; k < e; ++k) {
      Ak = CRowMap(A + k * rows * nv, rows, nv);
      bk = CVec(b + k * nv, nv);
      if (G_given) {  // the caller solved with the tracking's factors (the same bits)
        Gk = CRowMap(G + k * nv * d, nv, d);
      } else if (rows == nv) {
        luA.compute(Ak);
        Gk.noalias() = luA.solve(rhs);
      } else {  // NumPy's pinv: SVD, singular values below 1e-15 * the largest dropped
        svdA.compute(Ak, Eigen::ComputeThinU | Eigen::ComputeThinV);
        const auto& sv = svdA.singularValues();
        const double cut = 1e-15 * (sv.size() ? sv(0) : 0.0);
        inv = sv;
        for (int i = 0; i < sv.size(); ++i) inv(i) = sv(i) > cut ? 1.0 / sv(i) : 0.0;
        Gk.noalias() = svdA.matrixV() * inv.asDiagonal() * (svdA.matrixU().transpose() * rhs);
      }
      if (!G_given) RowMap(G + k * nv * d, nv, d) = Gk;
      project_sample(Gk, Ak.topRows(m), bk, iv, Nk, rk, lk, Lk, work);  // sample_maps.hpp
      RowMap(N + k * d * na, d, na) = Nk;
      Vec(r + k * d, d) = rk;
      if (m > 0) {
        Vec(lam0 + k * m, m) = lk;
        RowMap(Lam + k * m * na, m, na) = Lk;
      }
      if (d > 0 && na > 0) {
        sigma[k] = smallest_singular_value(Nk, svd_work);  // singular.hpp
      } else {
        sigma[k] = 0.0;
      }
    }
  });
}

void joint_wrench_maps(std::int64_t n, int J, int m, int na, const double* f, const double* Rj,
                       const double* pj, const double* Wl, const double* pa, const double* sign,
                       const double* lam0, const double* Lam, double* w0, double* W,
                       int threads) {
  using CVec3 = Eigen::Map<const Eigen::Vector3d>;
  using CRowMat = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                                Eigen::RowMajor>>;
  parallel_chunks(n, threads, [&](std::int64_t, std::int64_t s, std::int64_t e) {
    for (std::int64_t k = s; k < e; ++k) {
      const CRowMat Wk(Wl + k * 6 * m, 6, m), Lk(Lam + k * m * na, m, na);
      for (int i = 0; i < J; ++i) {  // sample_maps.hpp
        const std::int64_t ki = k * J + i;
        joint_wrench_sample(Eigen::Map<const RowMat3>(Rj + ki * 9),
                            Eigen::Vector3d(CVec3(pj + ki * 3)),
                            Eigen::Matrix<double, 6, 1>(Eigen::Map<const Eigen::Matrix<double, 6, 1>>(f + ki * 6)),
                            Wk, pa + k * m * 3, sign + i * m, lam0 + k * m, Lk,
                            Eigen::Map<Eigen::Matrix<double, 6, 1>>(w0 + ki * 6),
                            Eigen::Map<Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>>(
                                W + ki * 6 * na, 6, na));
      }
    }
  });
}

int hardware_threads() {
  const unsigned h = std::thread::hardware_concurrency();
  return h == 0 ? 1 : static_cast<int>(h);
}

}  // namespace pd
