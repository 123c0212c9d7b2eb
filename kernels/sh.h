/* Real orthonormal spherical harmonics Y_lm, bands l = 0 .. lmax <= SH_MAX_LMAX (8), evaluated
 * from a unit direction (x, y, z) without trigonometry. Conventions (pyclrender/core/sh.py):
 * index i = l*(l+1) + m; no Condon-Shortley phase (Sloan, "Stupid SH Tricks"), so
 * Y_1,-1 = c*y, Y_10 = c*z, Y_11 = c*x with c = sqrt(3/(4 pi)).
 *
 * Recurrences (no division, so the poles are ordinary points):
 *   C_m + i S_m = (x + i y)^m = sin^m(theta) e^(i m phi),  C_{m+1} = x C_m - y S_m,
 *                                                         S_{m+1} = x S_m + y C_m;
 *   q_m^m = SH_DIAG[m],  q_l^m = SH_A[p] (z q_{l-1}^m - SH_B[p] q_{l-2}^m),  p = l(l+1)/2 + m,
 *   the fully normalised associated Legendre recurrence with sin^m(theta) left out and
 *   sqrt(2) folded into SH_DIAG for m > 0; then Y_l0 = q_l^0, Y_lm = q_l^m C_m,
 *   Y_l,-m = q_l^m S_m. Tables: float32 roundings of recurrence_tables() in sh.py
 *   (tests/test_sh.py checks them).
 */
#ifndef PYCLRENDER_SH_H
#define PYCLRENDER_SH_H

#define SH_MAX_LMAX 8
#define SH_MAX_COEFFS 81
#define SH_N_COEFFS(lmax) (((lmax) + 1) * ((lmax) + 1))

/* q_m^m: sqrt(1/(4 pi)) prod_{k<=m} sqrt((2k+1)/(2k)), times sqrt(2) for m > 0. */
__constant float SH_DIAG[SH_MAX_LMAX + 1] = {
    2.820948064e-01f, 4.886025190e-01f, 5.462742448e-01f, 5.900436044e-01f, 6.258357167e-01f,
    6.563820839e-01f, 6.831840873e-01f, 7.071627378e-01f, 7.289266586e-01f,
};

/* a_lm = sqrt((4l^2 - 1) / (l^2 - m^2)) at p = l(l+1)/2 + m, 0 where unused (m = l). */
__constant float SH_A[(SH_MAX_LMAX + 1) * (SH_MAX_LMAX + 2) / 2] = {
    /* l = 0 */ 0.0f,
    /* l = 1 */ 1.732050776e+00f, 0.0f,
    /* l = 2 */ 1.936491728e+00f, 2.236068010e+00f, 0.0f,
    /* l = 3 */ 1.972026587e+00f, 2.091650009e+00f, 2.645751238e+00f, 0.0f,
    /* l = 4 */ 1.984313488e+00f, 2.049390078e+00f, 2.291287899e+00f, 3.000000000e+00f, 0.0f,
    /* l = 5 */ 1.989974856e+00f, 2.031009674e+00f, 2.171240568e+00f, 2.487468481e+00f,
                3.316624880e+00f, 0.0f,
    /* l = 6 */ 1.993043423e+00f, 2.021315098e+00f, 2.113941908e+00f, 2.301368237e+00f,
                2.673948288e+00f, 3.605551243e+00f, 0.0f,
    /* l = 7 */ 1.994891405e+00f, 2.015564442e+00f, 2.081665993e+00f, 2.207940102e+00f,
                2.430862188e+00f, 2.850438595e+00f, 3.872983456e+00f, 0.0f,
    /* l = 8 */ 1.996089935e+00f, 2.011869431e+00f, 2.061552763e+00f, 2.153221607e+00f,
                2.304886103e+00f, 2.557041645e+00f, 3.017804384e+00f, 4.123105526e+00f, 0.0f,
};

/* b_lm = sqrt(((l-1)^2 - m^2) / (4 (l-1)^2 - 1)) at p = l(l+1)/2 + m, 0 where unused. */
__constant float SH_B[(SH_MAX_LMAX + 1) * (SH_MAX_LMAX + 2) / 2] = {
    /* l = 0 */ 0.0f,
    /* l = 1 */ 0.0f, 0.0f,
    /* l = 2 */ 5.773502588e-01f, 0.0f, 0.0f,
    /* l = 3 */ 5.163977742e-01f, 4.472135901e-01f, 0.0f, 0.0f,
    /* l = 4 */ 5.070925355e-01f, 4.780914485e-01f, 3.779644668e-01f, 0.0f, 0.0f,
    /* l = 5 */ 5.039526224e-01f, 4.879500270e-01f, 4.364357889e-01f, 3.333333433e-01f,
                0.0f, 0.0f,
    /* l = 6 */ 5.025188923e-01f, 4.923659563e-01f, 4.605661929e-01f, 4.020151198e-01f,
                3.015113473e-01f, 0.0f, 0.0f,
    /* l = 7 */ 5.017452240e-01f, 4.947274327e-01f, 4.730499089e-01f, 4.345240891e-01f,
                3.739787936e-01f, 2.773500979e-01f, 0.0f, 0.0f,
    /* l = 8 */ 5.012804270e-01f, 4.961389303e-01f, 4.803844690e-01f, 4.529108107e-01f,
                4.113766849e-01f, 3.508231938e-01f, 2.581988871e-01f, 0.0f, 0.0f,
};

/* One body for both address spaces (OpenCL 1.2 has no generic pointers). lmax is clamped to
 * 0 .. SH_MAX_LMAX so a caller's mistake cannot index past the tables; hosts validate it. */
#define SH_EVAL_BODY(OUT)                                                                   \
    const int lm = clamp(lmax, 0, SH_MAX_LMAX);                                             \
    float c = 1.0f, s = 0.0f;                                                               \
    for (int m = 0; m <= lm; ++m) {                                                         \
        float q_prev = 0.0f, q = SH_DIAG[m];                                                \
        for (int l = m; l <= lm; ++l) {                                                     \
            if (l > m) {                                                                    \
                const int p = l * (l + 1) / 2 + m;                                          \
                const float q_next = SH_A[p] * (z * q - SH_B[p] * q_prev);                  \
                q_prev = q;                                                                 \
                q = q_next;                                                                 \
            }                                                                               \
            const int i = l * (l + 1);                                                      \
            if (m == 0) {                                                                   \
                OUT[i] = q;                                                                 \
            } else {                                                                        \
                OUT[i + m] = q * c;                                                         \
                OUT[i - m] = q * s;                                                         \
            }                                                                               \
        }                                                                                   \
        const float c_next = x * c - y * s;                                                 \
        s = x * s + y * c;                                                                  \
        c = c_next;                                                                         \
    }

/* Y_lm(x, y, z) for l <= lmax into out[0 .. SH_N_COEFFS(lmax) - 1] (private, e.g. float[81]). */
inline void sh_eval(float x, float y, float z, int lmax, float *out)
{
    SH_EVAL_BODY(out)
}

/* The same, written to global memory. */
inline void sh_eval_global(float x, float y, float z, int lmax, __global float *out)
{
    SH_EVAL_BODY(out)
}

#endif
