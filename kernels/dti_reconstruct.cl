/* Row reconstruction of the adaptive DTI precompute (pyclrender/animation/rows_device.py), one
 * work-item a row of a block, the block's rows kept on the device from G to the run-time
 * coefficients. The numpy references are in pyclrender/animation/rows_device.py (built from
 * pyclrender/animation/reconstruct.py, the method's description).
 *
 * Per reconstructed row b (cluster c = lab[b] of the V model, basis U_c: k x N):
 *   dti_rec_choose   p_j = mix lev_cj / sum lev + (1 - mix) G_j / sum G over the columns with
 *                    G_j > 0; s columns by systematic sampling of p with offset off1[b], h held-out
 *                    columns by systematic sampling of the uniform distribution over live columns
 *                    with offset off2[b]; W = G_j^2 / (s p_j) / sum G^2 for the fit
 *   dti_rec_fit      x = clip(prior + a U_c, 0, 1) with a the k x k weighted ridge fit to the
 *                    computed entries (Cholesky), prior_j = sum_q w_bq Vexp[idx_bq, j]; computed
 *                    entries kept exactly; err = G-weighted rms error at the held-out entries;
 *                    with refit, a is then fitted again to every traced entry (held-out ones
 *                    weighted G_j^2 live / sum G^2, the two samples mixed s : h) and x made
 *                    again; the held-out entries are kept exactly too
 *   dti_rec_put      x[at[r], :] = V[r, :] (explored rows, rows that fell back to full tracing)
 *   dti_rec_take     T[r, :] = G[at[r], :] x[at[r], :] (rows the host needs: the T-model sample)
 *   dti_rec_project  per row: the best of n_cand candidate clusters of the run-time bases
 *                    (mean + K components of T = G x): label and coefficients
 *   dti_rec_residual per row: what the run-time model misses, r = G x - (mean + coef . basis),
 *                    zero-padded to Nh (a power of two), in the orthonormal Haar basis; its m
 *                    largest coefficients by magnitude (ties: the lower index), sorted by index
 * Every work-item's result depends on its row alone: blocks and work-groups change nothing.
 */

#define DTI_REC_KMAX 16     /* V-model components (host checks) */
#define DTI_REC_TKMAX 32    /* run-time components (host checks) */
#define DTI_REC_RMAX 256    /* residual coefficients a row (host checks) */

__kernel void dti_rec_choose(const uint n, const uint N, const uint s, const uint h,
                             const float mix, __global const float *G,
                             __global const float *lev, __global const int *lab,
                             __global const float *off1, __global const float *off2,
                             __global int *cols, __global uchar *use, __global float *W,
                             __global int *live_out)
{
    const uint b = get_global_id(0);
    if (b >= n) return;
    __global const float *g = G + (size_t)b * N;
    __global const float *lv = lev + (size_t)lab[b] * N;
    float sum_l = 0.0f, sum_g = 0.0f, sum_g2 = 0.0f;
    int live = 0;
    for (uint j = 0; j < N; ++j) {
        const float gj = g[j];
        if (gj > 0.0f) {
            sum_l += lv[j];
            sum_g += gj;
            sum_g2 += gj * gj;
            ++live;
        }
    }
    live_out[b] = live;
    const float cl = sum_l > 0.0f ? mix / sum_l : 0.0f;
    const float cg = sum_g > 0.0f ? (1.0f - mix) / sum_g : 0.0f;
    float mass = 0.0f;
    for (uint j = 0; j < N; ++j)
        if (g[j] > 0.0f) mass += cl * lv[j] + cg * g[j];
    const uint S = s + h;
    __global int *c = cols + (size_t)b * S;
    __global uchar *u = use + (size_t)b * S;
    __global float *w = W + (size_t)b * s;
    /* systematic sampling: target m is the first column whose running mass exceeds
     * (m + off) / s of the total (numpy's searchsorted(side="right"), capped at N - 1) */
    const float o1 = off1[b];
    int chosen[3 * DTI_REC_KMAX], prev = -1;      /* the computed columns, kept for the checks */
    float acc = 0.0f;
    uint m = 0;
    for (uint j = 0; j < N && m < s; ++j) {
        const float pj = g[j] > 0.0f ? cl * lv[j] + cg * g[j] : 0.0f;
        acc += pj;
        while (m < s && (acc > ((float)m + o1) / (float)s * mass || j + 1 == N)) {
            c[m] = (int)j;
            chosen[m] = (int)j;
            const int ok = mass > 0.0f && prev != (int)j;
            prev = (int)j;
            u[m] = (uchar)ok;
            const float gn = g[j] / sqrt(fmax(sum_g2, 1e-30f));
            w[m] = ok && pj > 0.0f ? gn * gn / ((float)s * pj / mass) : 0.0f;
            ++m;
        }
    }
    /* held-out: the uniform distribution over live columns, so target m is the live column of
     * rank floor((m + off) / h * live) */
    const float o2 = off2[b];
    uint jj = 0;
    int seen = 0, col = (int)N - 1;      /* seen: live columns before jj; col: the last of them */
    for (uint m = 0; m < h; ++m) {
        const int want = min((int)floor(((float)m + o2) / (float)h * (float)live), live - 1);
        while (seen <= want && jj < N) {
            if (g[jj] > 0.0f) {
                ++seen;
                col = (int)jj;
            }
            ++jj;
        }
        c[s + m] = col;
        int ok = live > 0 && (m == 0 || prev != col);
        prev = col;
        for (uint q = 0; q < s; ++q)
            if (chosen[q] == col) ok = 0;
        u[s + m] = (uchar)ok;
    }
}

/* a += w U[:, j] r and the lower triangle of A += w U[:, j] U[:, j]^T */
static void rec_accumulate(const uint k, const uint N, __global const float *U, const uint j,
                           const float w, const float r, float *A, float *rhs)
{
    for (uint a = 0; a < k; ++a) {
        const float ua = w * U[(size_t)a * N + j];
        rhs[a] += ua * r;
        for (uint e = 0; e <= a; ++e) A[a * k + e] += ua * U[(size_t)e * N + j];
    }
}

/* rhs := A^-1 rhs by Cholesky A = L L^T in place (lower triangle), then two triangular solves */
static void rec_solve(const uint k, float *A, float *rhs)
{
    for (uint a = 0; a < k; ++a) {
        for (uint e = 0; e <= a; ++e) {
            float sum = A[a * k + e];
            for (uint f = 0; f < e; ++f) sum -= A[a * k + f] * A[e * k + f];
            if (a == e) A[a * k + a] = sqrt(fmax(sum, 1e-30f));
            else A[a * k + e] = sum / A[e * k + e];
        }
    }
    for (uint a = 0; a < k; ++a) {
        float sum = rhs[a];
        for (uint f = 0; f < a; ++f) sum -= A[a * k + f] * rhs[f];
        rhs[a] = sum / A[a * k + a];
    }
    for (int a = (int)k - 1; a >= 0; --a) {
        float sum = rhs[a];
        for (uint f = (uint)a + 1; f < k; ++f) sum -= A[f * k + a] * rhs[f];
        rhs[a] = sum / A[a * k + a];
    }
}

/* x = clip(prior + coef U, 0, 1) over the whole row */
static void rec_row(const uint k, const uint N, const uint nb, __global const uchar *vexp,
                    __global const int *q, __global const float *qw, __global const float *U,
                    const float *coef, __global float *x)
{
    uint j = 0;
    for (; j + 4 <= N; j += 4) {         /* 4 columns at a time: contiguous loads per row */
        float4 val = (float4)(0.0f);
        for (uint t = 0; t < nb; ++t)
            val += qw[t] * convert_float4(vload4(0, vexp + (size_t)q[t] * N + j));
        for (uint a = 0; a < k; ++a) val += coef[a] * vload4(0, U + (size_t)a * N + j);
        vstore4(clamp(val, 0.0f, 1.0f), 0, x + j);
    }
    for (; j < N; ++j) {
        float val = 0.0f;
        for (uint t = 0; t < nb; ++t) val += qw[t] * (float)vexp[(size_t)q[t] * N + j];
        for (uint a = 0; a < k; ++a) val += coef[a] * U[(size_t)a * N + j];
        x[j] = clamp(val, 0.0f, 1.0f);
    }
}

static float rec_prior(const uint N, const uint nb, __global const uchar *vexp,
                       __global const int *q, __global const float *qw, const uint j)
{
    float prior = 0.0f;
    for (uint t = 0; t < nb; ++t) prior += qw[t] * (float)vexp[(size_t)q[t] * N + j];
    return prior;
}

__kernel void dti_rec_fit(const uint n, const uint N, const uint k, const uint s, const uint h,
                          const uint nb, const float ridge, const uint refit,
                          __global const float *G,
                          __global const uchar *vexp, __global const int *nbr,
                          __global const float *nbw, __global const int *lab,
                          __global const float *comps, __global const int *cols,
                          __global const uchar *use, __global const uchar *vals,
                          __global const float *W, __global float *x_out,
                          __global float *err_out)
{
    const uint b = get_global_id(0);
    if (b >= n) return;
    const uint S = s + h;
    __global const int *c = cols + (size_t)b * S;
    __global const uchar *u = use + (size_t)b * S;
    __global const uchar *v = vals + (size_t)b * S;
    __global const float *w = W + (size_t)b * s;
    __global const int *q = nbr + (size_t)b * nb;
    __global const float *qw = nbw + (size_t)b * nb;
    __global const float *U = comps + (size_t)lab[b] * k * N;
    __global const float *g = G + (size_t)b * N;
    __global float *x = x_out + (size_t)b * N;
    float A[DTI_REC_KMAX * DTI_REC_KMAX], rhs[DTI_REC_KMAX];
    for (uint pass = 0; pass < (refit ? 2u : 1u); ++pass) {
        /* pass 0: the computed entries alone (the held-out check's fit); pass 1: every traced
         * entry, as the mixture (s W + h W_h) / S of the two samples' importance weights */
        for (uint a = 0; a < k; ++a) {
            rhs[a] = 0.0f;
            for (uint e = 0; e < k; ++e) A[a * k + e] = a == e ? ridge : 0.0f;
        }
        const float ws = pass ? (float)s / (float)S : 1.0f;
        for (uint m = 0; m < s; ++m) {
            if (!u[m] || !(w[m] > 0.0f)) continue;
            const uint j = (uint)c[m];
            rec_accumulate(k, N, U, j, ws * w[m], (float)v[m] - rec_prior(N, nb, vexp, q, qw, j),
                           A, rhs);
        }
        if (pass) {
            float sum_g2 = 0.0f;
            int live = 0;
            for (uint j = 0; j < N; ++j)
                if (g[j] > 0.0f) {
                    sum_g2 += g[j] * g[j];
                    ++live;
                }
            /* uniform over live columns: W_h = G_j^2 live / (h sum G^2) */
            const float wh = (float)live / ((float)S * fmax(sum_g2, 1e-30f));
            for (uint m = s; m < S; ++m) {
                if (!u[m]) continue;
                const uint j = (uint)c[m];
                rec_accumulate(k, N, U, j, wh * g[j] * g[j],
                               (float)v[m] - rec_prior(N, nb, vexp, q, qw, j), A, rhs);
            }
        }
        rec_solve(k, A, rhs);
        rec_row(k, N, nb, vexp, q, qw, U, rhs, x);
        for (uint m = 0; m < s; ++m)
            if (u[m]) x[c[m]] = (float)v[m];
        if (pass == 0) {
            float num = 0.0f, den = 0.0f;
            for (uint m = s; m < S; ++m) {
                if (!u[m]) continue;
                const float gj = g[c[m]], d = x[c[m]] - (float)v[m];
                num += gj * gj * d * d;
                den += gj * gj;
            }
            err_out[b] = den > 0.0f ? sqrt(num / den) : 0.0f;
        }
    }
    for (uint m = s; m < S; ++m)
        if (u[m]) x[c[m]] = (float)v[m];
}

__kernel void dti_rec_put(const uint n, const uint N, __global const int *at,
                          __global const uchar *V, __global float *x)
{
    const size_t gid = get_global_id(0);
    if (gid >= (size_t)n * N) return;
    const size_t r = gid / N, j = gid % N;
    x[(size_t)at[r] * N + j] = (float)V[gid];
}

__kernel void dti_rec_take(const uint n, const uint N, __global const int *at,
                           __global const float *G, __global const float *x, __global float *T)
{
    const size_t gid = get_global_id(0);
    if (gid >= (size_t)n * N) return;
    const size_t r = gid / N, j = gid % N, src = (size_t)at[r] * N + j;
    T[gid] = G[src] * x[src];
}

__kernel void dti_rec_project(const uint n, const uint N, const uint K, const uint n_cand,
                              __global const float *G, __global const float *x,
                              __global const float *tbasis, __global const int *cand,
                              __global int *label_out, __global float *coef_out)
{
    const uint b = get_global_id(0);
    if (b >= n) return;
    __global const float *g = G + (size_t)b * N;
    __global const float *xr = x + (size_t)b * N;
    float best_a[DTI_REC_TKMAX], a[DTI_REC_TKMAX];
    float best_e = 0.0f;
    int best = -1;
    for (uint t = 0; t < n_cand; ++t) {
        const int c = cand[(size_t)n_cand * b + t];
        bool seen = false;               /* a cluster named twice is projected once */
        for (uint u = 0; u < t; ++u) seen = seen || cand[(size_t)n_cand * b + u] == c;
        if (seen) continue;
        __global const float *tb = tbasis + (size_t)c * (K + 1) * N;
        /* one pass over the row per basis vector (the row stays in cache): a scalar
         * accumulator each, 4 columns at a time */
        float norm = 0.0f;
        for (uint e = 0; e <= K; ++e) {
            __global const float *ub = tb + (size_t)e * N;
            float4 acc4 = (float4)(0.0f);
            float acc = 0.0f;
            uint j = 0;
            for (; j + 4 <= N; j += 4) {
                const float4 r = vload4(0, g + j) * vload4(0, xr + j) - vload4(0, tb + j);
                acc4 += (e == 0 ? r : vload4(0, ub + j)) * r;
            }
            for (; j < N; ++j) {
                const float r = g[j] * xr[j] - tb[j];
                acc += (e == 0 ? r : ub[j]) * r;
            }
            acc += (acc4.x + acc4.y) + (acc4.z + acc4.w);
            if (e == 0) norm = acc;
            else a[e - 1] = acc;
        }
        float err = norm;
        for (uint e = 0; e < K; ++e) err -= a[e] * a[e];
        if (best < 0 || err < best_e) {
            best = c;
            best_e = err;
            for (uint e = 0; e < K; ++e) best_a[e] = a[e];
        }
    }
    label_out[b] = best;
    for (uint e = 0; e < K; ++e) coef_out[(size_t)b * K + e] = best_a[e];
}

/* The kept set as a binary heap whose root is the worst kept coefficient: a is worse than b
 * when |a| < |b|, or |a| == |b| and a's index is the higher. The m best under that strict order
 * are one set whatever order the candidates come in. */
static bool dti_worse(const float va, const int ia, const float vb, const int ib)
{
    return va < vb || (va == vb && ia > ib);
}

static void dti_sift_down(float *hv, int *hi, float *hs, const uint m, uint p)
{
    for (;;) {
        uint w = p;
        const uint l = 2 * p + 1, r = l + 1;
        if (l < m && dti_worse(hv[l], hi[l], hv[w], hi[w])) w = l;
        if (r < m && dti_worse(hv[r], hi[r], hv[w], hi[w])) w = r;
        if (w == p) return;
        const float tv = hv[p]; hv[p] = hv[w]; hv[w] = tv;
        const int ti = hi[p]; hi[p] = hi[w]; hi[w] = ti;
        const float ts = hs[p]; hs[p] = hs[w]; hs[w] = ts;
        p = w;
    }
}

/* Offer coefficient v of index j to the kept set (cnt of m filled so far). */
static void dti_offer(float *hv, int *hi, float *hs, const uint m, uint *cnt, const float v,
                      const int j)
{
    const float a = fabs(v);
    if (*cnt < m) {
        hv[*cnt] = a;
        hi[*cnt] = j;
        hs[*cnt] = v;
        if (++*cnt == m)
            for (int p = (int)m / 2 - 1; p >= 0; --p) dti_sift_down(hv, hi, hs, m, (uint)p);
    } else if (dti_worse(hv[0], hi[0], a, j)) {
        hv[0] = a;
        hi[0] = j;
        hs[0] = v;
        dti_sift_down(hv, hi, hs, m, 0);
    }
}

/* The residual first (one vectorised pass over the row per basis vector, as dti_rec_project
 * reads them: a strided read of all K + 1 basis rows per column was most of this kernel's
 * time), into work (n, Nh); then the transform level by level in place (w[p] is written after
 * w[2p], w[2p + 1] are read, and p <= 2p), each detail coefficient offered to the kept set as it
 * is made (none is stored). */
__kernel void dti_rec_residual(const uint n, const uint N, const uint Nh, const uint K,
                               const uint m, __global const float *G, __global const float *x,
                               __global const float *tbasis, __global const int *labels,
                               __global const float *coef, __global float *work,
                               __global ushort *idx_out, __global float *val_out)
{
    const uint b = get_global_id(0);
    if (b >= n) return;
    __global const float *g = G + (size_t)b * N;
    __global const float *xr = x + (size_t)b * N;
    __global float *w = work + (size_t)b * Nh;
    const int c = labels[b];
    if (c >= 0) {
        __global const float *tb = tbasis + (size_t)c * (K + 1) * N;
        uint j = 0;
        for (; j + 4 <= N; j += 4)
            vstore4(vload4(0, g + j) * vload4(0, xr + j) - vload4(0, tb + j), 0, w + j);
        for (; j < N; ++j) w[j] = g[j] * xr[j] - tb[j];
        for (uint e = 0; e < K; ++e) {
            __global const float *ub = tb + (size_t)(e + 1) * N;
            const float ae = coef[(size_t)b * K + e];
            for (j = 0; j + 4 <= N; j += 4)
                vstore4(vload4(0, w + j) - ae * vload4(0, ub + j), 0, w + j);
            for (; j < N; ++j) w[j] -= ae * ub[j];
        }
        for (j = N; j < Nh; ++j) w[j] = 0.0f;
    } else {
        for (uint j = 0; j < Nh; ++j) w[j] = 0.0f;
    }
    float hv[DTI_REC_RMAX], hs[DTI_REC_RMAX];
    int hi[DTI_REC_RMAX];
    uint cnt = 0;
    const float h = 0.70710678118654752f;
    for (uint len = Nh; len > 1; len >>= 1) {
        const uint hl = len >> 1;
        for (uint p = 0; p < hl; ++p) {
            const float u = w[2 * p], v = w[2 * p + 1];
            w[p] = (u + v) * h;
            dti_offer(hv, hi, hs, m, &cnt, (u - v) * h, (int)(hl + p));
        }
    }
    dti_offer(hv, hi, hs, m, &cnt, w[0], 0);
    for (uint q = 1; q < m; ++q) {           /* by index */
        const int t = hi[q];
        const float ts = hs[q];
        int p = (int)q - 1;
        while (p >= 0 && hi[p] > t) {
            hi[p + 1] = hi[p];
            hs[p + 1] = hs[p];
            --p;
        }
        hi[p + 1] = t;
        hs[p + 1] = ts;
    }
    for (uint q = 0; q < m; ++q) {
        idx_out[(size_t)b * m + q] = (ushort)hi[q];
        val_out[(size_t)b * m + q] = hs[q];
    }
}
