// Batched small linear algebra of the torque distribution (dynamics/distribution.py):
// the elimination of the equality N tau = r and the closed-form solution of the
// reduced QP when no bound is active. No model, no Python types (bindings in
// module.cpp); inputs and outputs are caller-owned row-major arrays.
#pragma once

#include <cstdint>

namespace pd {

// Per sample k, with N_k = U diag(s) [V1 V2]^T (full SVD, N (n, dof, na), na >= dof):
//   tau_p = V1 diag(1/s) U^T r_k (n, na)      the minimum-norm solution of N tau = r,
//   Z     = V2                   (n, na, nr)  an orthonormal null-space basis (nr = na - dof),
//   Hr    = Z^T H_k Z            (n, nr, nr), gr = Z^T (H_k tau_p + g_k) (n, nr),
//   P     = pinv(N_k^T) = U diag(1/s) V1^T (n, dof, na), singular values below
//           1e-15 s_max dropped (as numpy.linalg.pinv).
// H (n, na, na), g (n, na).
void distribution_reduce(std::int64_t n, int dof, int na, const double* N, const double* r,
                         const double* H, const double* g, double* tau_p, double* Z,
                         double* Hr, double* gr, double* P, int threads);

// The unconstrained minimiser of 1/2 xi^T Hr xi + gr^T xi per sample: xi = -Hr^-1 gr
// (Cholesky), Hr (n, nr, nr), gr (n, nr), xi (n, nr). ok[k] = 1 when Hr_k is positive
// definite with its smallest Cholesky pivot^2 above 1e-12 max|Hr_k| (else 0 and xi_k
// is left at zero: the caller solves that sample as a QP).
void reduced_solve(std::int64_t n, int nr, const double* Hr, const double* gr, double* xi,
                   std::uint8_t* ok, int threads);

}  // namespace pd
