/* mocap: format dispatch and motion summaries. */
#include "mocap/mocap.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_bvh.h"

gpdm_mocap_format gpdm_mocap_format_of(const char *path)
{
    const char *dot = strrchr(path, '.');
    const char *slash = strrchr(path, '/');
    if (!dot || (slash && dot < slash)) return GPDM_FMT_UNKNOWN;
    if (!strcasecmp(dot, ".asf")) return GPDM_FMT_ASF;
    if (!strcasecmp(dot, ".amc")) return GPDM_FMT_AMC;
    if (!strcasecmp(dot, ".bvh")) return GPDM_FMT_BVH;
    return GPDM_FMT_UNKNOWN;
}

int gpdm_mocap_guess_asf(const char *amc_path, char *buf, size_t bufsz)
{
    const char *slash = strrchr(amc_path, '/');
    const char *base = slash ? slash + 1 : amc_path;
    size_t dirlen = (size_t)(base - amc_path);
    size_t n = 0;
    while (base[n] && base[n] != '_' && base[n] != '.') n++;
    if (n == 0 || base[n] != '_') {
        if (bufsz) buf[0] = '\0';
        return 0;
    }
    int w = snprintf(buf, bufsz, "%.*s%.*s.asf", (int)dirlen, amc_path, (int)n, base);
    if (w < 0 || (size_t)w >= bufsz) return 0;
    struct stat st;
    return stat(buf, &st) == 0 && S_ISREG(st.st_mode);
}

int gpdm_mocap_load(const char *skel_path, const char *motion_path, gpdm_skel *skel,
                    gpdm_motion *m, gpdm_err *err)
{
    memset(skel, 0, sizeof *skel);
    memset(m, 0, sizeof *m);
    gpdm_mocap_format f = gpdm_mocap_format_of(motion_path);
    if (f == GPDM_FMT_BVH) return gpdm_bvh_read(motion_path, skel, m, err);
    if (f != GPDM_FMT_AMC)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "%s: not a motion file (expected .amc with an .asf, or .bvh)",
                            motion_path);
    char guess[4096];
    if (!skel_path) {
        if (!gpdm_mocap_guess_asf(motion_path, guess, sizeof guess))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "%s: no skeleton given (-a SKEL.asf) and %s not found",
                                motion_path, guess[0] ? guess : "no SUBJECT.asf");
        skel_path = guess;
    } else if (gpdm_mocap_format_of(skel_path) != GPDM_FMT_ASF) {
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: not an .asf skeleton file", skel_path);
    }
    int rc = gpdm_asf_read(skel_path, skel, err);
    if (rc) return rc;
    rc = gpdm_amc_read(motion_path, skel, m, err);
    if (rc) gpdm_skel_free(skel);
    return rc;
}

double gpdm_skel_unit_m(const gpdm_skel *s)
{
    if (s->kind == GPDM_SKEL_ASF && s->length_unit > 0) return 0.0254 / s->length_unit;
    return 0.0;
}

double gpdm_skel_size(const gpdm_skel *s)
{
    if (!s || s->njoints < 1) return 0.0;
    double *frame = calloc((size_t)(s->nchan > 0 ? s->nchan : 1), sizeof(double));
    double *pos = malloc((size_t)s->njoints * 3 * sizeof(double));
    double size = 0.0;
    if (frame && pos) {
        gpdm_skel_fk(s, frame, pos, NULL);
        for (int k = 0; k < 3; k++) {
            double lo = pos[k], hi = pos[k];
            for (int j = 1; j < s->njoints; j++) {
                lo = fmin(lo, pos[3 * j + k]);
                hi = fmax(hi, pos[3 * j + k]);
            }
            if (hi - lo > size) size = hi - lo;
        }
    }
    free(frame);
    free(pos);
    return isfinite(size) ? size : 0.0;
}

/* the candidates of UNIT GUESS (mocap.h), also the names gpdm_unit_parse knows */
static const struct {
    const char *name;
    double m;
} unit_table[] = {
    {"m", 1.0}, {"cmu", 0.0254 / 0.45}, {"in", 0.0254}, {"cm", 0.01}, {"mm", 0.001},
};

double gpdm_skel_guess_unit_m(const gpdm_skel *s, const char **name)
{
    double size = gpdm_skel_size(s);
    int best = 0;
    if (size > 0) {
        double best_d = INFINITY;
        for (int i = 0; i < (int)(sizeof unit_table / sizeof unit_table[0]); i++) {
            double d = fabs(log(size * unit_table[i].m / GPDM_UNIT_HUMAN_M));
            if (d < best_d) {
                best_d = d;
                best = i;
            }
        }
    }
    if (name) *name = unit_table[best].name;
    return unit_table[best].m;
}

double gpdm_unit_parse(const char *text)
{
    if (!text || !*text) return 0.0;
    for (int i = 0; i < (int)(sizeof unit_table / sizeof unit_table[0]); i++)
        if (!strcasecmp(text, unit_table[i].name)) return unit_table[i].m;
    char *end;
    double v = strtod(text, &end);
    if (*end || !isfinite(v) || !(v > 0) || v > 1e6) return 0.0;
    return v;
}

int gpdm_motion_summarise(const gpdm_skel *s, const gpdm_motion *m, gpdm_motion_summary *out,
                          gpdm_err *err)
{
    memset(out, 0, sizeof *out);
    if (m->nchan != s->nchan)
        return gpdm_err_set(err, GPDM_ERR_MISMATCH, "motion has %d channels, skeleton %d",
                            m->nchan, s->nchan);
    out->nframes = m->nframes;
    out->fps = m->frame_time > 0 ? 1.0 / m->frame_time : 0.0;
    out->duration_s = m->nframes * m->frame_time;
    out->height = gpdm_skel_height(s);
    if (m->nframes == 0 || s->njoints == 0) return GPDM_OK;
    double *pos = malloc((size_t)s->njoints * 3 * sizeof(double));
    if (!pos) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    double prev[3] = {0, 0, 0};
    out->lowest_y = INFINITY;
    for (int f = 0; f < m->nframes; f++) {
        gpdm_skel_fk(s, m->data + (size_t)f * m->nchan, pos, NULL);
        for (int j = 0; j < s->njoints; j++)
            if (pos[3 * j + 1] < out->lowest_y) out->lowest_y = pos[3 * j + 1];
        if (f == 0) memcpy(out->root_start, pos, sizeof out->root_start);
        else out->root_path_len += hypot(pos[0] - prev[0], pos[2] - prev[2]);
        memcpy(prev, pos, sizeof prev);
    }
    memcpy(out->root_end, prev, sizeof out->root_end);
    out->root_travel = hypot(out->root_end[0] - out->root_start[0],
                             out->root_end[2] - out->root_start[2]);
    free(pos);
    return GPDM_OK;
}

int gpdm_motion_lead_rest(const gpdm_skel *s, const gpdm_motion *m, double *ratio)
{
    if (ratio) *ratio = 0.0;
    if (!s || !m || !m->data || m->nframes < 4 || s->njoints < 2 || m->nchan != s->nchan) return 0;
    const int n = m->nframes;
    int W = (int)ceil(0.25 / (m->frame_time > 0 ? m->frame_time : 1.0 / 120));
    if (W > (n - 1) / 4) W = (n - 1) / 4;
    if (W < 2) W = 2;
    if (n - 1 <= W) return 0;
    const size_t J = (size_t)s->njoints;
    double *a = malloc(J * 3 * sizeof *a), *b = malloc(J * 3 * sizeof *b);
    double *step = malloc((size_t)n * sizeof *step);
    int drop = 0;
    if (a && b && step) {
        double *prev = a, *cur = b, M = 0.0;
        for (int f = 0; f < n; f++) {
            gpdm_skel_fk(s, m->data + (size_t)f * (size_t)m->nchan, cur, NULL);
            for (size_t j = J; j-- > 0;) /* root-relative (joint 0 is the root) */
                for (int k = 0; k < 3; k++) cur[3 * j + k] -= cur[k];
            step[f] = 0.0;
            for (size_t j = 1; f > 0 && j < J; j++) {
                double dx = cur[3 * j] - prev[3 * j], dy = cur[3 * j + 1] - prev[3 * j + 1],
                       dz = cur[3 * j + 2] - prev[3 * j + 2];
                step[f] = fmax(step[f], sqrt(dx * dx + dy * dy + dz * dz));
            }
            if (f > W) M = fmax(M, step[f]);
            double *t = prev;
            prev = cur;
            cur = t;
        }
        if (M > 0.0 && isfinite(M) && isfinite(step[1])) {
            if (ratio) *ratio = step[1] / M;
            if (step[1] > GPDM_LEAD_REST_RATIO * M) {
                drop = 1;
                for (int f = 2; f <= W; f++)
                    if (step[f] > GPDM_LEAD_REST_BLEND * M) drop = f;
            }
        }
    }
    free(a);
    free(b);
    free(step);
    return drop;
}
