/* Orthonormal shading frames from a unit normal.
 *
 * Duff, Burgess, Christensen, Hery, Kensler, Liani, Villemin, "Building an Orthonormal Basis,
 * Revisited", JCGT 6(1), 2017, listing 3: branchless, with the sign of n.z taken by copysign so
 * that both poles are handled (Frisvad's 2012 version breaks down near n = (0, 0, -1)).
 * The numpy mirror is pyclrender/core/frame.py. Frames live in private memory only.
 */
#ifndef PYCLRENDER_FRAME_H
#define PYCLRENDER_FRAME_H

typedef struct {
    float3 t; /* tangent */
    float3 b; /* bitangent */
    float3 n; /* normal: the local z axis */
} frame_t;

inline frame_t frame_from_normal(float3 n)
{
    const float s = copysign(1.0f, n.z);
    const float a = -1.0f / (s + n.z);
    const float c = n.x * n.y * a;
    frame_t f;
    f.t = (float3)(1.0f + s * n.x * n.x * a, s * c, -s * n.x);
    f.b = (float3)(c, s + n.y * n.y * a, -n.y);
    f.n = n;
    return f;
}

/* World direction -> coordinates in the frame (z along the normal). */
inline float3 frame_to_local(frame_t f, float3 v)
{
    return (float3)(dot(v, f.t), dot(v, f.b), dot(v, f.n));
}

/* Coordinates in the frame -> world direction. */
inline float3 frame_to_world(frame_t f, float3 v)
{
    return v.x * f.t + v.y * f.b + v.z * f.n;
}

#endif
