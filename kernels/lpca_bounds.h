/* Bound B2 of SortCluster-LPCA for one pair (i, j), shared by kernels/lpca_bounds.cl and
 * kernels/lpca_classify.cl. The derivation and the float32 error argument are in lpca_bounds.cl.
 * c: the vector's M coefficients in cluster i, cc = |c|^2, cn = |c|; p = i * k + j.
 * Returns 1 when cluster j is proved strictly farther than the current cluster (prune). */
#ifndef LPCA_BOUNDS_H
#define LPCA_BOUNDS_H

#ifndef LPCA_M
#error "LPCA_M (the number of components) must be defined"
#endif

inline int lpca_b2_prunes(const float *c, const float cc, const float cn, const size_t p,
                          __global const float *a, __global const float *g,
                          __global const float *C, __global const float *dmu,
                          const float host_gamma, const float t2)
{
    __global const float *gp = g + p * LPCA_M;
    __global const float *Cp = C + p * LPCA_M * LPCA_M;
    float gc = 0.0f, tg = 0.0f, ccp = 0.0f, tC = 0.0f;
    for (int l = 0; l < LPCA_M; ++l) {
        const float prod = gp[l] * c[l];
        gc += prod;
        tg += fabs(prod);
        float s = 0.0f, sa = 0.0f;
        for (int m = 0; m < LPCA_M; ++m) {
            const float e = Cp[l * LPCA_M + m] * c[m];
            s += e;
            sa += fabs(e);
        }
        ccp += s * s;
        tC += sa * sa;
    }
    const float ap = a[p];
    const float q = ap + 2.0f * gc + cc - ccp;
    const float dm = dmu[p] + cn;
    const float err = (6.0f * LPCA_M + 16.0f) * FLT_EPSILON * (ap + 2.0f * tg + cc + tC)
                      + 4.0f * host_gamma * dm * dm;
    return q - err > t2;
}

#endif
