/* Batched ray queries against a BVH (bvh.h): closest hit and any hit (occlusion).
 *
 * Rays are flat float arrays, origins and directions 3 floats a ray. tmin and tmax are read at
 * ray * t_stride: t_stride = 1 for per-ray limits, 0 for one value for every ray. */
#include "bvh.h"

/* out_t: hit distance (INFINITY on a miss); out_tri: original triangle id or -1;
 * out_uv: barycentrics (u, v), 2 floats a ray, (0, 0) on a miss. */
__kernel void trace_closest(const uint n, __global const bvh_node_t *nodes,
                            __global const float *tri_verts, __global const int *tri_ids,
                            __global const float *orig, __global const float *dirs,
                            __global const float *tmin, __global const float *tmax,
                            const uint t_stride, __global float *out_t, __global int *out_tri,
                            __global float *out_uv)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    bvh_hit_t h = bvh_closest_hit(nodes, tri_verts, vload3(gid, orig), vload3(gid, dirs),
                                  tmin[gid * t_stride], tmax[gid * t_stride]);
    out_t[gid] = h.t;
    out_tri[gid] = h.prim >= 0 ? tri_ids[h.prim] : -1;
    vstore2((float2)(h.u, h.v), gid, out_uv);
}

/* occluded[ray] = 1 if anything is hit with t in (tmin, tmax), else 0. */
__kernel void trace_any(const uint n, __global const bvh_node_t *nodes,
                        __global const float *tri_verts,
                        __global const float *orig, __global const float *dirs,
                        __global const float *tmin, __global const float *tmax,
                        const uint t_stride, __global uchar *occluded)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    occluded[gid] = (uchar)bvh_any_hit(nodes, tri_verts, vload3(gid, orig), vload3(gid, dirs),
                                       tmin[gid * t_stride], tmax[gid * t_stride]);
}
