// Batched Pinocchio kernels (see kernels.hpp).
#include "kernels.hpp"

#include <algorithm>
#include <exception>
#include <mutex>
#include <stdexcept>
#include <thread>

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

  // fn(begin, end, data) over [0, n) split in contiguous chunks, one per thread.
  template <class Fn>
  void parallel_for(std::int64_t n, int threads, Fn&& fn) {
    if (n <= 0) return;
    std::int64_t t = std::max<std::int64_t>(1, std::min<std::int64_t>(threads, n / kMinChunk));
    if (t == 1) {
      auto d = take();
      fn(std::int64_t(0), n, *d);
      give(std::move(d));
      return;
    }
    std::vector<std::unique_ptr<Data>> datas;
    for (std::int64_t i = 0; i < t; ++i) datas.push_back(take());
    std::vector<std::exception_ptr> errors(t);
    std::vector<std::thread> workers;
    const std::int64_t chunk = (n + t - 1) / t;
    for (std::int64_t i = 0; i < t; ++i) {
      const std::int64_t b = i * chunk, e = std::min(n, b + chunk);
      workers.emplace_back([&, i, b, e] {
        try {
          if (b < e) fn(b, e, *datas[i]);
        } catch (...) {
          errors[i] = std::current_exception();
        }
      });
    }
    for (auto& w : workers) w.join();
    for (auto& d : datas) give(std::move(d));
    for (auto& err : errors)
      if (err) std::rethrow_exception(err);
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

int hardware_threads() {
  const unsigned h = std::thread::hardware_concurrency();
  return h == 0 ? 1 : static_cast<int>(h);
}

}  // namespace pd
