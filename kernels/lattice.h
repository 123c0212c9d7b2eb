/* Randomly shifted rank-1 lattices (pyclrender/core/lattice.py chooses the generator and holds
 * the numpy reference): point j of n is (j / n, (j g mod n) / n) plus the shift, wrapped. Each
 * point alone is uniform on the unit square when the shift is, and a point set covers the square
 * evenly (one point in each of the n columns and n rows). */
#ifndef PYCLRENDER_LATTICE_H
#define PYCLRENDER_LATTICE_H

inline float2 lattice_point(uint j, uint n, uint g, float2 shift)
{
    const float below_one = 0x1.fffffep-1f;
    const float a = (float)j / (float)n + shift.x;
    const float b = (float)(uint)(((ulong)j * (ulong)g) % (ulong)n) / (float)n + shift.y;
    return (float2)(fmin(a - floor(a), below_one), fmin(b - floor(b), below_one));
}

#endif
