/* The scene as kernels see it: a BVH over leaf-ordered triangles with per-triangle material and
 * light, the material table, the lights, and the environment. Kernels take SCENE_PARAMS and build
 * a scene_t of pointers with SCENE_MAKE; pyclrender.integrators.device_scene.DeviceScene.args() passes
 * the matching buffers in the same order. */
#ifndef PYCLRENDER_SCENE_H
#define PYCLRENDER_SCENE_H

#include "bvh.h"
#include "material.h"
#include "lights.h"

typedef struct {
    __global const bvh_node_t *nodes;
    __global const float *tri_verts;     /* (T, 3, 3) leaf order */
    __global const float *tri_normals;   /* (T, 3, 3) shading normals at the corners, if any */
    __global const int *tri_material;    /* (T,) leaf order */
    __global const int *tri_light;       /* (T,) index into lights, or -1 */
    __global const Material *materials;
    __global const light_t *lights;
    __global const float *light_cdf;     /* (n_lights + 1,) */
    __global const int *light_prims;     /* area lights' triangles (leaf order), grouped by light */
    __global const float *light_prim_cdf;/* per group, n + 1 entries from 0 to 1 */
    __global const float *env_rgb;       /* (env_h, env_w, 3) */
    __global const float *env_marginal;  /* (env_h + 1,) */
    __global const float *env_conditional;  /* (env_h, env_w + 1) */
    __global const float *env_rot;       /* 3x3 world -> map */
    int n_lights, has_normals, env_light, env_w, env_h;
    float eps;                           /* ray offset per unit of |p| (fp32 rounding grows with it) */
} scene_t;

#define SCENE_PARAMS \
    __global const bvh_node_t *nodes, __global const float *tri_verts, \
    __global const float *tri_normals, __global const int *tri_material, \
    __global const int *tri_light, __global const Material *materials, \
    __global const light_t *lights, __global const float *light_cdf, \
    __global const int *light_prims, __global const float *light_prim_cdf, \
    __global const float *env_rgb, __global const float *env_marginal, \
    __global const float *env_conditional, __global const float *env_rot, \
    const int n_lights, const int has_normals, const int env_light, const int env_w, \
    const int env_h, const float scene_eps

#define SCENE_MAKE(S) \
    scene_t S; \
    S.nodes = nodes; S.tri_verts = tri_verts; S.tri_normals = tri_normals; \
    S.tri_material = tri_material; S.tri_light = tri_light; S.materials = materials; \
    S.lights = lights; S.light_cdf = light_cdf; S.light_prims = light_prims; \
    S.light_prim_cdf = light_prim_cdf; S.env_rgb = env_rgb; S.env_marginal = env_marginal; \
    S.env_conditional = env_conditional; S.env_rot = env_rot; S.n_lights = n_lights; \
    S.has_normals = has_normals; S.env_light = env_light; S.env_w = env_w; S.env_h = env_h; \
    S.eps = scene_eps

/* What a ray hit: position, normals facing the incoming ray, and the record indices. */
typedef struct {
    float3 p;
    float3 ng;        /* geometric normal, facing the ray's origin */
    float3 ns;        /* shading normal, on the side of ng */
    float t;
    int prim;         /* leaf-ordered triangle */
    int material;
    int light;        /* -1 unless the triangle is part of an area light */
    int front;        /* 1 when the ray arrives on the emitting side (the winding's normal) */
} surface_t;

inline int scene_intersect(const scene_t *S, float3 o, float3 d, float tmin, float tmax,
                           surface_t *s)
{
    const bvh_hit_t h = bvh_closest_hit(S->nodes, S->tri_verts, o, d, tmin, tmax);
    if (h.prim < 0) return 0;
    const float3 v0 = vload3(3 * h.prim, S->tri_verts);
    const float3 v1 = vload3(3 * h.prim + 1, S->tri_verts);
    const float3 v2 = vload3(3 * h.prim + 2, S->tri_verts);
    float3 ng = normalize(cross(v1 - v0, v2 - v0));
    s->front = dot(ng, d) < 0.0f;
    if (!s->front) ng = -ng;
    float3 ns = ng;
    if (S->has_normals) {
        const float w = 1.0f - h.u - h.v;
        const float3 n = w * vload3(3 * h.prim, S->tri_normals)
                       + h.u * vload3(3 * h.prim + 1, S->tri_normals)
                       + h.v * vload3(3 * h.prim + 2, S->tri_normals);
        const float len = length(n);
        if (len > 0.0f) {
            ns = n / len;
            if (dot(ns, ng) < 0.0f) ns = -ns;
        }
    }
    s->p = o + h.t * d;
    s->ng = ng;
    s->ns = ns;
    s->t = h.t;
    s->prim = h.prim;
    s->material = S->tri_material[h.prim];
    s->light = S->tri_light[h.prim];
    return 1;
}

/* A ray origin just off the surface on the side of direction d. */
inline float3 scene_offset(const scene_t *S, const surface_t *s, float3 d)
{
    const float scale = S->eps * (1.0f + fmax(fabs(s->p.x), fmax(fabs(s->p.y), fabs(s->p.z))));
    return s->p + (dot(d, s->ng) >= 0.0f ? scale : -scale) * s->ng;
}

inline int scene_occluded(const scene_t *S, float3 o, float3 d, float tmax)
{
    return bvh_any_hit(S->nodes, S->tri_verts, o, d, 0.0f, tmax);
}

#endif
