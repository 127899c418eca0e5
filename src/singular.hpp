// The smallest singular value of a small dense matrix: a QR factorisation with column
// pivoting, then one-sided (Hestenes) Jacobi on R^T, whose columns are rotated pairwise
// until orthogonal to working precision (the singular values are then their norms).
// Backward stable (error about eps * sigma_max, as LAPACK's SVD, the Python path's) and
// 1.3-2x faster than Eigen's two-sided JacobiSVD on the 6 x 6 to 10 x 10 reduced
// equations N of the catalog's robots (the projection's sigma_N, kernels.cpp).
#pragma once

#include <Eigen/Core>
#include <Eigen/QR>

namespace pd {

// Scratch of smallest_singular_value (one per thread; allocated at first use).
struct SingularWork {
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr;
  Eigen::MatrixXd W;
  Eigen::VectorXd sq;
};

// sigma_min of N (r x c), that is the min(r, c)-th singular value; 0 for an empty N.
double smallest_singular_value(const Eigen::MatrixXd& N, SingularWork& work);

}  // namespace pd
