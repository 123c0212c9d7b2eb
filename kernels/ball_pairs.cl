/* Point-centre pairs within each centre's radius, from a hashed uniform grid over the centres
 * (pyclrender/cache/ball_pairs.py builds the grid on the host with one sort; these kernels do
 * the search, the hot loop of record placement: weights, neighbour clamping, separation).
 *
 * The grid: cell side h >= twice every radius, cell (ix, iy, iz) = floor(c * inv_h) in fp32 (the
 * host computes the centres' cells with the same fp32 operation), slot = grid_hash(cell) & mask;
 * centres sorted by slot, slot_start[s] .. slot_start[s + 1] the centres of slot s, each with
 * its cell, so a hash collision is skipped rather than visited twice. A point visits the 2 x 2
 * x 2 cells nearest to it (from floor(p * inv_h - 1/2)): every centre within h / 2 of it lies in
 * one of them.
 *
 *   ball_count  one work item a point: how many centres k have |p - c_k|^2 <= r_k^2;
 *   ball_fill   the same search, writing the sorted index of each such centre at the point's
 *               offset (the host's exclusive scan of the counts); the order within a point is
 *               the search order, which depends on the grid only, not on batch or work-group
 *               size (the host sorts the pairs anyway). */

inline uint grid_hash(int x, int y, int z)
{
    uint h = (uint)x * 0x8DA6B343u ^ (uint)y * 0xD8163841u ^ (uint)z * 0xCB1AB31Fu;
    h ^= h >> 16; h *= 0x85EBCA6Bu; h ^= h >> 13; h *= 0xC2B2AE35u; h ^= h >> 16;
    return h;
}

#define BALL_SEARCH(BODY)                                                                    \
    const float3 p = vload3(i, pts);                                                         \
    const int bx = (int)floor(p.x * inv_h - 0.5f), by = (int)floor(p.y * inv_h - 0.5f),      \
              bz = (int)floor(p.z * inv_h - 0.5f);                                           \
    for (int z = bz; z <= bz + 1; ++z)                                                       \
        for (int y = by; y <= by + 1; ++y)                                                   \
            for (int x = bx; x <= bx + 1; ++x) {                                             \
                const uint s = grid_hash(x, y, z) & mask;                                    \
                for (int q = slot_start[s]; q < slot_start[s + 1]; ++q) {                    \
                    if (cen_cell[3 * q] != x || cen_cell[3 * q + 1] != y                     \
                        || cen_cell[3 * q + 2] != z) continue;                               \
                    const float3 e = p - vload3(q, cen);                                     \
                    const float r = rad[q];                                                  \
                    if (dot(e, e) <= r * r) { BODY }                                         \
                }                                                                            \
            }

__kernel void ball_count(const int n, __global const float *pts, __global const float *cen,
                         __global const float *rad, __global const int *cen_cell,
                         __global const int *slot_start, const uint mask, const float inv_h,
                         __global int *count)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    int c = 0;
    BALL_SEARCH(++c;)
    count[i] = c;
}

__kernel void ball_fill(const int n, __global const float *pts, __global const float *cen,
                        __global const float *rad, __global const int *cen_cell,
                        __global const int *slot_start, const uint mask, const float inv_h,
                        __global const int *offset, __global int *out_centre)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    int o = offset[i];
    BALL_SEARCH(out_centre[o++] = q;)
}
