// Batched Pinocchio kernels (see kernels.hpp).
#include "kernels.hpp"

#include <algorithm>
#include <exception>
#include <mutex>
#include <stdexcept>
#include <thread>

#include <Eigen/LU>
#include <Eigen/SVD>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>

namespace pd {

using Model = pinocchio::Model;
using Data = pinocchio::Data;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using RowMat6X = Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>;
using CVec = Eigen::Map<const Eigen::VectorXd>;
using Vec = Eigen::Map<Eigen::VectorXd>;

namespace {
// Below this many samples per thread, one more thread costs more than it saves.
constexpr std::int64_t kMinChunk = 16;

// fn(chunk, begin, end) over [0, n) split in contiguous chunks, one per thread
// (at most `threads`, at least kMinChunk samples each); exceptions are rethrown.
template <class Fn>
void parallel_chunks(std::int64_t n, int threads, Fn&& fn) {
  if (n <= 0) return;
  const std::int64_t t =
      std::max<std::int64_t>(1, std::min<std::int64_t>(threads, n / kMinChunk));
  if (t == 1) {
    fn(std::int64_t(0), std::int64_t(0), n);
    return;
  }
  std::vector<std::exception_ptr> errors(t);
  std::vector<std::thread> workers;
  const std::int64_t chunk = (n + t - 1) / t;
  for (std::int64_t i = 0; i < t; ++i) {
    const std::int64_t b = i * chunk, e = std::min(n, b + chunk);
    workers.emplace_back([&, i, b, e] {
      try {
        if (b < e) fn(i, b, e);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    });
  }
  for (auto& w : workers) w.join();
  for (auto& err : errors)
    if (err) std::rethrow_exception(err);
}

std::int64_t chunk_count(std::int64_t n, int threads) {
  return std::max<std::int64_t>(1, std::min<std::int64_t>(threads, n / kMinChunk));
}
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
  impl_->model.loadFromString(serialized);
}
CoreModel::~CoreModel() = default;

int CoreModel::nq() const { return impl_->model.nq; }
int CoreModel::nv() const { return impl_->model.nv; }
int CoreModel::njoints() const { return impl_->model.njoints; }
int CoreModel::nframes() const { return static_cast<int>(impl_->model.nframes); }
std::string CoreModel::name() const { return impl_->model.name; }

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
                           int threads) {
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
        if (w) {
          const pinocchio::Motion vf =
              pinocchio::getFrameVelocity(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED);
          Eigen::Map<Eigen::Vector3d>(w + ki * 3) = vf.angular();
        }
      }
    }
  });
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
      // rnea works in local frames: the world placements need forwardKinematics
      pinocchio::forwardKinematics(model, data, q);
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
                double* lam0, double* Lam, double* sigma, int threads) {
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
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(rows, d);
    rhs.bottomRows(d).setIdentity();
    Eigen::MatrixXd Gk(nv, d), Nk(d, na), Kiv(m, na), KKt(m, m);
    for (std::int64_t k = s; k < e; ++k) {
      CRowMap Ak(A + k * rows * nv, rows, nv);
      CVec bk(b + k * nv, nv);
      if (rows == nv) {
        Gk = Eigen::PartialPivLU<Eigen::MatrixXd>(Ak).solve(rhs);
      } else {  // NumPy's pinv: SVD, singular values below 1e-15 * the largest dropped
        Eigen::JacobiSVD<Eigen::MatrixXd> svd(Ak, Eigen::ComputeThinU | Eigen::ComputeThinV);
        const auto& sv = svd.singularValues();
        const double cut = 1e-15 * (sv.size() ? sv(0) : 0.0);
        Eigen::VectorXd inv = sv;
        for (int i = 0; i < sv.size(); ++i) inv(i) = sv(i) > cut ? 1.0 / sv(i) : 0.0;
        Gk = svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose() * rhs;
      }
      RowMap(G + k * nv * d, nv, d) = Gk;
      for (int a = 0; a < na; ++a) Nk.col(a) = Gk.row(iv[a]).transpose();
      RowMap(N + k * d * na, d, na) = Nk;
      Vec(r + k * d, d) = Gk.transpose() * bk;
      if (m > 0) {
        const auto K = Ak.topRows(m);
        KKt.noalias() = K * K.transpose();
        Eigen::PartialPivLU<Eigen::MatrixXd> lu(KKt);
        Vec(lam0 + k * m, m) = lu.solve(K * bk);
        for (int a = 0; a < na; ++a) Kiv.col(a) = K.col(iv[a]);
        RowMap(Lam + k * m * na, m, na) = -lu.solve(Kiv);
      }
      if (d > 0 && na > 0) {
        Eigen::JacobiSVD<Eigen::MatrixXd> svdN(Nk);
        sigma[k] = svdN.singularValues()(svdN.singularValues().size() - 1);
      } else {
        sigma[k] = 0.0;
      }
    }
  });
}

int hardware_threads() {
  const unsigned h = std::thread::hardware_concurrency();
  return h == 0 ? 1 : static_cast<int>(h);
}

}  // namespace pd
