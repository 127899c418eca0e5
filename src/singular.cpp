// One-sided Jacobi for the smallest singular value (see singular.hpp).
#include "singular.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace pd {

double smallest_singular_value(const Eigen::MatrixXd& N, SingularWork& ws) {
  const Eigen::Index R = N.rows(), C = N.cols();
  if (R == 0 || C == 0) return 0.0;
  // the k = min(R, C) vectors to orthogonalise, each of length len, stored one after
  // the other: the rows of N when it is wide or square, else its columns
  const bool rows = R <= C;
  const Eigen::Index k = rows ? R : C, len = rows ? C : R;
  ws.w.resize(static_cast<std::size_t>(k * len));
  ws.sq.resize(static_cast<std::size_t>(k));
  double* w = ws.w.data();
  double* sq = ws.sq.data();
  for (Eigen::Index i = 0; i < k; ++i) {
    double s = 0.0;
    for (Eigen::Index j = 0; j < len; ++j) {
      const double x = rows ? N(i, j) : N(j, i);
      w[i * len + j] = x;
      s += x * x;
    }
    sq[i] = s;
  }
  const double eps = std::numeric_limits<double>::epsilon();
  for (int sweep = 0; sweep < 64; ++sweep) {
    bool rotated = false;
    for (Eigen::Index i = 0; i + 1 < k; ++i) {
      for (Eigen::Index j = i + 1; j < k; ++j) {
        double* x = w + i * len;
        double* y = w + j * len;
        double g = 0.0;
        for (Eigen::Index t = 0; t < len; ++t) g += x[t] * y[t];
        const double a = sq[i], b = sq[j];
        if (g == 0.0 || std::abs(g) <= eps * std::sqrt(a * b)) continue;
        rotated = true;
        // the rotation of (x, y) that makes them orthogonal (the smaller angle)
        const double zeta = (b - a) / (2.0 * g);
        const double t = (zeta >= 0.0 ? 1.0 : -1.0) / (std::abs(zeta) + std::sqrt(1.0 + zeta * zeta));
        const double cs = 1.0 / std::sqrt(1.0 + t * t), sn = cs * t;
        double na = 0.0, nb = 0.0;
        for (Eigen::Index s = 0; s < len; ++s) {
          const double u = cs * x[s] - sn * y[s], v = sn * x[s] + cs * y[s];
          x[s] = u;
          y[s] = v;
          na += u * u;
          nb += v * v;
        }
        sq[i] = na;
        sq[j] = nb;
      }
    }
    if (!rotated) break;
  }
  double s = std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < k; ++i) s = std::min(s, sq[i]);
  return std::sqrt(s);
}

}  // namespace pd
