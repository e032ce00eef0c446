/* opt_problems: the objectives and the recording wrapper shared by the optimiser tests
 * (test_opt.c for SCG, test_lbfgs.c for L-BFGS): quadratics of chosen condition,
 * Rosenbrock, a Huber-like function, objectives that fail outside the start or everywhere,
 * and a recorder that counts evaluations, keeps the best point and flags non-finite
 * inputs. Header-only (static inline), included by each test. */
#ifndef GPDM_TEST_OPT_PROBLEMS_H
#define GPDM_TEST_OPT_PROBLEMS_H

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/gpdm_status.h"
#include "model/opt.h"
#include "test_util.h"

typedef struct rec {
    gpdm_opt_evaluate fn;
    void *inner;
    int n;
    int calls;
    int bad_input;     /* x contained NaN/Inf */
    double best_f;     /* lowest f of an evaluation that succeeded with finite f and g */
    double *best_x;
    /* progress bookkeeping */
    int prog_calls;
    int prog_increase; /* times f went up between reports */
    int prog_iter_gap; /* iteration numbers not 1, 2, 3, ... */
    int prog_eval_bad; /* n_eval in the report disagrees with calls */
    double last_f;
    int cancel_at;     /* 0: never */
} rec;

static inline void rec_init(rec *r, gpdm_opt_evaluate fn, void *inner, int n)
{
    memset(r, 0, sizeof *r);
    r->fn = fn;
    r->inner = inner;
    r->n = n;
    r->best_f = INFINITY;
    r->last_f = INFINITY;
    r->best_x = calloc((size_t)n, sizeof(double));
}

static inline void rec_free(rec *r)
{
    free(r->best_x);
    r->best_x = NULL;
}

static inline int rec_eval(void *inst, const double *x, double *f, double *g, int n)
{
    rec *r = inst;
    r->calls++;
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) r->bad_input = 1;
    int rc = r->fn(r->inner, x, f, g, n);
    if (rc == 0 && isfinite(*f)) {
        int fin = 1;
        for (int i = 0; i < n; i++) fin &= isfinite(g[i]) != 0;
        if (fin && *f < r->best_f) {
            r->best_f = *f;
            memcpy(r->best_x, x, (size_t)n * sizeof *x);
        }
    }
    return rc;
}

static inline int rec_progress(void *inst, const gpdm_opt_report *rp)
{
    rec *r = inst;
    r->prog_calls++;
    if (rp->iteration != r->prog_calls) r->prog_iter_gap++;
    if (rp->f > r->last_f) r->prog_increase++;
    if (rp->n_eval != r->calls) r->prog_eval_bad++;
    if (!isfinite(rp->f) || !isfinite(rp->gnorm_inf) || !isfinite(rp->alpha) ||
        !isfinite(rp->beta))
        r->prog_increase += 1000;
    r->last_f = rp->f;
    return r->cancel_at > 0 && rp->iteration >= r->cancel_at;
}

/* ---- objectives ---- */
typedef struct quad {
    int n;
    double *A; /* n x n col-major SPD */
    double *m; /* minimiser */
    double *r; /* scratch */
} quad;

/* A = H2 H1 diag(lam) H1 H2 with Householder reflections, lam log-spaced in [1, cond]. */
static inline void quad_make(quad *q, int n, double cond, uint64_t seed)
{
    q->n = n;
    q->A = calloc((size_t)n * n, sizeof(double));
    q->m = malloc((size_t)n * sizeof(double));
    q->r = malloc((size_t)n * sizeof(double));
    double *Q = calloc((size_t)n * n, sizeof(double));
    double *v = malloc((size_t)n * sizeof(double));
    uint64_t st = seed;
    for (int i = 0; i < n; i++) Q[i + (size_t)i * n] = 1;
    for (int h = 0; h < 2; h++) { /* Q <- (I - 2 v v^T / v.v) Q */
        double vv = 0;
        for (int i = 0; i < n; i++) {
            v[i] = test_urand(&st);
            vv += v[i] * v[i];
        }
        for (int j = 0; j < n; j++) {
            double s = 0;
            for (int i = 0; i < n; i++) s += v[i] * Q[i + (size_t)j * n];
            for (int i = 0; i < n; i++) Q[i + (size_t)j * n] -= 2 * s / vv * v[i];
        }
    }
    for (int k = 0; k < n; k++) {
        double lam = n == 1 ? 1 : pow(cond, (double)k / (n - 1));
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++)
                q->A[i + (size_t)j * n] += lam * Q[i + (size_t)k * n] * Q[j + (size_t)k * n];
    }
    for (int i = 0; i < n; i++) q->m[i] = 3 * test_urand(&st);
    free(Q);
    free(v);
}

static inline void quad_free(quad *q)
{
    free(q->A);
    free(q->m);
    free(q->r);
    q->A = q->m = q->r = NULL;
}

static inline int quad_eval(void *inst, const double *x, double *f, double *g, int n)
{
    quad *q = inst;
    for (int i = 0; i < n; i++) q->r[i] = x[i] - q->m[i];
    double s = 0;
    for (int i = 0; i < n; i++) {
        double gi = 0;
        for (int j = 0; j < n; j++) gi += q->A[i + (size_t)j * n] * q->r[j];
        g[i] = gi;
        s += q->r[i] * gi;
    }
    *f = 0.5 * s;
    return 0;
}

/* chained Rosenbrock: sum_i 100 (x_{i+1} - x_i^2)^2 + (1 - x_i)^2, minimum 0 at (1,...,1) */
static inline int rosen_eval(void *inst, const double *x, double *f, double *g, int n)
{
    (void)inst;
    double s = 0;
    for (int i = 0; i < n; i++) g[i] = 0;
    for (int i = 0; i + 1 < n; i++) {
        double a = x[i + 1] - x[i] * x[i], b = 1 - x[i];
        s += 100 * a * a + b * b;
        g[i] += -400 * a * x[i] - 2 * b;
        g[i + 1] += 200 * a;
    }
    *f = s;
    return 0;
}

/* pseudo-Huber sum_i sqrt(1 + (x_i - m_i)^2) - 1: flat far away, so a curvature-based step from
 * x = 0 overshoots the minimum m far beyond x[0] = 2. mode says what happens for x[0] > 2:
 * 0 fine, 1 evaluate returns -1, 2 returns 0 with f = NaN, 3 returns 0 with g[0] = Inf,
 * 4 returns -1 and writes NaN to f and g (garbage must not leak). */
typedef struct huber {
    int mode;
    double m[5];
} huber;

static inline int huber_eval(void *inst, const double *x, double *f, double *g, int n)
{
    huber *h = inst;
    double s = 0;
    for (int i = 0; i < n; i++) {
        double r = x[i] - h->m[i % 5], t = sqrt(1 + r * r);
        s += r * r / (1 + t); /* = t - 1, without cancelling: f resolves small r */
        g[i] = r / t;
    }
    *f = s;
    if (x[0] > 2) {
        switch (h->mode) {
        case 1: return -1;
        case 2: *f = NAN; return 0;
        case 3: g[0] = INFINITY; return 0;
        case 4:
            *f = NAN;
            for (int i = 0; i < n; i++) g[i] = NAN;
            return -1;
        default: break;
        }
    }
    return 0;
}

/* fails everywhere except at exactly the start point */
typedef struct only_start {
    double x0[2];
} only_start;

static inline int only_start_eval(void *inst, const double *x, double *f, double *g, int n)
{
    only_start *o = inst;
    if (memcmp(x, o->x0, 2 * sizeof(double)) != 0) return 1;
    return rosen_eval(NULL, x, f, g, n);
}

static inline int always_fail(void *inst, const double *x, double *f, double *g, int n)
{
    (void)inst; (void)x; (void)f; (void)g; (void)n;
    return 1;
}

/* The returned point must be a best one: f_out equals the lowest f the recorder saw, and
 * evaluating the returned x gives exactly f_out. */
static inline int is_best(const rec *R, const double *x, double f)
{
    double *g = malloc((size_t)R->n * sizeof *g), fx = NAN;
    int rc = R->fn(R->inner, x, &fx, g, R->n);
    free(g);
    return rc == 0 && fx == f && f == R->best_f;
}

static inline double max_abs_diff(int n, const double *a, const double *b)
{
    double m = 0;
    for (int i = 0; i < n; i++) m = fmax(m, fabs(a[i] - b[i]));
    return m;
}

static inline void print_result(const char *what, int rc, const gpdm_opt_result *r)
{
    printf("%-34s rc=%-18s status=%-15s iter=%5d evals=%5d acc=%5d rej=%4d fail=%3d f=%.3e |g|=%.2e\n",
           what, gpdm_strerror(rc), gpdm_opt_strstatus(r->status), r->iterations, r->n_eval,
           r->n_accepted, r->n_rejected, r->n_failed, r->f, r->gnorm_inf);

#endif
