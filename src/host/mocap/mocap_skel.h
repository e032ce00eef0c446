/* mocap_skel: the one skeleton + motion data model that ASF/AMC and BVH both load into,
 * rotation helpers, and forward kinematics (world joint positions per frame).
 *
 * Model. A skeleton is a tree of joints in depth-first order (parent index < own index).
 * Joint j sits at `offset` from its parent joint, expressed in the parent's rest frame
 * (for the root: its rest position). Its local rotation for one frame is
 *     L_j = C_j * M_j * C_j^T
 * where M_j is built from the joint's rotation channels and C_j is a constant
 * pre-rotation (the ASF `axis`; identity for BVH). World rotation and position:
 *     Q_j = Q_parent * L_j,   p_j = p_parent + Q_parent * offset_j  (+ root translation)
 * An ASF bone b becomes the joint at the bone's start (so its rotation moves its own tip);
 * a bone without children gets an end-site joint at its tip (offset = direction*length).
 * So the joint positions of an ASF skeleton are all bone starts and all bone tips, and
 * those of a BVH file are its joints and End Sites: the same points after conversion.
 *
 * Rotation channels compose by convention:
 *   GPDM_SKEL_BVH: M = R(c1) R(c2) R(c3) for channels listed c1 c2 c3 (BVH rule).
 *   GPDM_SKEL_ASF: M = R(c3) R(c2) R(c1): the first-listed axis is applied first
 *                  (Acclaim rule; CMU lists rx ry rz, so M = Rz Ry Rx). The ASF `axis`
 *                  angles and order build C the same way.
 * Matrices: 3x3 row-major double[9], column-vector convention (v' = R v). Angles in
 * degrees in motion data and files, radians nowhere in the public API.
 *
 * A motion is nframes rows of nchan doubles (row-major: frame f, channel c at
 * data[f * nchan + c]); joint j's channels are data[f*nchan + joint.chan_first + k].
 * Translations are in the skeleton's file units, rotations in degrees.
 *
 * Ownership: gpdm_skel and gpdm_motion own their arrays; *_free releases them, is
 * idempotent and accepts a zeroed struct. */
#ifndef GPDM_MOCAP_SKEL_H
#define GPDM_MOCAP_SKEL_H

#include "core/gpdm_status.h"

#define GPDM_NAME_MAX 64

typedef enum gpdm_chan {
    GPDM_CH_TX = 0, GPDM_CH_TY, GPDM_CH_TZ, GPDM_CH_RX, GPDM_CH_RY, GPDM_CH_RZ
} gpdm_chan;

typedef enum gpdm_skel_kind { GPDM_SKEL_ASF = 0, GPDM_SKEL_BVH = 1 } gpdm_skel_kind;

typedef struct gpdm_joint {
    char name[GPDM_NAME_MAX];
    int parent;          /* -1 for the root */
    int is_end;          /* 1: end site / bone tip, no channels */
    double offset[3];    /* from parent joint, in the parent's rest frame */
    double C[9];         /* pre-rotation; identity for BVH */
    int nchan;           /* 0..6 */
    gpdm_chan chan[6];   /* in file order */
    int chan_first;      /* index of the first channel in a frame row (-1 when nchan == 0) */
    /* ASF bone data, kept for AMC writing, `info` and conversion (zero for BVH joints) */
    int asf_id;
    double dir[3];       /* unit direction of the bone, world rest frame */
    double length;       /* bone length in file units */
    double axis_deg[3];  /* ASF axis angles */
    char axis_order[4];  /* e.g. "XYZ" */
    int has_limits;
    double limits[6][2]; /* per channel (file order) min max, degrees or length */
} gpdm_joint;

typedef struct gpdm_skel {
    gpdm_skel_kind kind;
    char name[GPDM_NAME_MAX];
    int njoints;
    gpdm_joint *joints;  /* njoints, depth-first, root first */
    int nchan;           /* channels per frame */
    double length_unit;  /* ASF `:units length` (0.45 for CMU), 1 for BVH */
    int angles_in_degrees; /* ASF `:units angle deg` (1) or rad (0). Motion data and axis_deg
                            * are always held in degrees: readers convert. */
    char source[512];    /* path it was read from, for messages and AMC headers */
} gpdm_skel;

typedef struct gpdm_motion {
    int nframes;
    int nchan;
    double frame_time;   /* seconds per frame (AMC: 1/120 unless told) */
    double *data;        /* nframes * nchan, row-major */
} gpdm_motion;

void gpdm_skel_free(gpdm_skel *s);
void gpdm_motion_free(gpdm_motion *m);
/* Allocates m->data (zeroed) for nframes x nchan. */
int gpdm_motion_alloc(gpdm_motion *m, int nframes, int nchan, double frame_time, gpdm_err *err);

/* Index of the joint called name, or -1. */
int gpdm_skel_find(const gpdm_skel *s, const char *name);
/* Appends a joint (copied) and returns its index, or -1 on allocation failure. Assigns
 * chan_first from the running channel count. */
int gpdm_skel_add_joint(gpdm_skel *s, const gpdm_joint *j);

/* Channel name as in BVH ("Xposition", "Zrotation") and ASF ("tx", "rz"). */
const char *gpdm_chan_bvh_name(gpdm_chan c);
const char *gpdm_chan_asf_name(gpdm_chan c);

/* Rotations (3x3 row-major, column-vector convention). */
void gpdm_rot_axis(int axis /* 0 x, 1 y, 2 z */, double deg, double R[9]);
void gpdm_mat3_mul(const double A[9], const double B[9], double out[9]); /* out may alias */
void gpdm_mat3_transpose(const double A[9], double out[9]);
void gpdm_mat3_identity(double R[9]);
/* Euler angles (degrees) -> R; order is a string like "XYZ"; `first_applied_first` 1 gives
 * R = R(o3) R(o2) R(o1) (ASF), 0 gives R = R(o1) R(o2) R(o3) (BVH). */
void gpdm_euler_to_mat(const char *order, const double deg[3], int first_applied_first,
                       double R[9]);

/* Local rotation L_j of joint j for one frame row (C M C^T), and root translation. */
void gpdm_skel_joint_local(const gpdm_skel *s, int j, const double *frame, double L[9],
                           double t[3] /* OUT: translation channels, zero if none */);

/* Forward kinematics of one frame: world positions pos[3*j..3*j+2] for every joint and,
 * if rot is not NULL, world rotations rot[9*j..]. frame has s->nchan values. */
void gpdm_skel_fk(const gpdm_skel *s, const double *frame, double *pos /* OUT */,
                  double *rot /* OUT, may be NULL */);

/* Height of the skeleton: max-min of y over the joint positions in the rest pose (all
 * channels zero). In file units. */
double gpdm_skel_height(const gpdm_skel *s);

#endif
