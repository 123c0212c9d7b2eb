/* Batch SH evaluation (sh.h): dirs (n, 3) flat floats -> out (n, (lmax+1)^2), row-major. */
#include "sh.h"

__kernel void sh_eval_batch(const uint n, const int lmax, __global const float *dirs,
                            __global float *out)
{
    const uint gid = get_global_id(0);
    if (gid >= n) return;
    const float3 d = vload3(gid, dirs);
    sh_eval_global(d.x, d.y, d.z, lmax, out + (size_t)gid * SH_N_COEFFS(lmax));
}
