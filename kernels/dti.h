/* The run-time light record of animation relighting (kernels/dti.cl), mirrored by
 * pyclrender.animation.lights.LIGHT_DTYPE; a test asserts the layout on every device. */
#ifndef PYCLRENDER_DTI_H
#define PYCLRENDER_DTI_H

#define DTI_LIGHT_AREA 0
#define DTI_LIGHT_POINT 1
#define DTI_LIGHT_SPOT 2

typedef struct {
    float position[4];
    float direction[4];   /* spot axis; the side an area light emits to */
    float color[4];       /* intensity (point, spot) or radiance (area) */
    float edge_u[4];      /* area: half-size edge vectors */
    float edge_v[4];
    float cos_cutoff;
    float cos_beam;
    int kind;
    int samples;          /* area: a samples x samples grid of cell centres */
} dti_light_t;            /* 96 bytes */

#endif
