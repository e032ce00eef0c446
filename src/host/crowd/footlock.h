/* footlock: planted feet for generated motions. A sampled motion's root path and its legs
 * come out of the pose GP separately (the root velocity is one pose column among the
 * others), so where the sampler moves them a little apart, a foot that should stand still
 * slides. Foot locking moves the root so that every foot in ground contact stays where it
 * is. Owner: crowd (footlock.h, footlock.c; used by crowd.c, gpdm crowd --foot-lock).
 *
 * CONTACT. Foot joint j (lfoot, ltoes, rfoot, rtoes - the CMU names - or LeftFoot,
 * LeftToeBase, RightFoot, RightToeBase, case-insensitive; those the skeleton has) is in
 * contact over the frame pair (t-1, t) when its height is within contact_m of its own
 * lowest height in the motion in both frames: the same rule as quality.h's foot-skate
 * measure and its 3 cm band by default (a wider band, 4 cm, also locks the frames of
 * heel strike and toe-off and moved 07_01's skate ratio from 1.54 to 1.76; 2 cm: 1.77).
 *
 * CORRECTION. With P_t the feet in contact over (t-1, t), d_j(t) the horizontal (x, z)
 * step of foot j from t-1 to t in world space and h_j its mean height over the pair above
 * its lowest, the root moves by
 *     delta_t = - sum_{j in P_t} w_j d_j(t) / sum w_j,   w_j = 1 / (h_j + 5 mm)
 * (0 when P_t is empty: swing, flight): the weighted mean contact foot stays exactly in
 * place (every joint moves with the root), and the foot nearest the ground - the planted
 * one, when a heel lifts or the other foot lands - counts most (07_01 / 07_02 skate ratio
 * x1.085 / x1.35 with the plain mean, x1.05 / x1.30 weighted).
 * delta is low-passed over time (Gaussian, sd smooth frames, truncated at 3 sd, renormalised
 * at the ends) so that contacts starting and ending do not jolt the root, and summed:
 *     offset_0 = 0, offset_t = offset_{t-1} + delta~_t      (metres, x and z)
 * The agent's travel then comes from its legs, as a person's does. The caller adds offset_t
 * to the root translation of frame t (rotated with the agent's heading); crowd.c does it
 * before placing the agents, so the placement's spacing guarantee holds for the locked
 * paths.
 *
 * Vertical positions and the legs' joint angles are not changed. */
#ifndef GPDM_CROWD_FOOTLOCK_H
#define GPDM_CROWD_FOOTLOCK_H

#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

#define GPDM_FOOTLOCK_NFEET     4
#define GPDM_FOOTLOCK_CONTACT_M 0.03 /* contact band above a foot's lowest height, metres */
#define GPDM_FOOTLOCK_SMOOTH    1.0  /* sd of the correction's low-pass, frames (docs/variety.md) */

typedef struct gpdm_footlock_opts {
    double contact_m; /* > 0 (default GPDM_FOOTLOCK_CONTACT_M) */
    double smooth;    /* >= 0 frames; 0: no low-pass (default GPDM_FOOTLOCK_SMOOTH) */
} gpdm_footlock_opts;

void gpdm_footlock_opts_init(gpdm_footlock_opts *o /* OUT */);

/* The foot joints of s (up to GPDM_FOOTLOCK_NFEET indices, in the order lfoot, ltoes,
 * rfoot, rtoes; missing ones left out). Returns how many were found. */
int gpdm_footlock_feet(const gpdm_skel *s, int feet[GPDM_FOOTLOCK_NFEET] /* OUT */);

/* What the lock did to one motion. */
typedef struct gpdm_footlock_stat {
    int contact_pairs; /* frame pairs with at least one foot in contact */
    double max_offset_m; /* largest |offset_t| */
    double slide_before; /* mean horizontal speed of the contact feet before (m/s) */
} gpdm_footlock_stat;

/* The root offsets (nframes x 2: x, z, metres, frame-major) that lock the feet of motion
 * mot on skeleton s (unit_m metres per file unit > 0). A skeleton without feet, or a motion
 * of fewer than 2 frames, gives zero offsets. stat may be NULL. GPDM_ERR_INVALID on bad
 * arguments or options, GPDM_ERR_NOMEM. */
int gpdm_footlock_offsets(const gpdm_skel *s, const gpdm_motion *mot, double unit_m,
                          const gpdm_footlock_opts *o, double *offset /* OUT nframes x 2 */,
                          gpdm_footlock_stat *stat /* OUT, may be NULL */, gpdm_err *err);

#endif
