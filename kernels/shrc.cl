/* SHRC's per-pixel f_lm tables (pyclrender/cache/shrc.py; numpy reference lobe_sh_tables):
 * the world-frame SH coefficients of f_glossy cos(theta) for the pixel's view direction, by a
 * fixed quadrature: the same n_quad stratified uniforms for every pixel, mapped through the
 * lobe's sampling routine, weight f cos / (pdf n_quad); samples below the shading or geometric
 * surface count as zero. One work item a pixel; out[(i * nc + c) * 3 + channel], bands above the
 * pixel's order[i] left 0 (SHRC multiplies them by 0 anyway). */
#include "pathtrace.h"
#include "sh.h"

__kernel void shrc_lobe_tables(SCENE_PARAMS, const int n, __global const int *pixel,
                               __global const float *ns, __global const float *ng,
                               __global const float *wo_world, __global const int *material,
                               const int lmax, __global const int *order, const int n_quad,
                               __global const float *uq, __global float *out)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    SCENE_MAKE(S);
    const int px = pixel[i];
    const int nc = SH_N_COEFFS(lmax);
    const int lp = clamp(order[i], 0, lmax);  /* the pixel's own band limit: zeros above it */
    const int np = SH_N_COEFFS(lp);
    float3 acc[SH_MAX_COEFFS];
    for (int c = 0; c < nc; ++c) acc[c] = (float3)(0.0f);
    const int mi = material[px];
    if (mi >= 0 && S.materials[mi].lobe != LOBE_NONE) {
        const Material m = S.materials[mi];
        const frame_t f = frame_from_normal(normalize(vload3(px, ns)));
        const float3 wo = normalize(frame_to_local(f, vload3(px, wo_world)));
        const float3 gn = vload3(px, ng);
        for (int q = 0; q < n_quad && wo.z > 1e-6f; ++q) {
            float pdf;
            const float3 wi = sample_direction(bsdf_lobe_kind(&m), vload2(q, uq), wo,
                                               bsdf_lobe_param(&m), &pdf);
            if (!(pdf > 0.0f) || wi.z <= 0.0f) continue;
            const float3 d = normalize(frame_to_world(f, wi));
            if (dot(d, gn) <= 0.0f) continue;
            const float3 w = bsdf_glossy(&m, wi, wo) * (wi.z / (pdf * (float)n_quad));
            float y[SH_MAX_COEFFS];
            sh_eval(d.x, d.y, d.z, lp, y);
            for (int c = 0; c < np; ++c) acc[c] += w * y[c];
        }
    }
    for (int c = 0; c < nc; ++c) vstore3(acc[c], i * nc + c, out);
}
