/* footlock: planted feet by moving the root (footlock.h). */
#include "crowd/footlock.h"

#include "gen/sample.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#define GPDM_FOOTLOCK_W0_M 0.005

void gpdm_footlock_opts_init(gpdm_footlock_opts *o)
{
    o->contact_m = GPDM_FOOTLOCK_CONTACT_M;
    o->smooth = GPDM_FOOTLOCK_SMOOTH;
    o->legs = 1;
    o->ease_s = GPDM_FOOTLOCK_EASE_S;
    o->legs_smooth = GPDM_FOOTLOCK_LEGS_SMOOTH;
}

int gpdm_footlock_feet(const gpdm_skel *s, int feet[GPDM_FOOTLOCK_NFEET])
{
    static const char *names[GPDM_FOOTLOCK_NFEET][2] = {{"lfoot", "LeftFoot"},
                                                        {"ltoes", "LeftToeBase"},
                                                        {"rfoot", "RightFoot"},
                                                        {"rtoes", "RightToeBase"}};
    int n = 0;
    for (int f = 0; f < GPDM_FOOTLOCK_NFEET; f++)
        for (int j = 0; j < s->njoints; j++)
            if (!strcasecmp(s->joints[j].name, names[f][0]) ||
                !strcasecmp(s->joints[j].name, names[f][1])) {
                feet[n++] = j;
                break;
            }
    return n;
}

/* World positions (metres) of the nf feet in every frame: P[(t * nf + k) * 3 + c]. */
static int feet_positions(const gpdm_skel *s, const gpdm_motion *mot, double unit_m,
                          const int *feet, int nf, double *P, gpdm_err *err)
{
    double *pos = malloc(sizeof(double) * 3 * (size_t)s->njoints);
    if (!pos) return gpdm_err_set(err, GPDM_ERR_NOMEM, "footlock: out of memory");
    for (int t = 0; t < mot->nframes; t++) {
        gpdm_skel_fk(s, mot->data + (size_t)t * mot->nchan, pos, NULL);
        for (int k = 0; k < nf; k++)
            for (int c = 0; c < 3; c++)
                P[((size_t)t * nf + k) * 3 + c] = pos[3 * feet[k] + c] * unit_m;
    }
    free(pos);
    return GPDM_OK;
}

/* delta_t (T x 2, delta_0 = 0) of footlock.h CORRECTION from the feet positions P. */
static void contact_steps(const double *P, int T, int nf, double contact_m, double *delta,
                          gpdm_footlock_stat *st)
{
    double low[GPDM_FOOTLOCK_NFEET];
    for (int k = 0; k < nf; k++) {
        low[k] = INFINITY;
        for (int t = 0; t < T; t++) low[k] = fmin(low[k], P[((size_t)t * nf + k) * 3 + 1]);
    }
    double slide = 0;
    long nslide = 0;
    delta[0] = delta[1] = 0;
    for (int t = 1; t < T; t++) {
        double dx = 0, dz = 0, ws = 0;
        int n = 0;
        for (int k = 0; k < nf; k++) {
            const double *a = P + ((size_t)(t - 1) * nf + k) * 3, *b = P + ((size_t)t * nf + k) * 3;
            if (a[1] > low[k] + contact_m || b[1] > low[k] + contact_m) continue;
            /* the nearer the ground, the more planted: weight 1 / (height above the lowest + 5 mm) */
            const double w = 1.0 / (0.5 * (a[1] + b[1]) - low[k] + GPDM_FOOTLOCK_W0_M);
            dx += w * (b[0] - a[0]);
            dz += w * (b[2] - a[2]);
            ws += w;
            slide += hypot(b[0] - a[0], b[2] - a[2]);
            nslide++;
            n++;
        }
        delta[2 * t] = n ? -dx / ws : 0;
        delta[2 * t + 1] = n ? -dz / ws : 0;
        st->contact_pairs += n > 0;
    }
    st->slide_before = nslide ? slide / (double)nslide : 0; /* per frame; the caller scales */
}

int gpdm_footlock_offsets(const gpdm_skel *s, const gpdm_motion *mot, double unit_m,
                          const gpdm_footlock_opts *o, double *offset, gpdm_footlock_stat *stat,
                          gpdm_err *err)
{
    gpdm_footlock_stat st = {0, 0, 0};
    if (!s || !mot || !o || !offset || !(unit_m > 0) || !isfinite(unit_m) || mot->nframes < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "footlock: bad arguments");
    if (!(o->contact_m > 0) || !isfinite(o->contact_m) || !(o->smooth >= 0) || o->smooth > 1000)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "footlock: contact band must be > 0 m, smoothing 0 .. 1000 frames");
    const int T = mot->nframes;
    memset(offset, 0, sizeof(double) * 2 * (size_t)T);
    int feet[GPDM_FOOTLOCK_NFEET];
    const int nf = gpdm_footlock_feet(s, feet);
    if (nf == 0 || T < 2) {
        if (stat) *stat = st;
        return GPDM_OK;
    }
    double *P = malloc(sizeof(double) * 3 * (size_t)T * nf);
    if (!P) return gpdm_err_set(err, GPDM_ERR_NOMEM, "footlock: out of memory");
    int rc = feet_positions(s, mot, unit_m, feet, nf, P, err);
    if (!rc) {
        contact_steps(P, T, nf, o->contact_m, offset, &st);
        /* the sampler's low-pass (sample.h PIPELINE 6) around zero: the same Gaussian */
        double *zero = calloc(2 * (size_t)T, sizeof *zero);
        rc = zero ? gpdm_sample_smooth_deviation(offset, zero, T, 2, o->smooth, err)
                  : gpdm_err_set(err, GPDM_ERR_NOMEM, "footlock: out of memory");
        free(zero);
    }
    free(P);
    if (rc) return rc;
    for (int t = 1; t < T; t++) {
        offset[2 * t] += offset[2 * (t - 1)];
        offset[2 * t + 1] += offset[2 * (t - 1) + 1];
    }
    const double x0 = offset[0], z0 = offset[1]; /* the low-pass may have spread into frame 0 */
    for (int t = 0; t < T; t++) {
        offset[2 * t] -= x0;
        offset[2 * t + 1] -= z0;
        st.max_offset_m = fmax(st.max_offset_m, hypot(offset[2 * t], offset[2 * t + 1]));
    }
    if (mot->frame_time > 0) st.slide_before /= mot->frame_time;
    if (stat) *stat = st;
    return GPDM_OK;
}
