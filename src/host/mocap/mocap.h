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
