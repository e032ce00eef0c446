/* mocap_retarget: one pose vector for motions of several skeletons (mocap_retarget.h). */
#include "mocap/mocap_retarget.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *kind_name(gpdm_skel_kind k)
{
    return k == GPDM_SKEL_ASF ? "an ASF skeleton" : "a BVH hierarchy";
}

static void chan_list(const gpdm_joint *j, char *buf, size_t n, gpdm_skel_kind kind)
{
    size_t at = 0;
    buf[0] = '\0';
    if (j->nchan == 0) {
        snprintf(buf, n, "none");
        return;
    }
    for (int k = 0; k < j->nchan && at < n; k++) {
        const char *nm =
            kind == GPDM_SKEL_ASF ? gpdm_chan_asf_name(j->chan[k]) : gpdm_chan_bvh_name(j->chan[k]);
        int w = snprintf(buf + at, n - at, "%s%s", k ? " " : "", nm);
        if (w < 0) break;
        at += (size_t)w;
    }
}

/* the first difference of joint j (same index on both), or 0 */
static int joint_differs(const gpdm_skel *a, const gpdm_skel *b, int j, char *why, size_t n)
{
    const gpdm_joint *x = &a->joints[j], *y = &b->joints[j];
    if (strcmp(x->name, y->name)) {
        snprintf(why, n, "joint %d is '%s', not '%s'", j + 1, y->name, x->name);
        return 1;
    }
    if (x->parent != y->parent) {
        snprintf(why, n, "joint '%s' hangs from '%s', not '%s'", x->name,
                 y->parent >= 0 ? b->joints[y->parent].name : "(none)",
                 x->parent >= 0 ? a->joints[x->parent].name : "(none)");
        return 1;
    }
    if (x->is_end != y->is_end) {
        snprintf(why, n, "joint '%s' is %san end site", x->name, y->is_end ? "" : "not ");
        return 1;
    }
    int same = x->nchan == y->nchan;
    for (int k = 0; same && k < x->nchan; k++)
        same = x->chan[k] == y->chan[k];
    if (!same) {
        char cx[64], cy[64];
        chan_list(x, cx, sizeof cx, a->kind);
        chan_list(y, cy, sizeof cy, b->kind);
        snprintf(why, n, "joint '%s' has channels %s, not %s", x->name, cy, cx);
        return 1;
    }
    for (int k = 0; k < 9; k++)
        if (!(fabs(x->C[k] - y->C[k]) <= GPDM_RETARGET_AXIS_TOL)) {
            snprintf(why, n, "joint '%s' has another axis (pre-rotation)", x->name);
            return 1;
        }
    return 0;
}

int gpdm_retarget_check(const gpdm_skel *model, const gpdm_skel *clip, char *why, size_t n)
{
    char tmp[256];
    if (!why) {
        why = tmp;
        n = sizeof tmp;
    }
    if (n) why[0] = '\0';
    const int nj = model->njoints < clip->njoints ? model->njoints : clip->njoints;
    for (int j = 0; j < nj; j++) {
        char jw[200];
        if (joint_differs(model, clip, j, jw, sizeof jw)) {
            if (model->njoints != clip->njoints || model->nchan != clip->nchan)
                snprintf(why, n, "%d joints / %d channels, not %d / %d; %s", clip->njoints,
                         clip->nchan, model->njoints, model->nchan, jw);
            else
                snprintf(why, n, "%s", jw);
            return 0;
        }
    }
    if (model->njoints != clip->njoints || model->nchan != clip->nchan) {
        snprintf(why, n, "%d joints / %d channels, not %d / %d", clip->njoints, clip->nchan,
                 model->njoints, model->nchan);
        return 0;
    }
    if (model->kind != clip->kind) {
        snprintf(why, n, "%s, not %s (their rotation channels compose in opposite orders)",
                 kind_name(clip->kind), kind_name(model->kind));
        return 0;
    }
    return 1;
}

int gpdm_retarget_same_shape(const gpdm_skel *model, const gpdm_skel *clip)
{
    if (model->njoints != clip->njoints) return 0;
    for (int j = 0; j < model->njoints; j++)
        for (int k = 0; k < 3; k++) {
            const double x = model->joints[j].offset[k], y = clip->joints[j].offset[k];
            if (!(fabs(x - y) <= GPDM_RETARGET_OFFSET_TOL * (1.0 + fabs(x)))) return 0;
        }
    return 1;
}

double gpdm_retarget_hip_height(const gpdm_skel *s)
{
    if (s->njoints < 1) return 0.0;
    double *frame = calloc((size_t)(s->nchan > 0 ? s->nchan : 1), sizeof(double));
    double *pos = malloc((size_t)s->njoints * 3 * sizeof(double));
    double h = 0.0;
    if (frame && pos) {
        gpdm_skel_fk(s, frame, pos, NULL);
        double lo = pos[1];
        for (int j = 1; j < s->njoints; j++)
            if (pos[3 * j + 1] < lo) lo = pos[3 * j + 1];
        h = pos[1] - lo;
    }
    free(frame);
    free(pos);
    return h;
}

double gpdm_retarget_size(const gpdm_skel *s)
{
    double sum = 0.0;
    for (int j = 1; j < s->njoints; j++) {
        const double *o = s->joints[j].offset;
        sum += sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
    }
    return sum;
}

double gpdm_retarget_scale(const gpdm_skel *model, const gpdm_skel *clip)
{
    if (gpdm_retarget_same_shape(model, clip)) return 1.0;
    const double hm = gpdm_retarget_hip_height(model), hc = gpdm_retarget_hip_height(clip);
    if (hm > 0 && hc > 0 && isfinite(hm / hc)) return hm / hc;
    const double sm = gpdm_retarget_size(model), sc = gpdm_retarget_size(clip);
    if (sm > 0 && sc > 0 && isfinite(sm / sc)) return sm / sc;
    return 1.0;
}

int gpdm_retarget_motion(const gpdm_skel *model, const gpdm_skel *clip, const gpdm_motion *m,
                         gpdm_motion *out, double *scale_out, gpdm_err *err)
{
    memset(out, 0, sizeof *out);
    char why[256];
    if (!gpdm_retarget_check(model, clip, why, sizeof why))
        return gpdm_err_set(err, GPDM_ERR_MISMATCH, "%s", why);
    if (m->nchan != clip->nchan || m->nframes < 0 || (m->nframes > 0 && !m->data))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "retarget: motion has %d channels, its skeleton %d", m->nchan,
                            clip->nchan);
    const double s = gpdm_retarget_scale(model, clip);
    int rc = gpdm_motion_alloc(out, m->nframes, m->nchan, m->frame_time, err);
    if (rc) return rc;
    const size_t total = (size_t)m->nframes * (size_t)m->nchan;
    if (total) memcpy(out->data, m->data, total * sizeof *out->data);
    for (size_t i = 0; i < total; i++)
        if (!isfinite(out->data[i])) {
            gpdm_motion_free(out);
            memset(out, 0, sizeof *out);
            return gpdm_err_set(err, GPDM_ERR_NUMERIC, "retarget: non-finite value at frame %zu",
                                i / (size_t)m->nchan);
        }
    if (s != 1.0)
        for (int j = 0; j < model->njoints; j++) {
            const gpdm_joint *jt = &model->joints[j];
            for (int k = 0; k < jt->nchan; k++) {
                if (jt->chan[k] > GPDM_CH_TZ) continue;
                const int c = jt->chan_first + k;
                for (int f = 0; f < m->nframes; f++)
                    out->data[(size_t)f * m->nchan + c] *= s;
            }
        }
    if (scale_out) *scale_out = s;
    return GPDM_OK;
}
