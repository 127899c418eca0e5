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
// H (n, na, na), g (n, na). A square N (na == dof) takes one LU instead: tau_p = N^-1 r,
// P = N^-T (the same values to rounding; Z, Hr, gr empty); a sample whose LU result is
// not finite (N exactly singular) is redone by the SVD.
void distribution_reduce(std::int64_t n, int dof, int na, const double* N, const double* r,
                         const double* H, const double* g, double* tau_p, double* Z,
                         double* Hr, double* gr, double* P, int threads);

// The samples whose reduced QP needs no solver, per sample k: xi = -Hr^-1 gr
// (Cholesky; Hr (n, nr, nr), gr (n, nr)), the torques tau = tau_p + Z xi (n, na) and
// the equality multipliers y = -P (H tau + g) (n, dof), P = pinv(N^T) (n, dof, na).
// ok[k] = 1 when Hr_k is positive definite with its smallest Cholesky pivot^2 above
// 1e-12 max|Hr_k|; else 0, tau_k = tau_p and y_k from it (the caller solves that
// sample as a QP). nr = 0 (no redundancy): tau = tau_p, ok = 1.
void distribution_free(std::int64_t n, int dof, int na, const double* tau_p, const double* Z,
                       const double* Hr, const double* gr, const double* H, const double* g,
                       const double* P, double* tau, double* y, std::uint8_t* ok, int threads);

// Gram products of the min-force objective, per sample: H = D^T D (n, na, na) and
// g = D^T F0 (n, na), D (n, m, na), F0 (n, m).
void gram(std::int64_t n, int m, int na, const double* D, const double* F0, double* H, double* g,
          int threads);

}  // namespace pd
