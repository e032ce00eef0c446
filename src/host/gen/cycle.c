/* cycle: does a training sequence close into a loop (cycle.h)? */
#include "gen/cycle.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* One sequence's rows of Y, row-major (n x D): the search below reads every pair of rows, and
 * a model of many sequences has its columns N doubles apart - a cache line per element. The
 * sums run in the order they did over the model's Y, so the result is the same to the bit. */
typedef struct seq_rows {
    const double *r; /* n x D, row i at r + i * D */
    int n, D;
    /* the screen (spread_screen): prefix sums over the rows centred on the sequence's mean,
     * P[(i) D + j] = sum_{k < i} c_kj and Q[i] = sum_{k < i} |c_k|^2, (n + 1) rows each */
    double *P, *Q;
} seq_rows;

/* squared distance of sequence rows a and b */
static double row_d2(const seq_rows *s, int a, int b)
{
    const double *x = s->r + (size_t)a * s->D, *y = s->r + (size_t)b * s->D;
    double t2 = 0;
    for (int j = 0; j < s->D; j++) {
        const double t = x[j] - y[j];
        t2 += t * t;
    }
    return t2;
}

/* RMS distance of rows lo..hi-1 to their mean row */
static double spread(const seq_rows *s, int lo, int hi)
{
    double ss = 0;
    for (int j = 0; j < s->D; j++) {
        const double *y = s->r + j;
        const size_t D = (size_t)s->D;
        double mu = 0, v = 0;
        for (int i = lo; i < hi; i++) mu += y[i * D];
        mu /= (hi - lo);
        for (int i = lo; i < hi; i++) v += (y[i * D] - mu) * (y[i * D] - mu);
        ss += v;
    }
    return sqrt(ss / (hi - lo));
}

/* spread(s, lo, hi)^2 from the prefix sums: O(D) instead of O((hi - lo) D), but a difference
 * of sums, so only good as a screen (its rounding error is ~ n eps of the clip's whole
 * spread^2, far below the margin the caller leaves). */
static double spread2_screen(const seq_rows *s, int lo, int hi)
{
    const size_t D = (size_t)s->D;
    const double len = hi - lo, *a = s->P + (size_t)lo * D, *b = s->P + (size_t)hi * D;
    double m2 = 0;
    for (size_t j = 0; j < D; j++) m2 += (b[j] - a[j]) * (b[j] - a[j]);
    return fmax(0.0, (s->Q[hi] - s->Q[lo] - m2 / len) / len);
}

/* the prefix sums of the screen; 0, or -1 out of memory */
static int screen_init(seq_rows *s)
{
    const size_t n = (size_t)s->n, D = (size_t)s->D;
    s->P = calloc((n + 1) * D, sizeof *s->P);
    s->Q = calloc(n + 1, sizeof *s->Q);
    double *mu = calloc(D, sizeof *mu);
    if (!s->P || !s->Q || !mu) {
        free(mu);
        return -1;
    }
    for (size_t i = 0; i < n; i++)
        for (size_t j = 0; j < D; j++) mu[j] += s->r[i * D + j];
    for (size_t j = 0; j < D; j++) mu[j] /= (double)n;
    for (size_t i = 0; i < n; i++) {
        double q = 0;
        for (size_t j = 0; j < D; j++) {
            const double c = s->r[i * D + j] - mu[j];
            s->P[(i + 1) * D + j] = s->P[i * D + j] + c;
            q += c * c;
        }
        s->Q[i + 1] = s->Q[i] + q;
    }
    free(mu);
    return 0;
}

/* the median distance between consecutive rows (n >= 2) */
static int median_step(const seq_rows *s, double *out, gpdm_err *err)
{
    const int n = s->n - 1;
    double *d = malloc(sizeof *d * (size_t)n);
    if (!d) return gpdm_err_set(err, GPDM_ERR_NOMEM, "cycle: out of memory");
    for (int i = 0; i < n; i++) d[i] = sqrt(row_d2(s, i, i + 1));
    qsort(d, (size_t)n, sizeof *d, cmp_double);
    *out = n % 2 ? d[n / 2] : 0.5 * (d[n / 2 - 1] + d[n / 2]);
    free(d);
    return GPDM_OK;
}

int gpdm_cycle_find(const gpdm_model *m, int seq, double frame_time, gpdm_cycle *out,
                    gpdm_err *err)
{
    if (!m || !out || !m->Y || !m->starts || seq < 0 || seq >= m->S || !(frame_time > 0))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "cycle: bad arguments");
    memset(out, 0, sizeof *out);
    const int lo = m->starts[seq], hi = m->starts[seq + 1];
    out->first = lo;
    out->last = hi - 1;
    out->loop_start = out->loop_end = -1;
    out->gap_steps = INFINITY;
    const int minp = (int)ceil(GPDM_CYCLE_MIN_PERIOD / frame_time);
    if (hi - lo < minp + 2) return GPDM_OK;
    const int n = hi - lo, D = m->D;
    double *r = malloc(sizeof *r * (size_t)n * (size_t)D);
    if (!r) return gpdm_err_set(err, GPDM_ERR_NOMEM, "cycle: out of memory");
    for (int i = 0; i < n; i++)
        for (int j = 0; j < D; j++) r[(size_t)i * D + j] = m->Y[lo + i + (size_t)j * m->N];
    seq_rows s = {r, n, D, NULL, NULL};
    double step = 0;
    int rc = screen_init(&s) ? gpdm_err_set(err, GPDM_ERR_NOMEM, "cycle: out of memory")
                             : median_step(&s, &step, err);
    const double whole = rc ? 0 : spread(&s, 0, n);
    if (rc || !(step > 0) || !(whole > 0)) {
        free(r);
        free(s.P);
        free(s.Q);
        return rc;
    }
    /* a candidate whose screened spread is below (1 - 1e-6) of the cover threshold cannot
     * reach it (the screen's error is ~1e-12 of whole^2); the rest get the exact spread, so
     * the loop chosen is the exact rule's */
    const double screen2 = GPDM_CYCLE_COVER * GPDM_CYCLE_COVER * whole * whole * (1.0 - 1e-6);
    /* sequence-relative indices below; out-> gets model frames */
    double best = INFINITY;
    int bi = -1, bj = -1;
    for (int j = minp + 1; j < n; j++)
        for (int i = 1; i <= j - minp; i++) {
            const double g2 = 0.5 * (row_d2(&s, i, j) + row_d2(&s, i - 1, j - 1));
            if (!(g2 < best)) continue;
            if (spread2_screen(&s, i, j) < screen2) continue;
            const double cover = spread(&s, i, j) / whole;
            if (cover < GPDM_CYCLE_COVER) continue;
            best = g2;
            bi = i;
            bj = j;
            out->cover = cover;
        }
    free(r);
    free(s.P);
    free(s.Q);
    if (bj < 0) return GPDM_OK;
    out->loop_start = lo + bi;
    out->loop_end = lo + bj;
    out->gap_steps = sqrt(best) / step;
    out->period_s = (out->loop_end - out->loop_start) * frame_time;
    out->cyclic = out->gap_steps <= GPDM_CYCLE_GAP;
    return GPDM_OK;
}

int gpdm_cycle_next(const gpdm_cycle *c, int f)
{
    if (c->cyclic && f == c->loop_end - 1) return c->loop_start;
    return f + 1 <= c->last ? f + 1 : -1;
}
