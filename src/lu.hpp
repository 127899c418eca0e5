// Batched LU factorisations kept for several solves (kinematics.solvers.track_motion:
// the velocity and the acceleration solves share one factorisation of [K; J_task]).
#pragma once

#include <cstdint>

namespace pd {

// Factor every A_k (n, r, r) by LU with partial pivoting (Eigen's PartialPivLU):
// LU (n, r*r) in Eigen's own column-major layout, perm (n, r) the row permutation,
// det (n,) (may be null). Returns false (outputs undefined) when a pivot is exactly 0.
bool lu_factor(std::int64_t n, int r, const double* A, double* LU, int* perm, double* det,
               int threads);

// Solve A_k x_k = rhs_k (rhs (n, r, p) row-major) with the factors of lu_factor: the
// same operations as PartialPivLU::solve, so the same bits as kernels' lu_solve.
void lu_solve_factored(std::int64_t n, int r, int p, const double* LU, const int* perm,
                       const double* rhs, double* x, int threads);

}  // namespace pd
