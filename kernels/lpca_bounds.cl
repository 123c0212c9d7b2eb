/* The distance bounds for LPCA classification (SortCluster-LPCA, Gassenbauer et al. 2011).
 *
 * One work item per data vector x whose current cluster is i. Inputs were prepared on the host in
 * float64 and rounded conservatively to float32 (compression/bounds.py says how):
 *   thr1[x]   >= rho_i(x) + d_up(x)          (rho_i = |x - mu_i|, d_up >= d_i(x) plus fp64 slack)
 *   thr2sq[x] >= (2 d_up(x) + dc(x))^2       (dc >= |c - coef|, the error of the coefficients)
 *   kappa_sorted[i][t] <= d(mu_i, A_j), j = order[i][t], ascending in t
 * and the per-pair quantities of bound B2 (r_ij = (I - U_j^T U_j)(mu_i - mu_j)):
 *   a[i][j] = |r_ij|^2, g[i][j] = U_i r_ij (M), C[i][j] = U_j U_i^T (M x M), dmu[i][j] >= |mu'_i| + |mu'_j|
 *   (means centred on their average, so dmu >= |mu_i - mu_j| and bounds the float64 error scale).
 *
 * Why the tests are lower bounds: x -> d(x, A_j) is 1-Lipschitz, so d(x, A_j) >= d(y, A_j) - |x - y|.
 *  B1, y = mu_i:  d(x, A_j) >= kappa_ij - rho_i. Prune when kappa_ij > rho_i + d_up, i.e. the bound
 *      exceeds d_up >= d_i; kappa ascending along the row, so the first such j ends the scan.
 *  B2, y = p = mu_i + U_i^T coef (the projection of x on A_i, up to the coefficients' rounding):
 *      |x - p| <= d_i + dc, and d(p, A_j)^2 = a + 2 g.c + |c|^2 - |C c|^2 exactly (orthonormal U).
 *      Prune when d(p, A_j) > 2 d_up + dc: then d(x, A_j) > d_up >= d_i.
 * The float32 evaluation of q = d(p, A_j)^2 is tested as q - E > thr2sq with E a bound on its
 * rounding error: each of the four terms carries at most (3M + 8) FLT_EPSILON times the sum of
 * the magnitudes of its products (inputs rounded once, M-term sums, the squares), doubled for
 * room; host_gamma (dmu + |c|)^2 covers the float64 error of a, g and C themselves (their expanded
 * forms err by at most about 10 D u dmu^2, host_gamma >= 288 D u: compression/bounds.py).
 * A pruned cluster is strictly farther than the current one, so the host's exact argmin over the
 * candidates written here is the argmin over all clusters (ties to the lowest index included).
 */

#include "lpca_bounds.h"

__kernel void lpca_bound_scan(const uint n, const uint k,
                              __global const int *labels,        /* (n)            */
                              __global const float *coef,        /* (n, M)         */
                              __global const float *thr1,        /* (n)            */
                              __global const float *thr2sq,      /* (n)            */
                              __global const int *order,         /* (k, k)         */
                              __global const float *kappa_sorted,/* (k, k)         */
                              __global const float *a,           /* (k, k)         */
                              __global const float *g,           /* (k, k, M)      */
                              __global const float *C,           /* (k, k, M, M)   */
                              __global const float *dmu,         /* (k, k)         */
                              const float host_gamma,
                              __global uchar *candidate)         /* (n, k) out     */
{
    const uint x = get_global_id(0);
    if (x >= n) return;
    const uint i = (uint)labels[x];
    float c[LPCA_M];
    float cc = 0.0f;
    for (int l = 0; l < LPCA_M; ++l) {
        c[l] = coef[(size_t)x * LPCA_M + l];
        cc += c[l] * c[l];
    }
    const float cn = sqrt(cc);
    const float t1 = thr1[x], t2 = thr2sq[x];
    __global uchar *out = candidate + (size_t)x * k;
    int stopped = 0;
    for (uint t = 0; t < k; ++t) {
        const uint j = (uint)order[(size_t)i * k + t];
        if (j == i) { out[j] = 1; continue; }
        if (stopped || kappa_sorted[(size_t)i * k + t] > t1) {  /* B1: this and all later j */
            stopped = 1;
            out[j] = 0;
            continue;
        }
        out[j] = lpca_b2_prunes(c, cc, cn, (size_t)i * k + j, a, g, C, dmu, host_gamma, t2)
                 ? 0 : 1;                                          /* B2 */
    }
}
