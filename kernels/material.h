/* The Material record shared by host and device: one BRDF = diffuse/pi + one glossy lobe.
 *
 * Mirrored on the host by pyclrender.core.material.MATERIAL_DTYPE; tests/test_material.py asserts
 * that the sizes and field offsets agree on every device. Only 4-byte fields, so there is no
 * padding and no float3 (which would be 16 bytes in a buffer).
 */
#ifndef PYCLRENDER_MATERIAL_H
#define PYCLRENDER_MATERIAL_H

#define LOBE_NONE 0
#define LOBE_PHONG 1
#define LOBE_WARD 2
#define LOBE_GGX 3

#define FRESNEL_NONE 0
#define FRESNEL_SCHLICK 1
#define FRESNEL_DIELECTRIC 2  /* GGX only: a dielectric coating (Mitsuba's roughplastic), below */

typedef struct {
    float diffuse[4];   /* rgb albedo of the Lambert layer (4th unused) */
    float specular[4];  /* rgb: Phong ks, Ward rho_s, GGX reflectance (Schlick F0) */
    float exponent;     /* modified Phong exponent; FRESNEL_DIELECTRIC: the coating's eta */
    float alpha;        /* Ward / GGX roughness */
    int lobe;           /* LOBE_NONE 0, LOBE_PHONG 1, LOBE_WARD 2, LOBE_GGX 3 */
    int fresnel;        /* FRESNEL_NONE 0, FRESNEL_SCHLICK 1, FRESNEL_DIELECTRIC 2 (GGX only) */
} Material;             /* 48 bytes */

/* FRESNEL_DIELECTRIC is Mitsuba's roughplastic: a GGX interface of relative index eta (exact
 * dielectric Fresnel, tinted by specular) over a Lambertian base seen through it,
 *     f = specular F(wi.h) D G2 / (4 cos_i cos_o) + diffuse / pi (1 - F(cos_i)) (1 - F(cos_o)),
 * where diffuse already holds kd / ((1 - Fdr) eta^2), Fdr being the base's internal
 * reflectance (pyclrender.core.material.roughplastic). Mitsuba uses the rough interface's
 * transmittance for 1 - F(cos); the smooth one used here agrees closely for alpha <= 0.1. */

#endif
