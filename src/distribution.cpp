// Batched linear algebra of the torque distribution (see distribution.hpp).
#include "distribution.hpp"
#include "parallel.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <thread>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>
#include <Eigen/SVD>

namespace pd {
namespace {

using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using CRowMap = Eigen::Map<const RowMat>;
using RowMap = Eigen::Map<RowMat>;
using CVecMap = Eigen::Map<const Eigen::VectorXd>;
using VecMap = Eigen::Map<Eigen::VectorXd>;

}  // namespace

namespace {

// The square case of distribution_reduce (na == dof, a non-redundant set): no null
// space, so tau_p = N^-1 r and P = pinv(N^T) = N^-T, from one LU with partial pivoting
// (Z, Hr, gr are empty). A sample whose LU gives a non-finite result (N exactly
// singular: check_solvable rules it out beforehand) is redone by the SVD path.
// Returns false for such a sample.
bool reduce_square_one(int dof, const double* N, const double* r, double* tau_p, double* P,
                       Eigen::MatrixXd& Nk, Eigen::MatrixXd& Pk, Eigen::VectorXd& tp,
                       Eigen::PartialPivLU<Eigen::MatrixXd>& lu) {
  Nk = CRowMap(N, dof, dof);
  lu.compute(Nk);
  tp.noalias() = lu.solve(CVecMap(r, dof));
  Pk = lu.inverse().transpose();  // N^-T
  if (!tp.allFinite() || !Pk.allFinite()) return false;
  VecMap(tau_p, dof) = tp;
  RowMap(P, dof, dof) = Pk;
  return true;
}

}  // namespace

void distribution_reduce(std::int64_t n, int dof, int na, const double* N, const double* r,
                         const double* H, const double* g, double* tau_p, double* Z,
                         double* Hr, double* gr, double* P, int threads) {
  const int nr = na - dof;
  // samples the square path could not do (exactly singular N), redone below by the SVD
  std::vector<std::uint8_t> redo;
  if (nr == 0 && dof > 0) {
    redo.assign(static_cast<std::size_t>(n), 0);
    for_chunks(n, threads, [&](std::int64_t s, std::int64_t e) {
      Eigen::MatrixXd Nk(dof, dof), Pk(dof, dof);
      Eigen::VectorXd tp(dof);
      Eigen::PartialPivLU<Eigen::MatrixXd> lu(dof);
      for (std::int64_t k = s; k < e; ++k)
        if (!reduce_square_one(dof, N + k * dof * dof, r + k * dof, tau_p + k * dof,
                               P + k * dof * dof, Nk, Pk, tp, lu))
          redo[k] = 1;
    });
    if (std::find(redo.begin(), redo.end(), std::uint8_t(1)) == redo.end()) return;
  }
  for_chunks(n, threads, [&](std::int64_t s, std::int64_t e) {
    Eigen::MatrixXd Nk(dof, na), Hk(na, na), Zk(na, nr), HZ(na, nr), V1(na, dof), Uk(dof, dof);
    Eigen::VectorXd c(dof), tp(na), h(na), inv(dof);
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(dof, na, Eigen::ComputeFullU | Eigen::ComputeFullV);
    for (std::int64_t k = s; k < e; ++k) {
      if (!redo.empty() && !redo[k]) continue;  // done by the square path
      Nk = CRowMap(N + k * dof * na, dof, na);
      Hk = CRowMap(H + k * na * na, na, na);
      svd.compute(Nk, Eigen::ComputeFullU | Eigen::ComputeFullV);
      const auto& sv = svd.singularValues();
      Uk = svd.matrixU();
      V1 = svd.matrixV().leftCols(dof);
      Zk = svd.matrixV().rightCols(nr);
      c.noalias() = Uk.transpose() * CVecMap(r + k * dof, dof);
      const double cut = 1e-15 * (dof ? sv(0) : 0.0);
      for (int i = 0; i < dof; ++i) {
        c(i) /= sv(i);  // as the NumPy reference: no cut (check_solvable rules it out)
        inv(i) = sv(i) > cut ? 1.0 / sv(i) : 0.0;
      }
      tp.noalias() = V1 * c;
      VecMap(tau_p + k * na, na) = tp;
      RowMap(Z + k * na * nr, na, nr) = Zk;
      HZ.noalias() = Hk * Zk;
      RowMap(Hr + k * nr * nr, nr, nr).noalias() = Zk.transpose() * HZ;
      h = CVecMap(g + k * na, na);
      h.noalias() += Hk * tp;
      VecMap(gr + k * nr, nr).noalias() = Zk.transpose() * h;
      RowMap(P + k * dof * na, dof, na).noalias() = Uk * inv.asDiagonal() * V1.transpose();
    }
  });
}

void distribution_free(std::int64_t n, int dof, int na, const double* tau_p, const double* Z,
                       const double* Hr, const double* gr, const double* H, const double* g,
                       const double* P, double* tau, double* y, std::uint8_t* ok, int threads) {
  const int nr = na - dof;
  for_chunks(n, threads, [&](std::int64_t s, std::int64_t e) {
    Eigen::MatrixXd Hk(nr, nr);
    Eigen::VectorXd xi(nr), t(na), grad(na);
    Eigen::LLT<Eigen::MatrixXd> llt(nr);
    for (std::int64_t k = s; k < e; ++k) {
      t = CVecMap(tau_p + k * na, na);
      bool good = true;
      if (nr > 0) {
        Hk = CRowMap(Hr + k * nr * nr, nr, nr);
        llt.compute(Hk);
        good = llt.info() == Eigen::Success;
        if (good) {
          const double scale = Hk.cwiseAbs().maxCoeff();
          const auto d = llt.matrixLLT().diagonal();
          good = (d.array() * d.array()).minCoeff() > 1e-12 * scale;
        }
        if (good) {
          xi = llt.solve(CVecMap(gr + k * nr, nr));
          t.noalias() -= CRowMap(Z + k * na * nr, na, nr) * xi;
        }
      }
      ok[k] = good ? 1 : 0;
      VecMap(tau + k * na, na) = t;
      grad = CVecMap(g + k * na, na);
      grad.noalias() += CRowMap(H + k * na * na, na, na) * t;
      VecMap(y + k * dof, dof).noalias() = -(CRowMap(P + k * dof * na, dof, na) * grad);
    }
  });
}

void gram(std::int64_t n, int m, int na, const double* D, const double* F0, double* H, double* g,
          int threads) {
  for_chunks(n, threads, [&](std::int64_t s, std::int64_t e) {
    Eigen::MatrixXd Dk(m, na), Hk(na, na);
    for (std::int64_t k = s; k < e; ++k) {
      Dk = CRowMap(D + k * m * na, m, na);
      Hk.noalias() = Dk.transpose() * Dk;
      RowMap(H + k * na * na, na, na) = Hk;
      VecMap(g + k * na, na).noalias() = Dk.transpose() * CVecMap(F0 + k * m, m);
    }
  });
}

}  // namespace pd
