// The constrained simulator's integration loop (see simulator.hpp). Every formula is
// written in the order of the Python reference (parallel_dyn/simulation/engine.py and
// the closures of parallel_dyn/model/closures/), so the two loops agree to rounding.
#include "simulator.hpp"

#include "closure_eval.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody.hpp>
#include "model_io.hpp"
#include <pinocchio/spatial.hpp>
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
#endif
#include <pinocchio/algorithm/contact-dynamics.hpp>

namespace pd {

using Model = pinocchio::Model;
using Data = pinocchio::Data;
using Matrix6x = Data::Matrix6x;
using Vec3 = Eigen::Vector3d;
constexpr auto LWA = pinocchio::LOCAL_WORLD_ALIGNED;

namespace {

// A closure (closures.hpp) with its frames as indices into the simulator's distinct frames.
struct Loop {
  ClosureSpec spec;
  int ia, ib;  // indices into Impl::frames
  int row, rows;
};

// Joints whose configuration group is not commutative: their velocity block.
struct Block {
  int idx_v, nv;
};

}  // namespace

struct Simulator::Impl {
  Model model;
  std::vector<Loop> loops;
  std::vector<pinocchio::FrameIndex> frames;  // distinct frames of the loops
  bool need_velocity = false;                 // some closure's drift reads frame velocities
  bool mimic = false;                         // the model has mimic joints
  std::vector<std::int64_t> iv;
  std::vector<Block> blocks;  // non-commutative joints (RKMK through dIntegrate)
  SimSettings settings;
  int m = 0;
};

namespace {

// Scratch of one run (the simulator itself is const while running: runs may overlap).
struct Work {
  Data data;
  Eigen::VectorXd tau_tree, zero, tau, phi, gamma, a;
  Eigen::MatrixXd K, Jint, KKt;
  std::vector<Matrix6x> J;
  std::vector<Eigen::Matrix<double, 6, 1>> acc, vel;  // (linear, angular)
  ClosureScratch cs;
  std::vector<pinocchio::Inertia> oY;
  std::vector<pinocchio::Force> of;
  Data::Matrix6x Ag;
  Eigen::LLT<Eigen::MatrixXd> llt;
  std::int64_t last = 0, evaluations = 0;

  Work(const Simulator::Impl& s)
      : data(s.model),
        tau_tree(Eigen::VectorXd::Zero(s.model.nv)),
        zero(Eigen::VectorXd::Zero(s.model.nv)),
        phi(s.m),
        gamma(s.m),
        a(s.model.nv),
        K(s.m, s.model.nv),
        KKt(s.m, s.m),
        Jint(s.model.nv, s.model.nv),
        J(s.frames.size(), Matrix6x::Zero(6, s.model.nv)),
        acc(s.frames.size(), Eigen::Matrix<double, 6, 1>::Zero()),
        vel(s.frames.size(), Eigen::Matrix<double, 6, 1>::Zero()),
        oY(s.model.njoints),
        of(s.model.njoints),
        Ag(6, s.model.nv) {}
};


// Frame placements (data.oMf of the loops' frames) after forward kinematics.
void placements(const Simulator::Impl& s, Work& w) {
  for (auto f : s.frames) pinocchio::updateFramePlacement(s.model, w.data, f);
}

// Frame Jacobians. getFrameJacobian writes the columns of the frame's supporting
// joints, always the same ones: the others stay zero from Work's construction (with
// mimic joints, whose columns it may add to, they are zeroed at every call).
void jacobians(const Simulator::Impl& s, Work& w) {
  for (std::size_t i = 0; i < s.frames.size(); ++i) {
    if (s.mimic) w.J[i].setZero();
    pinocchio::getFrameJacobian(s.model, w.data, s.frames[i], LWA, w.J[i]);
  }
}

// The loops' phi, K, gamma (each when asked) into w.phi, w.K, w.gamma at the placements
// and Jacobians in w (gamma: after forwardKinematics(q, v, 0), reading the frames'
// classical accelerations and, for the closures that need them, velocities).
void loop_terms(const Simulator::Impl& s, Work& w, bool phi, bool K, bool gamma) {
  if (gamma)
    for (std::size_t i = 0; i < s.frames.size(); ++i) {
      w.acc[i] =
          pinocchio::getFrameClassicalAcceleration(s.model, w.data, s.frames[i], LWA).toVector();
      if (s.need_velocity)
        w.vel[i] = pinocchio::getFrameVelocity(s.model, w.data, s.frames[i], LWA).toVector();
    }
  const auto& oMf = w.data.oMf;
  for (const Loop& c : s.loops) {
    FramePair f{&oMf[s.frames[c.ia]], &oMf[s.frames[c.ib]], &w.J[c.ia], &w.J[c.ib],
                &w.acc[c.ia], &w.acc[c.ib], &w.vel[c.ia], &w.vel[c.ib]};
    closure_eval(c.spec, f, phi ? w.phi.data() + c.row : nullptr, K ? &w.K : nullptr, c.row,
                 gamma ? w.gamma.data() + c.row : nullptr, w.cs);
  }
}

double max_abs(const Eigen::VectorXd& x) { return x.size() ? x.cwiseAbs().maxCoeff() : 0.0; }

// The torques of the table at t (TorqueTable.__call__: the interval of t, the last one
// remembered; outside the knots the end intervals).
void torques_at(const SimTorques& T, double t, Work& w) {
  std::int64_t i = w.last;
  if (!(T.knots[i] <= t && t < T.knots[i + 1])) {
    const std::int64_t j = std::upper_bound(T.knots, T.knots + T.nk, t) - T.knots - 1;
    i = std::min<std::int64_t>(std::max<std::int64_t>(j, 0), T.nk - 2);
    w.last = i;
  }
  const double* c = T.coef + i * 4 * T.na;
  const double x = t - T.knots[i];
  for (int k = 0; k < T.na; ++k)
    w.tau(k) = c[k] + x * (c[T.na + k] + x * (c[2 * T.na + k] + x * c[3 * T.na + k]));
}

// M (upper triangle) and nle into w.data after forwardKinematics(q, v, 0) and
// computeJointJacobians: the composite-rigid-body and Newton-Euler recursions in world
// axes on the kinematics already there (pinocchio's crba and nonLinearEffects would
// compute the joint transforms twice more). Per joint i: oY_i = oMi I_i, the world
// spatial velocity ov_i and acceleration with gravity oa_i = oMi a_i - g, the force
// of_i = oY_i oa_i + ov_i x* oY_i ov_i; backwards over the subtrees (contiguous
// velocity columns), nle_i = J_i^T f_subtree and M(i, j) = J_i^T Ycrb_j J_j for the
// joints j of the subtree of i (computeAllTerms' formula).
// Equal to crba + nonLinearEffects to rounding (the tests compare the accelerations).
void mass_and_bias(const Simulator::Impl& s, Work& w) {
  const Model& model = s.model;
  Data& data = w.data;
  const int nj = model.njoints;
  for (int i = 1; i < nj; ++i) {
    w.oY[i] = data.oMi[i].act(model.inertias[i]);
    const pinocchio::Motion ov = data.oMi[i].act(data.v[i]);
    const pinocchio::Motion oa = data.oMi[i].act(data.a[i]) - model.gravity;
    w.of[i] = w.oY[i] * oa + ov.cross(w.oY[i] * ov);
  }
  for (int i = nj - 1; i >= 1; --i) {
    const int iv = model.joints[i].idx_v(), nvi = model.joints[i].nv();
    const int sub = data.nvSubtree[i];
    const auto Ji = data.J.middleCols(iv, nvi);
    data.nle.segment(iv, nvi).noalias() = Ji.transpose() * w.of[i].toVector();
    // the columns Ycrb_j J_j of the subtree's joints j were made when j was reached
    w.Ag.middleCols(iv, nvi).noalias() = w.oY[i].matrix().lazyProduct(Ji);
    data.M.block(iv, iv, nvi, sub).noalias() =
        Ji.transpose().lazyProduct(w.Ag.middleCols(iv, sub));
    const pinocchio::JointIndex parent = model.parents[i];
    if (parent > 0) {
      w.oY[parent] += w.oY[i];
      w.of[parent] += w.of[i];
    }
  }
  data.M.diagonal() += model.armature;
}

// The constrained acceleration (ClosedLoopSimulator.acceleration) into w.a.
void evaluate(const Simulator::Impl& s, Work& w, const Eigen::VectorXd& q,
                  const Eigen::VectorXd& v, const Eigen::VectorXd& tau) {
  for (std::size_t i = 0; i < s.iv.size(); ++i) w.tau_tree(s.iv[i]) = tau(i);
  ++w.evaluations;
  if (s.m == 0) {
    w.a = pinocchio::aba(s.model, w.data, q, v, w.tau_tree);
    return;
  }
  // The Python path: forwardKinematics(q, v, 0) + computeJointJacobians, K and gamma,
  // then forwardDynamics(q, v, ...), whose computeAllTerms computes the kinematics again
  // with the centroidal terms and energies besides M and nle. Here: the kinematics
  // once, M and nle from it (mass_and_bias), then the same KKT solve (forwardDynamics
  // on M and nle in data); equal to rounding.
  pinocchio::forwardKinematics(s.model, w.data, q, v, w.zero);
  pinocchio::computeJointJacobians(s.model, w.data);
  placements(s, w);
  jacobians(s, w);
  loop_terms(s, w, false, true, true);
  mass_and_bias(s, w);
  w.a = pinocchio::forwardDynamics(s.model, w.data, w.tau_tree, w.K, w.gamma, 0.0);
}

// dy/dt for q(t) = integrate(q, y(t)) moving with velocity v (RKMK), into d.
void tangent(const Simulator::Impl& s, Work& w, const Eigen::VectorXd& q,
             const Eigen::VectorXd& y, const Eigen::VectorXd& v, Eigen::VectorXd& d) {
  d = v;
  if (s.blocks.empty()) return;
  pinocchio::dIntegrate(s.model, q, y, w.Jint, pinocchio::ARG1);
  for (const Block& b : s.blocks)
    d.segment(b.idx_v, b.nv) =
        w.Jint.block(b.idx_v, b.idx_v, b.nv, b.nv).partialPivLu().solve(v.segment(b.idx_v, b.nv));
}

// Kinematics, phi and K at q (projection's evaluation).
void loops_at(const Simulator::Impl& s, Work& w, const Eigen::VectorXd& q) {
  pinocchio::computeJointJacobians(s.model, w.data, q);
  placements(s, w);
  jacobians(s, w);
  loop_terms(s, w, true, true, false);
}

// ClosedLoopSimulator.project with max_residual = max_drift; status code 0, 2 or 3.
SimStatus project_state(const Simulator::Impl& s, Work& w, Eigen::VectorXd& q, Eigen::VectorXd& v) {
  SimStatus st;
  if (s.m == 0) return st;
  loops_at(s, w, q);
  const double before = max_abs(w.phi);
  st.value = before;
  if (!(before <= s.settings.max_drift)) {
    st.code = 2;
    return st;
  }
  const double tol = s.settings.position_tol;
  auto factor = [&] {
    w.KKt.noalias() = w.K.lazyProduct(w.K.transpose());
    w.llt.compute(w.KKt);
  };
  if (before > 1e3 * tol) {
    double res = before;
    bool converged = false;
    for (int it = 0; it < s.settings.max_newton; ++it) {
      factor();
      const Eigen::VectorXd dq = -(w.K.transpose() * w.llt.solve(w.phi));
      q = pinocchio::integrate(s.model, q, dq);
      loops_at(s, w, q);
      res = max_abs(w.phi);
      if (res <= tol) {
        converged = true;
        break;
      }
    }
    if (!converged) {
      st.code = 3;
      st.value = res;
      return st;
    }
    factor();
    const Eigen::VectorXd Kv = w.K * v;
    v -= w.K.transpose() * w.llt.solve(Kv);
    st.value = before;
    return st;
  }
  factor();
  const Eigen::VectorXd Kv = w.K * v;
  if (before > tol) {
    Eigen::MatrixXd rhs(s.m, 2);
    rhs.col(0) = w.phi;
    rhs.col(1) = Kv;
    const Eigen::MatrixXd x = w.llt.solve(rhs);
    const Eigen::VectorXd dq = -(w.K.transpose() * x.col(0));
    q = pinocchio::integrate(s.model, q, dq);
    v -= w.K.transpose() * x.col(1);
    return st;
  }
  v -= w.K.transpose() * w.llt.solve(Kv);
  return st;
}

}  // namespace

Simulator::Simulator(const std::string& serialized, std::vector<ClosureSpec> loops,
                     std::vector<std::int64_t> iv, SimSettings settings)
    : impl_(new Impl) {
  Impl& s = *impl_;
  load_model(serialized, s.model);
  s.settings = settings;
  const int nv = s.model.nv;
  for (auto i : iv)
    if (i < 0 || i >= nv)
      throw std::invalid_argument("actuated velocity index " + std::to_string(i) +
                                  " out of range [0, " + std::to_string(nv) + ")");
  s.iv = std::move(iv);
  auto frame_index = [&](std::int64_t f) {
    if (f < 0 || f >= static_cast<std::int64_t>(s.model.nframes))
      throw std::invalid_argument("frame id " + std::to_string(f) + " out of range [0, " +
                                  std::to_string(s.model.nframes) + ")");
    const auto fid = static_cast<pinocchio::FrameIndex>(f);
    auto it = std::find(s.frames.begin(), s.frames.end(), fid);
    if (it != s.frames.end()) return static_cast<int>(it - s.frames.begin());
    s.frames.push_back(fid);
    return static_cast<int>(s.frames.size() - 1);
  };
  int row = 0;
  for (const ClosureSpec& c : loops) {
    Loop l;
    l.spec = c;
    l.ia = frame_index(c.frame_a);
    l.ib = frame_index(c.frame_b);
    l.row = row;
    l.rows = closure_rows(c);  // throws on an unknown kind or a bad r
    if (closure_reads_velocity(c.kind)) s.need_velocity = true;
    row += l.rows;
    s.loops.push_back(l);
  }
  s.m = row;
  for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(s.model.njoints); ++j) {
    const auto& jm = s.model.joints[j];
    if (jm.shortname() == "JointModelMimic") s.mimic = true;
    if (jm.nv() != 1 && jm.shortname() != "JointModelTranslation")
      s.blocks.push_back({jm.idx_v(), jm.nv()});
  }
}

Simulator::~Simulator() = default;

int Simulator::nq() const { return impl_->model.nq; }
int Simulator::nv() const { return impl_->model.nv; }
int Simulator::rows() const { return impl_->m; }
int Simulator::n_act() const { return static_cast<int>(impl_->iv.size()); }

void Simulator::set_gravity(const double* g6) {
  impl_->model.gravity.linear() = Eigen::Map<const Vec3>(g6);
  impl_->model.gravity.angular() = Eigen::Map<const Vec3>(g6 + 3);
}

void Simulator::acceleration(const double* q, const double* v, const double* tau,
                             double* a) const {
  const Impl& s = *impl_;
  Work w(s);
  w.tau = Eigen::Map<const Eigen::VectorXd>(tau, s.iv.size());
  evaluate(s, w, Eigen::Map<const Eigen::VectorXd>(q, s.model.nq),
                   Eigen::Map<const Eigen::VectorXd>(v, s.model.nv), w.tau);
  Eigen::Map<Eigen::VectorXd>(a, s.model.nv) = w.a;
}

SimStatus Simulator::project(double* q, double* v) const {
  const Impl& s = *impl_;
  Work w(s);
  Eigen::VectorXd qq = Eigen::Map<const Eigen::VectorXd>(q, s.model.nq);
  Eigen::VectorXd vv = Eigen::Map<const Eigen::VectorXd>(v, s.model.nv);
  const SimStatus st = project_state(s, w, qq, vv);
  Eigen::Map<Eigen::VectorXd>(q, s.model.nq) = qq;
  Eigen::Map<Eigen::VectorXd>(v, s.model.nv) = vv;
  return st;
}

SimStatus Simulator::run(const double* q0, const double* v0, const double* times,
                         std::int64_t n_times, double dt, const SimTorques& torques, double* Q,
                         double* V) const {
  const Impl& s = *impl_;
  const int nq = s.model.nq, nv = s.model.nv;
  if (torques.nk < 2 || torques.na != static_cast<int>(s.iv.size()))
    throw std::invalid_argument("the torque table needs 2 knots or more and one column per "
                                "actuated joint");
  if (n_times < 1) throw std::invalid_argument("no output times");
  Work w(s);
  w.tau.resize(torques.na);
  Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(q0, nq);
  Eigen::VectorXd v = Eigen::Map<const Eigen::VectorXd>(v0, nv);
  Eigen::VectorXd q2(nq), q3(nq), q4(nq), v2(nv), v3(nv), v4(nv), y(nv), d2(nv), d3(nv),
      d4(nv), a1(nv), a2(nv), a3(nv), a4(nv), tm(torques.na);
  Eigen::Map<Eigen::VectorXd>(Q, nq) = q;
  Eigen::Map<Eigen::VectorXd>(V, nv) = v;
  SimStatus st;
  double t = times[0];
  for (std::int64_t k = 1; k < n_times; ++k) {
    // results.substeps: equal steps of at most dt over [t, times[k]]
    const double span = times[k] - t;
    const std::int64_t n =
        std::max<std::int64_t>(static_cast<std::int64_t>(std::ceil(span / dt * (1 - 1e-9))), 1);
    const double h = span / static_cast<double>(n);
    for (std::int64_t j = 0; j < n; ++j) {
      const double ts = t + static_cast<double>(j) * h;
      const double hh = 0.5 * h;
      // classical RK4 (ClosedLoopSimulator.rk4), term by term. A later stage, from the
      // state displaced by y (tangent) and c * a_prev (rate): its point qi, vi, its
      // acceleration ai under tau and its configuration rate di in q's tangent space.
      auto stage = [&](double c, const Eigen::VectorXd& a_prev, const Eigen::VectorXd& tau,
                       Eigen::VectorXd& qi, Eigen::VectorXd& vi, Eigen::VectorXd& ai,
                       Eigen::VectorXd& di) {
        vi = v + c * a_prev;
        qi = pinocchio::integrate(s.model, q, y);
        evaluate(s, w, qi, vi, tau);
        ai = w.a;
        tangent(s, w, q, y, vi, di);
      };
      torques_at(torques, ts, w);
      evaluate(s, w, q, v, w.tau);
      a1 = w.a;
      y = hh * v;
      torques_at(torques, ts + hh, w);
      tm = w.tau;
      stage(hh, a1, tm, q2, v2, a2, d2);
      y = hh * d2;
      stage(hh, a2, tm, q3, v3, a3, d3);
      y = h * d3;
      torques_at(torques, ts + h, w);
      stage(h, a3, w.tau, q4, v4, a4, d4);
      const double h6 = h / 6.0;
      y = h6 * (v + 2.0 * d2 + 2.0 * d3 + d4);
      q = pinocchio::integrate(s.model, q, y);
      v = v + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
      // ClosedLoopSimulator.step's checks and projection
      const double te = ts + h;
      if (!std::isfinite(q.sum() + v.sum())) {
        st.code = 1;
        st.t = te;
        break;
      }
      const SimStatus p = project_state(s, w, q, v);
      if (p.code) {
        st.code = p.code;
        st.value = p.value;
        st.t = te;
        break;
      }
      if (v.cwiseAbs().maxCoeff() > s.settings.max_speed) {
        st.code = 4;
        st.t = te;
        break;
      }
      ++st.steps;
    }
    if (st.code) break;
    t = times[k];
    Eigen::Map<Eigen::VectorXd>(Q + k * nq, nq) = q;
    Eigen::Map<Eigen::VectorXd>(V + k * nv, nv) = v;
  }
  st.evaluations = w.evaluations;
  return st;
}

}  // namespace pd

#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif
