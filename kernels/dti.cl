/* Direct-to-indirect transfer of animation relighting (pyclrender/animation/).
 *
 * An entry T[i, j] of one frame carries light leaving gather j (diffuse) to the eye through view
 * sample i, in one bounce:  T = G V  with the exact, cheap geometric factor
 *     G = s_i(w_ij) max(0, cos_i) max(0, cos_j) A_j / r^2      (r^2 >= near_field A_j)
 *     G = s_i(w_ij) pi F(x_i -> the square of area A_j at y_j)  (r^2 <  near_field A_j)
 * (s_i = the mean over rgb of the view sample's BRDF from w_ij to the eye, its glossy lobe
 * widened by the gather's solid angle (dti_widen); its colour is a per-row factor the host
 * applies) and the visibility V in {0, 1} that costs a shadow ray, traced by bvh_any_hit.
 * Near a gather, the point formula is replaced by the exact form factor of the
 * patch the gather stands for (bounded by pi, no clamp to tune): at contacts and corners most of
 * the one-bounce light comes from within one gather spacing, which the point formula with a
 * clamped 1/r^2 lost (dense tensor against the path tracer on cornell-animated, 64 x 36,
 * 4,096 gathers: 13.6 % -> 9.7 % relative RMSE). The numpy references are in
 * pyclrender/animation/entries.py.
 *
 * View samples: 12 floats each (position, shading normal, geometric normal, direction to the
 * eye), material index (-1: the pixel saw nothing). Gathers: 8 floats each (position, winding
 * normal, area weight, unused). Lights: dti_light_t, mirrored by pyclrender.animation.lights.
 */
#include "bvh.h"
#include "brdf.h"
#include "frame.h"
#include "dti.h"



inline float3 f3(__global const float *p) { return vload3(0, p); }

/* A ray origin off the surface at p (geometric normal ng) on the side of d. */
inline float3 dti_offset(float3 p, float3 ng, float3 d, float eps)
{
    const float scale = eps * (1.0f + fmax(fabs(p.x), fmax(fabs(p.y), fabs(p.z))));
    return p + (dot(d, ng) >= 0.0f ? scale : -scale) * ng;
}

/* pi x the form factor from the point x (unit normal n) to the square of area a centred at y in
 * the plane of the unit normal nj (edges along frame_from_normal(nj)), clipped to the half-space
 * n . (p - x) >= 0: Lambert's contour formula, (1/2) |sum over edges of angle_e n . unit normal_e|.
 * Clipping a convex quad by one plane leaves at most 5 vertices (8 slots for rounding). */
inline float dti_patch(float3 x, float3 n, float3 y, float3 nj, float a)
{
    const frame_t f = frame_from_normal(nj);
    const float h = 0.5f * sqrt(a);
    const float3 t = h * f.t, b = h * f.b, c = y - x;
    float3 p[4];
    p[0] = c - t - b; p[1] = c + t - b; p[2] = c + t + b; p[3] = c - t + b;
    float3 q[8];
    int m = 0;
    for (int k = 0; k < 4; ++k) {
        const float3 a0 = p[k], a1 = p[(k + 1) & 3];
        const float d0 = dot(a0, n), d1 = dot(a1, n);
        if (d0 >= 0.0f) q[m++] = a0;
        if ((d0 >= 0.0f) != (d1 >= 0.0f)) q[m++] = a0 + (d0 / (d0 - d1)) * (a1 - a0);
    }
    float sum = 0.0f;
    for (int k = 0; k < m; ++k) {
        const float3 u0 = q[k], u1 = q[k + 1 < m ? k + 1 : 0];
        const float l0 = length(u0), l1 = length(u1);
        if (!(l0 > 0.0f) || !(l1 > 0.0f)) continue;
        const float3 u = u0 / l0, v = u1 / l1;
        const float3 e = cross(u, v);
        const float el = length(e);
        if (el > 0.0f) sum += atan2(el, dot(u, v)) * dot(e, n) / el;
    }
    return 0.5f * fabs(sum);
}

/* The receiver's glossy lobe widened by the footprint of a gather (a disk of solid angle omega
 * from the receiver), as integrating the BRDF over the gather's patch would: a gather stands for
 * its patch in angle as in area (dti_patch), and a glossy lobe narrower than the gather spacing
 * otherwise sees the gathers as isolated spikes (cornell-animated, 64 x 36, 512 gathers: 38 % of
 * the dense tensor's squared error against the path tracer was on the glossy sphere). Gaussian
 * equivalents add variances: Phong exponent n (angle variance 1/n about the mirror direction):
 * 1/n' = 1/n + omega / (4 pi); Ward and GGX roughness alpha (of the half vector, whose angle is
 * half the reflected direction's): alpha'^2 = alpha^2 + omega / (8 pi). As omega -> 0 (more
 * gathers) the lobe is the BRDF's own. */
inline void dti_widen(Material *m, float omega)
{
    if (m->lobe == LOBE_PHONG && m->exponent > 0.0f)
        m->exponent = 1.0f / (1.0f / m->exponent + omega * (0.25f * BRDF_INV_PI));
    else if (m->lobe == LOBE_WARD || m->lobe == LOBE_GGX)
        m->alpha = sqrt(m->alpha * m->alpha + omega * (0.125f * BRDF_INV_PI));
}

/* G of view sample i and gather j; fills the shadow ray (origin, unit direction, tmax).
 * near_field: pairs with r^2 < near_field A_j take the gather's patch form factor (dti_patch). */
inline float dti_geometry(__global const float *view, __global const int *vmat,
                          __global const float *gath, __global const Material *materials,
                          const int i, const int j, const float near_field, const float eps,
                          float3 *o, float3 *d, float *tmax)
{
    const int m = vmat[i];
    if (m < 0) return 0.0f;
    __global const float *v = view + 12 * i;
    __global const float *g = gath + 8 * j;
    const float3 x = f3(v), ns = f3(v + 3), ng = f3(v + 6), wo = f3(v + 9);
    const float3 y = f3(g), nj = f3(g + 3);
    float3 w = y - x;
    const float r2 = dot(w, w);
    if (!(r2 > 0.0f)) return 0.0f;
    const float r = sqrt(r2);
    w /= r;
    const float ci = dot(ns, w), cj = -dot(nj, w);
    if (ci <= 0.0f || cj <= 0.0f || dot(ng, w) <= 0.0f) return 0.0f;
    const float a = g[6];
    const frame_t f = frame_from_normal(ns);
    Material mat = materials[m];
    dti_widen(&mat, fmin(a * cj / r2, 2.0f * M_PI_F));
    const float3 fr = brdf_eval(&mat, frame_to_local(f, w), frame_to_local(f, wo));
    const float s = (fr.x + fr.y + fr.z) * (1.0f / 3.0f);
    *o = dti_offset(x, ng, w, eps);
    *d = w;
    const float scale_j = eps * (1.0f + fmax(fabs(y.x), fmax(fabs(y.y), fabs(y.z))));
    *tmax = length(y - *o) * (1.0f - 1e-4f) - scale_j;
    return s * (r2 < near_field * a ? dti_patch(x, ns, y, nj, a) : ci * cj * a / r2);
}

/* Full rows: entry (b, j) of rows[b] for every gather j; v[] only when trace != 0. */
__kernel void dti_rows(const uint n_rows, const uint n_gathers, __global const int *rows,
                       __global const float *view, __global const int *vmat,
                       __global const float *gath, __global const Material *materials,
                       __global const bvh_node_t *nodes, __global const float *tri_verts,
                       const float near_field, const float eps, const int trace,
                       __global float *g_out, __global uchar *v_out)
{
    const size_t gid = get_global_id(0);
    if (gid >= (size_t)n_rows * n_gathers) return;
    const int b = (int)(gid / n_gathers), j = (int)(gid % n_gathers);
    float3 o, d;
    float tmax;
    const float g = dti_geometry(view, vmat, gath, materials, rows[b], j, near_field, eps,
                                 &o, &d, &tmax);
    g_out[gid] = g;
    if (trace)
        v_out[gid] = (g > 0.0f && tmax > 0.0f) ? (uchar)!bvh_any_hit(nodes, tri_verts, o, d,
                                                                      0.0f, tmax) : (uchar)0;
}

/* Scattered entries (rows[k], cols[k]): G and V. */
__kernel void dti_pairs(const uint n, __global const int *rows, __global const int *cols,
                        __global const float *view, __global const int *vmat,
                        __global const float *gath, __global const Material *materials,
                        __global const bvh_node_t *nodes, __global const float *tri_verts,
                        const float near_field, const float eps,
                        __global float *g_out, __global uchar *v_out)
{
    const uint k = get_global_id(0);
    if (k >= n) return;
    float3 o, d;
    float tmax;
    const float g = dti_geometry(view, vmat, gath, materials, rows[k], cols[k], near_field, eps,
                                 &o, &d, &tmax);
    g_out[k] = g;
    v_out[k] = (g > 0.0f && tmax > 0.0f) ? (uchar)!bvh_any_hit(nodes, tri_verts, o, d, 0.0f, tmax)
                                         : (uchar)0;
}

/* The chosen entries of a block of rows (adaptive precompute): entry (b, m) is (rows[b],
 * cols[b * S + m]), traced where use[] != 0 (v = 0 elsewhere). */
__kernel void dti_chosen(const uint n_rows, const uint S, __global const int *rows,
                         __global const int *cols, __global const uchar *use,
                         __global const float *view, __global const int *vmat,
                         __global const float *gath, __global const Material *materials,
                         __global const bvh_node_t *nodes, __global const float *tri_verts,
                         const float near_field, const float eps, __global uchar *v_out)
{
    const size_t gid = get_global_id(0);
    if (gid >= (size_t)n_rows * S) return;
    uchar v = 0;
    if (use[gid]) {
        float3 o, d;
        float tmax;
        const float g = dti_geometry(view, vmat, gath, materials, rows[gid / S], cols[gid],
                                     near_field, eps, &o, &d, &tmax);
        v = (g > 0.0f && tmax > 0.0f) ? (uchar)!bvh_any_hit(nodes, tri_verts, o, d, 0.0f, tmax)
                                      : (uchar)0;
    }
    v_out[gid] = v;
}

/* Spot falloff as Mitsuba 3's (and spot_falloff in kernels/lights.h, which the path-tracer
 * reference uses): 1 inside the beam, linear in angle to the cutoff. */
inline float dti_spot(__global const dti_light_t *l, float3 to_point)
{
    const float c = dot(f3(l->direction), to_point);
    if (c <= l->cos_cutoff) return 0.0f;
    if (c >= l->cos_beam) return 1.0f;
    const float cutoff = acos(l->cos_cutoff), beam = acos(l->cos_beam);
    return clamp((cutoff - acos(c)) / (cutoff - beam), 0.0f, 1.0f);
}

/* Direct light reflected at point p: sum over lights of f(wi, wo) L cos / pdf with shadow rays.
 * diffuse_only != 0 (gathers): f = albedo / pi of the material (gathers are diffuse), wo unused. */
inline float3 dti_direct_at(float3 p, float3 ns, float3 ng, float3 wo, int m, int diffuse_only,
                            __global const Material *materials,
                            __global const dti_light_t *lights, int n_lights,
                            __global const bvh_node_t *nodes, __global const float *tri_verts,
                            float eps)
{
    float3 sum = (float3)(0.0f);
    if (m < 0) return sum;
    const frame_t f = frame_from_normal(ns);
    const float3 wo_l = frame_to_local(f, wo);
    const Material mat = materials[m];
    const float3 kd = (float3)(mat.diffuse[0], mat.diffuse[1], mat.diffuse[2]) * BRDF_INV_PI;
    for (int li = 0; li < n_lights; ++li) {
        __global const dti_light_t *l = lights + li;
        const int n = l->kind == DTI_LIGHT_AREA ? l->samples : 1;
        const float3 c = f3(l->position), col = f3(l->color);
        for (int a = 0; a < n; ++a) {
            for (int b = 0; b < n; ++b) {
                float3 q = c, e = col;
                if (l->kind == DTI_LIGHT_AREA) {
                    const float su = 2.0f * ((float)a + 0.5f) / (float)n - 1.0f;
                    const float sv = 2.0f * ((float)b + 0.5f) / (float)n - 1.0f;
                    q = c + su * f3(l->edge_u) + sv * f3(l->edge_v);
                }
                float3 w = q - p;
                const float r2 = dot(w, w);
                if (!(r2 > 0.0f)) continue;
                const float r = sqrt(r2);
                w /= r;
                const float cos_p = dot(ns, w);
                if (cos_p <= 0.0f || dot(ng, w) <= 0.0f) continue;
                if (l->kind == DTI_LIGHT_AREA) {
                    const float cos_l = -dot(f3(l->direction), w);
                    if (cos_l <= 0.0f) continue;
                    const float area = 4.0f * length(f3(l->edge_u)) * length(f3(l->edge_v));
                    e *= cos_l * area / (float)(n * n);
                } else if (l->kind == DTI_LIGHT_SPOT) {
                    e *= dti_spot(l, -w);
                }
                if (e.x <= 0.0f && e.y <= 0.0f && e.z <= 0.0f) continue;
                const float3 o = dti_offset(p, ng, w, eps);
                if (bvh_any_hit(nodes, tri_verts, o, w, 0.0f, length(q - o) * (1.0f - 1e-5f)))
                    continue;
                const float3 fr = diffuse_only ? kd : brdf_eval(&mat, frame_to_local(f, w), wo_l);
                sum += fr * e * (cos_p / r2);
            }
        }
    }
    return sum;
}

/* Direct light at points: view samples (12 floats) or gathers (8 floats, diffuse_only). */
__kernel void dti_direct(const uint n, __global const float *pts, const int stride,
                         __global const int *mat, const int diffuse_only,
                         __global const Material *materials,
                         __global const dti_light_t *lights, const int n_lights,
                         __global const bvh_node_t *nodes, __global const float *tri_verts,
                         const float eps, __global float *out)
{
    const uint k = get_global_id(0);
    if (k >= n) return;
    __global const float *p = pts + (size_t)stride * k;
    const float3 x = f3(p), ns = f3(p + 3);
    const float3 ng = diffuse_only ? ns : f3(p + 6);
    const float3 wo = diffuse_only ? ns : f3(p + 9);
    vstore3(dti_direct_at(x, ns, ng, wo, mat[k], diffuse_only, materials, lights, n_lights,
                          nodes, tri_verts, eps), k, out);
}

/* The projection of the gathers' light on every basis row (per cluster c and basis vector k,
 * row 0 the mean): proj[c, k] = sum_j basis[c, k, j] B_j (rgb), in two launches so that a
 * frame has (rows x chunks) short work-items, not one long serial sum a row (one work-item a
 * row over 4,096 gathers, Kahan-summed, took ~65 ms a frame at 240 clusters x 25 rows on
 * 2-core PoCL):
 *   dti_project_partial  item (row, q): the plain sum over gathers [q DTI_CHUNK, (q + 1) DTI_CHUNK)
 *   dti_project_sum      item row: the Kahan sum of its chunks' partial sums, in chunk order
 * The result depends on neither work-group nor launch size. */
#define DTI_CHUNK 128

__kernel void dti_project_partial(const uint n_rows, const uint n_gathers,
                                  __global const float *basis, __global const float *radiance,
                                  __global float *partial)
{
    const uint n_chunks = (n_gathers + DTI_CHUNK - 1) / DTI_CHUNK;
    const size_t gid = get_global_id(0);
    if (gid >= (size_t)n_rows * n_chunks) return;
    const uint r = (uint)(gid / n_chunks), q = (uint)(gid % n_chunks);
    __global const float *row = basis + (size_t)r * n_gathers;
    const uint j0 = q * DTI_CHUNK, j1 = min(j0 + DTI_CHUNK, n_gathers);
    float s0 = 0.0f, s1 = 0.0f, s2 = 0.0f;
    for (uint j = j0; j < j1; ++j) {
        const float b = row[j];
        s0 += b * radiance[3 * j];
        s1 += b * radiance[3 * j + 1];
        s2 += b * radiance[3 * j + 2];
    }
    partial[3 * gid] = s0;
    partial[3 * gid + 1] = s1;
    partial[3 * gid + 2] = s2;
}

__kernel void dti_project_sum(const uint n_rows, const uint n_gathers,
                              __global const float *partial, __global float *proj)
{
    const uint n_chunks = (n_gathers + DTI_CHUNK - 1) / DTI_CHUNK;
    const uint r = get_global_id(0);
    if (r >= n_rows) return;
    for (int ch = 0; ch < 3; ++ch) {
        float s = 0.0f, comp = 0.0f;
        for (uint q = 0; q < n_chunks; ++q) {
            const float y = partial[3 * ((size_t)r * n_chunks + q) + ch] - comp;
            const float t = s + y;
            comp = (t - s) - y;
            s = t;
        }
        proj[3 * r + ch] = s;
    }
}

/* The gathers' light (N, 3) zero-padded to Nh (a power of two) in the orthonormal Haar basis
 * (rgb interleaved, as dti_rec_residual orders the rows' coefficients), one work-item a channel:
 * O(Nh) work in all, so a serial transform costs nothing next to the projection. work: (3, Nh). */
__kernel void dti_haar_light(const uint N, const uint Nh, __global const float *radiance,
                             __global float *work, __global float *haar)
{
    const uint ch = get_global_id(0);
    if (ch >= 3) return;
    __global float *w = work + (size_t)ch * Nh;
    for (uint j = 0; j < Nh; ++j) w[j] = j < N ? radiance[3 * j + ch] : 0.0f;
    const float h = 0.70710678118654752f;
    for (uint len = Nh; len > 1; len >>= 1) {
        const uint hl = len >> 1;
        for (uint p = 0; p < hl; ++p) {
            const float u = w[2 * p], v = w[2 * p + 1];
            w[p] = (u + v) * h;
            haar[3 * (hl + p) + ch] = (u - v) * h;
        }
    }
    haar[ch] = w[0];
}

/* A half float's bits (IEEE binary16, finite) as a float, exactly: its exponent and mantissa
 * moved into a float's places, then rebiased by 2^(127 - 15) (subnormals and zero included).
 * Why not vload_half: on 2-core PoCL dti_shade took 32-35 ms a frame with it against 8-10 ms
 * with this (320 x 180, 256 coefficients a row). */
inline float half_bits_to_float(const ushort h)
{
    return as_float(((uint)(h & 0x8000u) << 16) | ((uint)(h & 0x7fffu) << 13)) * 0x1p112f;
}

/* Per view sample: indirect = colour (rgb) x (proj[label, 0] + sum_k coef[k] proj[label, 1 + k]
 * + rscale sum_q rval[q] hlight[ridx[q]]), the last the row's sparse Haar residual (n_res
 * coefficients, half floats' bits over the row's scale rscale, as storage format 3 keeps them;
 * 0: none) against the light's Haar coefficients; beauty = direct + indirect. Rows with label -1
 * (missed pixels) are black. One pass over a row's coefficients for the three channels (a pass
 * a channel read the residual, the frame's largest input, three times: 21 ms against 8 ms). */
__kernel void dti_shade(const uint n, const uint n_coef, __global const int *labels,
                        __global const float *coef, __global const float *colour,
                        __global const float *proj, __global const float *direct,
                        const uint n_res, __global const ushort *ridx,
                        __global const ushort *rval, __global const float *rscale,
                        __global const float *hlight, __global float *indirect,
                        __global float *beauty)
{
    const uint i = get_global_id(0);
    if (i >= n) return;
    const int c = labels[i];
    float s0 = 0.0f, s1 = 0.0f, s2 = 0.0f;
    if (c >= 0) {
        __global const float *p = proj + (size_t)c * (n_coef + 1) * 3;
        __global const float *a = coef + (size_t)i * n_coef;
        s0 = p[0];
        s1 = p[1];
        s2 = p[2];
        for (uint k = 0; k < n_coef; ++k) {
            s0 += a[k] * p[3 * (1 + k)];
            s1 += a[k] * p[3 * (1 + k) + 1];
            s2 += a[k] * p[3 * (1 + k) + 2];
        }
        __global const ushort *q = ridx + (size_t)i * n_res;
        __global const ushort *v = rval + (size_t)i * n_res;
        float r0 = 0.0f, r1 = 0.0f, r2 = 0.0f;
        for (uint m = 0; m < n_res; ++m) {
            const float x = half_bits_to_float(v[m]);
            const size_t j = 3 * (size_t)q[m];
            r0 += x * hlight[j];
            r1 += x * hlight[j + 1];
            r2 += x * hlight[j + 2];
        }
        if (n_res) {
            const float sc = rscale[i];
            s0 += sc * r0;
            s1 += sc * r1;
            s2 += sc * r2;
        }
        s0 *= colour[3 * (size_t)i];
        s1 *= colour[3 * (size_t)i + 1];
        s2 *= colour[3 * (size_t)i + 2];
    }
    indirect[3 * (size_t)i] = s0;
    indirect[3 * (size_t)i + 1] = s1;
    indirect[3 * (size_t)i + 2] = s2;
    beauty[3 * (size_t)i] = s0 + direct[3 * (size_t)i];
    beauty[3 * (size_t)i + 1] = s1 + direct[3 * (size_t)i + 1];
    beauty[3 * (size_t)i + 2] = s2 + direct[3 * (size_t)i + 2];
}
