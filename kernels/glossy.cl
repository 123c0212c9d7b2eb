/* Kernels of the glossy-indirect methods (MC, SHRC, SDRC):
 *   gbuffer         first hits of pixel-centre camera rays (the shading points of every method);
 *   radiance_batch  "batched radiance sampling of records": incoming indirect radiance along given
 *                   rays (direct light at the hit by light sampling, plus path continuation);
 *   glossy_mc       the MC baseline: N glossy-lobe importance samples per shading point.
 * Incoming indirect radiance along a ray is the light reflected at its hit, without the hit's own
 * emission: pt_trace's direct + indirect. Streams: (seed, id, purpose) keyed, counted by sample. */
#include "pathtrace.h"
#include "lattice.h"

#define PURPOSE_MC 1u
#define PURPOSE_RECORD 2u
#define PURPOSE_MC_SHIFT 3u

/* Per pixel: position (3), shading normal (3), geometric normal (3), wo (3), t, material, or
 * material -1 where the ray misses. */
__kernel void gbuffer(SCENE_PARAMS, __global const float *cam, const int width, const int height,
                      __global float *pos, __global float *ns, __global float *ng,
                      __global float *wo, __global float *dist, __global int *material)
{
    const int gid = get_global_id(0);
    if (gid >= width * height) return;
    SCENE_MAKE(S);
    const int x = gid % width, y = gid / width;
    const float sx = 2.0f * ((float)x + 0.5f) / (float)width - 1.0f;
    const float sy = 1.0f - 2.0f * ((float)y + 0.5f) / (float)height;
    const float3 d = normalize(vload3(0, cam + 12) + sx * vload3(0, cam + 4) + sy * vload3(0, cam + 8));
    surface_t s;
    if (scene_intersect(&S, vload3(0, cam), d, 0.0f, INFINITY, &s)) {
        vstore3(s.p, gid, pos); vstore3(s.ns, gid, ns); vstore3(s.ng, gid, ng);
        vstore3(-d, gid, wo); dist[gid] = s.t; material[gid] = s.material;
    } else {
        vstore3((float3)(0.0f), gid, pos); vstore3((float3)(0.0f), gid, ns);
        vstore3((float3)(0.0f), gid, ng); vstore3(-d, gid, wo);
        dist[gid] = INFINITY; material[gid] = -1;
    }
}

/* Ray i leaves origin[i] (a surface point with geometric normal normal[i]) along dir[i]; returns
 * the incoming indirect radiance L[i] and the hit distance t[i] (INFINITY on a miss). Stream
 * (seed, ids[i], PURPOSE_RECORD), sample samples[i]; n_split continuations with n_light light
 * samples each at the hit (pt_trace_split). */
__kernel void radiance_batch(SCENE_PARAMS, const int n, __global const float *origin,
                             __global const float *normal, __global const float *dir,
                             __global const uint *ids, __global const uint *samples,
                             const uint seed_lo, const uint seed_hi, const int max_depth,
                             const int n_split, const int n_light,
                             __global float *L, __global float *t, __global uint *rays)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    SCENE_MAKE(S);
    const float3 d = vload3(i, dir), ngv = vload3(i, normal), p = vload3(i, origin);
    const float scale = S.eps * (1.0f + fmax(fabs(p.x), fmax(fabs(p.y), fabs(p.z))));
    const float3 o = p + (dot(d, ngv) >= 0.0f ? scale : -scale) * ngv;
    rng_t r = rng_make(seed_lo, seed_hi, ids[i], PURPOSE_RECORD, samples[i]);
    uint n_rays = 0;
    const pt_sample_t ps = pt_trace_split(&S, o, d, &r, max_depth, n_split, n_light, &n_rays);
    vstore3(ps.direct + ps.indirect, i, L);
    t[i] = ps.depth > 0.0f ? ps.depth : INFINITY;
    rays[i] = n_rays;
}

/* The MC estimate of the glossy-lobe indirect term at each G-buffer point: N directions from the
 * lobe's sampling routine, L_o = 1/N sum f_glossy cos L_i / pdf_lobe (samples below the surface
 * count as zero). Pixels without a glossy lobe (or a miss) get 0. Sample j of pixel i uses stream
 * (seed, i, PURPOSE_MC), sample index sample0 + j, so more samples extend the same sequence.
 * lattice_g > 0: direction j is instead point j of the pixel's n_dirs-point rank-1 lattice
 * (lattice.h; its shift from stream (seed, i, PURPOSE_MC_SHIFT, sample0)), the rest of its path
 * from the stream above: unbiased, and the call's directions stratify the lobe (a call with
 * another sample0 adds another, independent lattice).
 * n_split, n_light: the secondary estimator at each ray's hit (pt_trace_split; 1, 1: pt_trace). */
__kernel void glossy_mc(SCENE_PARAMS, const int n, __global const float *pos,
                        __global const float *ns, __global const float *ng,
                        __global const float *wo_world, __global const int *material,
                        const int n_dirs, const uint sample0, const uint seed_lo,
                        const uint seed_hi, const int max_depth, const int n_split,
                        const int n_light, const uint lattice_g, __global float *out,
                        __global uint *rays)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    SCENE_MAKE(S);
    float3 acc = (float3)(0.0f);
    uint n_rays = 0;
    const int mi = material[i];
    if (mi >= 0 && S.materials[mi].lobe != LOBE_NONE) {
        const Material m = S.materials[mi];
        const float3 p = vload3(i, pos), gn = vload3(i, ng);
        const frame_t f = frame_from_normal(vload3(i, ns));
        const float3 wo = frame_to_local(f, vload3(i, wo_world));
        const float scale = S.eps * (1.0f + fmax(fabs(p.x), fmax(fabs(p.y), fabs(p.z))));
        float2 shift = (float2)(0.0f);
        if (lattice_g > 0u) {
            rng_t rs = rng_make(seed_lo, seed_hi, (uint)i, PURPOSE_MC_SHIFT, sample0);
            shift = rng_next2(&rs);
        }
        for (int j = 0; j < n_dirs && wo.z > 0.0f; ++j) {
            rng_t r = rng_make(seed_lo, seed_hi, (uint)i, PURPOSE_MC, sample0 + (uint)j);
            const float2 u = rng_next2(&r);  /* drawn either way: the path's stream is the same */
            float pdf;
            const float3 wi = sample_direction(
                bsdf_lobe_kind(&m), lattice_g > 0u ? lattice_point((uint)j, (uint)n_dirs,
                                                                   lattice_g, shift) : u,
                wo, bsdf_lobe_param(&m), &pdf);
            if (!(pdf > 0.0f) || wi.z <= 0.0f) continue;
            const float3 d = frame_to_world(f, wi);
            if (dot(d, gn) <= 0.0f) continue;
            const pt_sample_t ps = pt_trace_split(&S, p + scale * gn, d, &r, max_depth, n_split,
                                                  n_light, &n_rays);
            acc += bsdf_glossy(&m, wi, wo) * (ps.direct + ps.indirect) * (wi.z / pdf);
        }
    }
    vstore3(n_dirs > 0 ? acc / (float)n_dirs : acc, i, out);
    rays[i] = n_rays;
}
