/* LPCA classification on the device: SortCluster (bound scan, then the survivors' distances in the
 * same work item) and brute force (every cluster), one work item per data vector.
 *
 * Distances are float32 with a rigorous error bound; a vector's label is decided here only when
 * the intervals prove it, otherwise the vector is flagged and the host settles it in float64
 * (compression/classify_device.py). Inputs (all float32, rows padded with zeros to a multiple of 8;
 * a zero pad changes no dot product):
 *   X (n, DP) vectors, mu (k, DP) means, U (k, M, DP) orthonormal-or-zero basis rows,
 *   xn[x] >= |x|, mn[j] >= |mu_j| (float64 norms rounded up), kappa: the host's error constant,
 *   eta: the float64 error scale (host_gamma) of the canonical distances.
 *
 * The float32 distance (lpca_distance): r = fl(x - mu) lane-wise in float8, s = sum r^2 and
 * c_l = sum U_l r accumulated in 8 lanes of DP/8 terms each, then a 3-level tree over the lanes,
 * d2 = s - sum c_l^2. With n8 = DP/8 + 4 roundings per sum (gamma(n) = n u / (1 - n u), u = 2^-24):
 *   |s - |r|^2| <= gamma(n8) |r|^2;  |c_l - U_l.r| <= eps_c |r|, eps_c = gamma(n8)(1 + u) + u
 *   (the second u: U rounded to float32);  so |d2 - f(r)^2| <= kappa * s, where f(r) is the exact
 *   distance with the float64 basis and kappa (compression/classify_device.py: error_constant) adds
 *   the squares, the m-term sum and the final subtraction, with a factor for s <= |r|^2 (1 + gamma).
 * The rounding of x and mu to float32 and of r moves r by at most delta = 2.01 u (|x| + |mu|); the
 * distance is 1-Lipschitz in r, so |f(r)^2 - d^2| <= delta (2 f + delta) with f <= sqrt(d2 + E1).
 * The canonical distance (the host's tie-break) is within eta (|x| + |mu|)^2 of the truth. Sum:
 *   E = kappa s + delta (2 fu + delta) + eta (|x| + |mu|)^2, widened by 1e-3 relative for the
 * float32 evaluation of E and of d2 +- E.
 *
 * Decision: hi_j = d2_j + E_j, lo_j = d2_j - E_j over the evaluated clusters; jH = argmin hi (lowest
 * index on equal hi), L = min lo over j != jH. If L > hi_jH, every evaluated j != jH has canonical
 * d^2 >= lo_j > hi_jH >= canonical d^2_jH: jH is the strict canonical argmin. SortCluster's
 * pruned clusters are strictly farther than the current one (lpca_bounds.cl), so jH is the argmin
 * over all clusters, as brute force finds it. Otherwise ambiguous[x] = 1 and the host decides.
 */

#include "lpca_bounds.h"

#define LPCA_DP8 (LPCA_DP / 8)

inline float lpca_hsum8(const float8 v)
{
    const float4 a = v.lo + v.hi;
    const float2 b = a.lo + a.hi;
    return b.x + b.y;
}

/* s = |r|^2 and the coefficients c (M) of x in cluster j, float32 (lane sums, then a tree). */
inline float lpca_project(__global const float8 *x8, const size_t j, __global const float8 *mu8,
                          __global const float8 *U8, float *c)
{
    __global const float8 *m8 = mu8 + j * LPCA_DP8;
    __global const float8 *u8 = U8 + j * (size_t)LPCA_M * LPCA_DP8;
    float8 acc_s = (float8)(0.0f);
    float8 acc[LPCA_M];
    #pragma unroll
    for (int l = 0; l < LPCA_M; ++l) acc[l] = (float8)(0.0f);
    for (int d = 0; d < LPCA_DP8; ++d) {
        const float8 r = x8[d] - m8[d];
        acc_s += r * r;
        #pragma unroll
        for (int l = 0; l < LPCA_M; ++l) acc[l] += u8[l * LPCA_DP8 + d] * r;
    }
    #pragma unroll
    for (int l = 0; l < LPCA_M; ++l) c[l] = lpca_hsum8(acc[l]);
    return lpca_hsum8(acc_s);
}

/* (d2, E): the float32 squared distance from (s, c) and its bound against the canonical one. */
inline float2 lpca_interval(const float s, const float *c, const float nsum, const float kappa,
                            const float eta)
{
    float cc = 0.0f;
    #pragma unroll
    for (int l = 0; l < LPCA_M; ++l) cc += c[l] * c[l];
    const float d2 = s - cc;
    const float e1 = kappa * s;
    const float fu = sqrt(fmax(d2 + e1, 0.0f));
    const float delta = 2.01f * (FLT_EPSILON * 0.5f) * nsum;
    const float e = (e1 + delta * (2.0f * fu + delta) + eta * nsum * nsum) * 1.001f
                    + 4.0f * FLT_EPSILON * fabs(d2);
    return (float2)(d2, e);
}

inline float2 lpca_distance(__global const float8 *x8, const size_t j,
                            __global const float8 *mu8, __global const float8 *U8,
                            const float xn, __global const float *mn, const float kappa,
                            const float eta)
{
    float c[LPCA_M];
    const float s = lpca_project(x8, j, mu8, U8, c);
    return lpca_interval(s, c, xn + mn[j], kappa, eta);
}

/* Running decision state: the smallest hi (and its index), the two smallest lo (and indices). */
typedef struct { float hi, lo1, lo2; int jh, jl1; } lpca_best;

inline void lpca_best_init(lpca_best *b)
{
    b->hi = INFINITY; b->lo1 = INFINITY; b->lo2 = INFINITY; b->jh = -1; b->jl1 = -1;
}

inline void lpca_best_add(lpca_best *b, const int j, const float2 de)
{
    const float hi = de.x + de.y, lo = de.x - de.y;
    if (hi < b->hi || (hi == b->hi && j < b->jh)) { b->hi = hi; b->jh = j; }
    if (lo < b->lo1) { b->lo2 = b->lo1; b->lo1 = lo; b->jl1 = j; }
    else if (lo < b->lo2) { b->lo2 = lo; }
}

inline void lpca_best_write(const lpca_best *b, const uint x, __global int *label,
                            __global uchar *ambiguous)
{
    const float other = (b->jl1 == b->jh) ? b->lo2 : b->lo1;   /* min lo over j != jH */
    label[x] = b->jh;
    ambiguous[x] = (other > b->hi) ? 0 : 1;
}

/* Brute force: every cluster evaluated. */
__kernel void lpca_classify_brute(const uint n, const uint k,
                                  __global const float8 *X, __global const float *xn,
                                  __global const float8 *mu, __global const float8 *U,
                                  __global const float *mn, const float kappa, const float eta,
                                  __global int *label, __global uchar *ambiguous)
{
    const uint x = get_global_id(0);
    if (x >= n) return;
    __global const float8 *x8 = X + (size_t)x * LPCA_DP8;
    lpca_best b;
    lpca_best_init(&b);
    for (uint j = 0; j < k; ++j)
        lpca_best_add(&b, (int)j, lpca_distance(x8, j, mu, U, xn[x], mn, kappa, eta));
    lpca_best_write(&b, x, label, ambiguous);
}

/* SortCluster: work item g takes vector perm[g] (vectors sorted by current cluster, so a work-group
 * reads the same clusters); its own-cluster distance, coefficients and thresholds are computed here
 * (below), then it scans as lpca_bound_scan does (B1, B2 of lpca_bounds.h) and evaluates the
 * survivors.
 *
 * Thresholds from the own cluster i (lpca_bounds.cl needs thr1 >= rho_i + d_up and
 * thr2sq >= (2 d_up + dc)^2 with d_up >= every distance bound used there), re-derived for float32:
 *   d_up^2 = d2 + E + eta (|x| + max_j |mu_j|)^2 >= the canonical d_i^2 plus the canonical error of
 *       any other cluster, so a cluster pruned as "true d_j > d_up" has canonical d_j > d_i, and
 *       the true d_i <= d_up;
 *   |r_hat| <= sqrt(s (1 + gs)), gs = gamma(n8); rho_i = |r| <= |r_hat| + delta;
 *   dc = |c_exact - c| <= sqrt(M) eps_c |r_hat| + delta (|U_i| <= 1 row-wise), so p = mu_i + U_i^T c
 *       is within d_i + dc of x, as B2 requires;
 * each rounded up by a relative 1e-4 (far above the few float32 roundings of the expressions). */
__kernel void lpca_classify_sortcluster(const uint n, const uint k,
                                        __global const int *perm,
                                        __global const float8 *X, __global const float *xn,
                                        __global const float8 *mu, __global const float8 *U,
                                        __global const float *mn, const float kappa,
                                        const float eta, const float eps_c, const float gs,
                                        const float mn_max,
                                        __global const int *labels,   /* (n) current cluster */
                                        __global const int *order,    /* (k, k)  */
                                        __global const float *kappa_sorted, /* (k, k) */
                                        __global const float *a,      /* (k, k)  */
                                        __global const float *g,      /* (k, k, M) */
                                        __global const float *C,      /* (k, k, M, M) */
                                        __global const float *dmu,    /* (k, k)  */
                                        const float host_gamma,
                                        __global int *label, __global uchar *ambiguous,
                                        __global uint *evaluated)     /* (n) distances computed */
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    const uint x = (uint)perm[gid];
    const uint i = (uint)labels[x];
    __global const float8 *x8 = X + (size_t)x * LPCA_DP8;
    const float xnx = xn[x];
    float c[LPCA_M];
    const float s = lpca_project(x8, i, mu, U, c);
    const float nsum = xnx + mn[i];
    const float2 own = lpca_interval(s, c, nsum, kappa, eta);
    const float up = 1.0001f;
    const float delta = 2.01f * (FLT_EPSILON * 0.5f) * nsum;
    const float xm = xnx + mn_max;
    const float d_up = sqrt(fmax(own.x + own.y + eta * xm * xm, 0.0f)) * up;
    const float rn = sqrt(s * (1.0f + gs)) * up;
    const float dc = (sqrt((float)LPCA_M) * eps_c * rn + delta) * up;
    const float t1 = (rn + delta + d_up) * up;
    const float t2 = (2.0f * d_up + dc) * (2.0f * d_up + dc) * up;
    float cc = 0.0f;
    #pragma unroll
    for (int l = 0; l < LPCA_M; ++l) cc += c[l] * c[l];
    const float cn = sqrt(cc);
    lpca_best b;
    lpca_best_init(&b);
    lpca_best_add(&b, (int)i, own);
    uint count = 1;
    for (uint t = 0; t < k; ++t) {
        const uint j = (uint)order[(size_t)i * k + t];
        if (j == i) continue;
        if (kappa_sorted[(size_t)i * k + t] > t1) break;          /* B1: this and all later j */
        if (lpca_b2_prunes(c, cc, cn, (size_t)i * k + j, a, g, C, dmu, host_gamma, t2))
            continue;                                            /* B2 */
        lpca_best_add(&b, (int)j, lpca_distance(x8, j, mu, U, xnx, mn, kappa, eta));
        ++count;
    }
    lpca_best_write(&b, x, label, ambiguous);
    evaluated[x] = count;
}
