/* mocap: one entry point that loads a motion from ASF+AMC or BVH by file extension, and a
 * summary of what a motion holds (frames, duration, height, root travel) for `gpdm info`.
 * The format modules are mocap_asf/mocap_amc/mocap_bvh; conversion is mocap_convert. */
#ifndef GPDM_MOCAP_H
#define GPDM_MOCAP_H

#include "mocap/mocap_skel.h"

typedef enum gpdm_mocap_format {
    GPDM_FMT_UNKNOWN = 0, GPDM_FMT_ASF, GPDM_FMT_AMC, GPDM_FMT_BVH
} gpdm_mocap_format;

/* Format from the file name's extension (case-insensitive). */
gpdm_mocap_format gpdm_mocap_format_of(const char *path);

/* For an AMC without a named skeleton: the CMU convention SUBJECT_TRIAL.amc -> SUBJECT.asf
 * in the same folder. Writes the candidate into buf; returns 1 if that file exists. */
int gpdm_mocap_guess_asf(const char *amc_path, char *buf, size_t bufsz);

/* Loads a motion: BVH (skel_path ignored, may be NULL) or AMC with the ASF at skel_path
 * (NULL: guessed as above; error if none). On failure both outputs are left freed. */
int gpdm_mocap_load(const char *skel_path, const char *motion_path, gpdm_skel *skel,
                    gpdm_motion *m, gpdm_err *err);

/* Meters per file unit: 0.0254 / length_unit for ASF (CMU: 1 unit = 1/0.45 inch); 0 when
 * unknown (BVH carries no units). */
double gpdm_skel_unit_m(const gpdm_skel *s);

/* Size of a skeleton: the longest side of the box around its joints in the rest pose (all
 * channels zero), in file units; 0 for an empty one. The longest side, not the height, so
 * that it measures a standing figure (height), a T-pose (height or arm span, alike for a
 * human) and a file whose up axis is z instead of y alike. */
double gpdm_skel_size(const gpdm_skel *s);

/* UNIT GUESS. Metres per file unit inferred from the size of a human skeleton, for files
 * that carry no unit (BVH). gpdm's own BVH writers use metres (`gpdm crowd`, `gpdm convert
 * --units m`), the skeleton's file unit (`gpdm sample`, `gpdm convert` by default: for a CMU
 * ASF 1/0.45 inch), centimetres or inches (`gpdm convert --units cm|in`); other programs
 * write centimetres (the CMU Daz-friendly BVH conversion, data/bvh), inches or millimetres.
 * Of those candidates (unit_table in mocap.c) the guess is the one that makes the figure's size
 * closest to GPDM_UNIT_HUMAN_M (1.7 m) on a log scale. Neighbouring candidates meet at
 * sizes S (file units) of 7.2, 45, 107 and 537: S < 7.2 is read as metres, 7.2-45 as CMU ASF
 * units, 45-107 as inches, 107-537 as centimetres, more as millimetres; so a figure of
 * 1.15-2.5 m (a child to a tall adult, a T-pose's arm span included) comes out right in every
 * candidate unit. Returns the candidate's metres per unit, and its name ("m", "cmu", "in",
 * "cm", "mm") in *name when name is not NULL; for an empty skeleton (size 0) 1 ("m").
 * Meaningful for human figures only: callers let the user override it. */
#define GPDM_UNIT_HUMAN_M 1.7
double gpdm_skel_guess_unit_m(const gpdm_skel *s, const char **name /* OUT, may be NULL */);

/* LEAD REST. Many exported clips begin with one frame of the rig's rest or bind pose, often
 * followed by a few frames of a blend out of it (data/bvh/10_01.bvh, a CMU conversion: the
 * left finger tips move 60, 24, 22 and 16 cm in its first four steps at 120 fps, where
 * nothing after the first quarter second moves more than 8.7 cm a step: 6.9x less - the
 * kick's foot). A clip that starts mid-motion has a first step of at most ~1-2x its later
 * largest (0.01 - 0.52 on the eight CMU clips).
 * Learned as part of the motion those frames are jumps the dynamics must explain, and where
 * every crowd agent would start. gpdm_motion_lead_rest returns how many leading frames of m
 * (on s) to leave out: with step(f) the largest root-relative displacement of any joint from
 * frame f-1 to f (every joint's position minus the root's, so a clip that starts walking
 * does not count), the lead window the first W = max(2, min((n-1)/4, 0.25 s)) steps and
 * M the largest step after it, frame 0 is a rest pose when step(1) > GPDM_LEAD_REST_RATIO M,
 * and then the frames before the last step of the window above GPDM_LEAD_REST_BLEND M are
 * left out too (10_01.bvh: 4 frames). 0 when frame 0 is no rest pose, or when the clip has
 * no steps after the window. Limit: a rest pose held for several frames is not caught (the
 * first step is then 0); `gpdm info` shows what the rule finds. *ratio (may be NULL): step(1) / M (0 when not computed). */
#define GPDM_LEAD_REST_RATIO 4.0
#define GPDM_LEAD_REST_BLEND 1.5
int gpdm_motion_lead_rest(const gpdm_skel *s, const gpdm_motion *m, double *ratio /* OUT */);

/* Metres per unit of a unit name as above ("m", "cm", "mm", "in", "cmu" = 1/0.45 inch, the
 * CMU ASF unit; any case) or of a number in (0, 1e6] (itself: metres per unit). 0 if not one
 * of them. */
double gpdm_unit_parse(const char *text);

typedef struct gpdm_motion_summary {
    int nframes;
    double fps, duration_s;
    double height;          /* skeleton height, file units (rest pose) */
    double root_start[3], root_end[3];
    double root_travel;     /* straight-line distance start -> end on the floor (x, z) */
    double root_path_len;   /* length of the root's path on the floor */
    double lowest_y;        /* lowest joint over the whole clip (floor contact check) */
} gpdm_motion_summary;

int gpdm_motion_summarise(const gpdm_skel *s, const gpdm_motion *m, gpdm_motion_summary *out,
                          gpdm_err *err);

#endif
