/* SDRC L-tree lookups on the device: for each query (record k, unit direction q), the stored
 * sample of record k nearest to q. Samples are grouped by record (CSR: record k owns rows
 * offset[k] .. offset[k + 1] - 1 of dirs), so a query scans only its record's samples: a few
 * tens on average, cheaper than a tree walk. The squared chord |q - d|^2 is minimised (it grows
 * with the angle and, unlike 1 - cos, keeps precision for small angles in fp32); ties keep the
 * first row. An empty record gives best = -1, chord2 = INFINITY. */

__kernel void ltree_nearest(const int n, __global const int *offset, __global const float *dirs,
                            __global const int *q_rec, __global const float *q_dir,
                            __global int *best, __global float *chord2)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const int k = q_rec[i];
    const float3 q = vload3(i, q_dir);
    int b = -1;
    float c = INFINITY;
    for (int j = offset[k]; j < offset[k + 1]; ++j) {
        const float3 e = q - vload3(j, dirs);
        const float d = dot(e, e);
        if (d < c) { c = d; b = j; }
    }
    best[i] = b;
    chord2[i] = c;
}
