// The one-sample inverse-dynamics step (see controller.hpp); its bindings are in
// controller_bind.cpp.
//
// The mathematics is the batch pipeline's, for one sample, in the same order:
// kinematics.solvers (_newton, track), model.tasks (TaskMap, MultiFrameTask: roll-pitch-yaw
// task rows) and model.closures (every closure kind) through closures.cpp's one-sample
// evaluation (loops_eval, task_eval, closure_eval, closure_wrench_map, part_drift: the
// batch kernels' own), dynamics.inverse (RNEA, the projection, the joint-wrench maps,
// sample_maps.hpp as kernels.cpp), dynamics.objectives (H, g) and
// dynamics.distribution (the SVD reduction of N tau = r; the reduced QP's
// unconstrained optimum, which is the QP's solution when it keeps within the bounds).
#include "controller.hpp"

#include "closure_eval.hpp"
#include "sample_maps.hpp"
#include "singular.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/SVD>


#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include "model_io.hpp"
#include <pinocchio/spatial.hpp>

namespace pd {

namespace {
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using Mat = Eigen::MatrixXd;
using VecX = Eigen::VectorXd;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMap = Eigen::Map<RowMat>;
const double kNoBound = 1e20;  // what distribution.solve puts for an infinite bound

}  // namespace

struct Controller::Impl {
  Model model;
  std::unique_ptr<Data> data;
  ControllerSpec spec;
  int nq, nv, m, nt, rows, d, na, J, r, P;
  bool square = false;
  // per closure: the two frames' world placements after kin()
  std::vector<pinocchio::SE3> Ma, Mb;
  Vec6 acc_a = Vec6::Zero(), acc_b = Vec6::Zero(), vel_a = Vec6::Zero(), vel_b = Vec6::Zero();
  ClosureScratch cs;
  Data::Matrix6x task_work;                  // task_eval's frame Jacobian
  Eigen::Matrix<double, 6, Eigen::Dynamic> Wc;  // one closure's wrench map
  Vec6 part_d;                               // one task part's drift
  // kinematics
  VecX q, q_prev, q_undo, v, a, dq, res, rhs, zero, x_zero;
  Mat Jac;  // A = [K; J_task] (rows, nv)
  Eigen::PartialPivLU<Mat> lu;
  Eigen::JacobiSVD<Mat> svdA;
  Mat pinv;  // (nv, rows) when A is not square
  double res_norm = 0.0;
  int its = 0;
  int det_sign = 0;
  // dynamics
  VecX b, rvec, lam0, sv, tmp_d, inv_s;
  Mat G, rhsG, N, Lam, Wl, paRows, w0, W, H, Z, Hr, Hs;
  VecX g, tau_p, gr, gs, xi, tau, lo, hi, step, Htp;
  ProjectionWork pw;
  Eigen::JacobiSVD<Mat> svdN;     // N's SVD when redundant (r > 0)
  Eigen::PartialPivLU<Mat> luN;    // N's LU when not (r = 0)
  SingularWork sing;               // sigma_N when not
  Eigen::LLT<Mat> llt;
  double sigma = 0.0, normN = 0.0;
  bool bounded = false;
  // outputs (the caller's arrays)
  double *o_q = nullptr, *o_v = nullptr, *o_a = nullptr, *o_tau = nullptr, *o_lam = nullptr,
         *o_w = nullptr, *o_tau_p = nullptr, *o_Z = nullptr, *o_Hs = nullptr, *o_gs = nullptr,
         *o_lo = nullptr, *o_hi = nullptr;

  // at qk: the loops' phi and K (closures.cpp loops_eval, every closure kind), the
  // task's error against x and Jacobian (task_eval, every task frame) into res and
  // A = Jac; false at gimbal lock
  bool kin(const VecX& qk, const double* x) {
    pinocchio::computeJointJacobians(model, *data, qk);
    loops_eval(model, *data, spec.loops, res.data(), &Jac, 0, cs);
    for (std::size_t i = 0; i < spec.loops.size(); ++i) {  // what drift() and dynamics() read
      Ma[i] = data->oMf[static_cast<pinocchio::FrameIndex>(spec.loops[i].frame_a)];
      Mb[i] = data->oMf[static_cast<pinocchio::FrameIndex>(spec.loops[i].frame_b)];
    }
    return task_eval(model, *data, spec.task, x, res.data() + m, &Jac, m, task_work,
                     spec.gimbal_cos);
  }

  // factor A for the solves with it; false when A is exactly singular (square)
  bool factor() {
    if (square) {
      lu.compute(Jac);
      const auto& LU = lu.matrixLU();
      for (int i = 0; i < rows; ++i)
        if (LU(i, i) == 0.0) return false;
      return true;
    }
    svdA.compute(Jac, Eigen::ComputeThinU | Eigen::ComputeThinV);
    const VecX& s = svdA.singularValues();
    const double cut = 1e-15 * (s.size() ? s(0) : 0.0);
    for (int i = 0; i < s.size(); ++i) inv_s(i) = s(i) > cut ? 1.0 / s(i) : 0.0;
    pinv.noalias() = svdA.matrixV() * inv_s.asDiagonal() * svdA.matrixU().transpose();
    return true;
  }

  void solveA(const VecX& rhs_, VecX& out) {
    if (square)
      out.noalias() = lu.solve(rhs_);
    else
      out.noalias() = pinv * rhs_;
  }

  int newton(const double* x) {
    q = q_prev;
    res_norm = std::numeric_limits<double>::infinity();
    for (its = 0; its <= spec.max_iter; ++its) {
      if (!kin(q, x)) return kGimbal;
      res_norm = res.norm();
      if (res_norm < spec.tol || its == spec.max_iter) break;
      bool done = false;
      if (square) {
        lu.compute(Jac);
        bool singular = false;
        for (int i = 0; i < nv; ++i) singular = singular || lu.matrixLU()(i, i) == 0.0;
        if (!singular) {
          dq.noalias() = -lu.solve(res);
          done = true;
        }
      }
      if (!done) {
        Eigen::JacobiSVD<Mat> svd(Jac, Eigen::ComputeThinU | Eigen::ComputeThinV);
        svd.setThreshold(std::numeric_limits<double>::epsilon() * std::max(rows, nv));
        dq = -svd.solve(res);
      }
      const double len = dq.norm();
      if (len > 0.5) dq *= 0.5 / len;  // keep Newton near the branch it started on
      q = pinocchio::integrate(model, q, dq);
    }
    return res_norm < spec.tol ? kOk : kNoConvergence;
  }

  // the drift [gamma; J_task_dot v] after forwardKinematics(q, v, 0), into rhs (negated
  // loop rows); xdd: the task accelerations
  void drift(const double* xdd) {
    constexpr auto LWA = pinocchio::LOCAL_WORLD_ALIGNED;
    int row = 0;
    for (std::size_t i = 0; i < spec.loops.size(); ++i) {  // closures.cpp: gamma
      const ClosureSpec& c = spec.loops[i];
      const auto fa = static_cast<pinocchio::FrameIndex>(c.frame_a);
      const auto fb = static_cast<pinocchio::FrameIndex>(c.frame_b);
      acc_a = pinocchio::getFrameClassicalAcceleration(model, *data, fa, LWA).toVector();
      acc_b = pinocchio::getFrameClassicalAcceleration(model, *data, fb, LWA).toVector();
      if (closure_reads_velocity(c.kind)) {
        vel_a = pinocchio::getFrameVelocity(model, *data, fa, LWA).toVector();
        vel_b = pinocchio::getFrameVelocity(model, *data, fb, LWA).toVector();
      }
      FramePair f{&Ma[i], &Mb[i], nullptr, nullptr, &acc_a, &acc_b, &vel_a, &vel_b};
      const int nr = closure_rows(c);
      closure_eval(c, f, nullptr, nullptr, row, rhs.data() + row, cs);
      rhs.segment(row, nr) = -rhs.segment(row, nr);
      row += nr;
    }
    int i = 0;
    for (const TaskPart& part : spec.task) {  // closures.cpp part_drift, per task frame
      const auto ft = static_cast<pinocchio::FrameIndex>(part.frame);
      const Vec6 acc = pinocchio::getFrameClassicalAcceleration(model, *data, ft, LWA).toVector();
      const Vec3 w = part_has_rotation(part)
                         ? Vec3(pinocchio::getFrameVelocity(model, *data, ft, LWA).angular())
                         : Vec3::Zero();
      // (the placement is kin()'s at this q, which was not at gimbal lock)
      part_drift(part, data->oMf[ft].rotation(), acc, w, part_d, spec.gimbal_cos);
      for (int k : part.rows) {
        rhs(m + i) = xdd[i] - part_d(k);
        ++i;
      }
    }
  }

  // everything after the motion: RNEA, projection, wrench maps, objective, reduced QP
  // the tick's motion written out, then its dynamics; q becomes the next Newton start
  // (the previous one kept for undo()) unless the step failed
  int finish_tick() {
    write_motion();
    const int st = dynamics();
    if (st == kOk || st == kNeedsQP || st == kSingularQP) {
      q_undo = q_prev;
      q_prev = q;
    }
    return st;
  }

  int dynamics() {
    b = pinocchio::rnea(model, *data, q, v, a);
    // world placements of the joints from rnea's liMi (as kernels.cpp's rnea)
    for (pinocchio::JointIndex i = 1; i < static_cast<pinocchio::JointIndex>(model.njoints);
         ++i) {
      const pinocchio::JointIndex parent = model.parents[i];
      if (parent > 0)
        data->oMi[i] = data->oMi[parent] * data->liMi[i];
      else
        data->oMi[i] = data->liMi[i];
    }
    // projection: G = A^-1 [0; I_d], N = G[iv]^T, r = G^T b, loop forces (sample_maps.hpp)
    if (square)
      G.noalias() = lu.solve(rhsG);
    else
      G.noalias() = pinv.rightCols(d);
    project_sample(G, Jac.topRows(m), b, spec.iv, N, rvec, lam0, Lam, pw);
    normN = N.norm();
    if (r == 0) {  // square N: sigma_N as the batch's projection (singular.hpp), tau = N^-1 r
      sigma = d > 0 ? smallest_singular_value(N, sing) : 0.0;
      if (!(sigma >= 1e-9 * std::max(normN, 1e-300))) return kTypeII;
      luN.compute(N);
      tau_p.noalias() = luN.solve(rvec);
    } else {  // N = U diag(sv) V^T: type II measure, minimum-norm solution, null space
      svdN.compute(N, Eigen::ComputeFullU | Eigen::ComputeFullV);
      sv = svdN.singularValues();
      sigma = d > 0 ? sv(d - 1) : 0.0;
      if (!(sigma >= 1e-9 * std::max(normN, 1e-300))) return kTypeII;
      tmp_d.noalias() = svdN.matrixU().transpose() * rvec;
      for (int i = 0; i < d; ++i) tmp_d(i) /= sv(i);
      tau_p.noalias() = svdN.matrixV().leftCols(d) * tmp_d;
      Z = svdN.matrixV().rightCols(r);
    }
    // the loops' wrench maps by rows (closures.cpp, every kind) and frame a's origins
    int row = 0;
    for (std::size_t i = 0; i < spec.loops.size(); ++i) {
      closure_wrench_map(spec.loops[i], Ma[i], Mb[i], Wc);
      const auto nr = Wc.cols();
      Wl.middleCols(row, nr) = Wc;
      paRows.middleCols(row, nr).colwise() = Ma[i].translation();
      row += static_cast<int>(nr);
    }
    // joint wrenches w = w0 + W tau (sample_maps.hpp, as kernels.cpp's joint_wrench_maps)
    for (int i = 0; i < J; ++i) {
      const auto jid = static_cast<pinocchio::JointIndex>(spec.joints[i]);
      joint_wrench_sample(data->oMi[jid].rotation(), data->oMi[jid].translation(),
                          data->f[jid].toVector(), Wl, paRows.data(), spec.sign.data() + i * m,
                          lam0.data(), Lam, w0.col(i), W.middleRows(6 * i, 6));
    }
    // the objective's H and g
    switch (spec.objective) {
      case 1: {  // min-force: F = F0 + D tau at the passive joints
        H.setZero();
        g.setZero();
        for (int p = 0; p < P; ++p) {
          const int i = spec.passive[p];
          const auto D = W.middleRows(6 * i, 3);
          H.noalias() += D.transpose() * D;
          g.noalias() += D.transpose() * w0.col(i).head<3>();
        }
        break;
      }
      case 2: {  // min-power: diag(alphadot^2 + eps max alphadot^2 + floor)
        double mx = 0.0;
        for (int k = 0; k < na; ++k) mx = std::max(mx, v(spec.iv[k]) * v(spec.iv[k]));
        H.setZero();
        for (int k = 0; k < na; ++k)
          H(k, k) = v(spec.iv[k]) * v(spec.iv[k]) + spec.power_eps * mx + spec.power_floor;
        break;
      }
      default:
        break;  // H = I, g = 0 (set once)
    }
    if (r == 0) {
      tau = tau_p;
      if (bounded)
        for (int k = 0; k < na; ++k)
          if (!(tau(k) >= spec.lower[k] && tau(k) <= spec.upper[k])) {
            finish_tau();
            return kInfeasible;
          }
      finish_tau();
      return finite_outputs() ? kOk : kNonFinite;
    }
    Htp.noalias() = H * tau_p;
    Htp += g;
    gr.noalias() = Z.transpose() * Htp;
    Hr.noalias() = Z.transpose() * H * Z;
    const double scale = std::max(Hr.cwiseAbs().maxCoeff(), 1e-300);
    Hs = Hr / scale;
    gs = gr / scale;
    if (bounded) {
      for (int k = 0; k < na; ++k) {
        lo(k) = spec.lower[k] - tau_p(k);
        hi(k) = spec.upper[k] - tau_p(k);
      }
    }
    llt.compute(Hs);
    if (llt.info() != Eigen::Success) {
      export_qp();
      return kSingularQP;
    }
    xi = llt.solve(gs);
    xi = -xi;
    step.noalias() = Z * xi;
    if (bounded)
      for (int k = 0; k < na; ++k)
        if (!(step(k) >= lo(k) && step(k) <= hi(k))) {
          export_qp();
          return kNeedsQP;
        }
    tau = tau_p + step;
    finish_tau();
    return finite_outputs() ? kOk : kNonFinite;
  }

  // NaN or infinite inputs (not checked on the way in) end here
  bool finite_outputs() const {
    return tau.allFinite() && Eigen::Map<const VecX>(o_w, 6 * J).allFinite();
  }

  void export_qp() {
    Eigen::Map<VecX>(o_tau_p, na) = tau_p;
    if (r > 0) {
      RowMap(o_Z, na, r) = Z;
      RowMap(o_Hs, r, r) = Hs;
      Eigen::Map<VecX>(o_gs, r) = gs;
    }
    Eigen::Map<VecX>(o_lo, na) = bounded ? lo : VecX::Constant(na, -kNoBound);
    Eigen::Map<VecX>(o_hi, na) = bounded ? hi : VecX::Constant(na, kNoBound);
  }

  // the outputs of the torques in tau
  void finish_tau() {
    Eigen::Map<VecX>(o_tau, na) = tau;
    if (m > 0) Eigen::Map<VecX>(o_lam, m).noalias() = lam0 + Lam * tau;
    RowMap wo(o_w, J, 6);
    for (int i = 0; i < J; ++i)
      wo.row(i) = (w0.col(i) + W.middleRows(6 * i, 6) * tau).transpose();
  }

  void write_motion() {
    Eigen::Map<VecX>(o_q, nq) = q;
    Eigen::Map<VecX>(o_v, nv) = v;
    Eigen::Map<VecX>(o_a, nv) = a;
  }
};

Controller::Controller(const std::string& serialized, const double* gravity6,
                       ControllerSpec spec, const double* q0)
    : impl_(new Impl) {
  Impl& s = *impl_;
  load_model(serialized, s.model);
  s.model.gravity.linear() = Eigen::Map<const Vec3>(gravity6);
  s.model.gravity.angular() = Eigen::Map<const Vec3>(gravity6 + 3);
  s.data.reset(new Data(s.model));
  s.nq = s.model.nq;
  s.nv = s.model.nv;
  const auto nframes = static_cast<std::int64_t>(s.model.nframes);
  s.m = 0;
  for (const auto& c : spec.loops) {
    for (auto f : {c.frame_a, c.frame_b})
      if (f < 0 || f >= nframes) throw std::invalid_argument("closure frame id out of range");
    s.m += closure_rows(c);  // throws on an unknown kind
  }
  if (spec.task.empty()) throw std::invalid_argument("the task has no frame");
  for (const auto& part : spec.task) {
    if (part.frame < 0 || part.frame >= nframes)
      throw std::invalid_argument("task frame id out of range");
    for (int k : part.rows)
      if (k < 0 || k > 5) throw std::invalid_argument("task row out of [0, 6)");
  }
  s.nt = task_rows(spec.task);
  s.rows = s.m + s.nt;
  s.d = s.nt;
  s.na = static_cast<int>(spec.iv.size());
  s.J = static_cast<int>(spec.joints.size());
  s.P = static_cast<int>(spec.passive.size());
  s.r = s.na - s.d;
  if (s.r < 0) throw std::invalid_argument("fewer actuators than degrees of freedom");
  for (auto i : spec.iv)
    if (i < 0 || i >= s.nv) throw std::invalid_argument("actuated velocity index out of range");
  for (auto j : spec.joints)
    if (j < 1 || j >= static_cast<std::int64_t>(s.model.njoints))
      throw std::invalid_argument("wrench joint id out of range");
  if (static_cast<int>(spec.sign.size()) != s.J * s.m)
    throw std::invalid_argument("sign must have J * m entries");
  for (int p : spec.passive)
    if (p < 0 || p >= s.J) throw std::invalid_argument("passive index out of range");
  s.bounded = !spec.lower.empty();
  if (s.bounded && (static_cast<int>(spec.lower.size()) != s.na ||
                    static_cast<int>(spec.upper.size()) != s.na))
    throw std::invalid_argument("lower and upper must have na entries");
  s.square = s.rows == s.nv;
  s.spec = std::move(spec);
  // every buffer once, by size (zeros)
  s.Ma.resize(s.spec.loops.size());
  s.Mb.resize(s.spec.loops.size());
  s.q_prev = q0 ? VecX(Eigen::Map<const VecX>(q0, s.nq)) : VecX(VecX::Zero(s.nq));
  s.q = s.q_undo = s.q_prev;
  for (VecX* x : {&s.v, &s.a, &s.dq, &s.zero, &s.b}) x->setZero(s.nv);
  for (VecX* x : {&s.res, &s.rhs}) x->setZero(s.rows);
  for (VecX* x : {&s.rvec, &s.sv, &s.tmp_d, &s.x_zero}) x->setZero(s.d);
  for (VecX* x : {&s.g, &s.tau_p, &s.tau, &s.lo, &s.hi, &s.step, &s.Htp}) x->setZero(s.na);
  for (VecX* x : {&s.gr, &s.gs, &s.xi}) x->setZero(s.r);
  s.lam0.setZero(s.m);
  s.inv_s.setZero(std::min(s.rows, s.nv));
  s.Jac.setZero(s.rows, s.nv);
  s.task_work.setZero(6, s.nv);
  s.pinv.setZero(s.nv, s.rows);
  s.G.setZero(s.nv, s.d);
  s.rhsG.setZero(s.rows, s.d);
  s.rhsG.bottomRows(s.d).setIdentity();
  s.N.setZero(s.d, s.na);
  s.Lam.setZero(s.m, s.na);
  s.Wl.setZero(6, s.m);
  s.paRows.setZero(3, s.m);
  s.w0.setZero(6, s.J);
  s.W.setZero(6 * s.J, s.na);
  s.H.setIdentity(s.na, s.na);
  s.Z.setZero(s.na, s.r);
  for (Mat* x : {&s.Hr, &s.Hs}) x->setZero(s.r, s.r);
  s.lu = Eigen::PartialPivLU<Mat>(s.rows);
  s.svdA = Eigen::JacobiSVD<Mat>(s.rows, s.nv, Eigen::ComputeThinU | Eigen::ComputeThinV);
  if (s.r > 0)
    s.svdN = Eigen::JacobiSVD<Mat>(s.d, s.na, Eigen::ComputeFullU | Eigen::ComputeFullV);
  else
    s.luN = Eigen::PartialPivLU<Mat>(s.d);
  s.llt = Eigen::LLT<Mat>(s.r);
}

Controller::~Controller() = default;

int Controller::nq() const { return impl_->nq; }
int Controller::nv() const { return impl_->nv; }
int Controller::m() const { return impl_->m; }
int Controller::d() const { return impl_->d; }
int Controller::na() const { return impl_->na; }
int Controller::nj() const { return impl_->J; }
int Controller::r() const { return impl_->r; }
double Controller::residual() const { return impl_->res_norm; }
double Controller::sigma() const { return impl_->sigma; }
double Controller::norm_N() const { return impl_->normN; }
int Controller::iterations() const { return impl_->its; }

void Controller::set_outputs(double* q, double* v, double* a, double* tau, double* lam,
                             double* wrench, double* tau_p, double* Z, double* Hs, double* gs,
                             double* lo, double* hi) {
  Impl& s = *impl_;
  s.o_q = q;
  s.o_v = v;
  s.o_a = a;
  s.o_tau = tau;
  s.o_lam = lam;
  s.o_w = wrench;
  s.o_tau_p = tau_p;
  s.o_Z = Z;
  s.o_Hs = Hs;
  s.o_gs = gs;
  s.o_lo = lo;
  s.o_hi = hi;
}

int Controller::from_task(const double* x, const double* xd, const double* xdd) {
  Impl& s = *impl_;
  const int st = s.newton(x);
  if (st != kOk) return st;
  // velocities: A v = [0; xd]
  if (!s.factor()) return kTypeI;
  if (s.square) {
    const int sg = s.lu.determinant() > 0 ? 1 : -1;
    if (s.det_sign != 0 && sg != s.det_sign) return kTypeI;
    s.det_sign = sg;
  }
  s.rhs.head(s.m).setZero();
  for (int i = 0; i < s.nt; ++i) s.rhs(s.m + i) = xd[i];
  s.solveA(s.rhs, s.v);
  // accelerations: A a = [-gamma; xdd - J_task_dot v]
  pinocchio::forwardKinematics(s.model, *s.data, s.q, s.v, s.zero);
  s.drift(xdd);
  s.solveA(s.rhs, s.a);
  return s.finish_tick();
}

int Controller::from_joints(const double* q, const double* v, const double* a) {
  Impl& s = *impl_;
  s.q = Eigen::Map<const VecX>(q, s.nq);
  s.v = Eigen::Map<const VecX>(v, s.nv);
  s.a = Eigen::Map<const VecX>(a, s.nv);
  if (!s.kin(s.q, s.x_zero.data())) return kGimbal;
  if (s.m > 0) {  // the loops must be closed (kin() wrote phi and K in res, Jac)
    const double vmax = s.v.cwiseAbs().maxCoeff();
    if (!(s.res.head(s.m).cwiseAbs().maxCoeff() <= s.spec.joint_tol) ||
        !((s.Jac.topRows(s.m) * s.v).cwiseAbs().maxCoeff() <= s.spec.joint_tol * (1.0 + vmax)))
      return kLoopsOpen;
  }
  if (!s.factor()) return kTypeI;
  if (s.square) {  // the motion must stay on one side of type I singularities too
    const int sg = s.lu.determinant() > 0 ? 1 : -1;
    if (s.det_sign != 0 && sg != s.det_sign) return kTypeI;
    s.det_sign = sg;
  }
  return s.finish_tick();
}

void Controller::undo() { impl_->q_prev = impl_->q_undo; }

void Controller::finish(const double* xi) {
  Impl& s = *impl_;
  s.xi = Eigen::Map<const VecX>(xi, s.r);
  s.tau.noalias() = s.Z * s.xi;
  s.tau += s.tau_p;
  s.finish_tau();
}

bool Controller::polish(const double* x, const double* z) {
  Impl& s = *impl_;
  const int r = s.r, na = s.na;
  if (r == 0) return false;
  const Eigen::Map<const VecX> zz(z, na);
  const double zmax = zz.cwiseAbs().maxCoeff();
  std::vector<int> act;
  for (int k = 0; k < na; ++k)
    if (zmax > 0.0 && std::abs(zz(k)) > 1e-7 * zmax) act.push_back(k);
  const int na_act = static_cast<int>(act.size());
  if (na_act == 0 || na_act > r) return false;
  // KKT of the equality-constrained QP on the active rows: Hs x + gs + Ca^T mu = 0
  Mat KKT = Mat::Zero(r + na_act, r + na_act);
  VecX rhs(r + na_act);
  KKT.topLeftCorner(r, r) = s.Hs;
  rhs.head(r) = -s.gs;
  for (int i = 0; i < na_act; ++i) {
    const int k = act[i];
    KKT.block(r + i, 0, 1, r) = s.Z.row(k);
    KKT.block(0, r + i, r, 1) = s.Z.row(k).transpose();
    rhs(r + i) = zz(k) > 0 ? s.hi(k) : s.lo(k);
  }
  Eigen::FullPivLU<Mat> lu(KKT);
  if (!lu.isInvertible()) return false;
  const VecX sol = lu.solve(rhs);
  const VecX xi = sol.head(r);
  const VecX cx = s.Z * xi;
  for (int k = 0; k < na; ++k) {
    const double span = std::max(std::abs(s.hi(k) - s.lo(k)), 1.0);
    const double slack = 1e-12 * std::max(span, std::abs(cx(k)));
    if (cx(k) < s.lo(k) - slack || cx(k) > s.hi(k) + slack) return false;
  }
  for (int i = 0; i < na_act; ++i)
    if (sol(r + i) * (zz(act[i]) > 0 ? 1.0 : -1.0) < 0.0) return false;
  (void)x;
  s.tau.noalias() = s.Z * xi;
  s.tau += s.tau_p;
  s.finish_tau();
  return true;
}

void Controller::reset(const double* q) {
  impl_->q_prev = Eigen::Map<const VecX>(q, impl_->nq);
  impl_->q_undo = impl_->q_prev;
  impl_->det_sign = 0;
}

}  // namespace pd
