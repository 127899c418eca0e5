// Batched LU solves: one solve per sample, or factorisations kept for several solves
// (kinematics.solvers.track_motion: the velocity and the acceleration solves share one
// factorisation of [K; J_task]).
#pragma once

#include <cstdint>

namespace pd {

// Square solves A[k] x[k] = rhs[k] by LU with partial pivoting, A (n, r, r), rhs (n, r, p);
// det (n,) may be null. Returns false (outputs undefined) when a pivot is exactly zero.
bool lu_solve(std::int64_t n, int r, int p, const double* A, const double* rhs, double* x,
              double* det, int threads);

// Factor every A_k (n, r, r) by LU with partial pivoting (Eigen's PartialPivLU):
// LU (n, r*r) in Eigen's own column-major layout, perm (n, r) the row permutation,
// det (n,) (may be null). Returns false (outputs undefined) when a pivot is exactly 0.
bool lu_factor(std::int64_t n, int r, const double* A, double* LU, int* perm, double* det,
               int threads);

// Solve A_k x_k = rhs_k (rhs (n, r, p) row-major) with the factors of lu_factor: the
// same operations as PartialPivLU::solve, so the same bits as lu_solve.
void lu_solve_factored(std::int64_t n, int r, int p, const double* LU, const int* perm,
                       const double* rhs, double* x, int threads);

}  // namespace pd
