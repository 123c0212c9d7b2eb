/* Unidirectional path tracing with next-event estimation and multiple importance sampling (power
 * heuristic, Veach 1997), Russian roulette after a few bounces.
 *
 * Besides the total, each sample is split into the buffers the caching methods are judged on:
 *   direct   light reaching the first hit straight from a light (NEE + MIS-weighted BSDF hits),
 *   indirect everything that arrives at the first hit after at least one more bounce,
 *   glossy   the part of `indirect` reflected by the glossy lobe at the first hit: the first
 *            bounce's throughput f cos / pdf is split into the lobe's share f_glossy cos / pdf,
 *            an unbiased split since f = f_diffuse + f_glossy.
 * Emission seen straight from the camera goes to the total only.
 */
#ifndef PYCLRENDER_PATHTRACE_H
#define PYCLRENDER_PATHTRACE_H

#include "philox.h"
#include "frame.h"
#include "bsdf.h"
#include "light_sampling.h"

#define PT_RR_DEPTH 3

typedef struct {
    float3 beauty, direct, indirect, glossy, normal;
    float depth;
} pt_sample_t;

inline float pt_power_heuristic(float a, float b)
{
    const float a2 = a * a, b2 = b * b;
    return a2 + b2 > 0.0f ? a2 / (a2 + b2) : 0.0f;
}

inline float pt_max3(float3 v) { return fmax(v.x, fmax(v.y, v.z)); }

/* Light from the scene along the ray (o, d), traced through at most max_depth bounces; adds the
 * rays it traces (closest-hit and shadow) to *n_rays. n_light0 light samples at the first hit
 * (MIS with the BSDF sample weighted by the sample counts); when have_first, *first (and
 * first_hit) is the first intersection, already traced (pt_trace_split shares it). */
inline pt_sample_t pt_trace_ex(const scene_t *S, float3 o, float3 d, rng_t *r, int max_depth,
                               uint *n_rays, const int n_light0, const int have_first,
                               const surface_t *first, const int first_hit)
{
    pt_sample_t out;
    out.beauty = out.direct = out.indirect = out.glossy = out.normal = (float3)(0.0f);
    out.depth = 0.0f;
    float3 beta = (float3)(1.0f);        /* path throughput */
    float3 beta_glossy = (float3)(0.0f); /* the same through the first hit's glossy lobe */
    float prev_pdf = 0.0f;               /* BSDF pdf of the last bounce (for MIS) */
    float prev_nl = 1.0f;                /* light samples taken at the last vertex (for MIS) */
    float3 prev_p = o;                   /* the last bounce's point (sphere lights' cones) */
    for (int depth = 0;; ++depth) {
        surface_t s;
        int hit;
        if (depth == 0 && have_first) {
            s = *first;
            hit = first_hit;
        } else {
            *n_rays += 1u;
            hit = scene_intersect(S, o, d, 0.0f, INFINITY, &s);
        }
        /* Emission found by this ray: from the camera (depth 0), or MIS-weighted after a bounce. */
        float3 Le = (float3)(0.0f);
        float w = 1.0f;
        if (!hit) {
            Le = env_radiance(S, d);
            if (depth > 0 && S->env_light >= 0)
                w = pt_power_heuristic(prev_pdf,
                                       prev_nl * S->lights[S->env_light].pmf * env_pdf(S, d));
        } else if (s.light >= 0 && s.front) {
            __global const light_t *l = S->lights + s.light;
            Le = light_rgb(l);
            if (depth > 0)
                w = pt_power_heuristic(prev_pdf,
                                       prev_nl * area_light_pdf_from(l, prev_p, s.t,
                                                                     dot(s.ng, -d)));
        }
        if (depth == 0) {
            out.beauty += Le;
            if (hit) { out.normal = s.ns; out.depth = s.t; }
        } else {
            const float3 c = beta * Le * w;
            if (depth == 1) out.direct += c; else out.indirect += c;
            if (depth >= 2) out.glossy += beta_glossy * Le * w;
        }
        if (!hit || depth >= max_depth) break;

        const Material m = S->materials[s.material];
        const frame_t f = frame_from_normal(s.ns);
        const float3 wo = frame_to_local(f, -d);
        if (wo.z <= 0.0f) break;           /* shading normal turned away from the viewer */

        /* Next-event estimation: nl light samples, each weighted 1 / nl. */
        const int nl = depth == 0 ? max(1, n_light0) : 1;
        for (int li = 0; li < nl; ++li) {
            const float3 ul = (float3)(rng_next(r), rng_next(r), rng_next(r));
            const light_sample_t ls = light_sample(S, s.p, ul);
            if (!(ls.pdf > 0.0f && dot(ls.wi, s.ng) > 0.0f)) continue;
            const float3 wi = frame_to_local(f, ls.wi);
            const float3 fr = bsdf_diffuse(&m, wi, wo) + bsdf_glossy(&m, wi, wo);
            if (!(pt_max3(fr) > 0.0f)) continue;
            const float3 so = scene_offset(S, &s, ls.wi);
            const float tmax = isinf(ls.dist) ? INFINITY : ls.dist * (1.0f - 1e-4f) - S->eps;
            *n_rays += 1u;
            int visible;
            if (ls.target >= 0) {   /* a direction towards a sphere light: did it reach it? */
                surface_t q;
                visible = scene_intersect(S, so, ls.wi, 0.0f, tmax, &q) && q.front
                          && q.light == ls.target;
            } else {
                visible = !scene_occluded(S, so, ls.wi, tmax);
            }
            if (visible) {
                const float wl = ls.delta ? 1.0f
                               : pt_power_heuristic((float)nl * ls.pdf, bsdf_pdf(&m, wi, wo));
                const float k = wi.z * wl / (ls.pdf * (float)nl);
                const float3 c = beta * fr * ls.L * k;
                if (depth == 0) out.direct += c; else out.indirect += c;
                if (depth >= 1) out.glossy += beta_glossy * fr * ls.L * k;
            }
        }

        /* Continue the path by sampling the material. */
        const float3 ub = (float3)(rng_next(r), rng_next(r), rng_next(r));
        float3 wi;
        float pdf;
        if (!bsdf_sample(&m, wo, ub, &wi, &pdf)) break;
        const float3 wi_world = frame_to_world(f, wi);
        if (dot(wi_world, s.ng) <= 0.0f) break;   /* below the true surface */
        const float3 fd = bsdf_diffuse(&m, wi, wo), fg = bsdf_glossy(&m, wi, wo);
        const float k = wi.z / pdf;
        if (depth == 0) beta_glossy = beta * fg * k;
        else beta_glossy *= (fd + fg) * k;
        beta *= (fd + fg) * k;
        prev_pdf = pdf;
        prev_nl = (float)nl;
        prev_p = s.p;
        o = scene_offset(S, &s, wi_world);
        d = wi_world;

        if (depth + 1 >= PT_RR_DEPTH) {
            const float q = fmin(0.95f, pt_max3(beta));
            if (!(q > 0.0f) || rng_next(r) >= q) break;
            beta /= q;
            beta_glossy /= q;
        }
    }
    out.beauty += out.direct + out.indirect;
    return out;
}

inline pt_sample_t pt_trace(const scene_t *S, float3 o, float3 d, rng_t *r, int max_depth,
                            uint *n_rays)
{
    surface_t none;
    return pt_trace_ex(S, o, d, r, max_depth, n_rays, 1, 0, &none, 0);
}

/* The secondary estimator of the caching methods and MC: the light reflected at the hit of
 * (o, d) (pt_trace's direct + indirect) from n_split continuations that share the first ray,
 * each with n_light light samples at that hit; returns their mean (beauty, glossy and normal
 * are not filled), depth = the hit distance (0 on a miss). n_split = n_light = 1 is pt_trace. */
inline pt_sample_t pt_trace_split(const scene_t *S, float3 o, float3 d, rng_t *r, int max_depth,
                                  int n_split, int n_light, uint *n_rays)
{
    if (n_split <= 1 && n_light <= 1) return pt_trace(S, o, d, r, max_depth, n_rays);
    surface_t s;
    *n_rays += 1u;
    const int hit = scene_intersect(S, o, d, 0.0f, INFINITY, &s);
    pt_sample_t out;
    out.beauty = out.direct = out.indirect = out.glossy = out.normal = (float3)(0.0f);
    out.depth = hit ? s.t : 0.0f;
    if (!hit) return out;
    const int c = max(1, n_split);
    for (int i = 0; i < c; ++i) {
        const pt_sample_t p = pt_trace_ex(S, o, d, r, max_depth, n_rays, n_light, 1, &s, 1);
        out.direct += p.direct;
        out.indirect += p.indirect;
    }
    out.direct /= (float)c;
    out.indirect /= (float)c;
    return out;
}

#endif
