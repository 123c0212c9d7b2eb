/* Direction sampling with pdfs w.r.t. solid angle; numpy mirror in pyclrender/core/sampling.py.
 *
 * Conventions (shared with the BRDFs): local shading frame with z = normal; wo points to the
 * viewer and wi to the light, both away from the surface; reflect(wo) = (-wo.x, -wo.y, wo.z).
 * Every sampler is a pure function of two uniforms u in [0, 1)^2 and returns a unit direction and
 * its pdf; the pdf_* function of the same routine gives the same density for any direction, so
 * pdf(sample) is consistent for MIS. A returned pdf of 0 marks a sample to discard. Samplers of
 * lobes (Phong, Ward, GGX) may return directions below the surface: the caller discards those;
 * their pdfs are densities over the whole sphere and integrate to 1 there.
 */
#ifndef PYCLRENDER_SAMPLING_H
#define PYCLRENDER_SAMPLING_H

#include "frame.h"

#define SAMPLING_PI 3.14159265358979323846f
#define SAMPLING_INV_PI 0.31830988618379067154f

/* Kind ids of sample_direction / pdf_direction; pyclrender.core.sampling.KINDS mirrors them. */
#define SAMPLE_UNIFORM_SPHERE 0
#define SAMPLE_COSINE_HEMISPHERE 1
#define SAMPLE_PHONG 2
#define SAMPLE_WARD 3
#define SAMPLE_GGX 4
#define SAMPLE_CONE 5

inline float3 reflect_local(float3 wo) { return (float3)(-wo.x, -wo.y, wo.z); }

/* w mirrored about the unit vector h. */
inline float3 reflect_about(float3 w, float3 h) { return 2.0f * dot(w, h) * h - w; }

/* ---- uniform sphere: pdf 1 / (4 pi) ---------------------------------------------------------- */

inline float pdf_uniform_sphere(void) { return 0.25f * SAMPLING_INV_PI; }

inline float3 sample_uniform_sphere(float2 u, float *pdf)
{
    const float z = 1.0f - 2.0f * u.x;
    /* sqrt(1 - z^2) = 2 sqrt(u (1 - u)): no cancellation at the poles */
    const float r = 2.0f * sqrt(u.x * (1.0f - u.x));
    const float phi = 2.0f * SAMPLING_PI * u.y;
    *pdf = pdf_uniform_sphere();
    return (float3)(r * cos(phi), r * sin(phi), z);
}

/* ---- cosine hemisphere around z: pdf cos(theta) / pi (Malley's method) ----------------------- */

inline float pdf_cosine_hemisphere(float3 w) { return w.z > 0.0f ? w.z * SAMPLING_INV_PI : 0.0f; }

inline float3 sample_cosine_hemisphere(float2 u, float *pdf)
{
    const float r = sqrt(u.x);
    const float z = sqrt(1.0f - u.x); /* > 0 since u.x < 1 */
    const float phi = 2.0f * SAMPLING_PI * u.y;
    *pdf = z * SAMPLING_INV_PI;
    return (float3)(r * cos(phi), r * sin(phi), z);
}

/* ---- normalized modified Phong lobe: pdf (n + 1) / (2 pi) cos^n(alpha) around a unit axis ---- */

inline float pdf_phong_lobe(float3 w, float3 axis, float n)
{
    const float c = dot(w, axis);
    return c > 0.0f ? (n + 1.0f) * 0.5f * SAMPLING_INV_PI * pow(c, n) : 0.0f;
}

inline float3 sample_phong_lobe(float2 u, float3 axis, float n, float *pdf)
{
    /* cos(alpha) = u'^(1 / (n + 1)) with u' = 1 - u in (0, 1]; through its log (log1p: exact
     * for small u) so that sin^2 = -expm1(2 log cos) keeps its precision near the axis. */
    const float log_c = log1p(-u.x) / (n + 1.0f);
    const float c = exp(log_c);
    const float s = sqrt(max(0.0f, -expm1(2.0f * log_c)));
    const float phi = 2.0f * SAMPLING_PI * u.y;
    *pdf = (n + 1.0f) * 0.5f * SAMPLING_INV_PI * exp(n * log_c);
    return frame_to_world(frame_from_normal(axis), (float3)(s * cos(phi), s * sin(phi), c));
}

/* The Phong lobe of the BRDF: around the mirror direction of wo. */
inline float pdf_phong(float3 wi, float3 wo, float n)
{
    return pdf_phong_lobe(wi, reflect_local(wo), n);
}

inline float3 sample_phong(float2 u, float3 wo, float n, float *pdf)
{
    return sample_phong_lobe(u, reflect_local(wo), n, pdf);
}

/* ---- half-vector helpers --------------------------------------------------------------------- */

/* The half vector of (wo, wi) in the upper hemisphere, or 0 when wi = -wo (no half vector). */
inline float3 half_vector_up(float3 wo, float3 wi)
{
    const float3 hv = wo + wi;
    const float l2 = dot(hv, hv);
    if (!(l2 > 0.0f)) return (float3)(0.0f);
    const float3 h = hv / sqrt(l2);
    return h.z < 0.0f ? -h : h;
}

/* ---- isotropic Ward: Walter 2005, "Notes on the Ward BRDF", half-vector sampling ------------- */

/* p_h(h) = exp(-tan^2(theta_h) / alpha^2) / (pi alpha^2 cos^3(theta_h)) for h.z > 0. */
inline float ward_half_pdf(float3 h, float alpha)
{
    if (!(h.z > 0.0f)) return 0.0f;
    const float a2 = alpha * alpha, c2 = h.z * h.z;
    const float tan2 = (h.x * h.x + h.y * h.y) / c2;
    return exp(-tan2 / a2) / (SAMPLING_PI * a2 * c2 * h.z);
}

inline float pdf_ward(float3 wi, float3 wo, float alpha)
{
    const float3 h = half_vector_up(wo, wi);
    const float oh = fabs(dot(wo, h));
    return oh > 0.0f ? ward_half_pdf(h, alpha) / (4.0f * oh) : 0.0f;
}

inline float3 sample_ward(float2 u, float3 wo, float alpha, float *pdf)
{
    const float a2 = alpha * alpha;
    const float up = 1.0f - u.x; /* in (0, 1]: log finite */
    const float tan2 = -a2 * log1p(-u.x);
    const float cos_h = 1.0f / sqrt(1.0f + tan2);
    const float sin_h = sqrt(tan2) * cos_h;
    const float phi = 2.0f * SAMPLING_PI * u.y;
    const float3 h = (float3)(sin_h * cos(phi), sin_h * sin(phi), cos_h);
    const float oh = dot(wo, h);
    /* exp(-tan^2 / alpha^2) is up itself */
    const float p_h = up / (SAMPLING_PI * a2 * cos_h * cos_h * cos_h);
    *pdf = fabs(oh) > 0.0f ? p_h / (4.0f * fabs(oh)) : 0.0f;
    return reflect_about(wo, h);
}

/* ---- GGX / Trowbridge-Reitz, isotropic alpha ------------------------------------------------- */

/* D(h) = alpha^2 / (pi ((alpha^2 - 1) cos^2 + 1)^2), the bracket written alpha^2 cos^2 + sin^2 so
 * that sharp lobes (alpha ~ 0.05) do not lose it to cancellation. */
inline float ggx_d(float3 h, float alpha)
{
    if (!(h.z > 0.0f)) return 0.0f;
    const float a2 = alpha * alpha;
    const float k = h.x * h.x + h.y * h.y + a2 * h.z * h.z;
    return a2 / (SAMPLING_PI * k * k);
}

/* Smith G1(w) = 2 / (1 + sqrt(1 + alpha^2 tan^2 theta)), multiplied through by w.z. */
inline float ggx_g1(float3 w, float alpha)
{
    if (!(w.z > 0.0f)) return 0.0f;
    const float a2 = alpha * alpha;
    return 2.0f * w.z / (w.z + sqrt(w.z * w.z + a2 * (w.x * w.x + w.y * w.y)));
}

/* pdf(wi) = D_wo(h) / (4 wo.h) = G1(wo) D(h) / (4 wo.z); wo.h >= 0 holds for h = unit(wo + wi). */
inline float pdf_ggx(float3 wi, float3 wo, float alpha)
{
    if (!(wo.z > 0.0f)) return 0.0f;
    const float3 hv = wo + wi;
    const float l2 = dot(hv, hv);
    if (!(l2 > 0.0f)) return 0.0f;
    const float3 h = hv / sqrt(l2);
    return ggx_g1(wo, alpha) * ggx_d(h, alpha) / (4.0f * wo.z);
}

/* A visible normal for wo.z > 0: Heitz 2018, "Sampling the GGX Distribution of Visible Normals",
 * JCGT 7(4), listing 1 (isotropic alpha). */
inline float3 sample_ggx_visible_normal(float2 u, float3 wo, float alpha)
{
    const float3 vh = normalize((float3)(alpha * wo.x, alpha * wo.y, wo.z));
    const float lensq = vh.x * vh.x + vh.y * vh.y;
    const float3 t1 = lensq > 0.0f ? (float3)(-vh.y, vh.x, 0.0f) / sqrt(lensq)
                                   : (float3)(1.0f, 0.0f, 0.0f);
    const float3 t2 = cross(vh, t1);
    const float r = sqrt(u.x);
    const float phi = 2.0f * SAMPLING_PI * u.y;
    const float p1 = r * cos(phi);
    const float s = 0.5f * (1.0f + vh.z);
    const float p2 = (1.0f - s) * sqrt(max(0.0f, 1.0f - p1 * p1)) + s * r * sin(phi);
    const float3 nh = p1 * t1 + p2 * t2 + sqrt(max(0.0f, 1.0f - p1 * p1 - p2 * p2)) * vh;
    return normalize((float3)(alpha * nh.x, alpha * nh.y, max(0.0f, nh.z)));
}

inline float3 sample_ggx(float2 u, float3 wo, float alpha, float *pdf)
{
    const float3 h = sample_ggx_visible_normal(u, wo, alpha);
    const float3 wi = reflect_about(wo, h);
    *pdf = wo.z > 0.0f ? ggx_g1(wo, alpha) * ggx_d(h, alpha) / (4.0f * wo.z) : 0.0f;
    return wi;
}

/* ---- uniform cone around z of half-angle theta_max, param = 1 - cos(theta_max) in (0, 2] ------
 * (the solid angle a sphere subtends). 1 - cos theta = (x^2 + y^2) / (1 + z) for unit w keeps
 * full precision for the tiny cones of small, distant lights, where 1 - z cancels. */

inline float cone_one_minus_cos(float3 w)
{
    return w.z > 0.0f ? (w.x * w.x + w.y * w.y) / (1.0f + w.z) : 1.0f - w.z;
}

inline float pdf_cone(float3 w, float omc)
{
    return cone_one_minus_cos(w) <= omc ? 0.5f * SAMPLING_INV_PI / omc : 0.0f;
}

inline float3 sample_cone(float2 u, float omc, float *pdf)
{
    const float t = u.x * omc;                          /* 1 - cos theta */
    const float z = 1.0f - t;
    const float r = sqrt(fmax(0.0f, t * (2.0f - t)));   /* sin theta */
    const float phi = 2.0f * SAMPLING_PI * u.y;
    *pdf = 0.5f * SAMPLING_INV_PI / omc;
    return (float3)(r * cos(phi), r * sin(phi), z);
}

/* ---- dispatch by kind (param: Phong exponent, Ward or GGX alpha, cone 1 - cos; else unused) -- */

inline float3 sample_direction(int kind, float2 u, float3 wo, float param, float *pdf)
{
    switch (kind) {
    case SAMPLE_UNIFORM_SPHERE: return sample_uniform_sphere(u, pdf);
    case SAMPLE_COSINE_HEMISPHERE: return sample_cosine_hemisphere(u, pdf);
    case SAMPLE_PHONG: return sample_phong(u, wo, param, pdf);
    case SAMPLE_WARD: return sample_ward(u, wo, param, pdf);
    case SAMPLE_GGX: return sample_ggx(u, wo, param, pdf);
    case SAMPLE_CONE: return sample_cone(u, param, pdf);
    default: *pdf = 0.0f; return (float3)(0.0f);
    }
}

inline float pdf_direction(int kind, float3 wi, float3 wo, float param)
{
    switch (kind) {
    case SAMPLE_UNIFORM_SPHERE: return pdf_uniform_sphere();
    case SAMPLE_COSINE_HEMISPHERE: return pdf_cosine_hemisphere(wi);
    case SAMPLE_PHONG: return pdf_phong(wi, wo, param);
    case SAMPLE_WARD: return pdf_ward(wi, wo, param);
    case SAMPLE_GGX: return pdf_ggx(wi, wo, param);
    case SAMPLE_CONE: return pdf_cone(wi, param);
    default: return 0.0f;
    }
}

#endif
