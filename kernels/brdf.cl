/* Batch BRDF evaluation (brdf.h), the kernel pyclrender.core.brdf.brdf_eval_device runs. */
#include "brdf.h"

/* out[i] = f(materials[mat_index[i]], wi[i], wo[i]); directions and results are 3 floats each.
 * An index outside the table (the host rejects those) yields NaN rather than a stray read. */
__kernel void brdf_eval_batch(const uint n, __global const Material *materials,
                              const uint n_materials, __global const uint *mat_index,
                              __global const float *wi, __global const float *wo,
                              __global float *out)
{
    const uint i = get_global_id(0);
    if (i >= n) return;
    const uint k = mat_index[i];
    float3 f = (float3)(NAN);
    if (k < n_materials) f = brdf_eval_global(materials, k, vload3(i, wi), vload3(i, wo));
    vstore3(f, i, out);
}
