/* BVH nodes and ray traversal: closest hit and any hit, for any kernel that traces rays.
 *
 * Built on the host by pyclrender/accel/bvh.py (binned SAH), flattened depth-first: the left child
 * of an interior node is the next node, `offset` is the right child; a leaf (count > 0) holds
 * triangles offset .. offset + count - 1 of the leaf-ordered arrays. Triangles are 9 floats each
 * (v0, v1, v2), read with vload3; tri_ids maps a leaf-ordered triangle to its original index.
 * Both faces are hit (no backface culling), so meshes of either winding work.
 */
#ifndef PYCLRENDER_BVH_H
#define PYCLRENDER_BVH_H

/* Mirrored by pyclrender.accel.bvh.NODE_DTYPE (32 bytes). */
typedef struct {
    float bmin[3];
    int offset;     /* interior: right child index; leaf: first triangle */
    float bmax[3];
    int count;      /* 0 for an interior node, else the leaf's triangle count */
} bvh_node_t;

/* The host builder keeps every leaf at depth <= BVH_STACK_SIZE - 1 and a ray at depth d has at most
 * d nodes pushed, so the stack cannot overflow. */
#define BVH_STACK_SIZE 64

typedef struct {
    float t;        /* INFINITY on a miss */
    int prim;       /* leaf-ordered triangle index, -1 on a miss */
    float u, v;     /* barycentrics: p = (1 - u - v) v0 + u v1 + v v2 */
} bvh_hit_t;

/* A ray prepared for slab tests: origin, reciprocal direction (+-INFINITY for +-0 components)
 * and, per axis, whether the reciprocal is negative (so the box's far plane is entered first). */
typedef struct {
    float3 o, inv_d;
    int3 neg;
} bvh_ray_t;

inline bvh_ray_t bvh_ray(float3 o, float3 d)
{
    bvh_ray_t r;
    r.o = o;
    r.inv_d = (float3)(1.0f / d.x, 1.0f / d.y, 1.0f / d.z);
    r.neg = (int3)(r.inv_d.x < 0.0f, r.inv_d.y < 0.0f, r.inv_d.z < 0.0f);
    return r;
}

/* Slab test of a node's box after Williams et al. 2005 ("An efficient and robust ray-box
 * intersection algorithm"): near and far planes picked by the direction's sign, distances
 * folded in with comparisons. A zero direction component makes the reciprocal infinite; an
 * origin exactly on that slab's plane then gives 0 * inf = NaN, which fails every comparison and
 * so leaves the interval unrestricted (the ray lies in the closed slab, as it should). The exit
 * distance is widened by 1 + 2 gamma(3) plus the reciprocal's rounding (Ize 2013, "Robust BVH ray
 * traversal"; pbrt-v3 section 3.9.2) so that rounding never culls a true hit.
 * Returns the entry distance, or INFINITY when the box is missed within [tmin, tmax]. */
inline float bvh_box_entry(__global const bvh_node_t *node, const bvh_ray_t *r,
                           float tmin, float tmax)
{
    const float widen = 1.000001f;
    float enter = tmin, leave = tmax, t;
    t = ((r->neg.x ? node->bmax[0] : node->bmin[0]) - r->o.x) * r->inv_d.x;
    enter = t > enter ? t : enter;
    t = ((r->neg.y ? node->bmax[1] : node->bmin[1]) - r->o.y) * r->inv_d.y;
    enter = t > enter ? t : enter;
    t = ((r->neg.z ? node->bmax[2] : node->bmin[2]) - r->o.z) * r->inv_d.z;
    enter = t > enter ? t : enter;
    t = ((r->neg.x ? node->bmin[0] : node->bmax[0]) - r->o.x) * r->inv_d.x * widen;
    leave = t < leave ? t : leave;
    t = ((r->neg.y ? node->bmin[1] : node->bmax[1]) - r->o.y) * r->inv_d.y * widen;
    leave = t < leave ? t : leave;
    t = ((r->neg.z ? node->bmin[2] : node->bmax[2]) - r->o.z) * r->inv_d.z * widen;
    leave = t < leave ? t : leave;
    return enter <= leave ? enter : INFINITY;
}

/* Moller and Trumbore 1997, "Fast, minimum storage ray/triangle intersection", without culling:
 * the determinant may take either sign. Writes t, u, v and returns 1 for a hit in (tmin, tmax). */
inline int bvh_triangle(__global const float *tri_verts, int prim, float3 o, float3 d,
                        float tmin, float tmax, float *t_out, float *u_out, float *v_out)
{
    float3 v0 = vload3(3 * prim, tri_verts);
    float3 e1 = vload3(3 * prim + 1, tri_verts) - v0;
    float3 e2 = vload3(3 * prim + 2, tri_verts) - v0;
    float3 p = cross(d, e2);
    float det = dot(e1, p);
    if (det == 0.0f) return 0;          /* ray parallel to the plane, or a degenerate triangle */
    float inv_det = 1.0f / det;
    float3 s = o - v0;
    float u = dot(s, p) * inv_det;
    if (u < 0.0f || u > 1.0f) return 0;
    float3 q = cross(s, e1);
    float v = dot(d, q) * inv_det;
    if (v < 0.0f || u + v > 1.0f) return 0;
    float t = dot(e2, q) * inv_det;
    if (!(t > tmin && t < tmax)) return 0;
    *t_out = t; *u_out = u; *v_out = v;
    return 1;
}

/* Closest hit of the ray o + t d with t in (tmin, tmax); front-to-back, stack based. Each pushed
 * node keeps its entry distance so that a pop beyond the closest hit so far is skipped. */
inline bvh_hit_t bvh_closest_hit(__global const bvh_node_t *nodes, __global const float *tri_verts,
                                 float3 o, float3 d, float tmin, float tmax)
{
    bvh_hit_t hit = {INFINITY, -1, 0.0f, 0.0f};
    bvh_ray_t r = bvh_ray(o, d);
    int stack[BVH_STACK_SIZE];
    float entry[BVH_STACK_SIZE];
    int sp = 0;
    int node = 0;
    if (bvh_box_entry(nodes, &r, tmin, tmax) == INFINITY) return hit;
    for (;;) {
        __global const bvh_node_t *n = nodes + node;
        if (n->count > 0) {
            for (int i = n->offset; i < n->offset + n->count; ++i) {
                float t, u, v;
                if (bvh_triangle(tri_verts, i, o, d, tmin, tmax, &t, &u, &v)) {
                    tmax = t;
                    hit.t = t; hit.prim = i; hit.u = u; hit.v = v;
                }
            }
        } else {
            int a = node + 1, b = n->offset;
            float ta = bvh_box_entry(nodes + a, &r, tmin, tmax);
            float tb = bvh_box_entry(nodes + b, &r, tmin, tmax);
            if (tb < ta) { int s = a; a = b; b = s; float tt = ta; ta = tb; tb = tt; }
            if (ta != INFINITY) {
                if (tb != INFINITY) { stack[sp] = b; entry[sp] = tb; ++sp; }  /* farther waits */
                node = a;
                continue;
            }
        }
        for (;;) {
            if (sp == 0) return hit;
            --sp;
            if (entry[sp] <= tmax) break;
        }
        node = stack[sp];
    }
}

/* 1 if any triangle is hit with t in (tmin, tmax); stops at the first one found. */
inline int bvh_any_hit(__global const bvh_node_t *nodes, __global const float *tri_verts,
                       float3 o, float3 d, float tmin, float tmax)
{
    bvh_ray_t r = bvh_ray(o, d);
    int stack[BVH_STACK_SIZE];
    int sp = 0;
    int node = 0;
    if (bvh_box_entry(nodes, &r, tmin, tmax) == INFINITY) return 0;
    for (;;) {
        __global const bvh_node_t *n = nodes + node;
        if (n->count > 0) {
            for (int i = n->offset; i < n->offset + n->count; ++i) {
                float t, u, v;
                if (bvh_triangle(tri_verts, i, o, d, tmin, tmax, &t, &u, &v)) return 1;
            }
        } else {
            int a = node + 1, b = n->offset;
            float ta = bvh_box_entry(nodes + a, &r, tmin, tmax);
            float tb = bvh_box_entry(nodes + b, &r, tmin, tmax);
            if (ta != INFINITY) {
                if (tb != INFINITY) stack[sp++] = b;
                node = a;
                continue;
            }
            if (tb != INFINITY) { node = b; continue; }
        }
        if (sp == 0) return 0;
        node = stack[--sp];
    }
}

#endif
