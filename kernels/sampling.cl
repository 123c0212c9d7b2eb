/* Batch kernels of the direction samplers (sampling.h) and frames (frame.h); host side and numpy
 * references in pyclrender/core/sampling.py and pyclrender/core/frame.py.
 *
 * Arrays are flat floats: uniforms (n, 2), directions (n, 3) through vload3/vstore3. `wo_step` is
 * 1 for one wo per item and 0 for a single wo shared by the whole batch. */
#include "philox.h"
#include "sampling.h"
#include "lattice.h"

/* dirs[i], pdf[i] = sample of `kind` from uniforms u[i] (and wo[i], param). */
__kernel void sample_batch(const uint n, const int kind, const float param,
                           __global const float *u, __global const float *wo, const uint wo_step,
                           __global float *dirs, __global float *pdf)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    float p;
    const float3 d = sample_direction(kind, vload2(gid, u), vload3(gid * wo_step, wo), param, &p);
    vstore3(d, gid, dirs);
    pdf[gid] = p;
}

/* pdf[i] = density of `kind` at direction wi[i] (given wo[i], param). */
__kernel void pdf_batch(const uint n, const int kind, const float param,
                        __global const float *wi, __global const float *wo, const uint wo_step,
                        __global float *pdf)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    pdf[gid] = pdf_direction(kind, vload3(gid, wi), vload3(gid * wo_step, wo), param);
}

/* GGX visible-normal samples with uniforms drawn on the device: stream id_base + i, sample index
 * `sample`, two uniforms (philox.h convention); the benchmark routine of `pyclrender bench`. */
__kernel void sample_ggx_philox(const uint n, const uint seed_lo, const uint seed_hi,
                                const uint id_base, const uint sample, const float alpha,
                                __global const float *wo, const uint wo_step,
                                __global float *dirs, __global float *pdf)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    rng_t r = rng_make(seed_lo, seed_hi, id_base + gid, 0u, sample);
    const float2 u = rng_next2(&r);
    float p;
    vstore3(sample_ggx(u, vload3(gid * wo_step, wo), alpha, &p), gid, dirs);
    pdf[gid] = p;
}

/* u[i] = point j[i] of the n_pts-point rank-1 lattice with generator g, shifted by shift[i]
 * (lattice.h; numpy reference pyclrender.core.lattice.lattice_points). */
__kernel void lattice_batch(const uint n, const uint n_pts, const uint g, __global const uint *j,
                            __global const float *shift, __global float *u)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    vstore2(lattice_point(j[gid], n_pts, g, vload2(gid, shift)), gid, u);
}

/* Frames of unit normals: basis (n, 9) as rows t, b, n; to_local[i] = to_local(frame_i, v[i]) and
 * to_world[i] = to_world(frame_i, v[i]). */
__kernel void frame_batch(const uint n, __global const float *normals, __global const float *v,
                          __global float *basis, __global float *to_local, __global float *to_world)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    const frame_t f = frame_from_normal(vload3(gid, normals));
    vstore3(f.t, 3 * gid, basis);
    vstore3(f.b, 3 * gid + 1, basis);
    vstore3(f.n, 3 * gid + 2, basis);
    const float3 x = vload3(gid, v);
    vstore3(frame_to_local(f, x), gid, to_local);
    vstore3(frame_to_world(f, x), gid, to_world);
}
