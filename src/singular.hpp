// The smallest singular value of a small dense matrix by one-sided (Hestenes) Jacobi:
// the columns of the thinner orientation are rotated pairwise until orthogonal to
// working precision; the singular values are then their norms. As accurate as
// Eigen's two-sided JacobiSVD (both are relatively accurate for every singular
// value) and 1.2-3x faster on the 6 x 6 to 10 x 10 reduced equations N of the
// catalog's robots (the projection's sigma_N, kernels.cpp).
#pragma once

#include <Eigen/Core>

namespace pd {

// sigma_min of N (r x c), that is the min(r, c)-th singular value; 0 for an empty N.
// work is scratch (resized as needed).
double smallest_singular_value(const Eigen::MatrixXd& N, Eigen::MatrixXd& work);

}  // namespace pd
