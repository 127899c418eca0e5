// One-sided Jacobi for the smallest singular value (see singular.hpp).
#include "singular.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace pd {

double smallest_singular_value(const Eigen::MatrixXd& N, SingularWork& ws) {
  if (N.rows() == 0 || N.cols() == 0) return 0.0;
  // Preconditioning (Drmac and Veselic): N P = Q R with column pivoting; N and R have the
  // same singular values, and the min(r, c) columns of R^T are already nearly orthogonal,
  // so the Jacobi sweeps below converge in 2-4 sweeps instead of 5-7.
  ws.qr.compute(N);
  const Eigen::Index k = std::min(N.rows(), N.cols());
  Eigen::MatrixXd& work = ws.W;
  work = ws.qr.matrixQR().topRows(k).triangularView<Eigen::Upper>().transpose();
  const Eigen::Index rows = work.rows(), c = work.cols();
  const double eps = std::numeric_limits<double>::epsilon();
  Eigen::VectorXd& sq = ws.sq;
  sq.resize(c);
  for (Eigen::Index i = 0; i < c; ++i) sq(i) = work.col(i).squaredNorm();
  for (int sweep = 0; sweep < 64; ++sweep) {
    bool rotated = false;
    for (Eigen::Index i = 0; i + 1 < c; ++i) {
      for (Eigen::Index j = i + 1; j < c; ++j) {
        const double g = work.col(i).dot(work.col(j));
        const double a = sq(i), b = sq(j);
        if (g == 0.0 || std::abs(g) <= eps * std::sqrt(a * b)) continue;
        rotated = true;
        // the rotation that makes columns i and j orthogonal (smaller angle)
        const double zeta = (b - a) / (2.0 * g);
        const double t = (zeta >= 0.0 ? 1.0 : -1.0) / (std::abs(zeta) + std::hypot(1.0, zeta));
        const double cs = 1.0 / std::sqrt(1.0 + t * t), sn = cs * t;
        double* x = work.col(i).data();
        double* y = work.col(j).data();
        for (Eigen::Index k = 0; k < rows; ++k) {
          const double xi = x[k], yi = y[k];
          x[k] = cs * xi - sn * yi;
          y[k] = sn * xi + cs * yi;
        }
        sq(i) = work.col(i).squaredNorm();
        sq(j) = work.col(j).squaredNorm();
      }
    }
    if (!rotated) break;
  }
  double s = std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < c; ++i) s = std::min(s, work.col(i).norm());
  return s;
}

}  // namespace pd
