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
 * Vertical positions and the legs' joint angles are not changed by this stage.
 *
 * LEGS (gpdm_footlock_legs, footlock_legs.c). Moving the root keeps the weighted mean of
 * the contact feet still; with both feet down (double support) or a heel turning about the
 * toes, each foot can still slide relative to that mean. The second stage plants each
 * foot through its own leg, on the final BVH motion (metres, world frame):
 *   - the leg: ankle = the foot joint that is not a toe (lfoot / LeftFoot), knee = its
 *     parent, hip = the knee's parent (not the root); each with three rotation channels
 *     (any order; the BVH rule M = R(c1) R(c2) R(c3));
 *   - its contact: the ankle within contact_m of its lowest height (as above); per run of
 *     contact frames (two or more) the anchor is the weighted mean of the ankle's
 *     horizontal positions over the run (weights 1 / (h + 5 mm)), and the leg's correction
 *     d_t = anchor - position. The toes are not anchored of their own: they follow the
 *     ankle, the foot keeping its orientation (anchoring the toes too, weighted with the
 *     ankle, switched anchors as the heel rose: on 8 demo walkers of 07_01 jitter x1.57 of
 *     the source against x1.21 with the ankle alone, both before the low-pass);
 *   - outside contact, d eases from the contact's edge value to 0 over ease_s seconds
 *     (raised cosine); a gap shorter than twice that blends the two edges linearly, so the
 *     swing carries the foot from one anchor to the next; then d is low-passed (Gaussian,
 *     sd legs_smooth frames, as the root stage; 07_01 demo walkers: sd 0 / 1 / 1.5 / 2 gave
 *     jitter x1.21 / 1.07 / 1.00 / 0.97 and skate x0.43 / 0.60 / 0.67 / 0.74 of the source,
 *     x0.82 and x1.31 without the stage);
 *   - analytic two-bone IK per frame: the ankle target is the ankle + (d_x, 0, d_z); the
 *     knee angle is set by the law of cosines (bend axis: the thigh x shin normal, the
 *     previous frame's for a straight leg), then the hip swings the leg onto the target;
 *     the foot keeps its world orientation, so the toes move with the ankle. A target
 *     beyond reach straightens the leg towards it (counted). Bone lengths are unchanged
 *     (rotations only), and so is every joint outside the two legs.
 * The new local rotations are written back as channel angles nearest the old ones (no
 * 360-degree jumps). */
#ifndef GPDM_CROWD_FOOTLOCK_H
#define GPDM_CROWD_FOOTLOCK_H

#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

#define GPDM_FOOTLOCK_NFEET     4
#define GPDM_FOOTLOCK_CONTACT_M 0.03 /* contact band above a foot's lowest height, metres */
#define GPDM_FOOTLOCK_SMOOTH    1.0  /* sd of the correction's low-pass, frames (docs/variety.md) */
#define GPDM_FOOTLOCK_EASE_S    0.1  /* LEGS: easing in and out of a contact, seconds */
#define GPDM_FOOTLOCK_LEGS_SMOOTH 1.5 /* LEGS: sd of the correction's low-pass, frames */

typedef struct gpdm_footlock_opts {
    double contact_m; /* > 0 (default GPDM_FOOTLOCK_CONTACT_M) */
    double smooth;    /* >= 0 frames; 0: no low-pass (default GPDM_FOOTLOCK_SMOOTH) */
    int legs;         /* 1 (default): the LEGS stage too (the caller runs it) */
    double ease_s;    /* LEGS easing in and out of contact, 0 .. 10 s (default
                       * GPDM_FOOTLOCK_EASE_S) */
    double legs_smooth; /* LEGS low-pass sd, 0 .. 1000 frames (default GPDM_FOOTLOCK_LEGS_SMOOTH) */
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

/* What the LEGS stage did to one motion. */
typedef struct gpdm_footlock_legs_stat {
    int legs;          /* legs found (0..2) */
    int contact_pairs; /* frame pairs of the ankles' contact runs, both legs */
    int out_of_reach;  /* frames where a leg could not reach its target */
    double max_shift_m; /* largest ankle move */
} gpdm_footlock_legs_stat;

/* LEGS: plants the feet of mot (on s, BVH kind, unit_m metres per file unit) by changing
 * the hip, knee and ankle rotation channels, in place. A skeleton without legs of that
 * shape leaves mot unchanged (stat->legs 0). stat may be NULL. GPDM_ERR_INVALID on bad
 * arguments or options, GPDM_ERR_NUMERIC, GPDM_ERR_NOMEM. */
int gpdm_footlock_legs(const gpdm_skel *s, gpdm_motion *mot, double unit_m,
                       const gpdm_footlock_opts *o, gpdm_footlock_legs_stat *stat /* OUT */,
                       gpdm_err *err);

#endif
