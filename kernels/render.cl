/* One progressive pass of the path tracer: spp samples for each pixel of a tile of rows, averaged
 * into per-pass buffers that the host accumulates (in float64). Pixel streams are keyed by the
 * pixel index and counted by the global sample index, so an image depends only on the seed and
 * the total sample count, never on the pass or tile split. */
#include "pathtrace.h"

/* cam: eye, right, up, forward as 4 floats each; right and up scaled to the image plane at
 * distance 1 (tan(fov / 2) times the aspect ratio, and tan(fov / 2)). */
__kernel void render_pass(SCENE_PARAMS, __global const float *cam, const int width, const int height,
                          const int row0, const int rows, const uint seed_lo, const uint seed_hi,
                          const uint sample0, const int spp, const int max_depth,
                          __global float *beauty, __global float *direct, __global float *indirect,
                          __global float *glossy, __global float *normal, __global float *depth,
                          __global uint *rays)
{
    const int gid = get_global_id(0);
    if (gid >= width * rows) return;
    SCENE_MAKE(S);
    const int x = gid % width, y = row0 + gid / width;
    const uint pixel = (uint)(y * width + x);
    const float3 eye = vload3(0, cam), right = vload3(0, cam + 4), up = vload3(0, cam + 8);
    const float3 fwd = vload3(0, cam + 12);
    float3 b = (float3)(0.0f), di = (float3)(0.0f), in = (float3)(0.0f), gl = (float3)(0.0f);
    float3 nrm = (float3)(0.0f);
    float dep = 0.0f;
    uint n_rays = 0;
    for (int s = 0; s < spp; ++s) {
        rng_t r = rng_make(seed_lo, seed_hi, pixel, 0u, sample0 + (uint)s);
        float2 j = rng_next2(&r);
#ifdef PT_PIXEL_CENTRE
        j = (float2)(0.5f);   /* point-sampled pixels (one ray direction a pixel, as a deep
                               * framebuffer's view samples): references for caches of them */
#endif
        const float sx = 2.0f * ((float)x + j.x) / (float)width - 1.0f;
        const float sy = 1.0f - 2.0f * ((float)y + j.y) / (float)height;
        const float3 d = normalize(fwd + sx * right + sy * up);
        const pt_sample_t p = pt_trace(&S, eye, d, &r, max_depth, &n_rays);
        b += p.beauty; di += p.direct; in += p.indirect; gl += p.glossy;
        nrm += p.normal; dep += p.depth;
    }
    const float inv = 1.0f / (float)spp;
    vstore3(b * inv, gid, beauty);
    vstore3(di * inv, gid, direct);
    vstore3(in * inv, gid, indirect);
    vstore3(gl * inv, gid, glossy);
    vstore3(nrm * inv, gid, normal);
    depth[gid] = dep * inv;
    rays[gid] = n_rays;
}
