/* pose: motion <-> pose vectors (spec section 1). Turns one or more motions on one
 * skeleton into the training matrix Y of the GPDM, and turns a pose matrix produced by the
 * model back into a motion on the same skeleton. Owner: pose.
 *
 * Works on the generic gpdm_skel / gpdm_motion model (mocap_skel.h) only, so ASF and BVH
 * skeletons are handled alike. The root is joint 0; its translation channels are those of
 * kind GPDM_CH_TX..TZ, its rotation channels the others.
 *
 * Concepts, one struct each:
 *   gpdm_pose_dofset   which skeleton channels enter the pose vector (the "DOF set").
 *   gpdm_pose_config   encoder settings: DOF set, subsampling, unwrap, drop-constant, centring.
 *   gpdm_pose_codec    everything needed to go from motions to Y and back (saved in a model).
 *   gpdm_pose_data     the encoded training matrix Y plus its sequence boundaries.
 *   gpdm_pose_decode_opts  where and how a decoded motion is placed (start, heading, rewrap).
 *
 * Channel roles. Every skeleton channel c has one role:
 *   GPDM_POSE_ROOT_ROT  a rotation channel of the root: its angle is a feature ("root
 *                       orientation").
 *   GPDM_POSE_ROOT_VEL  a translation channel of the root: the feature is NOT the position
 *                       but the root's world-frame velocity along that axis, the difference
 *                       of the root positions of consecutive kept frames (in file units per
 *                       kept frame). The first frame of each sequence gets the velocity of
 *                       its second frame, so a sequence of n kept frames gives n rows; a
 *                       one-frame sequence has velocity 0. Velocity never crosses from one
 *                       sequence into the next.
 *   GPDM_POSE_ANGLE     a rotation channel of any other joint (degrees).
 *   GPDM_POSE_TRANS     a translation channel of a non-root joint (some BVH files): its value
 *                       is a feature as it is (never unwrapped).
 *
 * Pose vector (one row of Y per kept frame), columns in this order:
 *   [ root rotation channels (root channel order) ;
 *     root velocities (root translation channels, root channel order) ;
 *     all other channels in skeleton channel order ]
 * restricted to the channels of the DOF set, minus the channels dropped as constant; every
 * column has its training mean subtracted (when centring is on, the default).
 *
 * Processing per channel, in this order:
 *   1. subsample: keep frames 0, k, 2k, ... of each sequence (k = step >= 1), so a sequence
 *      of n frames keeps ceil(n/k) frames; velocities are differences of kept frames.
 *   2. unwrap (default on) every rotation channel along time, per sequence: the first kept
 *      frame is unchanged, each later value gets the multiple of 360 that brings it within
 *      180 degrees of the previous (unwrapped) value. Values that need no shift are copied
 *      exactly. Channels outside the DOF set are unwrapped too (so their mean makes sense).
 *   3. drop-constant (default on): a channel of the DOF set whose feature (angle, velocity or
 *      value) has max - min <= const_tol (default 1e-9, in degrees or file units) over ALL
 *      kept frames of ALL training sequences is not a column; its training mean is stored
 *      instead. (CMU clavicle ry/rz carry ~1e-13 of noise: they are dropped.)
 *   4. the mean of every column over all N training rows is subtracted.
 * Channels outside the DOF set are no column either; their stored constant is the training
 * mean of their (unwrapped) value, except root translation channels outside the set, whose
 * stored constant velocity is 0 (the decoded root then stays at its start along that axis).
 *
 * Layout: Y is N x D, COLUMN-MAJOR with leading dimension ld = N: element (row i, column j)
 * is Y[i + j * N] (what LAPACKE_*(LAPACK_COL_MAJOR, ...) takes). Sequence s covers rows
 * starts[s] .. starts[s+1]-1; starts has nseq + 1 entries, starts[0] = 0, starts[nseq] = N.
 *
 * Decoding a T x D pose matrix (column-major, leading dimension ldy >= T) gives a motion of T
 * frames on the source skeleton: mean added back, every column into its channel, dropped and
 * outside channels set to their stored constant, the root velocity integrated into a root
 * path that starts at a chosen world position (x, z on the floor; y from the data - the
 * first training frame's root height - or given), all of it turned by a heading (rotation
 * Ry(heading) about the vertical +y axis, right-handed, as gpdm_rot_axis(1, heading)): the
 * path increments are rotated, and the root's local rotation L = C M C^T (mocap_skel.h
 * conventions) is replaced by Ry L and decomposed back into the root's own channel order
 * and composition rule, choosing per frame the Euler solution (and multiples of 360) closest
 * to the previous frame's angles, so the angles stay continuous. Heading 0 means "as
 * recorded" and leaves the root angles untouched. Row 0's velocity is not used (it repeats
 * row 1's). Frame time of the result = source frame time * step.
 * Angles come out continuous (as unwrapped); with rewrap = 1 each rotation channel is moved
 * by a multiple of 360 into the range [lo, hi] its raw input had over the training frames
 * (values already within lo - 1e-6 .. hi + 1e-6 are left alone; others get the shift that
 * brings them nearest to that range), which gives back the recorded angles exactly where
 * unwrapping changed them, provided the channel's raw range is narrower than 360 degrees.
 *
 * Codec text (gpdm_pose_codec_write / _read), one "key value..." per line, numbers "%.17g"
 * so that write -> read -> write is byte-identical:
 *   pose_codec 1
 *   pose.nchan NCHAN
 *   pose.step K
 *   pose.frame_time SECONDS              (of the source motion; decoded: * step)
 *   pose.unwrap 0|1
 *   pose.center 0|1
 *   pose.drop_constant 0|1
 *   pose.const_tol TOL
 *   pose.root_start X Y Z                (world root position of the first training frame)
 *   pose.chan C NAME ROLE STATE CONST LO HI    (NCHAN lines, C = 0..NCHAN-1 in order)
 *          NAME "joint.ch" (ch one of tx ty tz rx ry rz), ROLE rootrot|rootvel|angle|trans,
 *          STATE col|drop|out, CONST the stored constant (used unless STATE is col),
 *          LO HI the raw training range of the channel (for rewrap)
 *   pose.ncol D
 *   pose.col J C ROLE MEAN                (D lines, J = 0..D-1 in order)
 *   pose.end
 * Lines that are empty or start with '#' are skipped by the reader; unknown keys, missing
 * keys, repeats, out-of-order indices and inconsistent tables are errors "FILE:LINE: what".
 *
 * Ownership: every struct owns its arrays; *_free releases them, is idempotent, accepts a
 * zeroed struct, and leaves the struct zeroed. *_init zeroes / sets defaults. Functions
 * that fill an OUT struct free it first (so it must be zeroed or valid) and leave it zeroed
 * on failure. Errors: GPDM_ERR_INVALID (bad argument, unknown DOF token, empty set),
 * GPDM_ERR_MISMATCH (motion/skeleton/codec do not fit together), GPDM_ERR_NUMERIC
 * (non-finite input), GPDM_ERR_UNSUPPORTED (heading on a root without 3 distinct rotation
 * axes or without both x and z translation), GPDM_ERR_PARSE (codec text), GPDM_ERR_NOMEM. */
#ifndef GPDM_POSE_H
#define GPDM_POSE_H

#include <stdio.h>

#include "core/gpdm_io.h"
#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

#define GPDM_POSE_NAME_MAX (GPDM_NAME_MAX + 8) /* "joint.ch" */
#define GPDM_POSE_CONST_TOL 1e-9
#define GPDM_POSE_CODEC_VERSION 1

typedef enum gpdm_pose_role {
    GPDM_POSE_ROOT_ROT = 0,
    GPDM_POSE_ROOT_VEL,
    GPDM_POSE_ANGLE,
    GPDM_POSE_TRANS
} gpdm_pose_role;

typedef enum gpdm_pose_state {
    GPDM_POSE_COLUMN = 0, /* a column of Y */
    GPDM_POSE_DROPPED,    /* in the DOF set but constant in the training data */
    GPDM_POSE_OUTSIDE     /* not in the DOF set */
} gpdm_pose_state;

/* ---- DOF set --------------------------------------------------------------------------- */

typedef struct gpdm_pose_dofset {
    int nchan;          /* channel count of the skeleton it was built for */
    unsigned char *in;  /* nchan flags: 1 = channel c is in the set (owned) */
    int count;          /* number of channels in the set */
} gpdm_pose_dofset;

void gpdm_pose_dofset_init(gpdm_pose_dofset *d);
void gpdm_pose_dofset_free(gpdm_pose_dofset *d);
/* Every channel of the skeleton. */
int gpdm_pose_dofset_all(const gpdm_skel *s, gpdm_pose_dofset *out /* OUT */, gpdm_err *err);
/* The paper's set: every channel except those of the joints named lhand, rhand, lfingers,
 * rfingers, lthumb, rthumb, ltoes, rtoes. On a CMU skeleton that is 62 - 12 = 50 channels;
 * a skeleton without such joints (non-CMU, e.g. BVH) keeps all its channels. */
int gpdm_pose_dofset_default(const gpdm_skel *s, gpdm_pose_dofset *out /* OUT */,
                             gpdm_err *err);
/* Parses a comma-separated list (spaces around items allowed):
 *   "all" | "default"                    the sets above;
 *   "all,-x,..." | "default,+x,-y"       that set, then each item added (+) or removed (-);
 *   "-x,-y" | "+x,-y"                    starting with a sign: modifications of "default";
 *   "x,y,..."                            starting without a sign: exactly these items.
 * An item is a joint name (all its channels) or "joint.ch", ch one of tx ty tz rx ry rz or
 * the BVH names Xposition .. Zrotation (case-insensitive), e.g. "lfemur.rx", "root.ry",
 * "-lhand". "all"/"default" are allowed only as the first item. Errors (GPDM_ERR_INVALID)
 * name the offending item: "dof set 'lhnd': no joint 'lhnd' in skeleton 07.asf". */
int gpdm_pose_dofset_parse(const gpdm_skel *s, const char *spec,
                           gpdm_pose_dofset *out /* OUT */, gpdm_err *err);

/* "joint.ch" name of channel c of s (ASF channel names), into buf of size n. */
void gpdm_pose_chan_name(const gpdm_skel *s, int c, char *buf, size_t n);

/* ---- encoder --------------------------------------------------------------------------- */

typedef struct gpdm_pose_config {
    const gpdm_pose_dofset *dofset; /* not owned; NULL = gpdm_pose_dofset_default */
    int step;                       /* subsampling k >= 1 (default 1) */
    int unwrap;                     /* default 1 */
    int drop_constant;              /* default 1 */
    double const_tol;               /* default GPDM_POSE_CONST_TOL */
    int center;                     /* subtract column means; default 1 */
} gpdm_pose_config;

void gpdm_pose_config_init(gpdm_pose_config *cfg);

typedef struct gpdm_pose_codec {
    int nchan;            /* skeleton channels */
    int D;                /* feature columns */
    int step;             /* subsampling k */
    int unwrap, center, drop_constant;
    double const_tol;
    double frame_time;    /* source frame time (s); decoded motions get frame_time * step */
    double root_start[3]; /* world root position (offset + translation) of the first kept
                           * frame of the first training sequence */
    /* per column j = 0..D-1 (owned arrays) */
    int *col_chan;             /* source skeleton channel */
    gpdm_pose_role *col_role;  /* = chan_role[col_chan[j]] */
    double *col_mean;          /* training mean (0 when center is 0) */
    /* per skeleton channel c = 0..nchan-1 (owned arrays) */
    char (*chan_name)[GPDM_POSE_NAME_MAX]; /* "joint.ch", checked against the skeleton */
    gpdm_pose_role *chan_role;
    gpdm_pose_state *chan_state;
    int *chan_col;             /* its column, or -1 */
    double *chan_const;        /* value used when not a column (ROOT_VEL: a velocity) */
    double *chan_lo, *chan_hi; /* raw (not unwrapped) training range, for rewrap */
} gpdm_pose_codec;

void gpdm_pose_codec_init(gpdm_pose_codec *c);
void gpdm_pose_codec_free(gpdm_pose_codec *c);

typedef struct gpdm_pose_data {
    int N, D;
    double *Y;       /* N x D column-major, ld = N (owned) */
    int nseq;
    int *starts;     /* nseq + 1 entries (owned) */
    int unwrapped;   /* number of (sequence, channel) pairs in which unwrapping changed at
                      * least one value (all channels, in the set or not) */
} gpdm_pose_data;

void gpdm_pose_data_init(gpdm_pose_data *d);
void gpdm_pose_data_free(gpdm_pose_data *d);

/* Learns the codec from nseq training motions on skeleton s (all with s->nchan channels
 * and the same frame time) and encodes them into data. motions[i] are not modified. */
int gpdm_pose_encode(const gpdm_skel *s, const gpdm_motion *const *motions, int nseq,
                     const gpdm_pose_config *cfg, gpdm_pose_codec *codec /* OUT */,
                     gpdm_pose_data *data /* OUT */, gpdm_err *err);
/* Encodes motions with an existing codec (its step, unwrap, columns and means): for new
 * data in the space of a trained model. */
int gpdm_pose_codec_apply(const gpdm_pose_codec *codec, const gpdm_skel *s,
                          const gpdm_motion *const *motions, int nseq,
                          gpdm_pose_data *data /* OUT */, gpdm_err *err);

/* ---- decoder --------------------------------------------------------------------------- */

typedef struct gpdm_pose_decode_opts {
    double start_x, start_z; /* world root position of the first decoded frame */
    int height_given;        /* 0: root height = codec root_start[1] + integrated dy;
                              * 1: start_y + integrated dy */
    double start_y;
    double heading_deg;      /* rotation about +y applied to path and orientation */
    int rewrap;              /* 1: move angles into their raw training range (see above) */
} gpdm_pose_decode_opts;

/* Start at the codec's root_start (x, z; height from the data), heading 0, no rewrap. */
void gpdm_pose_decode_opts_init(const gpdm_pose_codec *c, gpdm_pose_decode_opts *o);
/* Start where frame (s->nchan values) has its root (x, y, z given), heading 0, no rewrap. */
void gpdm_pose_decode_opts_from_frame(const gpdm_skel *s, const double *frame,
                                      gpdm_pose_decode_opts *o);
/* World position of the root (joint 0 offset + its translation channels) in frame. */
void gpdm_pose_root_position(const gpdm_skel *s, const double *frame, double p[3]);

/* Decodes a T x D pose matrix Y (column-major, leading dimension ldy >= T, T >= 1; one
 * sequence) into a motion of T frames on s. o may be NULL (gpdm_pose_decode_opts_init). */
int gpdm_pose_decode(const gpdm_pose_codec *codec, const gpdm_skel *s, const double *Y, int T,
                     int ldy, const gpdm_pose_decode_opts *o, gpdm_motion *out /* OUT */,
                     gpdm_err *err);

/* ---- codec text ------------------------------------------------------------------------ */

/* Writes the codec lines (format above) to fp. GPDM_ERR_IO if a write fails. */
int gpdm_pose_codec_write(FILE *fp, const gpdm_pose_codec *c, gpdm_err *err);
/* Reads codec lines from t, starting at its next line ("pose_codec 1") up to and including
 * "pose.end". Errors: GPDM_ERR_PARSE "FILE:LINE: what" (FILE = t->path). */
int gpdm_pose_codec_read(gpdm_text *t, gpdm_pose_codec *out /* OUT */, gpdm_err *err);

#endif
