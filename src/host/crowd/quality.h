/* quality: how good a set of generated motions (the agents of a crowd, the outputs of
 * `gpdm sample`, another tool's) is against the one training clip they came from - jitter,
 * foot skate, closeness to the clip, variety between agents, coverage of the clip - with
 * fixed definitions, so that figures compare across tools (`gpdm quality`). Owner:
 * quality (files quality.h, quality.c; the command is cli/cli_quality.c).
 *
 * POSITIONS. Every measure is on joint WORLD POSITIONS from forward kinematics
 * (gpdm_skel_fk) in METRES, y up, the floor the x-z plane. Each input names its metres per
 * file unit (gpdm_quality_input.unit_m); 0 means: the training clip's own unit
 * (gpdm_skel_unit_m: 0.0254 / 0.45 = 0.056444 m for the CMU ASF files; a BVH carries none,
 * so a BVH training clip needs unit_m > 0), and for an agent the training unit times the
 * ratio of the skeletons' sizes (sum of the bone offsets' lengths, root excluded), so an
 * agent written in the training's native units (`gpdm convert`, `gpdm sample`) or in
 * metres (`gpdm crowd`) is measured alike.
 *
 * SKELETONS. An agent must have the training skeleton: the same joint names (matched
 * case-insensitively, in any order, the same count, each with the same parent; the training
 * root must be the agent's root) and, after the unit scale, every bone offset within 10 % of its
 * training length
 * + 1 cm of the training's (so a BVH export of the ASF skeleton - mocap_convert keeps the
 * bone names and end sites "<bone>_end" - matches, and a skeleton with other rest
 * directions does not). Otherwise GPDM_ERR_MISMATCH, one line "FILE: skeleton does not
 * match the training skeleton TRAIN: ...".
 * MEASURED JOINTS: the training skeleton's joints, leaving out each joint that is always
 * at the same place as another - a zero offset (at its parent: the CMU lhipjoint,
 * rhipjoint, lowerback start at the root) or the same offset as an earlier child of the
 * same parent (the CMU lowerneck / lclavicle / rclavicle all start at the thorax's tip) -
 * so no point counts twice (CMU: 31 of 38). J below is their count, root included.
 *
 * ROOT-RELATIVE POSE of a frame: for every measured joint but the root (J - 1 points),
 *     r_k = Ry(-h) (p_k - p_root)
 * where h is the root's HEADING, the yaw of its forward axis: f = Q_root (0, 0, 1) (the
 * root's local +z - the facing direction of the CMU rest pose - in world space, Q_root its
 * world rotation from FK), h = atan2(f_x, f_z) (the angle from +z towards +x, about +y,
 * right-handed: Ry(h) (0, 0, 1) = (sin h, 0, cos h)). When f is within 1e-6 of vertical the
 * previous frame's heading is kept (0 at frame 0). Where an agent stands and which way it
 * faces do not count (crowd agents are placed and turned); its pitch and roll do.
 * RMS distance of two poses = sqrt(mean over the J - 1 points of |r_k - r'_k|^2).
 *
 * MEASUREMENT RATE. Everything is measured at one rate r (fps), the training clip and every
 * agent brought to it: opts.subsample K > 0: r = training rate / K; else opts.fps F > 0:
 * r = F; else the lowest frame rate among the training clip and the agents (nothing is
 * upsampled). A motion at rate r0 is reduced to r by taking every K-th frame (frames 0, K,
 * 2K, ...) when r0 / r is an integer K (within 1e-6; no filtering), else RESAMPLED: frame i
 * at time i / r (i / r <= (n - 1) / r0) by Catmull-Rom cubic interpolation of the joint
 * positions and of the root's forward axis f between the source frames around it (end
 * frames repeated), then the heading taken from the interpolated f.
 *
 * THE MEASURES (dt = 1 / r; per motion, then over the agents):
 *   jitter    RMS over frames 1..T-2 and the J joints of |p(t-1) - 2 p(t) + p(t+1)| / dt^2
 *             (world positions, m/s^2). Reported: each agent's, the agents' mean, the
 *             training clip's, and ratio = mean / training.
 *   skate     the feet: joints named lfoot ltoes rfoot rtoes (CMU) or LeftFoot
 *             LeftToeBase RightFoot RightToeBase (BVH), case-insensitive, each one found
 *             (a left-out joint counts at the place of the one it coincides with). Per
 *             motion: the mean, over the feet and the frame pairs (t, t+1) in which that
 *             foot is within contact_m (3 cm) of its own lowest height in that motion in
 *             both frames, of its horizontal (x-z) speed |dp_xz| / dt (m/s); NaN when there
 *             is no such pair (or no foot). ratio = the agents' mean (over the agents
 *             with a value) / the training clip's.
 *   nearest   for each agent frame, the smallest RMS distance of its root-relative pose to
 *             any training frame's; per agent the mean and max over its frames; overall the
 *             mean over all agents' frames and the max (cm).
 *   pairwise  (variety) for each pair of agents (a, b), the smallest over time shifts s,
 *             |s| <= round(shift_s r) frames (0.6 s), of the RMS distance between a's frame
 *             t and b's frame t + s over the frames t both have (shifts that leave fewer
 *             than half of the shorter motion's frames in common are skipped); mean and min
 *             over the pairs (cm), and per agent the distance to its most similar other
 *             agent. NaN with fewer than 2 agents.
 *   coverage  training windows of W = max(2, round(window_s r)) frames (1/3 s), starts 0, H,
 *             2H, ... (H = max(1, round(W hop))), hop = 1/4 window: the share of them for
 *             which some agent has a window of W frames (any agent, any start frame) whose
 *             RMS distance (over the W frames and the J - 1 points, frame by frame) is
 *             within cover_m (5 cm). NaN when the training clip is shorter than W frames.
 *
 * Cost: FK and root-relative poses once per motion; nearest pose and coverage from one
 * agent x training frame distance matrix per agent (a BLAS product, the best match
 * recomputed exactly); pairwise shifts from FFT cross-correlations (each agent's spectra
 * once - n x 3 (J - 1) / 2 x L complex numbers, L the power of 2 >= longest agent + shift
 * + 1: 37 MB for 100 agents of 240 frames -, one product and one inverse FFT per pair, the
 * best shift recomputed exactly). 100 agents x 240 frames x 31 joints against the 316
 * frames of 07_01 at 120 fps: 0.7 s on one core (two thirds of it the 4950 pairs).
 *
 * Ownership: gpdm_quality_result owns its arrays (gpdm_quality_result_free, idempotent,
 * accepts a zeroed struct). Inputs are only read. */
#ifndef GPDM_CROWD_QUALITY_H
#define GPDM_CROWD_QUALITY_H

#include "core/gpdm_json.h"
#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

#define GPDM_QUALITY_NFEET 4

/* The measurement rate and the definitions' parameters. gpdm_quality_opts_default gives
 * the definitions above (fps 0, subsample 0: the lowest rate); change the parameters only
 * to experiment - figures compare across tools with the defaults. */
typedef struct gpdm_quality_opts {
    int subsample;    /* > 0: rate = training rate / subsample */
    double fps;       /* > 0 (and subsample 0): this rate; 0: the lowest input rate */
    double contact_m; /* skate: contact band above the foot's lowest height (0.03 m) */
    double shift_s;   /* pairwise: largest time shift (0.6 s) */
    double window_s;  /* coverage: window length (1/3 s) */
    double hop;       /* coverage: hop as a share of the window (0.25) */
    double cover_m;   /* coverage: RMS distance that counts as covered (0.05 m) */
} gpdm_quality_opts;

void gpdm_quality_opts_default(gpdm_quality_opts *o);

/* One motion to measure. name is for messages ("NAME: what") and may be NULL. */
typedef struct gpdm_quality_input {
    const gpdm_skel *skel;
    const gpdm_motion *motion;
    double unit_m; /* metres per file unit; 0: see POSITIONS */
    const char *name;
} gpdm_quality_input;

/* One agent's figures (NaN where undefined). */
typedef struct gpdm_quality_agent {
    int frames;    /* at the measurement rate */
    double unit_m; /* metres per file unit used */
    double jitter; /* m/s^2 */
    double skate;  /* m/s */
    double nearest_mean_cm, nearest_max_cm;
    double closest_cm; /* pairwise distance to its most similar other agent */
    int closest;       /* that agent's index (-1 when alone) */
    int closest_shift; /* its best shift, frames (b's frame t + s against this one's t) */
} gpdm_quality_agent;

typedef struct gpdm_quality_result {
    double fps;       /* measurement rate */
    int subsample;    /* training frames per measured frame, 0 when resampled */
    int train_frames; /* training clip, as given and at the measurement rate */
    int train_frames_measured;
    double train_unit_m;
    int njoints;                                 /* J: measured joints, root first */
    int *joints;                                 /* their indices in the training skeleton */
    int nfeet;                                   /* feet found (0..4) */
    int feet[GPDM_QUALITY_NFEET];                /* their indices in the training skeleton */
    int shift_frames, window_frames, hop_frames; /* the parameters in frames at fps */
    gpdm_quality_opts opts;                      /* as used */

    double train_jitter, jitter_mean, jitter_ratio;
    double train_skate, skate_mean, skate_ratio;
    double nearest_mean_cm, nearest_max_cm;
    long npairs;
    double pair_mean_cm, pair_min_cm;
    int pair_min_a, pair_min_b; /* the closest pair (-1 when none) */
    int windows, windows_covered;
    double coverage; /* windows_covered / windows, 0..1 */

    int nagents;
    gpdm_quality_agent *agent; /* nagents */
    double seconds;            /* time the measuring took */
} gpdm_quality_result;

/* Measures agents[0..nagents-1] against train. Errors (err->msg one line naming the input):
 * GPDM_ERR_INVALID (no agents, bad options, rate not > 0, a motion of fewer than 3 frames
 * at the measurement rate - an empty motion included -, training unit unknown),
 * GPDM_ERR_MISMATCH (skeleton differs from the training one, motion nchan differs from its
 * skeleton's), GPDM_ERR_NUMERIC (a non-finite value or frame time), GPDM_ERR_NOMEM.
 * *res is overwritten on entry; on failure it is left zeroed. */
int gpdm_quality_measure(const gpdm_quality_input *train, const gpdm_quality_input *agents,
                         int nagents, const gpdm_quality_opts *opts, gpdm_quality_result *res,
                         gpdm_err *err);
void gpdm_quality_result_free(gpdm_quality_result *r);

/* Checks that skel s (called name) has the skeleton ref (called ref_name; ref_unit_m its
 * metres per file unit, for the 1 cm), as in SKELETONS, and that ref's joints also hang
 * from the same parents in s; *scale = s's file units per ref file unit (the size ratio).
 * map (may be NULL; ref->njoints entries) gets s's joint index for each ref joint.
 * GPDM_ERR_MISMATCH with the one-line message otherwise. */
int gpdm_quality_match(const gpdm_skel *ref, const char *ref_name, double ref_unit_m,
                       const gpdm_skel *s, const char *name, double *scale, int *map,
                       gpdm_err *err);

/* The heading h (degrees, in (-180, 180]) of a world rotation R (row-major, as FK's rot):
 * atan2(f_x, f_z) of f = R (0, 0, 1); prev_deg when f is within 1e-6 of vertical. */
double gpdm_quality_heading_deg(const double R[9], double prev_deg);

/* 1 when name is one of the foot joints (see skate), case-insensitive. */
int gpdm_quality_is_foot(const char *name);

/* Writes the result as members of the JSON object now open in j: rate, counts, the
 * definitions' parameters, every overall figure and "agents", one object per agent
 * (names[i] as "file" when names is not NULL). train_skel gives the joints' names. */
void gpdm_quality_json(gpdm_json *j, const gpdm_quality_result *r, const gpdm_skel *train_skel,
                       const char *train_name, const char *const *names);

#endif
