/* PRT transfer (Sloan, Kautz, Snyder 2002): per-vertex projection of visibility-weighted light
 * onto real SH of bands 0..PRT_LMAX (sh.h), over jittered stratified directions on the sphere.
 *
 * Directions (prt_direction): N = n_z * n_phi strata, equal-area in (z, phi); stratum k
 * (row k / n_phi, column k % n_phi) is jittered by the Philox stream (seed, vertex, sample
 * pass * (N + 1) + k), and every vertex's set is turned about z by its own random angle (sample
 * pass * (N + 1) + N) so neighbouring vertices do not share a pattern. Each pass (bounce) has its
 * own directions. pyclrender/prt/reference.py mirrors all of this in numpy (Embree for the rays).
 *
 * Kernels:
 *   prt_diffuse_direct  T[v, i] = scale * sum_k V cos+ Y_i           one work item a vertex
 *   prt_diffuse_bounce  T[v, i] = scale * sum_k cos+ T_prev(hit)_i    one work item a vertex
 *   prt_glossy          pass 0: M[v, i, j] = scale * sum_k V Y_i Y_j
 *                       pass p > 0: M[v, i, j] = scale * sum_k Y_i T_prev(hit)_j
 *                       one work-group a vertex, one work item a row i (PRT_NC items): the
 *                       group traces rays and evaluates Y together into local memory, then
 *                       each item adds its matrix row, so each ray is traced once.
 * V is 1 for a direction above the tangent plane whose ray escapes; T_prev(hit) is the previous
 * diffuse pass's value interpolated with the hit's barycentrics (0 for a hit from behind).
 * Sums run over one stratum row at a time and then over rows (two-level), which keeps fp32
 * rounding at about the size of a row's sum rather than growing with N. The per-vertex kernels
 * are guarded by gid >= n; prt_glossy returns whole groups past the last vertex.
 */
#include "bvh.h"
#include "philox.h"
#include "sh.h"

#ifndef PRT_LMAX
#define PRT_LMAX 4
#endif
#define PRT_NC ((PRT_LMAX + 1) * (PRT_LMAX + 1))

/* ray outcomes besides a triangle id */
#define PRT_BELOW (-2)  /* direction below the vertex's tangent plane: never traced */
#define PRT_MISS (-1)

#define PRT_TWO_PI 6.28318530717958647692f

inline float prt_rotation(uint seed_lo, uint seed_hi, uint v, uint pass, uint n_dirs)
{
    rng_t r = rng_make(seed_lo, seed_hi, v, 0u, pass * (n_dirs + 1u) + n_dirs);
    return rng_next(&r);
}

inline float3 prt_direction(uint seed_lo, uint seed_hi, uint v, uint pass, uint k, uint n_z,
                            uint n_phi, float rot)
{
    const uint n_dirs = n_z * n_phi;
    rng_t r = rng_make(seed_lo, seed_hi, v, 0u, pass * (n_dirs + 1u) + k);
    const float2 u = rng_next2(&r);
    const uint kz = k / n_phi, kp = k - kz * n_phi;
    const float z = 1.0f - 2.0f * (((float)kz + u.x) / (float)n_z);
    const float phi = PRT_TWO_PI * (((float)kp + u.y) / (float)n_phi + rot);
    const float s = sqrt(max(0.0f, 1.0f - z * z));
    return (float3)(s * cos(phi), s * sin(phi), z);
}

/* A value of per-vertex data (PRT_NC floats a vertex) at a hit, by barycentric interpolation;
 * 0 when the ray meets the surface from behind (interpolated normal facing along the ray). */
inline int prt_hit_weights(__global const int *faces, __global const float *normals, int tri,
                           float2 uv, float3 d, int *vid, float *w)
{
    vid[0] = faces[3 * tri]; vid[1] = faces[3 * tri + 1]; vid[2] = faces[3 * tri + 2];
    w[0] = 1.0f - uv.x - uv.y; w[1] = uv.x; w[2] = uv.y;
    const float3 n = w[0] * vload3(vid[0], normals) + w[1] * vload3(vid[1], normals) +
                     w[2] * vload3(vid[2], normals);
    return dot(n, d) < 0.0f;
}

__kernel void prt_diffuse_direct(const uint n, const uint v_base,
                                 __global const float *positions, __global const float *normals,
                                 __global const bvh_node_t *nodes, __global const float *tri_verts,
                                 const uint shadowed, const uint seed_lo, const uint seed_hi,
                                 const uint n_z, const uint n_phi, const float eps,
                                 const float scale, __global float *out, __global uint *n_rays)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    const uint v = v_base + gid;
    uint traced = 0;
    const float3 nrm = vload3(v, normals);
    const float3 o = vload3(v, positions) + eps * nrm;
    const float rot = prt_rotation(seed_lo, seed_hi, v, 0u, n_z * n_phi);
    float acc[PRT_NC], row[PRT_NC], y[PRT_NC];
    for (int i = 0; i < PRT_NC; ++i) acc[i] = 0.0f;
    for (uint kz = 0; kz < n_z; ++kz) {
        for (int i = 0; i < PRT_NC; ++i) row[i] = 0.0f;
        for (uint kp = 0; kp < n_phi; ++kp) {
            const float3 d = prt_direction(seed_lo, seed_hi, v, 0u, kz * n_phi + kp, n_z, n_phi,
                                           rot);
            const float c = dot(nrm, d);
            if (!(c > 0.0f)) continue;
            traced += shadowed;
            if (shadowed && bvh_any_hit(nodes, tri_verts, o, d, 0.0f, INFINITY)) continue;
            sh_eval(d.x, d.y, d.z, PRT_LMAX, y);
            for (int i = 0; i < PRT_NC; ++i) row[i] += c * y[i];
        }
        for (int i = 0; i < PRT_NC; ++i) acc[i] += row[i];
    }
    for (int i = 0; i < PRT_NC; ++i) out[(size_t)gid * PRT_NC + i] = scale * acc[i];
    n_rays[gid] = traced;
}

/* One bounce of diffuse interreflection: light leaving the hit points toward the vertex, which is
 * the previous pass's exit-radiance transfer there (prev: PRT_NC floats for every vertex). */
__kernel void prt_diffuse_bounce(const uint n, const uint v_base,
                                 __global const float *positions, __global const float *normals,
                                 __global const bvh_node_t *nodes, __global const float *tri_verts,
                                 __global const int *tri_ids, __global const int *faces,
                                 __global const float *prev, const uint pass, const uint seed_lo,
                                 const uint seed_hi, const uint n_z, const uint n_phi,
                                 const float eps, const float scale, __global float *out,
                                 __global uint *n_rays)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    const uint v = v_base + gid;
    const float3 nrm = vload3(v, normals);
    const float3 o = vload3(v, positions) + eps * nrm;
    const float rot = prt_rotation(seed_lo, seed_hi, v, pass, n_z * n_phi);
    uint traced = 0;
    float acc[PRT_NC], row[PRT_NC];
    for (int i = 0; i < PRT_NC; ++i) acc[i] = 0.0f;
    for (uint kz = 0; kz < n_z; ++kz) {
        for (int i = 0; i < PRT_NC; ++i) row[i] = 0.0f;
        for (uint kp = 0; kp < n_phi; ++kp) {
            const float3 d = prt_direction(seed_lo, seed_hi, v, pass, kz * n_phi + kp, n_z, n_phi,
                                           rot);
            const float c = dot(nrm, d);
            if (!(c > 0.0f)) continue;
            ++traced;
            const bvh_hit_t h = bvh_closest_hit(nodes, tri_verts, o, d, 0.0f, INFINITY);
            if (h.prim < 0) continue;
            int vid[3];
            float w[3];
            if (!prt_hit_weights(faces, normals, tri_ids[h.prim], (float2)(h.u, h.v), d, vid, w))
                continue;
            for (int i = 0; i < PRT_NC; ++i)
                row[i] += c * (w[0] * prev[(size_t)vid[0] * PRT_NC + i] +
                               w[1] * prev[(size_t)vid[1] * PRT_NC + i] +
                               w[2] * prev[(size_t)vid[2] * PRT_NC + i]);
        }
        for (int i = 0; i < PRT_NC; ++i) acc[i] += row[i];
    }
    for (int i = 0; i < PRT_NC; ++i) out[(size_t)gid * PRT_NC + i] = scale * acc[i];
    n_rays[gid] = traced;
}

/* Directions a group handles at once in prt_glossy: its local memory is 2 * PRT_CHUNK * PRT_NC
 * floats (16 KiB at order 8), inside OpenCL 1.2's 32 KiB minimum. */
#define PRT_CHUNK 32

/* Pass 0: the shadowed transfer matrix; pass p > 0: one bounce, gathered from prev (the diffuse
 * pass p - 1, PRT_NC floats for every vertex). Launch with local size PRT_NC and n groups.
 * Per chunk of a stratum row, each item traces its share of the rays and leaves Y(d) and the
 * light's coefficients at d (Y(d) again for pass 0, the interpolated prev for a bounce) in local
 * memory; then item i adds y_i(d) * value_j(d) of every kept direction into its row. */
__kernel __attribute__((reqd_work_group_size(PRT_NC, 1, 1)))
void prt_glossy(const uint n, const uint v_base, __global const float *positions,
                __global const float *normals, __global const bvh_node_t *nodes,
                __global const float *tri_verts, __global const int *tri_ids,
                __global const int *faces, __global const float *prev, const uint pass,
                const uint seed_lo, const uint seed_hi, const uint n_z, const uint n_phi,
                const float eps, const float scale, __global float *out, __global uint *n_rays)
{
    __local float l_y[PRT_CHUNK * PRT_NC];
    __local float l_val[PRT_CHUNK * PRT_NC];
    __local int l_keep[PRT_CHUNK];
    const uint i = get_local_id(0), vl = get_group_id(0);
    if (vl >= n) return;  /* the whole group leaves together, before any barrier */
    const uint v = v_base + vl;
    const float3 nrm = vload3(v, normals);
    const float3 o = vload3(v, positions) + eps * nrm;
    const float rot = prt_rotation(seed_lo, seed_hi, v, pass, n_z * n_phi);
    uint traced = 0;
    float acc[PRT_NC], row[PRT_NC], y[PRT_NC];
    for (int j = 0; j < PRT_NC; ++j) acc[j] = 0.0f;
    for (uint kz = 0; kz < n_z; ++kz) {
        for (int j = 0; j < PRT_NC; ++j) row[j] = 0.0f;
        for (uint c0 = 0; c0 < n_phi; c0 += PRT_CHUNK) {
            const uint len = min((uint)PRT_CHUNK, n_phi - c0);
            for (uint t = i; t < len; t += PRT_NC) {
                const float3 d = prt_direction(seed_lo, seed_hi, v, pass, kz * n_phi + c0 + t,
                                               n_z, n_phi, rot);
                int keep = 0;
                if (dot(nrm, d) > 0.0f) {
                    ++traced;
                    if (pass == 0) {
                        keep = !bvh_any_hit(nodes, tri_verts, o, d, 0.0f, INFINITY);
                        if (keep) {
                            sh_eval(d.x, d.y, d.z, PRT_LMAX, y);
                            for (int j = 0; j < PRT_NC; ++j)
                                l_y[t * PRT_NC + j] = l_val[t * PRT_NC + j] = y[j];
                        }
                    } else {
                        const bvh_hit_t h = bvh_closest_hit(nodes, tri_verts, o, d, 0.0f, INFINITY);
                        int vid[3];
                        float w[3];
                        keep = h.prim >= 0 &&
                               prt_hit_weights(faces, normals, tri_ids[h.prim], (float2)(h.u, h.v),
                                               d, vid, w);
                        if (keep) {
                            sh_eval(d.x, d.y, d.z, PRT_LMAX, y);
                            for (int j = 0; j < PRT_NC; ++j) {
                                l_y[t * PRT_NC + j] = y[j];
                                l_val[t * PRT_NC + j] = w[0] * prev[(size_t)vid[0] * PRT_NC + j] +
                                                        w[1] * prev[(size_t)vid[1] * PRT_NC + j] +
                                                        w[2] * prev[(size_t)vid[2] * PRT_NC + j];
                            }
                        }
                    }
                }
                l_keep[t] = keep;
            }
            barrier(CLK_LOCAL_MEM_FENCE);
            for (uint t = 0; t < len; ++t) {
                if (!l_keep[t]) continue;
                const float yi = l_y[t * PRT_NC + i];
                for (int j = 0; j < PRT_NC; ++j) row[j] += yi * l_val[t * PRT_NC + j];
            }
            barrier(CLK_LOCAL_MEM_FENCE);  /* this chunk is used up before the next one lands */
        }
        for (int j = 0; j < PRT_NC; ++j) acc[j] += row[j];
    }
    const size_t r = (size_t)vl * PRT_NC + i;
    for (int j = 0; j < PRT_NC; ++j) out[r * PRT_NC + j] = scale * acc[j];
    n_rays[r] = traced;
}
