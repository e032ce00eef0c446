/* mocap_convert: ASF/BVH skeleton + motion -> BVH-kind skeleton + motion with identical FK,
 * and the continuity-keeping Z-Y-X Euler decomposition. See mocap_convert.h. */
#include "mocap/mocap_convert.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define DEG (180.0 / M_PI)
#define TWO_PI (2.0 * M_PI)

/* a + k*2pi closest to ref */
static double unwrap_to(double a, double ref) { return a + TWO_PI * nearbyint((ref - a) / TWO_PI); }

/* z of R = Rz(z) Ry(y) Rx(x) given x (Shoemake): sz = sx R02 - cx R01, cz = cx R11 - sx R12,
 * exact for the true x whatever y is, so z always matches the chosen x. */
static double z_given_x(const double R[9], double x)
{
    double sx = sin(x), cx = cos(x);
    return atan2(sx * R[2] - cx * R[1], cx * R[4] - sx * R[5]);
}

void gpdm_euler_zyx_from_mat(const double R[9], const double prev_deg[3], double deg_out[3])
{
    /* R = [cz cy, cz sy sx - sz cx, cz sy cx + sz sx;
     *      sz cy, sz sy sx + cz cx, sz sy cx - cz sx;
     *      -sy,   cy sx,            cy cx] */
    double zp = 0, yp = 0, xp = 0;
    if (prev_deg) {
        zp = prev_deg[0] / DEG;
        yp = prev_deg[1] / DEG;
        xp = prev_deg[2] / DEG;
    }
    double cy = hypot(R[0], R[3]), sy = -R[6];
    double yA = atan2(sy, cy);
    double xA = atan2(R[7], R[8]);
    double zA = z_given_x(R, xA);
    /* the two branches: (z, y, x) and (z + pi, pi - y, x + pi), each unwrapped to prev */
    double cand[2][3] = {{zA, yA, xA}, {zA + M_PI, M_PI - yA, xA + M_PI}};
    int best = 0;
    double bestd = INFINITY;
    for (int b = 0; b < 2; b++) {
        cand[b][0] = unwrap_to(cand[b][0], zp);
        cand[b][1] = unwrap_to(cand[b][1], yp);
        cand[b][2] = unwrap_to(cand[b][2], xp);
        double d0 = cand[b][0] - zp, d1 = cand[b][1] - yp, d2 = cand[b][2] - xp;
        double d = d0 * d0 + d1 * d1 + d2 * d2;
        if (d < bestd) {
            bestd = d;
            best = b;
        }
    }
    double z = cand[best][0], y = cand[best][1], x = cand[best][2];
    /* Near gimbal lock (cy -> 0) only x - z (sy > 0) or x + z (sy < 0) is determined: move
     * along that family to the point closest to prev. Moving x by t away from the exact
     * solution costs a reconstruction error of about |t| * cy, so t is limited to keep it
     * below 1e-15; in exact lock the move is free. */
    if (cy < 1e-6) {
        double s = sy > 0 ? 1.0 : -1.0; /* family: (z + s t, x + t) */
        double t = ((xp - x) + s * (zp - z)) / 2.0;
        double tmax = cy > 0 ? 1e-15 / cy : INFINITY;
        if (t > tmax) t = tmax;
        if (t < -tmax) t = -tmax;
        if (t != 0) {
            x += t;
            double zb = z_given_x(R, x); /* the formula follows the branch of x */
            z = unwrap_to(zb, zp);
        }
    }
    deg_out[0] = z * DEG;
    deg_out[1] = y * DEG;
    deg_out[2] = x * DEG;
}

static int has_rot(const gpdm_joint *j)
{
    for (int k = 0; k < j->nchan; k++)
        if (j->chan[k] >= GPDM_CH_RX) return 1;
    return 0;
}

static int has_pos(const gpdm_joint *j)
{
    for (int k = 0; k < j->nchan; k++)
        if (j->chan[k] <= GPDM_CH_TZ) return 1;
    return 0;
}

int gpdm_convert_to_bvh(const gpdm_skel *src, const gpdm_motion *m, double scale,
                        gpdm_skel *out, gpdm_motion *mout, gpdm_err *err)
{
    memset(out, 0, sizeof *out);
    memset(mout, 0, sizeof *mout);
    if (!isfinite(scale) || !(scale > 0))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "convert: scale %g must be finite and > 0",
                            scale);
    if (!src || src->njoints < 1 || !src->joints)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "convert: skeleton has no joints");
    if (!m || m->nchan != src->nchan || m->nframes < 0 ||
        (m->nframes > 0 && m->nchan > 0 && !m->data))
        return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                            "convert: motion has %d channels per frame, skeleton '%s' has %d",
                            m ? m->nchan : -1, src->name, src->nchan);
    for (int j = 0; j < src->njoints; j++) {
        const gpdm_joint *jt = &src->joints[j];
        if ((j == 0) != (jt->parent < 0) || jt->parent >= j)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "convert: joint '%s': the root must come first and every parent "
                                "before its children", jt->name);
        if (jt->is_end && jt->nchan)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "convert: end site '%s' has channels",
                                jt->name);
        if (jt->nchan < 0 || jt->nchan > 6 ||
            (jt->nchan > 0 && (jt->chan_first < 0 || jt->chan_first > src->nchan - jt->nchan)))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "convert: joint '%s' channels lie outside the frame", jt->name);
    }
    size_t nval = (size_t)m->nframes * (size_t)m->nchan;
    for (size_t i = 0; i < nval; i++)
        if (!isfinite(m->data[i]))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                "convert: frame %zu channel %zu is not finite",
                                i / (size_t)m->nchan + 1, i % (size_t)m->nchan + 1);

    int asf = src->kind == GPDM_SKEL_ASF;
    out->kind = GPDM_SKEL_BVH;
    memcpy(out->name, src->name, sizeof out->name);
    out->name[GPDM_NAME_MAX - 1] = '\0';
    memcpy(out->source, src->source, sizeof out->source);
    out->source[sizeof out->source - 1] = '\0';
    out->length_unit = 1.0;
    out->angles_in_degrees = 1;
    static const gpdm_chan pos_zyx[6] = {GPDM_CH_TX, GPDM_CH_TY, GPDM_CH_TZ,
                                         GPDM_CH_RZ, GPDM_CH_RY, GPDM_CH_RX};
    for (int j = 0; j < src->njoints; j++) {
        const gpdm_joint *sj = &src->joints[j];
        gpdm_joint nj;
        memset(&nj, 0, sizeof nj);
        memcpy(nj.name, sj->name, sizeof nj.name);
        nj.name[GPDM_NAME_MAX - 1] = '\0';
        nj.parent = sj->parent;
        nj.is_end = sj->is_end;
        for (int i = 0; i < 3; i++) nj.offset[i] = sj->offset[i] * scale;
        gpdm_mat3_identity(nj.C);
        if (!asf) {
            nj.nchan = sj->nchan;
            memcpy(nj.chan, sj->chan, sizeof nj.chan);
        } else if (!sj->is_end) {
            int pos = j == 0 || has_pos(sj);
            nj.nchan = pos ? 6 : 3;
            memcpy(nj.chan, pos ? pos_zyx : pos_zyx + 3, (size_t)nj.nchan * sizeof(gpdm_chan));
        }
        if (gpdm_skel_add_joint(out, &nj) < 0) {
            gpdm_skel_free(out);
            memset(out, 0, sizeof *out);
            return gpdm_err_set(err, GPDM_ERR_NOMEM, "convert: out of memory");
        }
    }
    int rc = gpdm_motion_alloc(mout, m->nframes, out->nchan, m->frame_time, err);
    double *prev = calloc((size_t)src->njoints * 3, sizeof(double));
    if (rc || !prev) {
        free(prev);
        gpdm_skel_free(out);
        gpdm_motion_free(mout);
        memset(out, 0, sizeof *out);
        memset(mout, 0, sizeof *mout);
        return rc ? rc : gpdm_err_set(err, GPDM_ERR_NOMEM, "convert: out of memory");
    }
    for (int f = 0; f < m->nframes; f++) {
        const double *row = m->data + (size_t)f * (size_t)m->nchan;
        double *orow = mout->data + (size_t)f * (size_t)mout->nchan;
        for (int j = 0; j < src->njoints; j++) {
            const gpdm_joint *sj = &src->joints[j], *oj = &out->joints[j];
            if (oj->nchan == 0) continue;
            double *o = orow + oj->chan_first;
            if (!asf) {
                for (int k = 0; k < sj->nchan; k++) {
                    double v = row[sj->chan_first + k];
                    o[k] = sj->chan[k] <= GPDM_CH_TZ ? v * scale : v;
                }
                continue;
            }
            double L[9], t[3];
            gpdm_skel_joint_local(src, j, row, L, t);
            if (oj->nchan == 6) {
                for (int i = 0; i < 3; i++) o[i] = t[i] * scale;
                o += 3;
            }
            if (has_rot(sj)) {
                gpdm_euler_zyx_from_mat(L, &prev[3 * j], o);
                memcpy(&prev[3 * j], o, 3 * sizeof(double));
            } else {
                o[0] = o[1] = o[2] = 0.0; /* no rotation channels: L = C C^T = I exactly */
            }
        }
    }
    free(prev);
    return GPDM_OK;
}
