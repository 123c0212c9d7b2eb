/* A material as a sampler: the diffuse layer and the glossy lobe of material.h, chosen with
 * probabilities proportional to their albedo weights, the pdf being the mixture of the two (one
 * sample of the balance heuristic over the layers). Local shading frame, conventions of brdf.h. */
#ifndef PYCLRENDER_BSDF_H
#define PYCLRENDER_BSDF_H

#include "brdf.h"
#include "sampling.h"

inline float3 mat_rgb4(const float *v) { return (float3)(v[0], v[1], v[2]); }

/* Probability of sampling the glossy lobe rather than the diffuse layer for the view wo: the
 * lobes' albedos (their reflectances; under a dielectric coating the Fresnel split at wo, as
 * Mitsuba's roughplastic). */
inline float bsdf_glossy_prob(const Material *m, float3 wo)
{
    if (m->lobe == LOBE_NONE) return 0.0f;
    float kd = m->diffuse[0] + m->diffuse[1] + m->diffuse[2];
    float ks = m->specular[0] + m->specular[1] + m->specular[2];
    if (m->fresnel == FRESNEL_DIELECTRIC) {
        const float f = brdf_fresnel_dielectric(wo.z, m->exponent);
        ks *= f;
        kd *= 1.0f - f;
    }
    return (kd + ks) > 0.0f ? ks / (kd + ks) : 0.5f;
}

inline int bsdf_lobe_kind(const Material *m)
{
    return m->lobe == LOBE_PHONG ? SAMPLE_PHONG : (m->lobe == LOBE_WARD ? SAMPLE_WARD : SAMPLE_GGX);
}

inline float bsdf_lobe_param(const Material *m)
{
    return m->lobe == LOBE_PHONG ? m->exponent : m->alpha;
}

/* The glossy lobe alone (0 for LOBE_NONE), above the horizon only. */
inline float3 bsdf_glossy(const Material *m, float3 wi, float3 wo)
{
    if (wi.z <= 0.0f || wo.z <= 0.0f) return (float3)(0.0f);
    const float3 spec = mat_rgb4(m->specular);
    switch (m->lobe) {
    case LOBE_PHONG: return brdf_phong(spec, m->exponent, wi, wo);
    case LOBE_WARD: return brdf_ward(spec, m->alpha, wi, wo);
    case LOBE_GGX: return brdf_ggx(spec, m->alpha, m->fresnel, m->exponent, wi, wo);
    default: return (float3)(0.0f);
    }
}

inline float3 bsdf_diffuse(const Material *m, float3 wi, float3 wo)
{
    if (wi.z <= 0.0f || wo.z <= 0.0f) return (float3)(0.0f);
    return brdf_base(m, wi, wo);
}

inline float bsdf_pdf(const Material *m, float3 wi, float3 wo)
{
    if (wi.z <= 0.0f || wo.z <= 0.0f) return 0.0f;
    const float pg = bsdf_glossy_prob(m, wo);
    float pdf = (1.0f - pg) * pdf_cosine_hemisphere(wi);
    if (pg > 0.0f) pdf += pg * pdf_direction(bsdf_lobe_kind(m), wi, wo, bsdf_lobe_param(m));
    return pdf;
}

/* Sample wi for wo with three uniforms; returns 0 when the sample is to be discarded. */
inline int bsdf_sample(const Material *m, float3 wo, float3 u, float3 *wi, float *pdf)
{
    if (wo.z <= 0.0f) return 0;
    const float pg = bsdf_glossy_prob(m, wo);
    float p;
    if (u.x < pg) *wi = sample_direction(bsdf_lobe_kind(m), (float2)(u.y, u.z), wo,
                                         bsdf_lobe_param(m), &p);
    else *wi = sample_cosine_hemisphere((float2)(u.y, u.z), &p);
    if (!(p > 0.0f) || (*wi).z <= 0.0f) return 0;
    *pdf = bsdf_pdf(m, *wi, wo);
    return *pdf > 0.0f;
}

#endif
