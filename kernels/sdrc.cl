/* SDRC's directional loop on the device (pyclrender/cache/sdrc.py orchestrates the waves).
 *
 * A record k's radiance samples live in directional cells: an octahedral map of the sphere cut
 * into res[k] x res[k] cells (res from the record's lobe width and the cache's resolution M). The
 * cells are stored in blocks of SDRC_BLOCK x SDRC_BLOCK, one block a (record, iu / SDRC_BLOCK,
 * iv / SDRC_BLOCK) key in an open-addressing hash table (linear probing; key_hi = record + 1,
 * 0 = empty slot; key_lo = bu << 16 | bv); a slot holds its block's cells, each the sum of its
 * samples' radiance and their count, and a cell answers with their mean. Blocks, because the
 * shade kernel reads the 2 x 2 cells around a direction (bilinear reconstruction), which mostly
 * lie in one block: one hash search instead of four. The host builds the table (it inserts the
 * new keys of a wave, see sdrc_cells.py, which mirrors cell, block and hash in numpy); the device
 * only reads the keys, so no 64-bit atomics are needed.
 *
 * Per wave:
 *   sdrc_request  one work item per (wave pixel, lobe sample j): sample w_j (point j of the
 *                 pixel's shifted lattice, or an independent draw), find the up-facing records
 *                 of the pixel; unless one of them holds a full cell (K samples) for w_j, emit
 *                 a request for a new sample in the cell of the heaviest up-facing record
 *                 (compacted with an atomic counter; the host sorts by item id, so the order of
 *                 the atomics does not matter);
 *   sdrc_cells_add scatter the wave's new block keys and samples into the table (one work
 *                 item a new key and a changed cell);
 *                 It also keeps, per item, w_j, its weight and the slots it found, for:
 *   sdrc_shade    one work item per wave pixel: L~(w_j) = sum_k w_k L_k(w_j) / sum w_k over
 *                 the records whose cells around w_j hold a sample, L_k the samples of
 *                 the 2 x 2 cells around w_j's octahedral position weighted by the bilinear
 *                 hat (see sdrc_record_radiance; bilinear = 0: the mean of w_j's own cell);
 *                 a direction no record answers is traced from the pixel itself (so no pixel
 *                 is left black);
 *                 L_o = 1/N sum_j f cos L~(w_j) / pdf_j. It reuses the request's lobe samples
 *                 (no second draw and BSDF evaluation) and slots (the fill only adds keys, so a
 *                 found slot stays valid unless the table was rebuilt: the host says which);
 *                 only pairs the request did not find are searched again.
 * Streams: lattice shifts (seed, pixel, PURPOSE_SDRC_SHIFT, 0), independent lobe samples (seed,
 * pixel, PURPOSE_SDRC_DIR, j), fallbacks (seed, pixel, PURPOSE_SDRC_FALLBACK, j): results depend
 * on the seed only, not on batch or work-group size. */
#include "pathtrace.h"
#include "lattice.h"

#define PURPOSE_SDRC_DIR 5u
#define PURPOSE_SDRC_FALLBACK 6u
#define PURPOSE_SDRC_SHIFT 7u
#define SDRC_MAX_PROBES 4096
#define SDRC_SLOT_UNKNOWN (-2)  /* item_slot: the request kernel did not look this pair up */
#define SDRC_BLOCK_SHIFT 2
#define SDRC_BLOCK (1 << SDRC_BLOCK_SHIFT)
#define SDRC_BLOCK_CELLS (SDRC_BLOCK * SDRC_BLOCK)

inline uint sdrc_hash(uint hi, uint lo)
{
    uint h = hi * 0x9E3779B1u ^ (lo + 0x7F4A7C15u + (hi << 6) + (hi >> 2));
    h ^= h >> 16; h *= 0x85EBCA6Bu; h ^= h >> 13; h *= 0xC2B2AE35u; h ^= h >> 16;
    return h;
}

/* Octahedral position of unit direction d in a res x res grid: cell (iu, iv) spans
 * [iu, iu + 1) x [iv, iv + 1). */
inline float2 sdrc_octahedral(float3 d, int res)
{
    const float s = fabs(d.x) + fabs(d.y) + fabs(d.z);
    float u = d.x / s, v = d.y / s;
    if (d.z < 0.0f) {
        const float uu = (1.0f - fabs(v)) * (u >= 0.0f ? 1.0f : -1.0f);
        const float vv = (1.0f - fabs(u)) * (v >= 0.0f ? 1.0f : -1.0f);
        u = uu; v = vv;
    }
    return (float2)((u + 1.0f) * 0.5f * (float)res, (v + 1.0f) * 0.5f * (float)res);
}

/* The cell (iu << 16 | iv) at octahedral position x in a res x res grid. */
inline uint sdrc_cell_at(float2 x, int res)
{
    const int iu = clamp((int)floor(x.x), 0, res - 1);
    const int iv = clamp((int)floor(x.y), 0, res - 1);
    return ((uint)iu << 16) | (uint)iv;
}

/* Octahedral cell (iu << 16 | iv) of unit direction d in a res x res grid. */
inline uint sdrc_cell(float3 d, int res)
{
    return sdrc_cell_at(sdrc_octahedral(d, res), res);
}

/* The hash key (bu << 16 | bv) of a cell's block, and the cell's index within the block. */
inline uint sdrc_block_key(uint iu, uint iv)
{
    return ((iu >> SDRC_BLOCK_SHIFT) << 16) | (iv >> SDRC_BLOCK_SHIFT);
}

inline int sdrc_sub(uint iu, uint iv)
{
    return (int)(((iu & (SDRC_BLOCK - 1)) << SDRC_BLOCK_SHIFT) | (iv & (SDRC_BLOCK - 1)));
}

/* Slot of key (hi, lo), or -1 when absent. mask = capacity - 1 (a power of two). */
inline int sdrc_find(__global const uint *key_hi, __global const uint *key_lo, uint mask,
                     uint hi, uint lo)
{
    uint s = sdrc_hash(hi, lo) & mask;
    for (int p = 0; p < SDRC_MAX_PROBES; ++p) {
        const uint h = key_hi[s];
        if (h == 0u) return -1;
        if (h == hi && key_lo[s] == lo) return (int)s;
        s = (s + 1u) & mask;
    }
    return -1;
}

/* The request's lobe samples reach the shade kernel through a buffer: scalar stores and loads,
 * since Oclgrind's uninitialised-value checker loses vstore3's writes to a buffer that a later
 * kernel reads with vload3 (it flags the reads). */
inline void sdrc_put3(float3 v, size_t i, __global float *a)
{
    a[3 * i] = v.x;
    a[3 * i + 1] = v.y;
    a[3 * i + 2] = v.z;
}

inline float3 sdrc_get3(size_t i, __global const float *a)
{
    return (float3)(a[3 * i], a[3 * i + 1], a[3 * i + 2]);
}

/* Lobe sample j of the pixel's n_dirs: world direction, weight f cos / pdf; false when it is
 * dropped (below the shading or geometric surface, zero pdf). lattice_g > 0: the lattice point j
 * (shift: stream (seed, pixel, PURPOSE_SDRC_SHIFT, 0)); 0: independent draws, stream (seed,
 * pixel, PURPOSE_SDRC_DIR, j), as glossy_mc's with another purpose. */
inline int sdrc_lobe_sample(const Material *m, frame_t f, float3 wo, float3 gn, uint pixel,
                            uint j, uint n_dirs, uint lattice_g, uint seed_lo, uint seed_hi,
                            float3 *dir, float3 *weight)
{
    float2 u;
    if (lattice_g > 0u) {
        rng_t r = rng_make(seed_lo, seed_hi, pixel, PURPOSE_SDRC_SHIFT, 0u);
        u = lattice_point(j, n_dirs, lattice_g, rng_next2(&r));
    } else {
        rng_t r = rng_make(seed_lo, seed_hi, pixel, PURPOSE_SDRC_DIR, j);
        u = rng_next2(&r);
    }
    float pdf;
    const float3 wi = sample_direction(bsdf_lobe_kind(m), u, wo, bsdf_lobe_param(m), &pdf);
    if (!(pdf > 0.0f) || wi.z <= 0.0f) return 0;
    const float3 d = frame_to_world(f, wi);
    if (dot(d, gn) <= 0.0f) return 0;
    *dir = d;
    *weight = bsdf_glossy(m, wi, wo) * (wi.z / pdf);
    return 1;
}

#define SDRC_PIXEL_PARAMS \
    __global const int *wave_pixel, __global const float *pos, __global const float *ns, \
    __global const float *ng, __global const float *wo_world, __global const int *material, \
    __global const int *pair_start, __global const int *pair_rec, __global const float *pair_w, \
    __global const float *rec_ng, __global const int *rec_res, \
    __global const uint *key_hi, __global const uint *key_lo, const uint mask

__kernel void sdrc_request(SCENE_PARAMS, const int n_wave, const int n_dirs, SDRC_PIXEL_PARAMS,
                           __global const float *cell_sum, __global const int *cell_count,
                           const int k_full, const uint lattice_g, const uint seed_lo,
                           const uint seed_hi, __global int *n_out, __global int *out_item,
                           __global int *out_rec,
                           __global uint *out_cell, __global float *out_dir,
                           const int max_pairs, __global float *item_dir,
                           __global float *item_wt, __global int *item_slot)
{
    const int item = get_global_id(0);
    if (item >= n_wave * n_dirs) return;
    SCENE_MAKE(S);
    const int w = item / n_dirs, j = item % n_dirs;
    const int px = wave_pixel[w];
    /* every item's entries are written before any early return (no sample: a zero direction,
     * which shade skips; no slot looked up: SDRC_SLOT_UNKNOWN), so shade reads nothing stale */
    __global int *slot_of = item_slot + (size_t)item * (size_t)max_pairs;
    for (int q = 0; q < max_pairs; ++q) slot_of[q] = SDRC_SLOT_UNKNOWN;
    sdrc_put3((float3)(0.0f), (size_t)item, item_dir);
    sdrc_put3((float3)(0.0f), (size_t)item, item_wt);
    const int mi = material[px];
    if (mi < 0 || S.materials[mi].lobe == LOBE_NONE) return;
    const Material m = S.materials[mi];
    const frame_t f = frame_from_normal(vload3(px, ns));
    const float3 wo = frame_to_local(f, vload3(px, wo_world));
    if (wo.z <= 0.0f) return;
    float3 d, wt;
    if (!sdrc_lobe_sample(&m, f, wo, vload3(px, ng), (uint)px, (uint)j, (uint)n_dirs, lattice_g,
                          seed_lo, seed_hi, &d, &wt))
        return;
    sdrc_put3(d, (size_t)item, item_dir);
    sdrc_put3(wt, (size_t)item, item_wt);
    int best = -1;
    uint best_cell = 0u;
    for (int p = pair_start[w]; p < pair_start[w + 1]; ++p) {  /* heaviest first */
        const int k = pair_rec[p];
        if (dot(d, vload3(k, rec_ng)) <= 1e-4f) continue;
        const uint c = sdrc_cell(d, rec_res[k]);
        const uint iu = c >> 16, iv = c & 0xFFFFu;
        const int s = sdrc_find(key_hi, key_lo, mask, (uint)k + 1u, sdrc_block_key(iu, iv));
        if (p - pair_start[w] < max_pairs) slot_of[p - pair_start[w]] = s;
        if (s >= 0 && cell_count[SDRC_BLOCK_CELLS * s + sdrc_sub(iu, iv)] >= k_full)
            return;  /* a full cell answers: nothing to do */
        if (best < 0) { best = k; best_cell = c; }
    }
    if (best < 0) return;   /* no record sees w_j: the shade kernel traces it from the pixel */
    const int o = atomic_inc(n_out);
    out_item[o] = item;
    out_rec[o] = best;
    out_cell[o] = best_cell;
    vstore3(d, o, out_dir);
}

/* Write n_keys new block keys (key_slot, hi, lo; every slot once), and add n new (cell, radiance
 * sum, count) entries (cell = SDRC_BLOCK_CELLS * slot + index in the block; every cell once).
 * Keys and cells are separate arrays, so the two index spaces never touch the same address. */
__kernel void sdrc_cells_add(const int n_keys, __global const int *key_slot,
                             __global const uint *hi, __global const uint *lo, const int n,
                             __global const int *cell, __global const float *add_sum,
                             __global const int *add_count, __global uint *key_hi,
                             __global uint *key_lo, __global float *cell_sum,
                             __global int *cell_count)
{
    const int i = get_global_id(0);
    if (i < n_keys) {
        key_hi[key_slot[i]] = hi[i];
        key_lo[key_slot[i]] = lo[i];
    }
    if (i < n) {
        const int c = cell[i];
        vstore3(vload3(c, cell_sum) + vload3(i, add_sum), c, cell_sum);
        cell_count[c] += add_count[i];
    }
}

/* The slot of record k's block (bu, bv): the known one when it is the block of the pair's own
 * cell (own_slot: the request kernel's, or found here), else a hash search. */
inline int sdrc_block_slot(__global const uint *key_hi, __global const uint *key_lo, uint mask,
                           int k, uint bkey, uint own_key, int own_slot)
{
    return bkey == own_key ? own_slot : sdrc_find(key_hi, key_lo, mask, (uint)k + 1u, bkey);
}

/* Accumulate cell (iu, iv) of the block in slot s with weight w into (acc, wsum): its radiance sum
 * into acc and its sample count into wsum, both weighted by w. */
inline void sdrc_bilinear_tap(__global const float *cell_sum, __global const int *cell_count,
                              int s, uint iu, uint iv, float w, float3 *acc, float *wsum)
{
    if (s < 0 || w <= 0.0f) return;
    const int c = SDRC_BLOCK_CELLS * s + sdrc_sub(iu, iv);
    const int n = cell_count[c];
    if (n <= 0) return;
    *acc += w * vload3(c, cell_sum);
    *wsum += w * (float)n;
}

/* Record k's estimate of the radiance from d (false: none of the cells read holds a sample).
 * own_slot: the slot of the block of d's own cell (SDRC_SLOT_UNKNOWN: search it). bilinear: the
 * samples of the 2 x 2 cells whose centres bracket d's octahedral position (indices clamped at the
 * map's border), each cell's weighted by the bilinear hat at d: sum_c w_c S_c / sum_c w_c n_c (S_c
 * and n_c the cell's radiance sum and count; a tent-kernel regression, so a cell of few samples
 * weighs less than a full one). Else the mean of d's own cell. */
inline int sdrc_record_radiance(__global const uint *key_hi, __global const uint *key_lo,
                                uint mask, __global const float *cell_sum,
                                __global const int *cell_count, int k, int res, float3 d,
                                int own_slot, int bilinear, float3 *L)
{
    const float2 x = sdrc_octahedral(d, res);
    const uint c = sdrc_cell_at(x, res), iu = c >> 16, iv = c & 0xFFFFu;
    const uint own_key = sdrc_block_key(iu, iv);
    if (own_slot < 0) own_slot = sdrc_find(key_hi, key_lo, mask, (uint)k + 1u, own_key);
    float3 acc = (float3)(0.0f);
    float wsum = 0.0f;
    if (!bilinear) {
        sdrc_bilinear_tap(cell_sum, cell_count, own_slot, iu, iv, 1.0f, &acc, &wsum);
    } else {
        const float fx = x.x - 0.5f, fy = x.y - 0.5f;
        const float x0 = floor(fx), y0 = floor(fy);
        const float tx = fx - x0, ty = fy - y0;
        const uint u0 = (uint)clamp((int)x0, 0, res - 1), u1 = (uint)clamp((int)x0 + 1, 0, res - 1);
        const uint v0 = (uint)clamp((int)y0, 0, res - 1), v1 = (uint)clamp((int)y0 + 1, 0, res - 1);
        const uint k00 = sdrc_block_key(u0, v0), k10 = sdrc_block_key(u1, v0);
        const uint k01 = sdrc_block_key(u0, v1), k11 = sdrc_block_key(u1, v1);
        const int s00 = sdrc_block_slot(key_hi, key_lo, mask, k, k00, own_key, own_slot);
        const int s10 = k10 == k00 ? s00
                                   : sdrc_block_slot(key_hi, key_lo, mask, k, k10, own_key, own_slot);
        const int s01 = k01 == k00 ? s00
                                   : sdrc_block_slot(key_hi, key_lo, mask, k, k01, own_key, own_slot);
        const int s11 = k11 == k10 ? s10 : k11 == k01 ? s01
                                   : sdrc_block_slot(key_hi, key_lo, mask, k, k11, own_key, own_slot);
        sdrc_bilinear_tap(cell_sum, cell_count, s00, u0, v0, (1.0f - tx) * (1.0f - ty), &acc, &wsum);
        sdrc_bilinear_tap(cell_sum, cell_count, s10, u1, v0, tx * (1.0f - ty), &acc, &wsum);
        sdrc_bilinear_tap(cell_sum, cell_count, s01, u0, v1, (1.0f - tx) * ty, &acc, &wsum);
        sdrc_bilinear_tap(cell_sum, cell_count, s11, u1, v1, tx * ty, &acc, &wsum);
    }
    if (!(wsum > 0.0f)) return 0;
    *L = acc / wsum;
    return 1;
}

__kernel void sdrc_shade(SCENE_PARAMS, const int n_wave, const int n_dirs, SDRC_PIXEL_PARAMS,
                         __global const float *cell_sum, __global const int *cell_count,
                         const uint seed_lo, const uint seed_hi, const int max_depth,
                         const int n_split, const int n_light,
                         const int max_pairs, __global const float *item_dir,
                         __global const float *item_wt, __global const int *item_slot,
                         const int slots_valid, const int bilinear,
                         __global float *out, __global uint *rays, __global int *stats)
{
    const int w = get_global_id(0);
    if (w >= n_wave) return;
    SCENE_MAKE(S);
    const int px = wave_pixel[w];
    float3 acc = (float3)(0.0f);
    uint n_rays = 0;
    int lookups = 0, answered = 0, fallbacks = 0;
    const int mi = material[px];
    if (mi >= 0 && S.materials[mi].lobe != LOBE_NONE) {
        const float3 p = vload3(px, pos), gn = vload3(px, ng);
        const frame_t f = frame_from_normal(vload3(px, ns));
        const float3 wo = frame_to_local(f, vload3(px, wo_world));
        const float scale = S.eps * (1.0f + fmax(fabs(p.x), fmax(fabs(p.y), fabs(p.z))));
        for (int j = 0; j < n_dirs && wo.z > 0.0f; ++j) {
            /* the request kernel's lobe sample of item (w, j), and the slots it found */
            const size_t item = (size_t)w * (size_t)n_dirs + (size_t)j;
            const float3 d = sdrc_get3(item, item_dir);
            if (d.x == 0.0f && d.y == 0.0f && d.z == 0.0f) continue;
            const float3 wt = sdrc_get3(item, item_wt);
            __global const int *slot_of = item_slot + item * (size_t)max_pairs;
            float3 num = (float3)(0.0f);
            float den = 0.0f;
            for (int q = pair_start[w]; q < pair_start[w + 1]; ++q) {
                const int k = pair_rec[q];
                if (dot(d, vload3(k, rec_ng)) <= 1e-4f) continue;
                ++lookups;
                /* a slot found before the fill still holds its key (the table only gains
                 * keys unless it was rebuilt); an absent or unvisited one is searched again */
                const int s = slots_valid && q - pair_start[w] < max_pairs
                                  ? slot_of[q - pair_start[w]] : SDRC_SLOT_UNKNOWN;
                float3 Lk;
                if (!sdrc_record_radiance(key_hi, key_lo, mask, cell_sum, cell_count, k,
                                          rec_res[k], d, s, bilinear, &Lk))
                    continue;
                ++answered;
                const float wk = pair_w[q];
                num += wk * Lk;
                den += wk;
            }
            float3 L;
            if (den > 0.0f) {
                L = num / den;
            } else {
                rng_t r = rng_make(seed_lo, seed_hi, (uint)px, PURPOSE_SDRC_FALLBACK, (uint)j);
                const pt_sample_t ps = pt_trace_split(&S, p + scale * gn, d, &r, max_depth,
                                                      n_split, n_light, &n_rays);
                L = ps.direct + ps.indirect;
                ++fallbacks;
            }
            acc += wt * L;
        }
    }
    vstore3(n_dirs > 0 ? acc / (float)n_dirs : acc, px, out);
    rays[px] = n_rays;
    stats[3 * w] = lookups;
    stats[3 * w + 1] = answered;
    stats[3 * w + 2] = fallbacks;
}

/* The lookup alone, for tests and tools: cell, block slot (-1: absent), count and mean of the
 * cell of direction q_dir[i] in record q_rec[i], and the record's bilinear estimate (interp; zero
 * and interp_ok 0 when none of its cells holds a sample). */
__kernel void sdrc_lookup(const int n, __global const int *q_rec, __global const float *q_dir,
                          __global const int *rec_res, __global const uint *key_hi,
                          __global const uint *key_lo, const uint mask,
                          __global const float *cell_sum, __global const int *cell_count,
                          __global uint *cell, __global int *slot, __global float *mean,
                          __global int *count, __global float *interp, __global int *interp_ok)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const int k = q_rec[i];
    const float3 d = vload3(i, q_dir);
    const uint c = sdrc_cell(d, rec_res[k]);
    const uint iu = c >> 16, iv = c & 0xFFFFu;
    const int s = sdrc_find(key_hi, key_lo, mask, (uint)k + 1u, sdrc_block_key(iu, iv));
    const int ci = SDRC_BLOCK_CELLS * s + sdrc_sub(iu, iv);
    const int cnt = s >= 0 ? cell_count[ci] : 0;
    cell[i] = c;
    slot[i] = s;
    count[i] = cnt;
    vstore3(cnt > 0 ? vload3(ci, cell_sum) / (float)cnt : (float3)(0.0f), i, mean);
    float3 L = (float3)(0.0f);
    interp_ok[i] = sdrc_record_radiance(key_hi, key_lo, mask, cell_sum, cell_count, k,
                                        rec_res[k], d, SDRC_SLOT_UNKNOWN, 1, &L);
    vstore3(L, i, interp);
}
