// One-sided Jacobi singular values and the singular-path measures (see singular.hpp).
#include "singular.hpp"
#include "parallel.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>


namespace pd {
namespace {

// Rotate the k vectors of length len stored one after the other at w (their squared
// norms in sq) pairwise until orthogonal; sq then holds the squared singular values.
void jacobi_sweeps(double* w, double* sq, std::int64_t k, std::int64_t len) {
  const double eps = std::numeric_limits<double>::epsilon();
  for (int sweep = 0; sweep < 64; ++sweep) {
    bool rotated = false;
    for (std::int64_t i = 0; i + 1 < k; ++i) {
      for (std::int64_t j = i + 1; j < k; ++j) {
        double* x = w + i * len;
        double* y = w + j * len;
        double g = 0.0;
        for (std::int64_t t = 0; t < len; ++t) g += x[t] * y[t];
        const double a = sq[i], b = sq[j];
        if (g == 0.0 || std::abs(g) <= eps * std::sqrt(a * b)) continue;
        rotated = true;
        // the rotation of (x, y) that makes them orthogonal (the smaller angle)
        const double zeta = (b - a) / (2.0 * g);
        const double t = (zeta >= 0.0 ? 1.0 : -1.0) / (std::abs(zeta) + std::sqrt(1.0 + zeta * zeta));
        const double cs = 1.0 / std::sqrt(1.0 + t * t), sn = cs * t;
        double na = 0.0, nb = 0.0;
        for (std::int64_t s = 0; s < len; ++s) {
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
}

// Copy the rows (r <= c) or the columns of the r x c matrix given by at(i, j) into the
// scratch, run the sweeps; returns the number k of squared singular values in ws.sq.
template <class At>
std::int64_t squared_singular_values(std::int64_t R, std::int64_t C, At at, SingularWork& ws) {
  const bool rows = R <= C;
  const std::int64_t k = rows ? R : C, len = rows ? C : R;
  ws.w.resize(static_cast<std::size_t>(k * len));
  ws.sq.resize(static_cast<std::size_t>(k));
  double* w = ws.w.data();
  double* sq = ws.sq.data();
  for (std::int64_t i = 0; i < k; ++i) {
    double s = 0.0;
    for (std::int64_t j = 0; j < len; ++j) {
      const double x = rows ? at(i, j) : at(j, i);
      w[i * len + j] = x;
      s += x * x;
    }
    sq[i] = s;
  }
  jacobi_sweeps(w, sq, k, len);
  return k;
}

}  // namespace

double smallest_singular_value(const Eigen::MatrixXd& N, SingularWork& ws) {
  const Eigen::Index R = N.rows(), C = N.cols();
  if (R == 0 || C == 0) return 0.0;
  const std::int64_t k = squared_singular_values(
      R, C, [&](std::int64_t i, std::int64_t j) { return N(i, j); }, ws);
  double s = std::numeric_limits<double>::infinity();
  for (std::int64_t i = 0; i < k; ++i) s = std::min(s, ws.sq[i]);
  return std::sqrt(s);
}

double inverse_condition(const double* M, int R, int C, SingularWork& ws) {
  if (R == 0 || C == 0) return 0.0;
  const std::int64_t k = squared_singular_values(
      R, C, [&](std::int64_t i, std::int64_t j) { return M[i * C + j]; }, ws);
  double lo = std::numeric_limits<double>::infinity(), hi = 0.0;
  for (std::int64_t i = 0; i < k; ++i) {
    lo = std::min(lo, ws.sq[i]);
    hi = std::max(hi, ws.sq[i]);
  }
  return hi > 0.0 ? std::sqrt(lo) / std::sqrt(hi) : 0.0;
}

void inverse_condition_batch(std::int64_t n, int r, int c, const double* M, double* out,
                             int threads) {
  for_chunks(n, threads, [&](std::int64_t s, std::int64_t e) {
    SingularWork ws;
    for (std::int64_t k = s; k < e; ++k) out[k] = inverse_condition(M + k * r * c, r, c, ws);
  });
}

namespace {

// The scratch of screen(), grown once per chunk.
struct ScreenWork {
  std::vector<double> a, x, inv_diag;
};

// Sum of squares of n numbers, in four interleaved partial sums (no chain of n adds).
double sum_squares(const double* v, std::int64_t n) {
  double s[4] = {0.0, 0.0, 0.0, 0.0};
  std::int64_t i = 0;
  for (; i + 4 <= n; i += 4)
    for (int l = 0; l < 4; ++l) s[l] += v[i + l] * v[i + l];
  for (; i < n; ++i) s[0] += v[i] * v[i];
  return (s[0] + s[1]) + (s[2] + s[3]);
}

// 1 / (|M|_F |M^+|_F) of the r x c row-major matrix at p, and det M when square (else
// NaN) into *det when det is not null (see singular.hpp). Plain loops on one scratch,
// row-oriented so that the inner loops are independent (Eigen's dynamic-size LU and QR
// cost 3-5x more on these 6 x 6 to 12 x 12 matrices).
double screen(const double* p, int r, int c, ScreenWork& w, double* det) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (det) *det = r == c ? 0.0 : nan;
  if (r == 0 || c == 0) return 0.0;
  const double nf = std::sqrt(sum_squares(p, static_cast<std::int64_t>(r) * c));
  const int k = std::min(r, c);
  w.a.resize(static_cast<std::size_t>(k) * k);
  w.x.resize(static_cast<std::size_t>(k) * k);
  w.inv_diag.resize(static_cast<std::size_t>(k));
  double* a = w.a.data();
  double* x = w.x.data();  // the inverse, row by row
  double* id = w.inv_diag.data();
  if (r == c) {
    // LU with partial pivoting, in place (row-major): M = P^T L U
    std::copy(p, p + static_cast<std::int64_t>(k) * k, a);
    double dt = 1.0;
    for (int j = 0; j < k; ++j) {
      int piv = j;
      double big = std::abs(a[j * k + j]);
      for (int i = j + 1; i < k; ++i)
        if (std::abs(a[i * k + j]) > big) {
          big = std::abs(a[i * k + j]);
          piv = i;
        }
      if (big == 0.0) return 0.0;  // exactly singular: det 0, bound 0
      if (piv != j) {
        std::swap_ranges(a + j * k, a + j * k + k, a + piv * k);
        dt = -dt;
      }
      const double pv = a[j * k + j];
      dt *= pv;
      id[j] = 1.0 / pv;
      for (int i = j + 1; i < k; ++i) {
        const double l = a[i * k + j] * id[j];
        a[i * k + j] = l;
        for (int t = j + 1; t < k; ++t) a[i * k + t] -= l * a[j * k + t];
      }
    }
    if (det) *det = dt;
    // |M^-1|_F = |U^-1 L^-1|_F (P only permutes columns): X = L^-1 by rows, then
    // U^-1 X by rows from the last
    for (int i = 0; i < k; ++i) {
      double* xi = x + i * k;
      for (int j = 0; j < k; ++j) xi[j] = i == j ? 1.0 : 0.0;
      for (int t = 0; t < i; ++t) {
        const double l = a[i * k + t];
        const double* xt = x + t * k;
        for (int j = 0; j <= t; ++j) xi[j] -= l * xt[j];  // X is lower triangular
      }
    }
    for (int i = k - 1; i >= 0; --i) {
      double* xi = x + i * k;
      for (int t = i + 1; t < k; ++t) {
        const double u = a[i * k + t];
        const double* xt = x + t * k;
        for (int j = 0; j < k; ++j) xi[j] -= u * xt[j];
      }
      for (int j = 0; j < k; ++j) xi[j] *= id[i];
    }
  } else {
    // |M^+|_F^2 = trace(G^-1) = |L^-1|_F^2, G = M^T M (r > c) or M M^T (r < c) = L L^T
    const bool tall = r > c;
    std::fill(a, a + static_cast<std::int64_t>(k) * k, 0.0);
    if (tall) {
      for (int t = 0; t < r; ++t) {
        const double* pt = p + static_cast<std::int64_t>(t) * c;
        for (int i = 0; i < k; ++i)
          for (int j = 0; j <= i; ++j) a[i * k + j] += pt[i] * pt[j];
      }
    } else {
      for (int i = 0; i < k; ++i)
        for (int j = 0; j <= i; ++j) {
          const double* pi = p + static_cast<std::int64_t>(i) * c;
          const double* pj = p + static_cast<std::int64_t>(j) * c;
          double s4[4] = {0.0, 0.0, 0.0, 0.0};
          int t = 0;
          for (; t + 4 <= c; t += 4)
            for (int l = 0; l < 4; ++l) s4[l] += pi[t + l] * pj[t + l];
          for (; t < c; ++t) s4[0] += pi[t] * pj[t];
          a[i * k + j] = (s4[0] + s4[1]) + (s4[2] + s4[3]);
        }
    }
    for (int j = 0; j < k; ++j) {  // Cholesky, lower triangle
      double d = a[j * k + j];
      for (int t = 0; t < j; ++t) d -= a[j * k + t] * a[j * k + t];
      if (!(d > 0.0)) return 0.0;  // rank deficient to working precision
      const double l = std::sqrt(d);
      a[j * k + j] = l;
      id[j] = 1.0 / l;
      for (int i = j + 1; i < k; ++i) {
        double s = a[i * k + j];
        for (int t = 0; t < j; ++t) s -= a[i * k + t] * a[j * k + t];
        a[i * k + j] = s * id[j];
      }
    }
    for (int i = 0; i < k; ++i) {  // X = L^-1 by rows (lower triangular)
      double* xi = x + i * k;
      for (int j = 0; j < k; ++j) xi[j] = i == j ? 1.0 : 0.0;
      for (int t = 0; t < i; ++t) {
        const double l = a[i * k + t];
        const double* xt = x + t * k;
        for (int j = 0; j <= t; ++j) xi[j] -= l * xt[j];
      }
      for (int j = 0; j <= i; ++j) xi[j] *= id[i];
    }
  }
  const double b = 1.0 / (nf * std::sqrt(sum_squares(x, static_cast<std::int64_t>(k) * k)));
  return std::isfinite(b) && nf > 0.0 ? b : 0.0;
}

}  // namespace

void path_screen(std::int64_t n, int m, int d, int nv, const double* A,
                 const std::vector<std::int64_t>& iv, double* bound_I, double* det_I,
                 double* bound_II, double* det_II, int threads) {
  const int rows = m + d, na = static_cast<int>(iv.size()), rb = m + na;
  for (auto i : iv)
    if (i < 0 || i >= nv)
      throw std::invalid_argument("actuated velocity index " + std::to_string(i) +
                                  " out of range [0, " + std::to_string(nv) + ")");
  parallel_chunks(n, threads, [&](std::int64_t, std::int64_t s, std::int64_t e) {
    ScreenWork w;
    std::vector<double> B(static_cast<std::size_t>(rb) * nv, 0.0);
    for (int a = 0; a < na; ++a) B[static_cast<std::size_t>(m + a) * nv + iv[a]] = 1.0;
    for (std::int64_t k = s; k < e; ++k) {
      const double* Ak = A + k * rows * nv;
      bound_I[k] = screen(Ak, rows, nv, w, det_I ? det_I + k : nullptr);
      std::copy(Ak, Ak + static_cast<std::int64_t>(m) * nv, B.begin());  // K, then S
      bound_II[k] = screen(B.data(), rb, nv, w, det_II + k);
    }
  });
}

}  // namespace pd
