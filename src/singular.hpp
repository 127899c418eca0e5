// The smallest singular value of a small dense matrix by one-sided (Hestenes) Jacobi:
// the rows or the columns (the fewer) are rotated pairwise until orthogonal to working
// precision; the singular values are then their norms. Relatively accurate like Eigen's
// two-sided JacobiSVD, agreeing with it and LAPACK's SVD (the Python path's) to about
// eps * cond, and 2-3x faster than JacobiSVD on the 6 x 6 to 10 x 10 reduced equations N
// of the catalog's robots (the projection's sigma_N, kernels.cpp): plain loops on one
// scratch buffer instead of Eigen's dynamic-size 2 x 2 SVDs.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace pd {

// Scratch of smallest_singular_value (one per thread).
struct SingularWork {
  std::vector<double> w, sq;
};

// sigma_min of N (r x c), that is the min(r, c)-th singular value; 0 for an empty N.
double smallest_singular_value(const Eigen::MatrixXd& N, SingularWork& work);

}  // namespace pd
