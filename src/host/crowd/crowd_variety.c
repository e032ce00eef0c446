/* crowd_variety: how alike the agents of a crowd move (phase-aligned joint-angle distance
 * between agents) and how far each one strays from the training data (latent drift, in
 * units of the dynamics kernel's length scale), for the manifest, the warning and the
 * redraw guard of gpdm_crowd_build (crowd.h, VARIETY AND DRIFT). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "crowd/crowd.h"

/* columns that are joint angles (not root orientation, not root velocity) */
static int angle_columns(const gpdm_model *m, int *cols)
{
    int na = 0;
    for (int j = 0; j < m->D; j++)
        if (m->codec.col_role && m->codec.col_role[j] == GPDM_POSE_ANGLE) cols[na++] = j;
    return na;
}

double gpdm_crowd_pose_distance(const double *a, const double *b, int T, int na, int max_shift,
                                int *shift)
{
    double best = INFINITY;
    int bs = 0;
    if (max_shift > T / 2) max_shift = T / 2; /* keep at least half the frames in common */
    for (int s = -max_shift; s <= max_shift; s++) {
        const int t0 = s < 0 ? -s : 0, t1 = s > 0 ? T - s : T;
        double acc = 0;
        for (int t = t0; t < t1; t++) {
            const double *pa = a + (size_t)t * na, *pb = b + (size_t)(t + s) * na;
            for (int k = 0; k < na; k++) {
                const double d = pa[k] - pb[k];
                acc += d * d;
            }
        }
        const double d = sqrt(acc / ((double)(t1 - t0) * na));
        if (d < best) {
            best = d;
            bs = s;
        }
    }
    if (shift) *shift = bs;
    return best;
}

double gpdm_crowd_latent_drift(const gpdm_model *m, const double *x, int T)
{
    const int N = m->N, q = m->q;
    double worst = 0;
    for (int t = 0; t < T; t++) {
        double best = INFINITY;
        for (int i = 0; i < N; i++) {
            double d2 = 0;
            for (int k = 0; k < q && d2 < best; k++) {
                const double d = x[(size_t)t * q + k] - m->X[i + (size_t)k * N];
                d2 += d * d;
            }
            if (d2 < best) best = d2;
        }
        if (best > worst) worst = best;
    }
    return sqrt(worst);
}

double gpdm_crowd_dyn_length_scale(const gpdm_model *m)
{
    return m->a[1] > 0 ? 1.0 / sqrt(m->a[1]) : INFINITY;
}

static int cmp_dbl(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

double gpdm_crowd_auto_tau(const gpdm_model *m, double R, int iterations, double *step)
{
    /* s = the median, over the training latents, of the distance to the nearest training
     * latent that is not one of its own neighbours in time (|i - j| > GPDM_CROWD_NN_SKIP
     * frames of the same sequence): how far apart the parts of the training path lie */
    const int N = m->N, q = m->q;
    double *d = malloc(sizeof(double) * (size_t)(N > 1 ? N : 1));
    int k = 0;
    for (int i = 0; d && i < N; i++) {
        int si = 0;
        while (si + 1 < m->S && i >= m->starts[si + 1]) si++;
        double best = INFINITY;
        for (int j = 0; j < N; j++) {
            if (j >= m->starts[si] && j < m->starts[si + 1] && abs(i - j) <= GPDM_CROWD_NN_SKIP)
                continue;
            double d2 = 0;
            for (int e = 0; e < q && d2 < best; e++) {
                const double u = m->X[j + (size_t)e * N] - m->X[i + (size_t)e * N];
                d2 += u * u;
            }
            if (d2 < best) best = d2;
        }
        if (isfinite(best)) d[k++] = sqrt(best);
    }
    double s = 0;
    if (k > 0) {
        qsort(d, (size_t)k, sizeof *d, cmp_dbl);
        s = k % 2 ? d[k / 2] : 0.5 * (d[k / 2 - 1] + d[k / 2]);
    }
    free(d);
    if (step) *step = s;
    const double kk = iterations > 0 ? (double)GPDM_CROWD_VARIETY_ITERS / iterations : 1.0;
    const double tau = m->a[3] * (R * s) * (R * s) * kk;
    return tau > 1 && isfinite(tau) ? tau : 1.0;
}

/* pair k of the evaluated set: all pairs when they fit the budget, else (i, i + d mod n) for
 * d = 1 .. per/2 (each agent against its per nearest indices) */
static void pair_plan(int n, int *npairs, int *per)
{
    const long all = (long)n * (n - 1) / 2;
    if (all <= GPDM_CROWD_VARIETY_PAIRS) {
        *npairs = (int)all;
        *per = 0;
        return;
    }
    int half = (int)(GPDM_CROWD_VARIETY_PAIRS / n);
    if (half < 1) half = 1;
    *per = half;
    *npairs = n * half;
}

int gpdm_crowd_variety_compute(const gpdm_model *m, const gpdm_sample_result *res, int max_shift,
                               int pairs, gpdm_crowd_variety *v, gpdm_crowd_diag *d, gpdm_err *err)
{
    if (!m || !res || !v || !d || res->M < 1 || !res->poses || !res->latent)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd variety: nothing sampled");
    const int n = res->M, T = res->T, MT = res->M * res->T;
    memset(v, 0, sizeof *v);
    v->max_shift = max_shift < 0 ? 0 : max_shift;
    v->ls_dyn = gpdm_crowd_dyn_length_scale(m);
    v->min_a = v->min_b = -1;
    int *cols = malloc(sizeof(int) * (size_t)m->D);
    if (!cols) return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd variety: out of memory");
    const int na = angle_columns(m, cols);
    v->columns = na;
    double *P = na > 0 ? malloc(sizeof(double) * (size_t)MT * na) : NULL;
    if (na > 0 && !P) {
        free(cols);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd variety: out of memory");
    }
    /* frame-major copy of the joint-angle columns: agent i's frame t at P[(i T + t) na] */
    for (int p = 0; p < MT && na > 0; p++)
        for (int k = 0; k < na; k++)
            P[(size_t)p * na + k] = res->poses[p + (size_t)cols[k] * MT];
    for (int i = 0; i < n; i++) {
        gpdm_crowd_diag *di = &d[i];
        memset(di, 0, sizeof *di);
        di->similar = -1;
        di->similar_deg = INFINITY;
        di->drift = gpdm_crowd_latent_drift(m, res->latent + (size_t)i * T * m->q, T);
        di->drift_ls = di->drift / v->ls_dyn;
        di->sigma2_max = res->motion[i].sigma2_max;
        di->nearest_mean = res->motion[i].nearest_mean;
        di->nearest_max = res->motion[i].nearest_max;
        if (di->drift_ls > v->drift_ls_max) v->drift_ls_max = di->drift_ls;
    }
    int npairs, per;
    pair_plan(n, &npairs, &per);
    if (!pairs) npairs = 0;
    double sum = 0;
    int done = 0;
    v->spread_min_deg = INFINITY;
    for (int k = 0; k < npairs && na > 0; k++) {
        int a, b;
        if (per == 0) { /* k-th pair of the upper triangle, row by row */
            a = 0;
            int rem = k;
            while (rem >= n - 1 - a) {
                rem -= n - 1 - a;
                a++;
            }
            b = a + 1 + rem;
        } else {
            a = k / per;
            b = (a + 1 + k % per) % n;
        }
        int sh;
        const double dist = gpdm_crowd_pose_distance(P + (size_t)a * T * na, P + (size_t)b * T * na,
                                                     T, na, v->max_shift, &sh);
        sum += dist;
        done++;
        if (dist < v->spread_min_deg) {
            v->spread_min_deg = dist;
            v->min_a = a < b ? a : b;
            v->min_b = a < b ? b : a;
        }
        if (dist < d[a].similar_deg) {
            d[a].similar_deg = dist;
            d[a].similar = b;
            d[a].similar_shift = sh;
        }
        if (dist < d[b].similar_deg) {
            d[b].similar_deg = dist;
            d[b].similar = a;
            d[b].similar_shift = -sh;
        }
    }
    v->pairs = done;
    v->spread_mean_deg = done ? sum / done : NAN;
    if (!done) v->spread_min_deg = NAN;
    for (int i = 0; i < n; i++)
        if (d[i].similar < 0) d[i].similar_deg = NAN;
    free(P);
    free(cols);
    return GPDM_OK;
}
