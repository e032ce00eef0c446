/* cycle: does a training sequence close into a loop? Decided from the data, so that
 * generation can treat a walk (a gait cycle that repeats) differently from a kick or a
 * jump (one action with a beginning and an end). Owner: gen (cycle.h, cycle.c; used by
 * sample.c's training start, crowd.c's default length, `gpdm info MODEL`).
 *
 * THE TEST, on the model's pose vectors Y (one row per training frame, the model's units)
 * of sequence s with n frames: with step = the median distance between consecutive rows
 * and for frames i < j of the sequence, the loop gap
 *     g(i, j) = sqrt((|y_j - y_i|^2 + |y_{j-1} - y_{i-1}|^2) / 2) / step
 * (pose and velocity both matched, in steps). The best loop is the (i, j) with the smallest
 * gap among those with period j - i >= min_period frames (0.4 s) whose segment i..j-1
 * moves: its RMS spread about its own mean pose is >= GPDM_CYCLE_COVER (0.6) of the whole
 * sequence's (a stretch of standing still also "closes", trivially; it is not the motion).
 * The sequence is CYCLIC when that gap is <= GPDM_CYCLE_GAP (2 steps): frame j then
 * continues as frame i does, and frames i..j-1 repeat for any length.
 * Measured on the CMU clips at 60 fps: the walks 07_01 / 07_02 / 07_05 close (gap 1.0, 1.4,
 * 1.6 steps; periods 65, 130, 92 frames); the kicks 10_01 / 10_03, the jumps 16_01 / 16_05
 * and the pitch 124_01 do not (docs/variety.md).
 *
 * Cost: O(n^2 D), once per model (n = 400 frames, D = 46: ~15 M operations). */
#ifndef GPDM_GEN_CYCLE_H
#define GPDM_GEN_CYCLE_H

#include "core/gpdm_status.h"
#include "model/gpdm_model.h"

#define GPDM_CYCLE_GAP        2.0  /* largest loop gap of a cyclic sequence, in steps */
#define GPDM_CYCLE_COVER      0.6  /* smallest spread of the loop segment, share of the clip's */
#define GPDM_CYCLE_MIN_PERIOD 0.4  /* shortest period, seconds */

typedef struct gpdm_cycle {
    int cyclic;       /* 1: the sequence closes (THE TEST) */
    int first, last;  /* its frame range in the model: rows first .. last (inclusive) */
    int loop_start;   /* the best loop: frame loop_end continues as loop_start does, */
    int loop_end;     /* model rows; -1 when no loop qualified */
    double gap_steps; /* its gap (INFINITY when none) */
    double period_s;  /* (loop_end - loop_start) frames in seconds */
    double cover;     /* the loop segment's spread / the sequence's */
} gpdm_cycle;

/* THE TEST for sequence seq of m (0 .. S-1). frame_time: seconds per model frame (> 0).
 * GPDM_ERR_INVALID on bad arguments, GPDM_ERR_NOMEM. */
int gpdm_cycle_find(const gpdm_model *m, int seq, double frame_time, gpdm_cycle *out /* OUT */,
                    gpdm_err *err);

/* The model row that follows row f in a training walk along sequence c: f + 1, wrapping
 * from c->loop_end - 1 back to c->loop_start when c is cyclic (the frame after
 * loop_end - 1 is loop_end, which looks like loop_start); -1 past the sequence's end. */
int gpdm_cycle_next(const gpdm_cycle *c, int f);

#endif
