/* opt: gradient-based minimisers decoupled from the objective by callbacks (libLBFGS /
 * GSL style). The optimiser never sees the model: it calls evaluate(instance, x, &f, g, n)
 * for f(x) and its gradient, and progress(instance, report) once per iteration. This file
 * declares the shared API (parameters, statuses, report, result); opt_scg.c implements
 * scaled conjugate gradients (Moller 1993), in the form of Netlab's scg.m; opt_lbfgs.c
 * limited-memory BFGS with a strong-Wolfe line search (gpdm_opt_lbfgs, end of this file).
 *
 * Contract of gpdm_opt_scg (every minimiser here keeps it):
 * - x is in/out: the start on entry; on EVERY return after the start was evaluated, the
 *   best (lowest f) point that was successfully evaluated, and *f_out its value. So a run
 *   that is cancelled, hits a limit or meets failing evaluations leaves the last good state.
 * - A failed evaluation (evaluate returns non-zero, or f or any g[i] is NaN/Inf although it
 *   returned 0) is a rejected step: nothing from it is used, the scale parameter is raised
 *   so that the next trial step is at most a quarter of the failed one, and the optimiser
 *   retries from the last good point. After params.max_fail consecutive failures it stops
 *   with GPDM_OPT_EVAL_FAILED. No non-finite value ever reaches x, f_out or the report.
 * - Workspace: gpdm_opt_scg allocates it once per call (5 n doubles), nothing per
 *   iteration. gpdm_opt_scg_work takes a caller-provided one of
 *   gpdm_opt_scg_work_size(n) doubles and allocates nothing.
 * - Ownership: all arrays belong to the caller; the optimiser keeps no pointer after it
 *   returns. evaluate receives a pointer into the workspace (or x itself): it must not keep
 *   it or write through it.
 *
 * Return value: a gpdm_status. GPDM_OK when a stopping rule or an iteration/evaluation
 * limit ended the run (x is a usable point; result.status says which rule);
 * GPDM_ERR_CANCELLED when progress cancelled; GPDM_ERR_NUMERIC when evaluations failed
 * (at the start point, or max_fail in a row); GPDM_ERR_INVALID for bad arguments;
 * GPDM_ERR_NOMEM. result.status always holds the named reason. */
#ifndef GPDM_OPT_H
#define GPDM_OPT_H

#include <stddef.h>

/* Objective: writes f(x) to *f and the gradient to g[0..n-1]. Returns 0 on success,
 * non-zero when f cannot be evaluated at x (e.g. a kernel matrix is not positive definite).
 * The optimiser treats a non-finite *f or g[i] as a failure as well. */
typedef int (*gpdm_opt_evaluate)(void *instance, const double *x, double *f /* OUT */,
                                 double *g /* OUT */, int n);

/* Why a run stopped. */
typedef enum gpdm_opt_status {
    GPDM_OPT_RUNNING = 0,        /* not stopped (seen only inside the optimiser) */
    GPDM_OPT_CONVERGED_GRAD,     /* |g|_inf <= gtol at the current point */
    GPDM_OPT_CONVERGED_F,        /* accepted step with |f_old - f_new| < ftol * max(1, |f_old|) */
    GPDM_OPT_CONVERGED_X,        /* trial step |alpha d|_inf < xtol * max(1, |x|_inf) */
    GPDM_OPT_MAX_ITER,           /* params.max_iter iterations done */
    GPDM_OPT_MAX_EVAL,           /* params.max_eval evaluations done */
    GPDM_OPT_CANCELLED,          /* the progress callback returned non-zero */
    GPDM_OPT_EVAL_FAILED,        /* params.max_fail consecutive evaluations failed */
    GPDM_OPT_START_FAILED,       /* the evaluation at the start point failed; x untouched */
    GPDM_OPT_INVALID,            /* bad arguments (n < 1, NULL x or evaluate, bad params) */
    GPDM_OPT_NOMEM,              /* workspace allocation failed */
    GPDM_OPT_CONVERGED_PLATEAU   /* not set by the optimisers: a driver's plateau rule (learn.h)
                                    stopped the run through progress */
} gpdm_opt_status;

/* Name of a status ("converged-grad", "max-iter", ...). Never NULL. */
const char *gpdm_opt_strstatus(int status);

/* Stopping rules and algorithm constants. Get defaults from gpdm_opt_params_init, then
 * change what you need. A tolerance of 0 switches its rule off (the gradient rule still
 * stops at an exactly zero gradient). The rules are checked in this order: gradient
 * (at the start and after each accepted step), objective change and step (each
 * iteration), then max_eval, max_iter, progress/cancel. */
typedef struct gpdm_opt_params {
    int max_iter;       /* iterations (one trial step each, accepted or not); default 1000 */
    int max_eval;       /* evaluations of f and g in all, 0 = no limit; default 0 */
    int max_fail;       /* consecutive failed evaluations before GPDM_OPT_EVAL_FAILED; default 20 */
    double gtol;        /* on the INFINITY norm of the gradient, absolute; default 1e-6 */
    double ftol;        /* on the objective change of an accepted step, relative to
                           max(1, |f|); default 1e-12 */
    double xtol;        /* on the step |alpha d|_inf of a trial step that did not fail, relative
                           to max(1, |x|_inf); accepted steps and steps rejected for raising f
                           both count (a rejected tiny step means no decrease is left at that
                           resolution); default 1e-10 */
    double sigma0;      /* SCG: finite-difference length for the curvature d^T H d, divided
                           by |d|_2; default 1e-4 (Moller: sigma <= 1e-4; Netlab 1e-4) */
    double beta_init;   /* SCG: initial scale parameter (Moller's lambda_1); default 1.0 as
                           in Netlab / Wang's GPDM code */
    /* L-BFGS only (SCG ignores them); 0 means the default given */
    int lbfgs_m;        /* correction pairs kept; default 10 */
    int ls_max_eval;    /* evaluations per line search; default 20 */
    double ls_c1;       /* sufficient-decrease (Armijo) constant, in (0, ls_c2); default 1e-4 */
    double ls_c2;       /* strong-Wolfe curvature constant, in (ls_c1, 1); default 0.9 */
    int lbfgs_h0;       /* initial inverse Hessian: GPDM_OPT_LBFGS_H0_SCALAR (gamma I) or
                           GPDM_OPT_LBFGS_H0_DIAG (a diagonal, see gpdm_opt_lbfgs); default
                           diagonal */
} gpdm_opt_params;

enum { GPDM_OPT_LBFGS_H0_SCALAR = 1, GPDM_OPT_LBFGS_H0_DIAG = 2 };

void gpdm_opt_params_init(gpdm_opt_params *p /* OUT */);

/* Passed to progress after every iteration. f and gnorm_inf describe the CURRENT point (the
 * best accepted one), so f never increases from one report to the next. */
typedef struct gpdm_opt_report {
    int iteration;      /* 1, 2, ... */
    double f;           /* objective at the current point */
    double gnorm_inf;   /* |g|_inf at the current point */
    double alpha;       /* step length along the search direction tried this iteration
                           (0 when the curvature probe failed and no step was tried) */
    double step_inf;    /* |alpha d|_inf of that trial step */
    double beta;        /* SCG scale parameter (Moller's lambda) after this iteration */
    int accepted;       /* 1 when this iteration's step was accepted */
    int n_eval;         /* evaluations so far (failed ones included) */
    int n_rejected;     /* trial steps rejected because f did not decrease, so far */
    int n_failed;       /* failed evaluations so far (not only consecutive) */
} gpdm_opt_report;

/* Returns non-zero to cancel the run (status GPDM_OPT_CANCELLED). May be NULL. */
typedef int (*gpdm_opt_progress)(void *instance, const gpdm_opt_report *r);

typedef struct gpdm_opt_result {
    int status;         /* gpdm_opt_status */
    int iterations;     /* iterations done (= number of progress calls, when progress set) */
    int n_eval;         /* evaluations of evaluate() */
    int n_accepted;     /* accepted steps */
    int n_rejected;     /* steps rejected because f did not decrease */
    int n_failed;       /* failed evaluations */
    double f;           /* best f (= *f_out); +Inf when the start failed */
    double gnorm_inf;   /* |g|_inf at the returned x (+Inf when the start failed) */
} gpdm_opt_result;

/* Scaled conjugate gradients. n >= 1; x[0..n-1] in: start, out: best point found; f_out
 * (OUT, may be NULL): its objective; progress and params may be NULL (defaults);
 * result (OUT, may be NULL). See the contract at the top of this file. */
int gpdm_opt_scg(int n, double *x, double *f_out, gpdm_opt_evaluate evaluate,
                 gpdm_opt_progress progress, void *instance, const gpdm_opt_params *params,
                 gpdm_opt_result *result);

/* Workspace size (in doubles) of gpdm_opt_scg_work for n parameters; 0 when n < 1. */
size_t gpdm_opt_scg_work_size(int n);

/* As gpdm_opt_scg, with a caller-provided workspace of gpdm_opt_scg_work_size(n) doubles
 * (its contents on entry do not matter). Allocates nothing. */
int gpdm_opt_scg_work(int n, double *x, double *f_out, gpdm_opt_evaluate evaluate,
                      gpdm_opt_progress progress, void *instance,
                      const gpdm_opt_params *params, gpdm_opt_result *result, double *work);

/* Limited-memory BFGS (Nocedal 1980; Nocedal & Wright 2006, algorithms 7.4 and 3.5/3.6)
 * with the two-loop recursion over params.lbfgs_m correction pairs, initial inverse Hessian
 * gamma I (gamma = s^T y / y^T y of the newest pair), and a strong-Wolfe line search
 * (bracketing, then zoom by safeguarded cubic interpolation). Same contract as gpdm_opt_scg
 * (top of this file), with these meanings:
 * - one iteration = one line search (one or more evaluations); the first trial step is 1
 *   along the quasi-Newton direction (1/|g|_2 along -g when no pair is stored yet);
 * - a failed evaluation inside the line search marks that step as too long: the next trial
 *   is at most a quarter of the way from the last good step length to it; max_fail
 *   consecutive failures stop the run (GPDM_OPT_EVAL_FAILED);
 * - a line search that ends without a point satisfying the strong Wolfe conditions takes
 *   its best point with sufficient decrease (Armijo) if it has one (accepted); one without
 *   any decrease is a rejected iteration: the pairs are dropped and the next iteration
 *   starts again along -g; a rejected iteration along -g whose last trial step was below
 *   xtol stops with GPDM_OPT_CONVERGED_X;
 * - a pair with s^T y <= 1e-12 |s|_2 |y|_2 (no positive curvature) is not stored;
 * - report.alpha is the step length taken (or last tried), report.beta the current gamma.
 * Allocates gpdm_opt_lbfgs_work_size doubles once per call. */
int gpdm_opt_lbfgs(int n, double *x, double *f_out, gpdm_opt_evaluate evaluate,
                   gpdm_opt_progress progress, void *instance, const gpdm_opt_params *params,
                   gpdm_opt_result *result);

/* Workspace size (in doubles) of gpdm_opt_lbfgs for n parameters and the history of params
 * (NULL: the default); 0 when n < 1 or params are invalid. */
size_t gpdm_opt_lbfgs_work_size(int n, const gpdm_opt_params *params);

/* As gpdm_opt_lbfgs with a caller-provided workspace of gpdm_opt_lbfgs_work_size(n, params)
 * doubles (its contents on entry do not matter). Allocates nothing. */
int gpdm_opt_lbfgs_work(int n, double *x, double *f_out, gpdm_opt_evaluate evaluate,
                        gpdm_opt_progress progress, void *instance,
                        const gpdm_opt_params *params, gpdm_opt_result *result, double *work);

#endif
