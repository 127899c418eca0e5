// Batched LU factorisations kept for several solves (see lu.hpp).
#include "lu.hpp"
#include "parallel.hpp"

#include <algorithm>
#include <exception>
#include <thread>
#include <utility>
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

// Factor each of the n r x r row-major matrices at A (in chunks over threads), write
// det[k] when det is not null, and hand each factored matrix to use(k, lu, scratch),
// scratch being one make_scratch() per chunk (the caller's work arrays); a singular
// matrix is skipped. Returns false when any was singular.
template <class MakeScratch, class Use>
bool each_factored(std::int64_t n, int r, const double* A, double* det, int threads,
                   MakeScratch make_scratch, Use use) {
  std::vector<char> singular(static_cast<std::size_t>(n), 0);
  for_chunks(n, threads, [&](std::int64_t s, std::int64_t e) {
    Eigen::MatrixXd Ak(r, r);
    Eigen::PartialPivLU<Eigen::MatrixXd> lu(r);
    auto scratch = make_scratch();
    for (std::int64_t k = s; k < e; ++k) {
      if (!factor(A + k * r * r, r, Ak, lu)) {
        singular[k] = 1;
        continue;
      }
      if (det) det[k] = lu.determinant();
      use(k, lu, scratch);
    }
  });
  for (char c : singular)
    if (c) return false;
  return true;
}

}  // namespace

bool lu_solve(std::int64_t n, int r, int p, const double* A, const double* rhs, double* x,
              double* det, int threads) {
  return each_factored(n, r, A, det, threads,
                       [&] { return std::pair<Eigen::MatrixXd, Eigen::MatrixXd>(
                                 Eigen::MatrixXd(r, p), Eigen::MatrixXd(r, p)); },
                       [&](std::int64_t k, const Eigen::PartialPivLU<Eigen::MatrixXd>& lu,
                           std::pair<Eigen::MatrixXd, Eigen::MatrixXd>& BX) {
                         BX.first = Eigen::Map<const RowMat>(rhs + k * r * p, r, p);
                         BX.second.noalias() = lu.solve(BX.first);
                         Eigen::Map<RowMat>(x + k * r * p, r, p) = BX.second;
                       });
}

bool lu_factor(std::int64_t n, int r, const double* A, double* LU, int* perm, double* det,
               int threads) {
  return each_factored(n, r, A, det, threads, [] { return 0; },
                       [&](std::int64_t k, const Eigen::PartialPivLU<Eigen::MatrixXd>& lu, int&) {
                         Eigen::Map<Eigen::MatrixXd>(LU + k * r * r, r, r) = lu.matrixLU();
                         const auto& ind = lu.permutationP().indices();
                         for (int i = 0; i < r; ++i) perm[k * r + i] = ind(i);
                       });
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
