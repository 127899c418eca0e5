// Singular values of small dense matrices by one-sided (Hestenes) Jacobi: the rows or
// the columns (the fewer) are rotated pairwise until orthogonal to working precision;
// the singular values are then their norms. Relatively accurate like Eigen's two-sided
// JacobiSVD, agreeing with it and LAPACK's SVD (the Python path's) to about eps * cond,
// and 2-3x faster than JacobiSVD on the 6 x 6 to 10 x 10 matrices of the catalog's
// robots: plain loops on one scratch buffer instead of Eigen's dynamic-size 2 x 2 SVDs.
//
// Used for the projection's sigma_N (kernels.cpp) and for the exact singular-path
// measures of kinematics.singularity.path_measures, which screens every sample by the
// cheaper Frobenius-norm bound (path_screen below) and computes them where it matters.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace pd {

// Scratch of the functions below (one per thread).
struct SingularWork {
  std::vector<double> w, sq;
};

// sigma_min of N (r x c), that is the min(r, c)-th singular value; 0 for an empty N.
double smallest_singular_value(const Eigen::MatrixXd& N, SingularWork& work);

// sigma_min / sigma_max of the r x c row-major matrix at M (the inverse condition
// number, min(r, c)-th singular value over the first); 0 when sigma_max is 0 or M is
// empty (NumPy's np.linalg.svd on the Python path: kernels.python.inverse_condition).
double inverse_condition(const double* M, int r, int c, SingularWork& work);

// The inverse condition numbers of a batch: out[k] = inverse_condition(M_k), M (n, r, c)
// row-major.
void inverse_condition_batch(std::int64_t n, int r, int c, const double* M, double* out,
                             int threads);

// The singular-path screen of every sample (kernels.python.path_screen): with
// A = [K; J_task] (n, m + d, nv) row-major and the actuated velocity indices iv (na),
// for M = A_k and M = B_k = [K_k; S] (m + na, nv), S's rows e_iv:
//   bound = 1 / (|M|_F |M^+|_F), a lower bound of the inverse condition number within
//           a factor min(r, c) of it (0 when M is rank deficient): |M^-1|_F from the LU
//           with partial pivoting of a square M, else |M^+|_F^2 = trace(G^-1) from the
//           Cholesky factor of G = M^T M (or M M^T when M is wide; accurate to eps *
//           cond^2, enough for a screen: the exact value is computed below 1e-3);
//   det   = det M from that LU when M is square, else NaN.
// Out: bound_I, det_I (may be null: not computed), bound_II, det_II, each (n,).
void path_screen(std::int64_t n, int m, int d, int nv, const double* A,
                 const std::vector<std::int64_t>& iv, double* bound_I, double* det_I,
                 double* bound_II, double* det_II, int threads);

}  // namespace pd
