/* mocap_skel: skeleton/motion containers, rotations and forward kinematics. */
#include "mocap/mocap_skel.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

void gpdm_skel_free(gpdm_skel *s)
{
    if (!s) return;
    free(s->joints);
    s->joints = NULL;
    s->njoints = 0;
    s->nchan = 0;
}

void gpdm_motion_free(gpdm_motion *m)
{
    if (!m) return;
    free(m->data);
    m->data = NULL;
    m->nframes = 0;
    m->nchan = 0;
}

int gpdm_motion_alloc(gpdm_motion *m, int nframes, int nchan, double frame_time,
                      gpdm_err *err)
{
    if (nframes < 0 || nchan < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "motion of %d frames x %d channels",
                            nframes, nchan);
    size_t n = (size_t)nframes * (size_t)nchan;
    m->data = calloc(n ? n : 1, sizeof(double));
    if (!m->data) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory for a motion");
    m->nframes = nframes;
    m->nchan = nchan;
    m->frame_time = frame_time;
    return GPDM_OK;
}

int gpdm_skel_find(const gpdm_skel *s, const char *name)
{
    for (int j = 0; j < s->njoints; j++)
        if (strcmp(s->joints[j].name, name) == 0) return j;
    return -1;
}

int gpdm_skel_add_joint(gpdm_skel *s, const gpdm_joint *j)
{
    gpdm_joint *nj = realloc(s->joints, (size_t)(s->njoints + 1) * sizeof *nj);
    if (!nj) return -1;
    s->joints = nj;
    nj[s->njoints] = *j;
    nj[s->njoints].chan_first = j->nchan > 0 ? s->nchan : -1;
    s->nchan += j->nchan;
    return s->njoints++;
}

const char *gpdm_chan_bvh_name(gpdm_chan c)
{
    static const char *n[] = {"Xposition", "Yposition", "Zposition",
                              "Xrotation", "Yrotation", "Zrotation"};
    return (unsigned)c < 6 ? n[c] : "?";
}

const char *gpdm_chan_asf_name(gpdm_chan c)
{
    static const char *n[] = {"tx", "ty", "tz", "rx", "ry", "rz"};
    return (unsigned)c < 6 ? n[c] : "?";
}

void gpdm_mat3_identity(double R[9])
{
    for (int i = 0; i < 9; i++) R[i] = (i % 4 == 0) ? 1.0 : 0.0;
}

void gpdm_mat3_mul(const double A[9], const double B[9], double out[9])
{
    double t[9];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            t[3 * i + k] = A[3 * i] * B[k] + A[3 * i + 1] * B[3 + k] + A[3 * i + 2] * B[6 + k];
    memcpy(out, t, sizeof t);
}

void gpdm_mat3_transpose(const double A[9], double out[9])
{
    double t[9];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) t[3 * i + k] = A[3 * k + i];
    memcpy(out, t, sizeof t);
}

void gpdm_rot_axis(int axis, double deg, double R[9])
{
    double a = deg * (M_PI / 180.0), c = cos(a), s = sin(a);
    gpdm_mat3_identity(R);
    int i = (axis + 1) % 3, k = (axis + 2) % 3; /* x: (y,z), y: (z,x), z: (x,y) */
    R[3 * i + i] = c;
    R[3 * i + k] = -s;
    R[3 * k + i] = s;
    R[3 * k + k] = c;
}

void gpdm_euler_to_mat(const char *order, const double deg[3], int first_applied_first,
                       double R[9])
{
    gpdm_mat3_identity(R);
    for (int n = 0; n < 3 && order[n]; n++) {
        int ax = order[n] - 'X';
        if (ax < 0 || ax > 2) ax = order[n] - 'x';
        if (ax < 0 || ax > 2) continue;
        double Ra[9];
        gpdm_rot_axis(ax, deg[n], Ra);
        if (first_applied_first)
            gpdm_mat3_mul(Ra, R, R); /* R = Ra * R: later axes multiply on the left */
        else
            gpdm_mat3_mul(R, Ra, R);
    }
}

void gpdm_skel_joint_local(const gpdm_skel *s, int j, const double *frame, double L[9],
                           double t[3])
{
    const gpdm_joint *jt = &s->joints[j];
    double M[9];
    gpdm_mat3_identity(M);
    t[0] = t[1] = t[2] = 0.0;
    int asf = s->kind == GPDM_SKEL_ASF;
    for (int k = 0; k < jt->nchan; k++) {
        double v = frame[jt->chan_first + k];
        gpdm_chan c = jt->chan[k];
        if (c <= GPDM_CH_TZ) {
            t[c] = v;
            continue;
        }
        double Ra[9];
        gpdm_rot_axis((int)c - GPDM_CH_RX, v, Ra);
        if (asf)
            gpdm_mat3_mul(Ra, M, M);
        else
            gpdm_mat3_mul(M, Ra, M);
    }
    double CT[9];
    gpdm_mat3_transpose(jt->C, CT);
    gpdm_mat3_mul(jt->C, M, L);
    gpdm_mat3_mul(L, CT, L);
}

static void mat3_apply(const double R[9], const double v[3], double out[3])
{
    for (int i = 0; i < 3; i++) out[i] = R[3 * i] * v[0] + R[3 * i + 1] * v[1] + R[3 * i + 2] * v[2];
}

void gpdm_skel_fk(const gpdm_skel *s, const double *frame, double *pos, double *rot)
{
    double *Q = rot ? rot : malloc((size_t)(s->njoints > 0 ? s->njoints : 1) * 9 * sizeof(double));
    if (!Q) return; /* out of memory: positions left untouched */
    for (int j = 0; j < s->njoints; j++) {
        const gpdm_joint *jt = &s->joints[j];
        double L[9], t[3], off[3];
        gpdm_skel_joint_local(s, j, frame, L, t);
        if (jt->parent < 0) {
            for (int i = 0; i < 3; i++) pos[3 * j + i] = jt->offset[i] + t[i];
            memcpy(&Q[9 * j], L, sizeof L);
        } else {
            const double *Qp = &Q[9 * jt->parent];
            double v[3] = {jt->offset[0] + t[0], jt->offset[1] + t[1], jt->offset[2] + t[2]};
            mat3_apply(Qp, v, off);
            for (int i = 0; i < 3; i++) pos[3 * j + i] = pos[3 * jt->parent + i] + off[i];
            gpdm_mat3_mul(Qp, L, &Q[9 * j]);
        }
    }
    if (!rot) free(Q);
}

double gpdm_skel_height(const gpdm_skel *s)
{
    if (s->njoints == 0) return 0.0;
    double *frame = calloc((size_t)(s->nchan > 0 ? s->nchan : 1), sizeof(double));
    double *pos = malloc((size_t)s->njoints * 3 * sizeof(double));
    double h = 0.0;
    if (frame && pos) {
        gpdm_skel_fk(s, frame, pos, NULL);
        double lo = pos[1], hi = pos[1];
        for (int j = 1; j < s->njoints; j++) {
            if (pos[3 * j + 1] < lo) lo = pos[3 * j + 1];
            if (pos[3 * j + 1] > hi) hi = pos[3 * j + 1];
        }
        h = hi - lo;
    }
    free(frame);
    free(pos);
    return h;
}
