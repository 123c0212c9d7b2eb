/* Interactive relighting from precomputed transfer (pyclrender/relight/): what changes per frame
 * (the lighting) meets what is kept on the device per camera (the deep framebuffer: per-pixel
 * triangle id and barycentrics from trace_closest in traverse.cl; per-vertex view-dependent BRDF
 * coefficients b(wo)) and per transfer (vectors, matrices, or LPCA clusters).
 *
 * Compile-time: RELIGHT_LMAX = L - 1 for a transfer of order L, RELIGHT_NC = L**2 (<= 64).
 * Lighting: RELIGHT_NC x 3 floats (coefficient i, channel c at 3 i + c), already rotated.
 * Vertex values: 3 floats a vertex. The numpy references are in pyclrender/relight/reference.py.
 *
 * Kernels (one work item a vertex, cluster row, or pixel; all guarded by gid >= n):
 *   relight_mark_visible   mask[v] = 1 for the vertices of every triangle a pixel sees
 *   relight_brdf_coeffs    b_i(wo) = sum_q (kd/pi + ks lobe(wi_q, wo)) cos+ w_q Y_i(wi_q) per
 *                          visible vertex (0 elsewhere), wo toward the eye; the rule is
 *                          Gauss-Legendre rows x uniform phi, summed a row at a time, then rows
 *   relight_diffuse        out[v] = T[v] . l
 *   relight_glossy         out[v] = b[v] . (M[v] l), visible vertices (0 elsewhere)
 *   relight_glossy_fold    t[v] = M[v]^T b[v] once per camera: then b . (M l) = t . l, and a
 *                          frame of glossy transfer costs what a diffuse one does
 *   relight_cpca_project   P[c, j, r] = B_cj[r, :] . l, B_c0 the mean, B_cj component j - 1
 *   relight_cpca_diffuse   out[v] = P[c, 0] + sum_j w_vj P[c, j + 1]          (c = label[v])
 *   relight_cpca_glossy    out[v] = b[v] . (P[c, 0] + sum_j w_vj P[c, j + 1]), visible only
 *   relight_background_basis  per camera: Y(d) of the pixels whose rays escape
 *   relight_image_surface  per hit pixel: vertex values interpolated with the hit's barycentrics
 *   relight_image_background  per escaping pixel: the SH environment (or black)
 *                          both write linear RGBA float (a = coverage) and 8-bit sRGB RGBA
 *                          after 2**exposure
 */
#include "brdf.h"
#include "frame.h"
#include "sh.h"

#ifndef RELIGHT_LMAX
#define RELIGHT_LMAX 4
#endif
#define RELIGHT_NC ((RELIGHT_LMAX + 1) * (RELIGHT_LMAX + 1))

#define RELIGHT_LOBE_PHONG 1
#define RELIGHT_LOBE_WARD 2

/* Vertex visibility from the deep framebuffer. Many pixels mark one vertex: atomic_or keeps the
 * writes race-free (the value is the same whoever writes it). mask must be zeroed first. */
__kernel void relight_mark_visible(const uint n_pix, __global const int *hit_tri,
                                   __global const int *faces, __global volatile int *mask)
{
    const uint gid = get_global_id(0);
    if (gid >= n_pix) return;
    const int tri = hit_tri[gid];
    if (tri < 0) return;
    atomic_or(&mask[faces[3 * tri]], 1);
    atomic_or(&mask[faces[3 * tri + 1]], 1);
    atomic_or(&mask[faces[3 * tri + 2]], 1);
}

__kernel void relight_brdf_coeffs(const uint n, __global const float *positions,
                                  __global const float *normals, __global const int *mask,
                                  const float eye_x, const float eye_y, const float eye_z,
                                  __global const float *q_dirs, __global const float *q_weights,
                                  __global const float *q_y, const uint n_z, const uint n_phi,
                                  const int lobe, const float param, const float albedo,
                                  const float specular, __global float *out)
{
    const uint v = get_global_id(0);
    if (v >= n) return;
    float acc[RELIGHT_NC], row[RELIGHT_NC];
    for (int i = 0; i < RELIGHT_NC; ++i) acc[i] = 0.0f;
    const frame_t fr = frame_from_normal(vload3(v, normals));
    float3 wo = (float3)(eye_x, eye_y, eye_z) - vload3(v, positions);
    wo = wo / fmax(length(wo), 1e-30f);
    const float3 wo_l = frame_to_local(fr, wo);
    if (mask[v] && wo_l.z > 0.0f) {
        const float kd = albedo * BRDF_INV_PI;
        for (uint kz = 0; kz < n_z; ++kz) {
            for (int i = 0; i < RELIGHT_NC; ++i) row[i] = 0.0f;
            for (uint kp = 0; kp < n_phi; ++kp) {
                const uint q = kz * n_phi + kp;
                const float3 wi_l = frame_to_local(fr, vload3(q, q_dirs));
                if (!(wi_l.z > 0.0f)) continue;
                const float lobe_v = lobe == RELIGHT_LOBE_PHONG
                    ? brdf_phong((float3)(1.0f), param, wi_l, wo_l).x
                    : brdf_ward((float3)(1.0f), param, wi_l, wo_l).x;
                const float f = (kd + specular * lobe_v) * wi_l.z * q_weights[q];
                __global const float *y = q_y + (size_t)q * RELIGHT_NC;
                for (int i = 0; i < RELIGHT_NC; ++i) row[i] += f * y[i];
            }
            for (int i = 0; i < RELIGHT_NC; ++i) acc[i] += row[i];
        }
    }
    for (int i = 0; i < RELIGHT_NC; ++i) out[(size_t)v * RELIGHT_NC + i] = acc[i];
}

__kernel void relight_diffuse(const uint n, __global const float *transfer,
                              __global const float *light, __global float *out)
{
    const uint v = get_global_id(0);
    if (v >= n) return;
    __global const float *t = transfer + (size_t)v * RELIGHT_NC;
    float3 s = (float3)(0.0f);
    for (int i = 0; i < RELIGHT_NC; ++i) s += t[i] * vload3(i, light);
    vstore3(s, v, out);
}

__kernel void relight_glossy(const uint n, __global const float *transfer,
                             __global const float *bcoef, __global const int *mask,
                             __global const float *light, __global float *out)
{
    const uint v = get_global_id(0);
    if (v >= n) return;
    float3 s = (float3)(0.0f);
    if (mask[v]) {
        __global const float *m = transfer + (size_t)v * RELIGHT_NC * RELIGHT_NC;
        __global const float *b = bcoef + (size_t)v * RELIGHT_NC;
        for (int i = 0; i < RELIGHT_NC; ++i) {
            float3 c = (float3)(0.0f);
            for (int j = 0; j < RELIGHT_NC; ++j) c += m[i * RELIGHT_NC + j] * vload3(j, light);
            s += b[i] * c;
        }
    }
    vstore3(s, v, out);
}

__kernel void relight_glossy_fold(const uint n, __global const float *transfer,
                                  __global const float *bcoef, __global const int *mask,
                                  __global float *out)
{
    const uint v = get_global_id(0);
    if (v >= n) return;
    float t[RELIGHT_NC];
    for (int j = 0; j < RELIGHT_NC; ++j) t[j] = 0.0f;
    if (mask[v]) {
        __global const float *m = transfer + (size_t)v * RELIGHT_NC * RELIGHT_NC;
        __global const float *b = bcoef + (size_t)v * RELIGHT_NC;
        for (int i = 0; i < RELIGHT_NC; ++i) {
            const float bi = b[i];
            for (int j = 0; j < RELIGHT_NC; ++j) t[j] += bi * m[i * RELIGHT_NC + j];
        }
    }
    for (int j = 0; j < RELIGHT_NC; ++j) out[(size_t)v * RELIGHT_NC + j] = t[j];
}

/* n = k * (n_comp + 1) * rows items; rows = 1 (vectors) or RELIGHT_NC (matrices, D = rows * NC).
 * out: (k, n_comp + 1, rows, 3). */
__kernel void relight_cpca_project(const uint n, const uint n_comp, const uint rows,
                                   __global const float *means, __global const float *comps,
                                   __global const float *light, __global float *out)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    const uint r = gid % rows, cj = gid / rows, j = cj % (n_comp + 1), c = cj / (n_comp + 1);
    const size_t d = (size_t)rows * RELIGHT_NC;
    __global const float *basis = j == 0 ? means + c * d : comps + ((size_t)c * n_comp + j - 1) * d;
    basis += (size_t)r * RELIGHT_NC;
    float3 s = (float3)(0.0f);
    for (int i = 0; i < RELIGHT_NC; ++i) s += basis[i] * vload3(i, light);
    vstore3(s, gid, out);
}

__kernel void relight_cpca_diffuse(const uint n, const uint n_comp, __global const int *labels,
                                   __global const float *coefs, __global const float *proj,
                                   __global float *out)
{
    const uint v = get_global_id(0);
    if (v >= n) return;
    const size_t base = (size_t)labels[v] * (n_comp + 1);
    float3 s = vload3(base, proj);
    for (uint j = 0; j < n_comp; ++j) s += coefs[(size_t)v * n_comp + j] * vload3(base + 1 + j, proj);
    vstore3(s, v, out);
}

__kernel void relight_cpca_glossy(const uint n, const uint n_comp, __global const int *labels,
                                  __global const float *coefs, __global const float *proj,
                                  __global const float *bcoef, __global const int *mask,
                                  __global float *out)
{
    const uint v = get_global_id(0);
    if (v >= n) return;
    float3 s = (float3)(0.0f);
    if (mask[v]) {
        /* b . P_j first (RELIGHT_NC MACs a basis), then the weighted sum of n_comp + 1 numbers */
        const size_t base = (size_t)labels[v] * (n_comp + 1) * RELIGHT_NC;
        __global const float *b = bcoef + (size_t)v * RELIGHT_NC;
        for (uint j = 0; j <= n_comp; ++j) {
            float3 c = (float3)(0.0f);
            for (int i = 0; i < RELIGHT_NC; ++i) c += b[i] * vload3(base + j * RELIGHT_NC + i, proj);
            s += (j == 0 ? 1.0f : coefs[(size_t)v * n_comp + j - 1]) * c;
        }
    }
    vstore3(s, v, out);
}

/* Once per camera: Y_i(d) of every pixel whose ray escapes, the bg_pix[j] (j < n_bg), stored
 * plane by plane (y_bg[i * n_bg + j]) so neighbouring work items read neighbouring floats and a
 * frame's background is a dot product per pixel rather than the SH recurrence. */
__kernel void relight_background_basis(const uint n_bg, __global const int *bg_pix,
                                       __global const float *dirs, __global float *y_bg)
{
    const uint j = get_global_id(0);
    if (j >= n_bg) return;
    float y[RELIGHT_NC];
    const float3 d = vload3(bg_pix[j], dirs);
    sh_eval(d.x, d.y, d.z, RELIGHT_LMAX, y);
    for (int i = 0; i < RELIGHT_NC; ++i) y_bg[(size_t)i * n_bg + j] = y[i];
}

/* round(255 * srgb_encode(x)) as the number of thresholds x reaches: thr[k - 1] is the linear
 * value whose encoding is (k - 0.5) / 255 (k = 1..255, ascending, float64 in the session; thr[255]
 * = +inf pads the table). x in [2**-13, 1) falls in one of 13 x 128 buckets by its exponent and
 * top 7 mantissa bits; a bucket holds at most one threshold (the session checks), so lut[bucket] =
 * the count at the bucket's start, plus one comparison, is the exact count (srgb_lut in
 * session.py, tested against the search). thr[0] > 2**-13 and thr[254] < 1; NaN gives 0. */
#define RELIGHT_SRGB_LO 0x1p-13f
#define RELIGHT_SRGB_LO_BITS 0x39000000u
inline uchar relight_srgb8(float x, __global const uchar *lut, __global const float *thr)
{
    /* branch-free (selects), so PoCL keeps the work items of a group in vector lanes */
    const float xc = clamp(x, RELIGHT_SRGB_LO, 0x1.fffffep-1f);
    const uint k = lut[(as_uint(xc) - RELIGHT_SRGB_LO_BITS) >> 16];
    const uint v = k + (xc >= thr[k] ? 1u : 0u);
    return (uchar)(x >= 1.0f ? 255u : (x >= RELIGHT_SRGB_LO ? v : 0u));
}

/* Shared tail of the two image kernels: the float pixel (unscaled) and the 8-bit one after
 * scale = 2**exposure; NaN, infinite and negative values show as black, as tonemap_srgb does. */
inline void relight_store(const uint p, const float3 c, const float a, const float scale,
                          __global const uchar *lut, __global const float *thr,
                          const int write_linear, __global float *out_linear,
                          __global uchar *out_rgba)
{
    if (write_linear) vstore4((float4)(c, a), p, out_linear);
    float3 x = select(c, (float3)(0.0f), isnan(c) || isinf(c) || c < 0.0f);
    x *= scale;
    const uchar4 px = (uchar4)(relight_srgb8(x.x, lut, thr), relight_srgb8(x.y, lut, thr),
                               relight_srgb8(x.z, lut, thr), (uchar)255);
    vstore4(px, p, out_rgba);
}

/* The image in two launches over per-camera pixel lists, so a work group never mixes the two
 * branches (PoCL runs both sides of a divergent branch for the whole vectorised group).
 * relight_image_surface: the hit pixels surf_pix[j]: vertex values interpolated with the hit's
 * barycentrics, a = 1. */
__kernel void relight_image_surface(const uint n_surf, __global const int *surf_pix,
                                    __global const int *hit_tri, __global const float *hit_uv,
                                    __global const int *faces, __global const float *vrad,
                                    const float scale, __global const uchar *srgb_lut,
                                    __global const float *srgb_thr, const int write_linear,
                                    __global float *out_linear, __global uchar *out_rgba)
{
    const uint j = get_global_id(0);
    if (j >= n_surf) return;
    const uint p = surf_pix[j];
    const int tri = hit_tri[p];
    const float2 uv = vload2(p, hit_uv);
    const float3 c = (1.0f - uv.x - uv.y) * vload3(faces[3 * tri], vrad) +
        uv.x * vload3(faces[3 * tri + 1], vrad) + uv.y * vload3(faces[3 * tri + 2], vrad);
    relight_store(p, c, 1.0f, scale, srgb_lut, srgb_thr, write_linear, out_linear, out_rgba);
}

/* relight_image_background: the escaping pixels bg_pix[j]: the SH environment (its band-limited
 * radiance, from y_bg of relight_background_basis) when background is 1, black otherwise; a = 0. */
__kernel void relight_image_background(const uint n_bg, __global const int *bg_pix,
                                       __global const float *light, const int background,
                                       __global const float *y_bg, const float scale,
                                       __global const uchar *srgb_lut,
                                       __global const float *srgb_thr, const int write_linear,
                                       __global float *out_linear, __global uchar *out_rgba)
{
    const uint j = get_global_id(0);
    if (j >= n_bg) return;
    /* scalar channels: PoCL vectorises these across work items better than float3 */
    float r = 0.0f, g = 0.0f, b = 0.0f;
    if (background) {
        for (int i = 0; i < RELIGHT_NC; ++i) {
            const float y = y_bg[(size_t)i * n_bg + j];
            r += y * light[3 * i];
            g += y * light[3 * i + 1];
            b += y * light[3 * i + 2];
        }
    }
    relight_store(bg_pix[j], (float3)(r, g, b), 0.0f, scale, srgb_lut, srgb_thr, write_linear, out_linear,
                  out_rgba);
}

/* Approximate background (session background_step = g >= 2): the exact SH environment on a
 * coarse screen grid of nodes (every g-th pixel in x and y, the last row and column included;
 * basis from relight_background_basis over the node pixels), then bilinear interpolation per
 * escaping pixel. The band-limited environment is smooth at the scale of a few pixels, so the
 * error is far below an 8-bit step (the tests bound it); 1/g**2 of the dot products a frame.
 * relight_background_nodes: rad[j] = Y(node j) . l. */
__kernel void relight_background_nodes(const uint n_nodes, __global const float *light,
                                       __global const float *y_nodes, __global float *rad)
{
    const uint j = get_global_id(0);
    if (j >= n_nodes) return;
    float r = 0.0f, g = 0.0f, b = 0.0f;
    for (int i = 0; i < RELIGHT_NC; ++i) {
        const float y = y_nodes[(size_t)i * n_nodes + j];
        r += y * light[3 * i];
        g += y * light[3 * i + 1];
        b += y * light[3 * i + 2];
    }
    vstore3((float3)(r, g, b), j, rad);
}

/* The escaping pixels bg_pix[j] of a width-wide image from the node grid (gw nodes a row, node
 * (gx, gy) at pixel (min(gx g, width - 1), min(gy g, height - 1))); a = 0. */
__kernel void relight_image_background_grid(const uint n_bg, __global const int *bg_pix,
                                            const uint width, const uint height, const uint step,
                                            const uint gw, const uint gh,
                                            __global const float *rad, const float scale,
                                            __global const uchar *srgb_lut,
                                            __global const float *srgb_thr,
                                            const int write_linear, __global float *out_linear,
                                            __global uchar *out_rgba)
{
    const uint j = get_global_id(0);
    if (j >= n_bg) return;
    /* integer division has no vector instruction on CPUs: divide in float, exact here since
     * p < 2**24 and (p + 0.5) / width stays > 0.5 / width away from an integer */
    const uint p = bg_pix[j];
    const uint y = (uint)(((float)p + 0.5f) / (float)width), x = p - y * width;
    const float inv_step = 1.0f / (float)step;
    const uint gx0 = (uint)(((float)x + 0.5f) * inv_step), gy0 = (uint)(((float)y + 0.5f) * inv_step);
    const uint gx1 = min(gx0 + 1, gw - 1), gy1 = min(gy0 + 1, gh - 1);
    const uint x0 = gx0 * step, y0 = gy0 * step;
    const uint x1 = min(x0 + step, width - 1), y1 = min(y0 + step, height - 1);
    const float tx = x1 > x0 ? (float)(x - x0) / (float)(x1 - x0) : 0.0f;
    const float ty = y1 > y0 ? (float)(y - y0) / (float)(y1 - y0) : 0.0f;
    const float3 top = mix(vload3(gy0 * gw + gx0, rad), vload3(gy0 * gw + gx1, rad), tx);
    const float3 bot = mix(vload3(gy1 * gw + gx0, rad), vload3(gy1 * gw + gx1, rad), tx);
    relight_store(p, mix(top, bot, ty), 0.0f, scale, srgb_lut, srgb_thr, write_linear,
                  out_linear, out_rgba);
}
