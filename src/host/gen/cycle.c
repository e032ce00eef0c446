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

/* squared distance of model rows a and b of Y (N x D column-major) */
static double row_d2(const gpdm_model *m, int a, int b)
{
    double s = 0;
    for (int j = 0; j < m->D; j++) {
        const double t = m->Y[a + (size_t)j * m->N] - m->Y[b + (size_t)j * m->N];
        s += t * t;
    }
    return s;
}

/* RMS distance of rows lo..hi-1 to their mean row */
static double spread(const gpdm_model *m, int lo, int hi)
{
    double ss = 0;
    for (int j = 0; j < m->D; j++) {
        const double *y = m->Y + (size_t)j * m->N;
        double mu = 0, v = 0;
        for (int i = lo; i < hi; i++) mu += y[i];
        mu /= (hi - lo);
        for (int i = lo; i < hi; i++) v += (y[i] - mu) * (y[i] - mu);
        ss += v;
    }
    return sqrt(ss / (hi - lo));
}

/* the median distance between consecutive rows of lo..hi-1 (hi - lo >= 2) */
static int median_step(const gpdm_model *m, int lo, int hi, double *out, gpdm_err *err)
{
    const int n = hi - lo - 1;
    double *d = malloc(sizeof *d * (size_t)n);
    if (!d) return gpdm_err_set(err, GPDM_ERR_NOMEM, "cycle: out of memory");
    for (int i = 0; i < n; i++) d[i] = sqrt(row_d2(m, lo + i, lo + i + 1));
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
    double step = 0;
    int rc = median_step(m, lo, hi, &step, err);
    if (rc) return rc;
    const double whole = spread(m, lo, hi);
    if (!(step > 0) || !(whole > 0)) return GPDM_OK;
    double best = INFINITY;
    for (int j = lo + minp + 1; j < hi; j++)
        for (int i = lo + 1; i <= j - minp; i++) {
            const double g2 = 0.5 * (row_d2(m, i, j) + row_d2(m, i - 1, j - 1));
            if (!(g2 < best)) continue;
            const double cover = spread(m, i, j) / whole;
            if (cover < GPDM_CYCLE_COVER) continue;
            best = g2;
            out->loop_start = i;
            out->loop_end = j;
            out->cover = cover;
        }
    if (out->loop_end < 0) return GPDM_OK;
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
