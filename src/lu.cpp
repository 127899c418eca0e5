// Batched LU factorisations kept for several solves (see lu.hpp).
#include "lu.hpp"
#include "parallel.hpp"

#include <algorithm>
#include <exception>
#include <thread>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>

namespace pd {
namespace {

using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Factor the r x r row-major matrix at A into lu; false when a pivot is exactly zero.
bool factor(const double* A, int r, Eigen::MatrixXd& Ak, Eigen::PartialPivLU<Eigen::MatrixXd>& lu) {
  Ak = Eigen::Map<const RowMat>(A, r, r);
  lu.compute(Ak);
  for (int i = 0; i < r; ++i)
    if (lu.matrixLU()(i, i) == 0.0) return false;
  return true;
}

}  // namespace

bool lu_solve(std::int64_t n, int r, int p, const double* A, const double* rhs, double* x,
              double* det, int threads) {
  std::vector<char> singular(static_cast<std::size_t>(n), 0);
  for_chunks(n, threads, [&](std::int64_t s, std::int64_t e) {
    Eigen::MatrixXd Ak(r, r), Bk(r, p), Xk(r, p);
    Eigen::PartialPivLU<Eigen::MatrixXd> lu(r);
    for (std::int64_t k = s; k < e; ++k) {
      if (!factor(A + k * r * r, r, Ak, lu)) {
        singular[k] = 1;
        continue;
      }
      if (det) det[k] = lu.determinant();
      Bk = Eigen::Map<const RowMat>(rhs + k * r * p, r, p);
      Xk.noalias() = lu.solve(Bk);
      Eigen::Map<RowMat>(x + k * r * p, r, p) = Xk;
    }
  });
  for (char c : singular)
    if (c) return false;
  return true;
}

bool lu_factor(std::int64_t n, int r, const double* A, double* LU, int* perm, double* det,
               int threads) {
  std::vector<char> singular(static_cast<std::size_t>(n), 0);
  for_chunks(n, threads, [&](std::int64_t s, std::int64_t e) {
    Eigen::MatrixXd Ak(r, r);
    Eigen::PartialPivLU<Eigen::MatrixXd> lu(r);
    for (std::int64_t k = s; k < e; ++k) {
      if (!factor(A + k * r * r, r, Ak, lu)) {
        singular[k] = 1;
        continue;
      }
      if (det) det[k] = lu.determinant();
      Eigen::Map<Eigen::MatrixXd>(LU + k * r * r, r, r) = lu.matrixLU();
      const auto& ind = lu.permutationP().indices();
      for (int i = 0; i < r; ++i) perm[k * r + i] = ind(i);
    }
  });
  for (char c : singular)
    if (c) return false;
  return true;
}

void lu_solve_factored(std::int64_t n, int r, int p, const double* LU, const int* perm,
                       const double* rhs, double* x, int threads) {
  for_chunks(n, threads, [&](std::int64_t s, std::int64_t e) {
    Eigen::MatrixXd Bk(r, p), Xk(r, p);
    Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> P(r);
    for (std::int64_t k = s; k < e; ++k) {
      const Eigen::Map<const Eigen::MatrixXd> M(LU + k * r * r, r, r);
      for (int i = 0; i < r; ++i) P.indices()(i) = perm[k * r + i];
      Bk = Eigen::Map<const RowMat>(rhs + k * r * p, r, p);
      Xk = P * Bk;  // as PartialPivLU::_solve_impl
      M.triangularView<Eigen::UnitLower>().solveInPlace(Xk);
      M.triangularView<Eigen::Upper>().solveInPlace(Xk);
      Eigen::Map<RowMat>(x + k * r * p, r, p) = Xk;
    }
  });
}

}  // namespace pd
