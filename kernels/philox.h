/* Philox4x32-10 counter-based RNG (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3",
 * SC 2011), checked against Random123's known-answer vectors in tests/test_rng.py.
 *
 * Stream convention (DESIGN.md): key = (seed_lo, seed_hi); counter = (sample, block, id_lo, id_hi),
 * where `id` names the stream (pixel, vertex, record), `sample` counts samples in that stream and
 * `block` counts 4-word draws within one sample. Results therefore depend on (seed, id, sample,
 * dimension) only: never on batch size, work-group size or device.
 */
#ifndef PYCLRENDER_PHILOX_H
#define PYCLRENDER_PHILOX_H

#define PHILOX_M0 0xD2511F53u
#define PHILOX_M1 0xCD9E8D57u
#define PHILOX_W0 0x9E3779B9u
#define PHILOX_W1 0xBB67AE85u

inline uint4 philox4x32_round(uint4 c, uint2 k)
{
    uint hi0 = mul_hi(PHILOX_M0, c.x), lo0 = PHILOX_M0 * c.x;
    uint hi1 = mul_hi(PHILOX_M1, c.z), lo1 = PHILOX_M1 * c.z;
    return (uint4)(hi1 ^ c.y ^ k.x, lo1, hi0 ^ c.w ^ k.y, lo0);
}

inline uint4 philox4x32_10(uint4 c, uint2 k)
{
    for (int r = 0; r < 9; ++r) {
        c = philox4x32_round(c, k);
        k.x += PHILOX_W0;
        k.y += PHILOX_W1;
    }
    return philox4x32_round(c, k);
}

/* 24 high bits to a float in [0, 1): exactly representable, never 1.0f. */
inline float u01_from_uint(uint x) { return (float)(x >> 8) * 0x1.0p-24f; }

/* A sequential view of one (seed, id, sample) stream: rng_next() returns its uniforms in order. */
typedef struct {
    uint2 key;
    uint4 ctr;
    uint buf[4];
    int used;
} rng_t;

inline rng_t rng_make(uint seed_lo, uint seed_hi, uint id_lo, uint id_hi, uint sample)
{
    rng_t r;
    r.key = (uint2)(seed_lo, seed_hi);
    r.ctr = (uint4)(sample, 0u, id_lo, id_hi);
    r.buf[0] = r.buf[1] = r.buf[2] = r.buf[3] = 0u;
    r.used = 4;
    return r;
}

inline float rng_next(rng_t *r)
{
    if (r->used == 4) {
        uint4 v = philox4x32_10(r->ctr, r->key);
        r->buf[0] = v.x; r->buf[1] = v.y; r->buf[2] = v.z; r->buf[3] = v.w;
        r->ctr.y += 1u;
        r->used = 0;
    }
    return u01_from_uint(r->buf[r->used++]);
}

inline float2 rng_next2(rng_t *r)
{
    float a = rng_next(r);
    float b = rng_next(r);
    return (float2)(a, b);
}

#endif
