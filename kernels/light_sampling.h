/* Next-event estimation: choose a light, a point on it (or a direction for the environment), and
 * the pdf in solid angle at the shading point; and the pdf that BSDF-sampled hits need for MIS. */
#ifndef PYCLRENDER_LIGHT_SAMPLING_H
#define PYCLRENDER_LIGHT_SAMPLING_H

#include "scene.h"
#include "frame.h"
#include "sampling.h"

typedef struct {
    float3 wi;       /* unit direction from the shading point to the light */
    float dist;      /* distance to the light point; INFINITY for the environment */
    float3 L;        /* radiance (or intensity / dist^2 for delta lights) arriving along wi */
    float pdf;       /* solid-angle pdf including the light choice; 0 marks no sample */
    int delta;       /* point and spot lights cannot be hit by BSDF sampling: no MIS */
    int target;      /* >= 0: a direction in a sphere light's cone; the sample counts only if the
                        closest hit along wi is that light's front (else shadow-test to dist) */
} light_sample_t;

/* Environment radiance arriving from world direction d (0 when the scene has none). */
inline float3 env_radiance(const scene_t *S, float3 d)
{
    if (S->env_light < 0) return (float3)(0.0f);
    __global const light_t *l = S->lights + S->env_light;
    const float3 scale = light_rgb(l);
    if (S->env_w == 0) return scale;
    const int2 t = env_texel(env_to_map(S->env_rot, d), S->env_w, S->env_h);
    return scale * vload3(t.y * S->env_w + t.x, S->env_rgb);
}

/* Solid-angle pdf of env_sample() choosing d, without the light's pmf. */
inline float env_pdf(const scene_t *S, float3 d)
{
    if (S->env_w == 0) return 0.25f / LIGHTS_PI;
    const float3 m = env_to_map(S->env_rot, d);
    const int2 t = env_texel(m, S->env_w, S->env_h);
    const float sin_theta = sqrt(fmax(0.0f, 1.0f - m.y * m.y));
    if (sin_theta <= 0.0f) return 0.0f;
    const float p_row = S->env_marginal[t.y + 1] - S->env_marginal[t.y];
    __global const float *cond = S->env_conditional + t.y * (S->env_w + 1);
    const float p_col = cond[t.x + 1] - cond[t.x];
    return p_row * p_col * (float)(S->env_w * S->env_h) / (2.0f * LIGHTS_PI * LIGHTS_PI * sin_theta);
}

inline float3 env_sample(const scene_t *S, float2 u, float *pdf)
{
    if (S->env_w == 0) {
        const float z = 1.0f - 2.0f * u.x, r = 2.0f * sqrt(u.x * (1.0f - u.x));
        const float phi = 2.0f * LIGHTS_PI * u.y;
        *pdf = 0.25f / LIGHTS_PI;
        return (float3)(r * cos(phi), r * sin(phi), z);
    }
    const int row = cdf_find(S->env_marginal, S->env_h, u.x);
    __global const float *cond = S->env_conditional + row * (S->env_w + 1);
    const int col = cdf_find(cond, S->env_w, u.y);
    /* reuse the uniforms within the chosen bins for the position inside the texel */
    const float r0 = S->env_marginal[row], r1 = S->env_marginal[row + 1];
    const float c0 = cond[col], c1 = cond[col + 1];
    const float fv = clamp((u.x - r0) / fmax(r1 - r0, 1e-30f), 0.0f, 0.99999994f);
    const float fu = clamp((u.y - c0) / fmax(c1 - c0, 1e-30f), 0.0f, 0.99999994f);
    const float theta = LIGHTS_PI * ((float)row + fv) / (float)S->env_h;
    const float phi = 2.0f * LIGHTS_PI * ((float)col + fu) / (float)S->env_w;
    const float3 m = (float3)(sin(theta) * sin(phi), cos(theta), -sin(theta) * cos(phi));
    const float3 d = env_from_map(S->env_rot, m);
    *pdf = env_pdf(S, d);
    return d;
}

/* Area density pmf / area of a point on area light l, turned into solid angle at distance dist
 * for a light whose normal makes cosine cos_l with the direction back to the shading point. */
inline float area_light_pdf(__global const light_t *l, float dist, float cos_l)
{
    return cos_l > 0.0f ? l->pmf / l->area * dist * dist / cos_l : 0.0f;
}

/* 1 - cos of the cone that sphere light l subtends at p, or 0 when l is no sphere or p is
 * inside it (then it is sampled by area). The light's triangles are inscribed in the sphere, so
 * every direction that reaches them lies in the cone: the cone's pdf is theirs. */
inline float sphere_light_cone(__global const light_t *l, float3 p, float3 *axis, float *dist)
{
    const float r = l->position[3];
    if (!(r > 0.0f)) return 0.0f;
    const float3 to = (float3)(l->position[0], l->position[1], l->position[2]) - p;
    const float d2 = dot(to, to), s2 = r * r / d2;
    if (!(s2 < 0.999f)) return 0.0f;
    *dist = sqrt(d2);
    *axis = to / *dist;
    return s2 / (1.0f + sqrt(1.0f - s2));
}

/* Solid-angle pdf of light_sample() choosing the point that a ray from p met at distance dist on
 * area light l (cosine cos_l there). */
inline float area_light_pdf_from(__global const light_t *l, float3 p, float dist, float cos_l)
{
    float3 axis;
    float dc;
    const float omc = sphere_light_cone(l, p, &axis, &dc);
    if (omc > 0.0f) return cos_l > 0.0f ? l->pmf * 0.5f / (LIGHTS_PI * omc) : 0.0f;
    return area_light_pdf(l, dist, cos_l);
}

inline light_sample_t light_sample(const scene_t *S, float3 p, float3 u)
{
    light_sample_t ls;
    ls.pdf = 0.0f; ls.delta = 0; ls.dist = INFINITY; ls.target = -1;
    ls.wi = (float3)(0.0f, 0.0f, 1.0f); ls.L = (float3)(0.0f);
    if (S->n_lights == 0) return ls;
    const int li = cdf_find(S->light_cdf, S->n_lights, u.x);
    __global const light_t *l = S->lights + li;
    /* rescale u.x within the chosen bin: one uniform picks the light and the triangle */
    const float c0 = S->light_cdf[li], c1 = S->light_cdf[li + 1];
    const float ux = clamp((u.x - c0) / fmax(c1 - c0, 1e-30f), 0.0f, 0.99999994f);
    float3 axis;
    float dc;
    const float omc = l->kind == LIGHT_AREA ? sphere_light_cone(l, p, &axis, &dc) : 0.0f;
    if (omc > 0.0f) {   /* sphere light: uniform in the cone it subtends */
        float pdf;
        const float3 w = sample_cone((float2)(ux, u.y), omc, &pdf);
        ls.wi = frame_to_world(frame_from_normal(axis), w);
        ls.dist = dc + l->position[3];
        ls.L = light_rgb(l);
        ls.pdf = l->pmf * pdf;
        ls.target = li;
    } else if (l->kind == LIGHT_AREA) {
        __global const float *cdf = S->light_prim_cdf + l->cdf_first;
        const int k = cdf_find(cdf, l->count, ux);
        const int prim = S->light_prims[l->first + k];
        const float3 v0 = vload3(3 * prim, S->tri_verts);
        const float3 v1 = vload3(3 * prim + 1, S->tri_verts);
        const float3 v2 = vload3(3 * prim + 2, S->tri_verts);
        const float su = sqrt(u.y);
        const float3 q = (1.0f - su) * v0 + su * (1.0f - u.z) * v1 + su * u.z * v2;
        const float3 n = normalize(cross(v1 - v0, v2 - v0));   /* emitting side: the winding's */
        float3 to = q - p;
        const float dist = length(to);
        if (!(dist > 0.0f)) return ls;
        to /= dist;
        const float cos_l = -dot(n, to);
        if (cos_l <= 0.0f) return ls;
        ls.wi = to; ls.dist = dist; ls.L = light_rgb(l);
        ls.pdf = area_light_pdf(l, dist, cos_l);
    } else if (l->kind == LIGHT_POINT || l->kind == LIGHT_SPOT) {
        const float3 pos = (float3)(l->position[0], l->position[1], l->position[2]);
        float3 to = pos - p;
        const float dist = length(to);
        if (!(dist > 0.0f)) return ls;
        to /= dist;
        float3 I = light_rgb(l);
        if (l->kind == LIGHT_SPOT) I *= spot_falloff(l, -to);
        ls.wi = to; ls.dist = dist; ls.L = I / (dist * dist);
        ls.pdf = l->pmf; ls.delta = 1;
    } else {
        float pdf;
        ls.wi = env_sample(S, (float2)(u.y, u.z), &pdf);
        ls.L = env_radiance(S, ls.wi);
        ls.pdf = l->pmf * pdf;
    }
    return ls;
}

#endif
