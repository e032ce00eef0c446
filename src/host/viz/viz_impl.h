/* viz_impl: helpers shared inside the viz_* files (not part of the public API). */
#ifndef GPDM_VIZ_IMPL_H
#define GPDM_VIZ_IMPL_H

#include "viz/viz.h"

#define M_PI_VIZ 3.14159265358979323846

/* 1, 2 or 5 times a power of ten, >= x (x > 0). */
double gpdm_viz_nice_step(double x);

#endif
