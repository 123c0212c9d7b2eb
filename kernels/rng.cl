/* Test and benchmark kernels of the Philox RNG (philox.h). */
#include "philox.h"

/* Raw Philox4x32-10 of n (counter, key) pairs: counters (n, 4), keys (n, 2), out (n, 4). */
__kernel void philox_raw(const uint n, __global const uint *ctr, __global const uint *key,
                         __global uint *out)
{
    const uint i = get_global_id(0);
    if (i >= n) return;
    uint4 c = vload4(i, ctr);
    uint2 k = vload2(i, key);
    vstore4(philox4x32_10(c, k), i, out);
}

/* Uniforms of streams id_base .. id_base + n_ids - 1, samples 0 .. n_samples - 1, n_dims each:
 * out[((id - id_base) * n_samples + sample) * n_dims + dim]. One work item per (id, sample). */
__kernel void rng_uniform(const uint seed_lo, const uint seed_hi, const uint id_base,
                          const uint n_ids, const uint n_samples, const uint n_dims,
                          __global float *out)
{
    const uint gid = get_global_id(0);
    if (gid >= n_ids * n_samples) return;
    const uint local_id = gid / n_samples, sample = gid % n_samples;
    rng_t r = rng_make(seed_lo, seed_hi, id_base + local_id, 0u, sample);
    __global float *dst = out + (size_t)gid * n_dims;
    for (uint d = 0; d < n_dims; ++d) dst[d] = rng_next(&r);
}
