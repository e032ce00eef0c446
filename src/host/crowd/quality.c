/* quality: jitter, foot skate, nearest pose, pairwise variety and coverage of generated
 * motions against their training clip (definitions in quality.h). */
#include "crowd/quality.h"

#include <cblas.h>
#include <ctype.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "mocap/mocap.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static const char *const foot_names[GPDM_QUALITY_NFEET][2] = {{"lfoot", "LeftFoot"},
                                                              {"ltoes", "LeftToeBase"},
                                                              {"rfoot", "RightFoot"},
                                                              {"rtoes", "RightToeBase"}};

void gpdm_quality_opts_default(gpdm_quality_opts *o)
{
    o->subsample = 0;
    o->fps = 0;
    o->contact_m = 0.03;
    o->shift_s = 0.6;
    o->window_s = 1.0 / 3.0;
    o->hop = 0.25;
    o->cover_m = 0.05;
}

static int name_eq(const char *a, const char *b)
{
    for (; *a && *b; a++, b++)
        if (tolower((unsigned char)*a) != tolower((unsigned char)*b)) return 0;
    return *a == *b;
}

int gpdm_quality_is_foot(const char *name)
{
    for (int f = 0; f < GPDM_QUALITY_NFEET; f++)
        if (name_eq(name, foot_names[f][0]) || name_eq(name, foot_names[f][1])) return 1;
    return 0;
}

double gpdm_quality_heading_deg(const double R[9], double prev_deg)
{
    const double fx = R[2], fy = R[5], fz = R[8];
    const double h2 = fx * fx + fz * fz, n2 = h2 + fy * fy;
    if (!(h2 > 1e-12 * n2)) return prev_deg;
    return atan2(fx, fz) * (180.0 / M_PI);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static const char *nm(const char *s)
{
    return s ? s : "motion";
}

static double norm3(const double *v)
{
    return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

/* ---- skeletons ------------------------------------------------------------------------ */

static int has_translation(const gpdm_joint *jt)
{
    for (int k = 0; k < jt->nchan; k++)
        if (jt->chan[k] <= GPDM_CH_TZ) return 1;
    return 0;
}

int gpdm_quality_match(const gpdm_skel *ref, const char *ref_name, double ref_unit_m,
                       const gpdm_skel *s, const char *name, double *scale, int *map, gpdm_err *err)
{
    const char *rn = nm(ref_name), *n = nm(name);
    if (!ref || !s || ref->njoints < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: no skeleton", n);
    if (s->njoints != ref->njoints)
        return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                            "%s: skeleton does not match the training skeleton %s: %d joints, "
                            "the training's has %d",
                            n, rn, s->njoints, ref->njoints);
    int *m = map ? map : malloc((size_t)ref->njoints * sizeof(int));
    if (!m) return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", n);
    int rc = 0;
    double sr = 0, ss = 0;
    for (int i = 0; i < ref->njoints && !rc; i++) {
        int j = -1;
        for (int k = 0; k < s->njoints && j < 0; k++)
            if (!strcmp(s->joints[k].name, ref->joints[i].name)) j = k;
        for (int k = 0; k < s->njoints && j < 0; k++)
            if (name_eq(s->joints[k].name, ref->joints[i].name)) j = k;
        if (j < 0) {
            rc = gpdm_err_set(err, GPDM_ERR_MISMATCH,
                              "%s: skeleton does not match the training skeleton %s: no joint "
                              "'%s'",
                              n, rn, ref->joints[i].name);
            break;
        }
        m[i] = j;
    }
    for (int i = 0; i < ref->njoints && !rc; i++) {
        const int pr = ref->joints[i].parent, ps = s->joints[m[i]].parent;
        if ((pr < 0) != (ps < 0) || (pr >= 0 && m[pr] != ps)) {
            rc = gpdm_err_set(err, GPDM_ERR_MISMATCH,
                              "%s: skeleton does not match the training skeleton %s: joint "
                              "'%s' hangs from '%s', in the training from '%s'",
                              n, rn, s->joints[m[i]].name, ps >= 0 ? s->joints[ps].name : "(none)",
                              pr >= 0 ? ref->joints[pr].name : "(none)");
            break;
        }
        if (pr >= 0) {
            sr += norm3(ref->joints[i].offset);
            ss += norm3(s->joints[m[i]].offset);
        }
    }
    double sc = 1.0;
    if (!rc) {
        if (sr > 0 && !(ss > 0))
            rc = gpdm_err_set(err, GPDM_ERR_MISMATCH,
                              "%s: skeleton does not match the training skeleton %s: all its "
                              "bones have length 0",
                              n, rn);
        else if (sr > 0)
            sc = ss / sr;
        if (!isfinite(sc) || !(sc > 0))
            rc = gpdm_err_set(err, GPDM_ERR_MISMATCH, "%s: skeleton size is not finite", n);
    }
    const double cm = ref_unit_m > 0 ? 0.01 / ref_unit_m : 0.0;
    for (int i = 1; i < ref->njoints && !rc; i++) {
        if (ref->joints[i].parent < 0) continue;
        const double *o = ref->joints[i].offset, *q = s->joints[m[i]].offset;
        const double d[3] = {q[0] / sc - o[0], q[1] / sc - o[1], q[2] / sc - o[2]};
        if (norm3(d) > 0.1 * norm3(o) + cm + 1e-9 * sr) {
            const double u = ref_unit_m > 0 ? 100 * ref_unit_m : 1;
            rc = gpdm_err_set(err, GPDM_ERR_MISMATCH,
                              "%s: skeleton does not match the training skeleton %s: the offset "
                              "of '%s' is (%.3g %.3g %.3g) %s, the training's (%.3g %.3g %.3g)",
                              n, rn, ref->joints[i].name, q[0] / sc * u, q[1] / sc * u,
                              q[2] / sc * u, ref_unit_m > 0 ? "cm" : "units", o[0] * u, o[1] * u,
                              o[2] * u);
        }
    }
    if (!map) free(m);
    if (!rc && scale) *scale = sc;
    return rc;
}

/* The measured joints of ref (root first) and, for every joint, the measured joint it
 * coincides with (rep). Returns J. */
static int joint_set(const gpdm_skel *ref, int *joints, int *rep)
{
    double size = 0;
    for (int i = 1; i < ref->njoints; i++)
        size += norm3(ref->joints[i].offset);
    const double tiny = 1e-9 * (size > 0 ? size / ref->njoints : 1.0);
    int J = 0;
    for (int i = 0; i < ref->njoints; i++) {
        const gpdm_joint *jt = &ref->joints[i];
        rep[i] = -1;
        if (jt->parent >= 0 && !has_translation(jt)) {
            if (norm3(jt->offset) <= tiny) {
                rep[i] = rep[jt->parent];
            } else {
                for (int k = 0; k < i && rep[i] < 0; k++) {
                    const gpdm_joint *sb = &ref->joints[k];
                    if (sb->parent != jt->parent || has_translation(sb)) continue;
                    const double d[3] = {sb->offset[0] - jt->offset[0],
                                         sb->offset[1] - jt->offset[1],
                                         sb->offset[2] - jt->offset[2]};
                    if (norm3(d) <= tiny) rep[i] = rep[k];
                }
            }
        }
        if (rep[i] < 0) {
            rep[i] = J;
            joints[J++] = i;
        }
    }
    return J;
}

/* ---- one motion at the measurement rate ----------------------------------------------- */

typedef struct qclip {
    int T;
    double *pos; /* T x J x 3, world, metres */
    double *rel; /* T x D (D = 3 (J - 1)), root-relative */
    double *nrm; /* T: |rel(t)|^2 */
} qclip;

static void qclip_free(qclip *c)
{
    free(c->pos);
    free(c->rel);
    free(c->nrm);
    memset(c, 0, sizeof *c);
}

static void catmull_rom(const double *src, int n, int w, double u, double *out)
{
    int i = (int)floor(u);
    if (i < 0) i = 0;
    if (i > n - 1) i = n - 1;
    const double s = u - i;
    const int i0 = i > 0 ? i - 1 : 0, i2 = i + 1 < n ? i + 1 : n - 1,
              i3 = i + 2 < n ? i + 2 : n - 1;
    const double *p0 = src + (size_t)i0 * w, *p1 = src + (size_t)i * w, *p2 = src + (size_t)i2 * w,
                 *p3 = src + (size_t)i3 * w;
    const double s2 = s * s, s3 = s2 * s;
    for (int k = 0; k < w; k++)
        out[k] = 0.5 * (2 * p1[k] + (p2[k] - p0[k]) * s +
                        (2 * p0[k] - 5 * p1[k] + 4 * p2[k] - p3[k]) * s2 +
                        (3 * p1[k] - p0[k] - 3 * p2[k] + p3[k]) * s3);
}

/* Checks motion in (called name) and brings it to `rate`: FK with map (training joint ->
 * in's joint), the J measured joints `joints` (training indices), unit_m; *K_out = K when
 * subsampled by K, 0 when resampled. */
static int prepare(const gpdm_quality_input *in, const char *name, const int *map,
                   const int *joints, int J, double unit_m, double rate, qclip *c, int *K_out,
                   gpdm_err *err)
{
    const gpdm_skel *s = in->skel;
    const gpdm_motion *m = in->motion;
    memset(c, 0, sizeof *c);
    const int n = m->nframes;
    const double r0 = 1.0 / m->frame_time;
    const double ratio = r0 / rate;
    const double Kd = nearbyint(ratio);
    const int integer = Kd >= 1 && fabs(ratio - Kd) <= 1e-6 * ratio;
    const int T =
        n < 1 ? 0 : (integer ? (n - 1) / (int)Kd + 1 : (int)floor((n - 1) / ratio + 1e-9) + 1);
    if (T < 3)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "%s: %d frame%s at %g fps: fewer than 3 at the measurement rate %g fps",
                            name, n, n == 1 ? "" : "s", r0, rate);
    if (K_out) *K_out = integer ? (int)Kd : 0;
    const int w = 3 * J + 3; /* positions + the root's forward axis */
    const int D = 3 * (J - 1);
    double *src = malloc((size_t)n * w * sizeof(double));
    double *fp = malloc((size_t)s->njoints * 3 * sizeof(double));
    double *fr = malloc((size_t)s->njoints * 9 * sizeof(double));
    c->T = T;
    c->pos = malloc((size_t)T * 3 * J * sizeof(double));
    c->rel = malloc((size_t)T * (D > 0 ? D : 1) * sizeof(double));
    c->nrm = malloc((size_t)T * sizeof(double));
    int rc = 0;
    if (!src || !fp || !fr || !c->pos || !c->rel || !c->nrm) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", name);
        goto done;
    }
    const int root = map[joints[0]];
    for (int f = 0; f < n; f++) {
        if (integer && f % (int)Kd) continue;
        gpdm_skel_fk(s, m->data + (size_t)f * m->nchan, fp, fr);
        double *row = src + (size_t)f * w;
        for (int k = 0; k < J; k++)
            for (int i = 0; i < 3; i++)
                row[3 * k + i] = unit_m * fp[3 * map[joints[k]] + i];
        row[3 * J] = fr[9 * root + 2];
        row[3 * J + 1] = fr[9 * root + 5];
        row[3 * J + 2] = fr[9 * root + 8];
    }
    double *tmp = malloc((size_t)w * sizeof(double));
    if (!tmp) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", name);
        goto done;
    }
    double h = 0;
    for (int t = 0; t < T; t++) {
        const double *row;
        if (integer) {
            row = src + (size_t)t * (int)Kd * w;
        } else {
            catmull_rom(src, n, w, t * ratio, tmp);
            row = tmp;
        }
        memcpy(c->pos + (size_t)t * 3 * J, row, (size_t)3 * J * sizeof(double));
        const double R[9] = {0, 0, row[3 * J], 0, 0, row[3 * J + 1], 0, 0, row[3 * J + 2]};
        h = gpdm_quality_heading_deg(R, h);
        const double ch = cos(h * M_PI / 180), sh = sin(h * M_PI / 180);
        const double *p = c->pos + (size_t)t * 3 * J;
        double *r = c->rel + (size_t)t * D, nn = 0;
        for (int k = 1; k < J; k++) {
            const double dx = p[3 * k] - p[0], dy = p[3 * k + 1] - p[1], dz = p[3 * k + 2] - p[2];
            r[3 * (k - 1)] = ch * dx - sh * dz;
            r[3 * (k - 1) + 1] = dy;
            r[3 * (k - 1) + 2] = sh * dx + ch * dz;
            nn += dx * dx + dy * dy + dz * dz;
        }
        c->nrm[t] = nn;
    }
    free(tmp);
done:
    free(src);
    free(fp);
    free(fr);
    if (rc) qclip_free(c);
    return rc;
}

static int check_motion(const gpdm_quality_input *in, const char *name, gpdm_err *err)
{
    if (!in->skel || !in->motion) return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: no motion", name);
    const gpdm_motion *m = in->motion;
    if (m->nchan != in->skel->nchan)
        return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                            "%s: motion has %d channels per frame, its skeleton %d", name, m->nchan,
                            in->skel->nchan);
    if (m->nframes < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: the motion has no frames", name);
    if (!m->data) return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: the motion has no data", name);
    if (!isfinite(m->frame_time) || !(m->frame_time > 0))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "%s: frame time %g is not a positive number",
                            name, m->frame_time);
    for (size_t i = 0; i < (size_t)m->nframes * m->nchan; i++)
        if (!isfinite(m->data[i]))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                "%s: frame %zu, channel %zu is not a finite number", name,
                                i / m->nchan, i % m->nchan);
    if (!isfinite(in->unit_m) || in->unit_m < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: unit %g m is not a number >= 0", name,
                            in->unit_m);
    return 0;
}

/* ---- the measures --------------------------------------------------------------------- */

static double jitter_of(const qclip *c, int J, double dt)
{
    double acc = 0;
    for (int t = 1; t + 1 < c->T; t++) {
        const double *a = c->pos + (size_t)(t - 1) * 3 * J, *b = a + 3 * J, *d = b + 3 * J;
        for (int k = 0; k < 3 * J; k++) {
            const double s = a[k] - 2 * b[k] + d[k];
            acc += s * s;
        }
    }
    return sqrt(acc / ((double)(c->T - 2) * J)) / (dt * dt);
}

static double skate_of(const qclip *c, int J, const int *feet, int nf, double dt, double band)
{
    double sum = 0;
    long cnt = 0;
    for (int f = 0; f < nf; f++) {
        const int k = feet[f];
        double lo = INFINITY;
        for (int t = 0; t < c->T; t++)
            lo = fmin(lo, c->pos[((size_t)t * J + k) * 3 + 1]);
        for (int t = 0; t + 1 < c->T; t++) {
            const double *a = c->pos + ((size_t)t * J + k) * 3, *b = a + 3 * J;
            if (a[1] <= lo + band && b[1] <= lo + band) {
                sum += hypot(b[0] - a[0], b[2] - a[2]) / dt;
                cnt++;
            }
        }
    }
    return cnt ? sum / (double)cnt : NAN;
}

static double sqdist(const double *a, const double *b, int D)
{
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0; /* four chains: the sum is latency-bound */
    int k = 0;
    for (; k + 4 <= D; k += 4) {
        const double d0 = a[k] - b[k], d1 = a[k + 1] - b[k + 1], d2 = a[k + 2] - b[k + 2],
                     d3 = a[k + 3] - b[k + 3];
        s0 += d0 * d0;
        s1 += d1 * d1;
        s2 += d2 * d2;
        s3 += d3 * d3;
    }
    for (; k < D; k++)
        s0 += (a[k] - b[k]) * (a[k] - b[k]);
    return (s0 + s1) + (s2 + s3);
}

/* Nearest training pose of every frame of agent a and the coverage of the training windows
 * (covered[w] set to 1). G: scratch a.T x tr.T. */
static void nearest_cover(const qclip *a, const qclip *tr, int D, int W, int H, int nwin,
                          double cover_m, double *G, unsigned char *covered, double *sum_cm,
                          double *max_cm)
{
    const int Ta = a->T, Tt = tr->T;
    const double P = D / 3.0;
    cblas_dgemm(CblasRowMajor, CblasNoTrans, CblasTrans, Ta, Tt, D, 1.0, a->rel, D, tr->rel, D, 0.0,
                G, Tt);
    double sum = 0, mx = 0;
    for (int i = 0; i < Ta; i++) {
        double *g = G + (size_t)i * Tt, best = INFINITY;
        int bt = 0;
        for (int t = 0; t < Tt; t++) {
            double d = a->nrm[i] + tr->nrm[t] - 2 * g[t];
            if (d < 0) d = 0;
            g[t] = d; /* squared distance summed over the points */
            if (d < best) {
                best = d;
                bt = t;
            }
        }
        double e = sqdist(a->rel + (size_t)i * D, tr->rel + (size_t)bt * D, D);
        /* the expansion's rounding can hide a better frame only within its own error */
        const double tol = 1e-12 * (a->nrm[i] + tr->nrm[bt]) * 64;
        for (int t = 0; t < Tt; t++)
            if (t != bt && g[t] <= best + tol)
                e = fmin(e, sqdist(a->rel + (size_t)i * D, tr->rel + (size_t)t * D, D));
        const double cm = 100 * sqrt(e / P);
        sum += cm;
        mx = fmax(mx, cm);
    }
    *sum_cm += sum;
    *max_cm = fmax(*max_cm, mx);
    const double thr = (double)W * P * cover_m * cover_m;
    for (int w = 0; w < nwin; w++) {
        if (covered[w]) continue;
        const int s = w * H;
        for (int a0 = 0; a0 + W <= Ta && !covered[w]; a0++) {
            double acc = 0;
            int k = 0;
            for (; k < W && acc <= thr; k++)
                acc += G[(size_t)(a0 + k) * Tt + s + k];
            if (k == W && acc <= thr) covered[w] = 1;
        }
    }
}

/* ---- pairwise distances by FFT cross-correlation -------------------------------------- */

typedef struct fft_plan {
    int L;
    double *tw; /* L/2 twiddles e^{-2 pi i k / L}, interleaved */
    int *rev;
} fft_plan;

static void fft_free(fft_plan *p)
{
    free(p->tw);
    free(p->rev);
}

static int fft_init(fft_plan *p, int L)
{
    p->L = L;
    p->tw = malloc((size_t)L * sizeof(double));
    p->rev = malloc((size_t)L * sizeof(int));
    if (!p->tw || !p->rev) return -1;
    for (int k = 0; k < L / 2; k++) {
        p->tw[2 * k] = cos(2 * M_PI * k / L);
        p->tw[2 * k + 1] = -sin(2 * M_PI * k / L);
    }
    int bits = 0;
    while ((1 << bits) < L)
        bits++;
    for (int i = 0; i < L; i++) {
        int r = 0;
        for (int b = 0; b < bits; b++)
            if (i & (1 << b)) r |= 1 << (bits - 1 - b);
        p->rev[i] = r;
    }
    return 0;
}

/* In place, x = L interleaved complex values; inverse includes the 1/L. */
static void fft_run(const fft_plan *p, double *x, int inverse)
{
    const int L = p->L;
    for (int i = 0; i < L; i++) {
        const int j = p->rev[i];
        if (i < j) {
            double t = x[2 * i];
            x[2 * i] = x[2 * j];
            x[2 * j] = t;
            t = x[2 * i + 1];
            x[2 * i + 1] = x[2 * j + 1];
            x[2 * j + 1] = t;
        }
    }
    const double sg = inverse ? -1.0 : 1.0;
    for (int len = 2; len <= L; len <<= 1) {
        const int half = len / 2, step = L / len;
        for (int i = 0; i < L; i += len)
            for (int k = 0; k < half; k++) {
                const double wr = p->tw[2 * k * step], wi = sg * p->tw[2 * k * step + 1];
                double *a = x + 2 * (i + k), *b = x + 2 * (i + k + half);
                const double tr = b[0] * wr - b[1] * wi, ti = b[0] * wi + b[1] * wr;
                b[0] = a[0] - tr;
                b[1] = a[1] - ti;
                a[0] += tr;
                a[1] += ti;
            }
    }
    if (inverse)
        for (int i = 0; i < 2 * L; i++)
            x[i] /= L;
}

/* exact mean (over the common frames) of the squared distance summed over the points, at
 * shift s (b's frame t + s against a's t) */
static double pair_exact(const qclip *a, const qclip *b, int D, int s)
{
    const int lo = s < 0 ? -s : 0, hi = a->T < b->T - s ? a->T : b->T - s;
    double acc = 0;
    for (int t = lo; t < hi; t++)
        acc += sqdist(a->rel + (size_t)t * D, b->rel + (size_t)(t + s) * D, D);
    return acc / (hi - lo);
}

static int pairwise(const qclip *cl, int n, int D, int S, gpdm_quality_result *res, gpdm_err *err)
{
    int Tmax = 0;
    for (int a = 0; a < n; a++)
        Tmax = cl[a].T > Tmax ? cl[a].T : Tmax;
    int L = 4;
    while (L < Tmax + S + 1)
        L <<= 1;
    const int Dc = (D + 1) / 2;
    const double P = D / 3.0;
    const size_t per = (size_t)Dc * L * 2;
    double *spec = malloc((size_t)n * per * sizeof(double));
    double **cum = calloc((size_t)n, sizeof(double *));
    double *acc = malloc((size_t)L * 4 * sizeof(double)); /* interleaved, then re[L] im[L] */
    double *dv = malloc((size_t)(2 * S + 1) * sizeof(double));
    fft_plan fp = {0};
    int rc = 0;
    if (!spec || !cum || !acc || !dv || fft_init(&fp, L)) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "quality: out of memory for %d agents' spectra", n);
        goto done;
    }
    /* spectra of the complex signals z_k(t) = rel(t)[2k] + i rel(t)[2k+1], stored split:
     * L real parts then L imaginary parts, so the pair products vectorise */
    for (int a = 0; a < n; a++) {
        const qclip *c = &cl[a];
        cum[a] = malloc((size_t)(c->T + 1) * sizeof(double));
        if (!cum[a]) {
            rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "quality: out of memory");
            goto done;
        }
        cum[a][0] = 0;
        for (int t = 0; t < c->T; t++)
            cum[a][t + 1] = cum[a][t] + c->nrm[t];
        for (int k = 0; k < Dc; k++) {
            double *z = acc, *zs = spec + a * per + (size_t)k * L * 2;
            memset(z, 0, (size_t)L * 2 * sizeof(double));
            for (int t = 0; t < c->T; t++) {
                z[2 * t] = c->rel[(size_t)t * D + 2 * k];
                z[2 * t + 1] = 2 * k + 1 < D ? c->rel[(size_t)t * D + 2 * k + 1] : 0.0;
            }
            fft_run(&fp, z, 0);
            for (int w = 0; w < L; w++) {
                zs[w] = z[2 * w];
                zs[L + w] = z[2 * w + 1];
            }
        }
    }
    double sum = 0;
    res->pair_min_cm = INFINITY;
    double *restrict pr = acc + 2 * L, *restrict pi = acc + 3 * L;
    for (int a = 0; a < n; a++)
        for (int b = a + 1; b < n; b++) {
            const qclip *ca = &cl[a], *cb = &cl[b];
            memset(pr, 0, (size_t)L * 2 * sizeof(double));
            /* P(w) = sum_k conj(Za_k(w)) Zb_k(w); its inverse FFT is the cross-correlation
             * c(s) = sum_t conj(z_a(t)) z_b(t + s), whose real part is sum_t a(t) . b(t + s) */
            for (int k = 0; k < Dc; k++) {
                const double *restrict ar = spec + a * per + (size_t)k * L * 2, *restrict ai =
                                                                                    ar + L;
                const double *restrict br = spec + b * per + (size_t)k * L * 2, *restrict bi =
                                                                                    br + L;
                for (int w = 0; w < L; w += 4) /* L is a power of 2, >= 4 */
                    for (int v = w; v < w + 4; v++) {
                        pr[v] += ar[v] * br[v] + ai[v] * bi[v];
                        pi[v] += ar[v] * bi[v] - ai[v] * br[v];
                    }
            }
            for (int w = 0; w < L; w++) {
                acc[2 * w] = pr[w];
                acc[2 * w + 1] = pi[w];
            }
            fft_run(&fp, acc, 1);
            const int minov = ((ca->T < cb->T ? ca->T : cb->T) + 1) / 2;
            const double tol = 1e-10 * (cum[a][ca->T] + cum[b][cb->T]);
            double best = INFINITY;
            int bs = 0;
            for (int s = -S; s <= S; s++) {
                dv[s + S] = INFINITY;
                const int lo = s < 0 ? -s : 0, hi = ca->T < cb->T - s ? ca->T : cb->T - s;
                if (hi - lo < minov) continue;
                const double c = acc[2 * ((s + L) % L)];
                const double ss = cum[a][hi] - cum[a][lo] + cum[b][hi + s] - cum[b][lo + s] - 2 * c;
                dv[s + S] = ss;
                const double d = ss / (hi - lo);
                if (d < best) {
                    best = d;
                    bs = s;
                }
            }
            /* exact at the best shift and at any the correlation's rounding cannot tell apart */
            double e = pair_exact(ca, cb, D, bs);
            int es = bs;
            for (int s = -S; s <= S; s++) {
                if (s == bs || !isfinite(dv[s + S])) continue;
                const int lo = s < 0 ? -s : 0, hi = ca->T < cb->T - s ? ca->T : cb->T - s;
                if (dv[s + S] / (hi - lo) <= best + tol / (hi - lo)) {
                    const double x = pair_exact(ca, cb, D, s);
                    if (x < e) {
                        e = x;
                        es = s;
                    }
                }
            }
            const double cm = 100 * sqrt(e / P);
            sum += cm;
            res->npairs++;
            if (cm < res->pair_min_cm) {
                res->pair_min_cm = cm;
                res->pair_min_a = a;
                res->pair_min_b = b;
            }
            gpdm_quality_agent *qa = &res->agent[a], *qb = &res->agent[b];
            if (!(cm >= qa->closest_cm)) {
                qa->closest_cm = cm;
                qa->closest = b;
                qa->closest_shift = es;
            }
            if (!(cm >= qb->closest_cm)) {
                qb->closest_cm = cm;
                qb->closest = a;
                qb->closest_shift = -es;
            }
        }
    res->pair_mean_cm = sum / (double)res->npairs;
done:
    if (cum)
        for (int a = 0; a < n; a++)
            free(cum[a]);
    free(cum);
    free(spec);
    free(acc);
    free(dv);
    fft_free(&fp);
    return rc;
}

/* ---- the whole measurement ------------------------------------------------------------ */

void gpdm_quality_result_free(gpdm_quality_result *r)
{
    if (!r) return;
    free(r->joints);
    free(r->agent);
    memset(r, 0, sizeof *r);
}

static int check_opts(const gpdm_quality_opts *o, gpdm_err *err)
{
    if (o->subsample < 0 || o->subsample > 1000000)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "quality: subsample %d (0 .. 1000000)",
                            o->subsample);
    if (!isfinite(o->fps) || o->fps < 0 || o->fps > 1e6)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "quality: fps %g (0 .. 1e6)", o->fps);
    if (!(o->contact_m > 0) || !(o->contact_m < 1e3) || !(o->shift_s >= 0) || !(o->shift_s < 1e4) ||
        !(o->window_s > 0) || !(o->window_s < 1e4) || !(o->hop > 0) || !(o->hop <= 1) ||
        !(o->cover_m > 0) || !(o->cover_m < 1e3))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "quality: parameters out of range (contact %g m, shift %g s, window "
                            "%g s, hop %g, cover %g m)",
                            o->contact_m, o->shift_s, o->window_s, o->hop, o->cover_m);
    return 0;
}

int gpdm_quality_measure(const gpdm_quality_input *train, const gpdm_quality_input *agents,
                         int nagents, const gpdm_quality_opts *opts, gpdm_quality_result *res,
                         gpdm_err *err)
{
    if (!res) return gpdm_err_set(err, GPDM_ERR_INVALID, "quality: no result");
    memset(res, 0, sizeof *res);
    const double t0 = now_s();
    gpdm_quality_opts o;
    if (opts)
        o = *opts;
    else
        gpdm_quality_opts_default(&o);
    int rc = check_opts(&o, err);
    if (rc) return rc;
    if (!train) return gpdm_err_set(err, GPDM_ERR_INVALID, "quality: no training clip");
    if (nagents < 1 || !agents)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "quality: no agents to measure");
    const char *tname = nm(train->name);
    if ((rc = check_motion(train, tname, err))) return rc;
    const gpdm_skel *ts = train->skel;
    if (ts->njoints < 2 || ts->joints[0].parent >= 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: skeleton has fewer than 2 joints", tname);
    char aname[64];
#define ANAME(i)                                                                                   \
    (agents[i].name ? agents[i].name : (snprintf(aname, sizeof aname, "agent %d", (i)), aname))
    for (int i = 0; i < nagents; i++)
        if ((rc = check_motion(&agents[i], ANAME(i), err))) return rc;
    const double tu = train->unit_m > 0 ? train->unit_m : gpdm_skel_unit_m(ts);
    if (!(tu > 0))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "%s: the length unit is unknown (a BVH carries none): give its metres "
                            "per file unit",
                            tname);
    const double rt = 1.0 / train->motion->frame_time;
    double rate;
    if (o.subsample > 0) {
        rate = rt / o.subsample;
    } else if (o.fps > 0) {
        rate = o.fps;
    } else {
        rate = rt;
        for (int i = 0; i < nagents; i++)
            rate = fmin(rate, 1.0 / agents[i].motion->frame_time);
    }
    const int n = nagents;
    res->fps = rate;
    res->opts = o;
    res->train_unit_m = tu;
    res->train_frames = train->motion->nframes;
    res->nagents = n;
    res->pair_min_a = res->pair_min_b = -1;
    const int NJ = ts->njoints;
    int *rep = malloc((size_t)NJ * sizeof(int)), *map = malloc((size_t)NJ * sizeof(int));
    res->joints = malloc((size_t)NJ * sizeof(int));
    res->agent = calloc((size_t)n, sizeof(gpdm_quality_agent));
    qclip *cl = calloc((size_t)n, sizeof(qclip)), ct = {0};
    double *G = NULL;
    unsigned char *covered = NULL;
    if (!rep || !map || !res->joints || !res->agent || !cl) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "quality: out of memory");
        goto done;
    }
    const int J = joint_set(ts, res->joints, rep), D = 3 * (J - 1);
    res->njoints = J;
    int feet[GPDM_QUALITY_NFEET], nf = 0;
    for (int f = 0; f < GPDM_QUALITY_NFEET; f++)
        for (int j = 0; j < NJ; j++)
            if (name_eq(ts->joints[j].name, foot_names[f][0]) ||
                name_eq(ts->joints[j].name, foot_names[f][1])) {
                res->feet[nf] = j;
                feet[nf++] = rep[j];
                break;
            }
    res->nfeet = nf;
    for (int j = 0; j < NJ; j++)
        map[j] = j;
    int K = 0;
    if ((rc = prepare(train, tname, map, res->joints, J, tu, rate, &ct, &K, err))) goto done;
    res->subsample = K;
    res->train_frames_measured = ct.T;
    int Tamax = 0;
    for (int i = 0; i < n; i++) {
        const gpdm_quality_input *in = &agents[i];
        const char *an = ANAME(i);
        double scale = 1;
        if ((rc = gpdm_quality_match(ts, tname, tu, in->skel, an, &scale, map, err))) goto done;
        double u = in->unit_m;
        if (!(u > 0)) u = gpdm_skel_unit_m(in->skel);
        if (!(u > 0)) u = tu / scale;
        if ((rc = prepare(in, an, map, res->joints, J, u, rate, &cl[i], NULL, err))) goto done;
        res->agent[i].unit_m = u;
        res->agent[i].frames = cl[i].T;
        if (cl[i].T > Tamax) Tamax = cl[i].T;
    }
#undef ANAME
    const double dt = 1.0 / rate;
    res->train_jitter = jitter_of(&ct, J, dt);
    res->train_skate = skate_of(&ct, J, feet, nf, dt, o.contact_m);
    const int W = (int)fmax(2, nearbyint(o.window_s * rate));
    const int H = (int)fmax(1, nearbyint(W * o.hop));
    const int nwin = ct.T >= W ? (ct.T - W) / H + 1 : 0;
    res->window_frames = W;
    res->hop_frames = H;
    res->shift_frames = (int)nearbyint(o.shift_s * rate);
    res->windows = nwin;
    G = malloc((size_t)Tamax * ct.T * sizeof(double));
    covered = calloc((size_t)(nwin > 0 ? nwin : 1), 1);
    if (!G || !covered) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "quality: out of memory");
        goto done;
    }
    double jsum = 0, ssum = 0, nsum = 0, nmax = 0;
    int sn = 0;
    long nfr = 0;
    for (int i = 0; i < n; i++) {
        gpdm_quality_agent *qa = &res->agent[i];
        qa->jitter = jitter_of(&cl[i], J, dt);
        qa->skate = skate_of(&cl[i], J, feet, nf, dt, o.contact_m);
        jsum += qa->jitter;
        if (isfinite(qa->skate)) {
            ssum += qa->skate;
            sn++;
        }
        double s = 0, mx = 0;
        nearest_cover(&cl[i], &ct, D, W, H, nwin, o.cover_m, G, covered, &s, &mx);
        qa->nearest_mean_cm = s / cl[i].T;
        qa->nearest_max_cm = mx;
        nsum += s;
        nfr += cl[i].T;
        nmax = fmax(nmax, mx);
        qa->closest_cm = NAN;
        qa->closest = -1;
        qa->closest_shift = 0;
    }
    res->jitter_mean = jsum / n;
    res->jitter_ratio = res->train_jitter > 0 ? res->jitter_mean / res->train_jitter : NAN;
    res->skate_mean = sn ? ssum / sn : NAN;
    res->skate_ratio = res->train_skate > 0 ? res->skate_mean / res->train_skate : NAN;
    res->nearest_mean_cm = nsum / (double)nfr;
    res->nearest_max_cm = nmax;
    for (int w = 0; w < nwin; w++)
        res->windows_covered += covered[w];
    res->coverage = nwin ? (double)res->windows_covered / nwin : NAN;
    res->pair_mean_cm = res->pair_min_cm = NAN;
    if (n >= 2 && (rc = pairwise(cl, n, D, res->shift_frames, res, err))) goto done;
    res->seconds = now_s() - t0;
done:
    if (cl)
        for (int i = 0; i < n; i++)
            qclip_free(&cl[i]);
    free(cl);
    qclip_free(&ct);
    free(rep);
    free(map);
    free(G);
    free(covered);
    if (rc) gpdm_quality_result_free(res);
    return rc;
}

/* ---- JSON ----------------------------------------------------------------------------- */

void gpdm_quality_json(gpdm_json *j, const gpdm_quality_result *r, const gpdm_skel *train_skel,
                       const char *train_name, const char *const *names)
{
    if (train_name) gpdm_json_str(j, "training", train_name);
    gpdm_json_num(j, "fps", r->fps);
    gpdm_json_num(j, "frame_time", 1.0 / r->fps);
    gpdm_json_int(j, "subsample", r->subsample);
    gpdm_json_bool(j, "resampled", r->subsample == 0);
    gpdm_json_int(j, "train_frames", r->train_frames);
    gpdm_json_int(j, "train_frames_measured", r->train_frames_measured);
    gpdm_json_num(j, "train_unit_m", r->train_unit_m);
    gpdm_json_int(j, "agents", r->nagents);
    gpdm_json_int(j, "joints", r->njoints);
    if (train_skel) {
        gpdm_json_arr_begin(j, "joint_names");
        for (int k = 0; k < r->njoints; k++)
            gpdm_json_str(j, NULL, train_skel->joints[r->joints[k]].name);
        gpdm_json_arr_end(j);
        gpdm_json_arr_begin(j, "feet");
        for (int k = 0; k < r->nfeet; k++)
            gpdm_json_str(j, NULL, train_skel->joints[r->feet[k]].name);
        gpdm_json_arr_end(j);
    }
    gpdm_json_obj_begin(j, "parameters");
    gpdm_json_str(j, "positions", "world joint positions from FK, metres, y up");
    gpdm_json_str(j, "root_relative",
                  "minus the root position, turned by minus the root heading atan2(f_x, f_z), "
                  "f = R_root (0,0,1)");
    gpdm_json_num(j, "contact_m", r->opts.contact_m);
    gpdm_json_num(j, "shift_s", r->opts.shift_s);
    gpdm_json_int(j, "shift_frames", r->shift_frames);
    gpdm_json_num(j, "window_s", r->opts.window_s);
    gpdm_json_int(j, "window_frames", r->window_frames);
    gpdm_json_num(j, "hop", r->opts.hop);
    gpdm_json_int(j, "hop_frames", r->hop_frames);
    gpdm_json_num(j, "cover_m", r->opts.cover_m);
    gpdm_json_obj_end(j);
    gpdm_json_obj_begin(j, "jitter");
    gpdm_json_str(j, "unit", "m/s^2");
    gpdm_json_num(j, "agents_mean", r->jitter_mean);
    gpdm_json_num(j, "training", r->train_jitter);
    gpdm_json_num(j, "ratio", r->jitter_ratio);
    gpdm_json_obj_end(j);
    gpdm_json_obj_begin(j, "skate");
    gpdm_json_str(j, "unit", "m/s");
    gpdm_json_num(j, "agents_mean", r->skate_mean);
    gpdm_json_num(j, "training", r->train_skate);
    gpdm_json_num(j, "ratio", r->skate_ratio);
    gpdm_json_obj_end(j);
    gpdm_json_obj_begin(j, "nearest");
    gpdm_json_num(j, "mean_cm", r->nearest_mean_cm);
    gpdm_json_num(j, "max_cm", r->nearest_max_cm);
    gpdm_json_obj_end(j);
    gpdm_json_obj_begin(j, "pairwise");
    gpdm_json_int(j, "pairs", r->npairs);
    gpdm_json_num(j, "mean_cm", r->pair_mean_cm);
    gpdm_json_num(j, "min_cm", r->pair_min_cm);
    gpdm_json_arr_begin(j, "min_pair");
    if (r->pair_min_a >= 0) {
        gpdm_json_int(j, NULL, r->pair_min_a);
        gpdm_json_int(j, NULL, r->pair_min_b);
    }
    gpdm_json_arr_end(j);
    gpdm_json_obj_end(j);
    gpdm_json_obj_begin(j, "coverage");
    gpdm_json_num(j, "share", r->coverage);
    gpdm_json_num(j, "percent", 100 * r->coverage);
    gpdm_json_int(j, "windows", r->windows);
    gpdm_json_int(j, "covered", r->windows_covered);
    gpdm_json_obj_end(j);
    gpdm_json_num(j, "seconds", r->seconds);
    gpdm_json_arr_begin(j, "per_agent");
    for (int i = 0; i < r->nagents; i++) {
        const gpdm_quality_agent *a = &r->agent[i];
        gpdm_json_obj_begin(j, NULL);
        gpdm_json_int(j, "index", i);
        if (names && names[i]) gpdm_json_str(j, "file", names[i]);
        gpdm_json_int(j, "frames", a->frames);
        gpdm_json_num(j, "unit_m", a->unit_m);
        gpdm_json_num(j, "jitter", a->jitter);
        gpdm_json_num(j, "skate", a->skate);
        gpdm_json_num(j, "nearest_mean_cm", a->nearest_mean_cm);
        gpdm_json_num(j, "nearest_max_cm", a->nearest_max_cm);
        gpdm_json_num(j, "closest_cm", a->closest_cm);
        gpdm_json_int(j, "closest", a->closest);
        gpdm_json_int(j, "closest_shift", a->closest_shift);
        gpdm_json_obj_end(j);
    }
    gpdm_json_arr_end(j);
}
