/* Light records and light sampling: area lights (emissive triangles, sampled by area), point and
 * spot lights, and the environment (constant, or a lat-long map sampled by its luminance).
 *
 * light_t is mirrored by pyclrender.integrators.device_scene.LIGHT_DTYPE (a test asserts the layout).
 * One light is chosen by the `pmf` of each record (proportional to an estimate of its power);
 * within an area light a triangle is chosen by area, so a point's area density is pmf / area.
 *
 * Lat-long convention (Mitsuba 3's): map coordinates u = atan2(d.x, -d.z) / (2 pi) mod 1,
 * v = acos(d.y) / pi, row 0 at the top (v = 0, +y); the map is read texel by texel (no
 * filtering) so that its sampling pdf is exact. pyclrender.integrators.envmap_sampling mirrors this.
 */
#ifndef PYCLRENDER_LIGHTS_H
#define PYCLRENDER_LIGHTS_H

#define LIGHT_AREA 0
#define LIGHT_POINT 1
#define LIGHT_SPOT 2
#define LIGHT_ENV 3

#define LIGHTS_PI 3.14159265358979323846f

typedef struct {
    float radiance[4];   /* area: emitted radiance; point/spot: intensity; env: constant * scale */
    float position[4];   /* point, spot; a sphere light (area): centre and radius (else 0) */
    float direction[4];  /* spot axis (unit) */
    float cos_cutoff;    /* spot: no light beyond this cone */
    float cos_beam;      /* spot: full intensity inside this cone */
    int kind;            /* LIGHT_* */
    int first;           /* area: first entry of its triangles in light_prims / light_prim_cdf */
    int count;           /* area: number of triangles */
    float area;          /* area: total area */
    float pmf;           /* probability of choosing this light for next-event estimation */
    int cdf_first;       /* area: first of its count + 1 entries in light_prim_cdf */
} light_t;               /* 80 bytes */

inline float3 light_rgb(__global const light_t *l)
{
    return (float3)(l->radiance[0], l->radiance[1], l->radiance[2]);
}

/* First index i in [0, n) with cdf[i + 1] > u, for an increasing cdf of n + 1 entries
 * (cdf[0] = 0, cdf[n] = 1): the bin that u falls in. Zero-width bins are never returned. */
inline int cdf_find(__global const float *cdf, int n, float u)
{
    int lo = 0, hi = n - 1;
    while (lo < hi) {
        const int mid = (lo + hi) / 2;
        if (cdf[mid + 1] > u) hi = mid; else lo = mid + 1;
    }
    return lo;
}

/* Mitsuba 3's spot falloff: 1 inside the beam, then linear in the angle down to 0 at the cutoff
 * (Mitsuba 0.6 used a smoothstep; Mitsuba 3's spot.cpp is linear). */
inline float spot_falloff(__global const light_t *l, float3 to_point)
{
    const float3 axis = (float3)(l->direction[0], l->direction[1], l->direction[2]);
    const float c = dot(axis, to_point);
    if (c <= l->cos_cutoff) return 0.0f;
    if (c >= l->cos_beam) return 1.0f;
    const float cutoff = acos(l->cos_cutoff), beam = acos(l->cos_beam);
    return clamp((cutoff - acos(c)) / (cutoff - beam), 0.0f, 1.0f);
}

/* Direction (unit, world) -> lat-long texel; rot maps world to map space (row-major 3x3). */
inline float3 env_to_map(__global const float *rot, float3 d)
{
    return (float3)(rot[0] * d.x + rot[1] * d.y + rot[2] * d.z,
                    rot[3] * d.x + rot[4] * d.y + rot[5] * d.z,
                    rot[6] * d.x + rot[7] * d.y + rot[8] * d.z);
}

inline float3 env_from_map(__global const float *rot, float3 m)
{   /* the transpose: rot is a rotation */
    return (float3)(rot[0] * m.x + rot[3] * m.y + rot[6] * m.z,
                    rot[1] * m.x + rot[4] * m.y + rot[7] * m.z,
                    rot[2] * m.x + rot[5] * m.y + rot[8] * m.z);
}

inline int2 env_texel(float3 m, int w, int h)
{
    float u = atan2(m.x, -m.z) * (0.5f / LIGHTS_PI);
    u = u - floor(u);
    const float v = acos(clamp(m.y, -1.0f, 1.0f)) / LIGHTS_PI;
    return (int2)(min((int)(u * w), w - 1), min((int)(v * h), h - 1));
}

#endif
