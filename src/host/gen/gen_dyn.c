/* gen_dyn: reference dynamics predictor and trajectory energy (see the header and
 * docs/gpdm-spec.md section 3).
 *
 * Cost of one batch evaluation of C chains, M = T - 2 pairs each, with gradient: kernel rows
 * N_d C M (2q) flops + N_d C M exp; two dtrsm of (N_d x N_d) by (N_d x C M), 2 N_d^2 C M
 * flops (the dominant term); per chain a dsyrk N_d M^2, dpotrf + dpotri M^3, the product
 * P G 2 N_d M^2, and the contraction U^T H, U^T (H .* K_rbf) 8 q N_d M. Nothing allocates. */
#include "gen/gen_dyn.h"

#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <cblas.h>

#include "core/gpdm_linalg.h"
#include "model/gpdm_objective.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

static double hyp_clamp(double h)
{
    return h < GPDM_OBJ_HYP_MIN ? GPDM_OBJ_HYP_MIN : h > GPDM_OBJ_HYP_MAX ? GPDM_OBJ_HYP_MAX : h;
}

static int all_finite(const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* ---- predictor ------------------------------------------------------------------------- */

void gpdm_dyn_free(gpdm_dyn *d)
{
    if (!d) return;
    free(d->mem);
    memset(d, 0, sizeof *d);
}

/* GPDM_ERR_INVALID unless every a_j is finite and > 0. */
static int hyp_check(const double a[4], gpdm_err *err)
{
    for (int j = 0; j < 4; j++)
        if (!isfinite(a[j]) || !(a[j] > 0.0))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: a%d = %g is not > 0", j + 1,
                                a[j]);
    return GPDM_OK;
}

/* Doubles of a predictor over n points (outputs: the exact form's X_out kept too). */
static size_t dyn_doubles(size_t n, size_t q, int outputs)
{
    return n * 2 * q + (outputs ? n * q : 0) + n * q + n * n + 2 * n;
}

/* Points the buffers of d into its one block m (sizes in d; Xo only when outputs). */
static void dyn_carve(gpdm_dyn *d, double *m, int outputs)
{
    const size_t n = (size_t)d->Nd, q = (size_t)d->q;
    d->mem = m;
    d->U = m; m += n * 2 * q;
    d->Xo = outputs ? m : NULL; m += outputs ? n * q : 0;
    d->A = m; m += n * q;
    d->L = m; m += n * n;
    d->scratch = m;
}

/* Sizes, clamped a and the buffers of a predictor over n points. */
static int dyn_alloc(gpdm_dyn *d, int n, int q, int outputs, const double a[4], gpdm_err *err)
{
    double *m = malloc(dyn_doubles((size_t)n, (size_t)q, outputs) * sizeof(double));
    if (!m) return gpdm_err_set(err, GPDM_ERR_NOMEM, "gen_dyn: out of memory (%d points)", n);
    d->Nd = n;
    d->q = q;
    dyn_carve(d, m, outputs);
    for (int j = 0; j < 4; j++) d->a[j] = hyp_clamp(a[j]);
    return GPDM_OK;
}

int gpdm_dyn_init(gpdm_dyn *d, const double *X, int N, int q, int ldx, const int *starts,
                  int S, const double a[4], gpdm_err *err)
{
    if (!d) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: no predictor struct");
    memset(d, 0, sizeof *d);
    if (!X || !starts || !a)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: NULL argument");
    if (N < 1 || N > 1000000 || q < 1 || q > 1000 || ldx < N || S < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: bad sizes N=%d q=%d ldx=%d S=%d",
                            N, q, ldx, S);
    if (starts[0] != 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gen_dyn: first sequence starts at %d, not 0", starts[0]);
    for (int s = 0; s < S; s++) {
        long end = s + 1 < S ? starts[s + 1] : N;
        if (end - starts[s] < 2 || end > N)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "gen_dyn: sequence %d (frames %d..%ld) has fewer than 2 frames "
                                "or ends past N = %d",
                                s + 1, starts[s], end - 1, N);
    }
    if ((long)N - 2L * S < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gen_dyn: no dynamics pairs (N = %d frames in %d sequences)", N, S);
    int st = hyp_check(a, err);
    if (st) return st;
    for (int k = 0; k < q; k++)
        for (int i = 0; i < N; i++)
            if (!isfinite(X[IDX(i, k, ldx)]))
                return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                    "gen_dyn: latent X[%d][%d] is not finite", i, k);

    const int Nd = N - 2 * S, q2 = 2 * q;
    const size_t nd = (size_t)Nd;
    if ((st = dyn_alloc(d, Nd, q, 1, a, err))) return st;
    d->N = N;
    d->S = S;

    /* pairs by frame, per sequence, exactly as gpdm_objective.c */
    int pi = 0;
    for (int s = 0; s < S; s++) {
        int end = s + 1 < S ? starts[s + 1] : N;
        for (int t = starts[s] + 2; t < end; t++, pi++)
            for (int k = 0; k < q; k++) {
                d->U[IDX(pi, k, Nd)] = X[IDX(t - 1, k, ldx)];
                d->U[IDX(pi, q + k, Nd)] = X[IDX(t - 2, k, ldx)];
                d->Xo[IDX(pi, k, Nd)] = X[IDX(t, k, ldx)];
            }
    }
    /* K_X by the objective's own construction (bit for bit) */
    gpdm_obj_kx_build(Nd, q2, d->U, d->a, d->L, NULL, d->scratch);
    st = gpdm_linalg_chol(Nd, d->L, Nd, GPDM_LINALG_JITTER_MAX_REL, d->scratch, &d->jitter, err);
    if (st) {
        gpdm_dyn_free(d);
        return st;
    }
    memcpy(d->A, d->Xo, nd * (size_t)q * sizeof(double));
    if ((st = gpdm_linalg_chol_solve(Nd, q, d->L, Nd, d->A, Nd, err))) {
        gpdm_dyn_free(d);
        return st;
    }
    if (!all_finite(d->A, nd * (size_t)q)) {
        gpdm_dyn_free(d);
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "gen_dyn: K_X^-1 X_out is not finite");
    }
    return GPDM_OK;
}

int gpdm_dyn_init_predictor(gpdm_dyn *d, const double *U, int n, int q, const double *L,
                            const double *A, const double a[4], double jitter, gpdm_err *err)
{
    if (!d) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: no predictor struct");
    memset(d, 0, sizeof *d);
    if (!U || !L || !A || !a) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: NULL argument");
    if (n < 1 || n > 1000000 || q < 1 || q > 1000)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: bad predictor sizes n=%d q=%d", n, q);
    int st = hyp_check(a, err);
    if (st) return st;
    const size_t nn = (size_t)n, qq = (size_t)q;
    if ((st = dyn_alloc(d, n, q, 0, a, err))) return st;
    d->inducing = n;
    d->jitter = jitter;
    memcpy(d->U, U, nn * 2 * qq * sizeof *U);
    memcpy(d->A, A, nn * qq * sizeof *A);
    int ok = all_finite(U, nn * 2 * qq) && all_finite(A, nn * qq);
    for (int j = 0; j < n; j++) {
        for (int i = 0; i < n; i++) d->L[IDX(i, j, n)] = i >= j ? L[IDX(i, j, n)] : 0.0;
        ok &= d->L[IDX(j, j, n)] > 0.0;
    }
    if (ok && all_finite(d->L, nn * nn)) return GPDM_OK;
    gpdm_dyn_free(d);
    return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                        "gen_dyn: predictor inputs, factor or weights not finite (or the "
                        "factor's diagonal not > 0)");
}

int gpdm_dyn_copy(gpdm_dyn *dst, const gpdm_dyn *src, gpdm_err *err)
{
    if (!dst) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: no predictor struct");
    memset(dst, 0, sizeof *dst);
    if (!src || !src->mem)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: predictor not initialised");
    const int outputs = src->Xo != NULL;
    const size_t n = dyn_doubles((size_t)src->Nd, (size_t)src->q, outputs);
    double *m = malloc(n * sizeof(double));
    if (!m) return gpdm_err_set(err, GPDM_ERR_NOMEM, "gen_dyn: out of memory (copy)");
    memcpy(m, src->mem, n * sizeof(double));
    *dst = *src;
    dyn_carve(dst, m, outputs);
    return GPDM_OK;
}

/* Kernel column of u (2q values, stride 1) against the training inputs: kr[i] = RBF part,
 * ks[i] = full k_X(u_i, u) without noise. */
static void kern_col(const gpdm_dyn *d, const double *u, double *kr, double *ks)
{
    const int Nd = d->Nd, q2 = 2 * d->q;
    const double a1 = d->a[0], ha2 = 0.5 * d->a[1], a3 = d->a[2];
    for (int i = 0; i < Nd; i++) kr[i] = ks[i] = 0.0;
    for (int k = 0; k < q2; k++) {
        const double *Uk = d->U + IDX(0, k, Nd), uk = u[k];
        for (int i = 0; i < Nd; i++) {
            double df = Uk[i] - uk;
            kr[i] += df * df;
            ks[i] += Uk[i] * uk;
        }
    }
    for (int i = 0; i < Nd; i++) {
        double k = a1 * exp(-ha2 * kr[i]);
        kr[i] = k;
        ks[i] = k + a3 * ks[i];
    }
}

static double kern_self(const gpdm_dyn *d, const double *u)
{
    double uu = 0.0;
    for (int k = 0; k < 2 * d->q; k++) uu += u[k] * u[k];
    return d->a[0] + d->a[2] * uu + 1.0 / d->a[3];
}

static int dyn_ok(const gpdm_dyn *d, gpdm_err *err)
{
    if (!d || !d->mem || d->Nd < 1 || d->q < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: predictor not initialised");
    return GPDM_OK;
}

int gpdm_dyn_predict(const gpdm_dyn *d, const double *u, double *mu, double *sigma2,
                     double *scratch, gpdm_err *err)
{
    int st = dyn_ok(d, err);
    if (st) return st;
    if (!u || !mu) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: NULL argument");
    const int Nd = d->Nd, q = d->q;
    if (!all_finite(u, (size_t)(2 * q)))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "gen_dyn: non-finite input u");
    double *kr = scratch ? scratch : d->scratch, *ks = kr + Nd;
    kern_col(d, u, kr, ks);
    double muv[q];
    cblas_dgemv(CblasColMajor, CblasTrans, Nd, q, 1.0, d->A, Nd, ks, 1, 0.0, muv, 1);
    if (!all_finite(muv, (size_t)q))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "gen_dyn: predicted mean is not finite");
    if (sigma2) {
        cblas_dtrsv(CblasColMajor, CblasLower, CblasNoTrans, CblasNonUnit, Nd, d->L, Nd, ks, 1);
        double s2 = kern_self(d, u) - cblas_ddot(Nd, ks, 1, ks, 1);
        if (!isfinite(s2) || !(s2 > 0.0))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                "gen_dyn: predictive variance %g is not > 0", s2);
        *sigma2 = s2;
    }
    memcpy(mu, muv, (size_t)q * sizeof *mu);
    return GPDM_OK;
}

int gpdm_dyn_mean(const gpdm_dyn *d, const double *x1, const double *x2, int T, double *Xh,
                  double *sigma2, double *scratch, gpdm_err *err)
{
    int st = dyn_ok(d, err);
    if (st) return st;
    if (!x1 || !x2 || !Xh) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: NULL argument");
    if (T < 1) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: T = %d frames < 1", T);
    const int q = d->q;
    if (!all_finite(x1, (size_t)q) || !all_finite(x2, (size_t)q))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "gen_dyn: non-finite start state");
    memcpy(Xh, x1, (size_t)q * sizeof *Xh);
    if (sigma2) sigma2[0] = 0.0;
    if (T == 1) return GPDM_OK;
    memcpy(Xh + q, x2, (size_t)q * sizeof *Xh);
    if (sigma2) sigma2[1] = 0.0;
    double u[2 * q];
    for (int t = 2; t < T; t++) {
        memcpy(u, Xh + IDX(0, t - 1, q), (size_t)q * sizeof *u);
        memcpy(u + q, Xh + IDX(0, t - 2, q), (size_t)q * sizeof *u);
        if ((st = gpdm_dyn_predict(d, u, Xh + IDX(0, t, q), sigma2 ? sigma2 + t : NULL, scratch,
                                   err)))
            return st;
    }
    return GPDM_OK;
}

/* ---- workspace ------------------------------------------------------------------------- */

typedef struct wsizes {
    size_t uh, kr, sm, r, sd, h, du, tmp;
} wsizes;

static size_t work_sizes(const gpdm_dyn *d, int T, int C, wsizes *z)
{
    size_t M = T > 2 ? (size_t)(T - 2) : 0, c = (size_t)C, nd = (size_t)d->Nd,
           q = (size_t)d->q;
    z->uh = c * 2 * q * M;
    z->kr = nd * c * M;
    z->sm = c * M * M;
    z->r = c * M * q;
    z->sd = c * M;
    z->h = nd * M;
    z->du = 2 * q * M;
    z->tmp = 2 * q * M + M;
    return z->uh + 2 * z->kr + z->sm + 2 * z->r + z->sd + z->h + z->du + z->tmp;
}

size_t gpdm_dyn_work_size(const gpdm_dyn *d, int T, int C)
{
    if (!d || !d->mem || T < 1 || C < 1) return 0;
    wsizes z;
    return work_sizes(d, T, C, &z);
}

void gpdm_dyn_work_free(gpdm_dyn_work *w)
{
    if (!w) return;
    free(w->mem);
    free(w->chain_status);
    memset(w, 0, sizeof *w);
}

int gpdm_dyn_work_init(gpdm_dyn_work *w, const gpdm_dyn *d, int T, int C, gpdm_err *err)
{
    if (!w) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: no workspace struct");
    memset(w, 0, sizeof *w);
    int st = dyn_ok(d, err);
    if (st) return st;
    if (T < 1 || C < 1 || (size_t)C * (size_t)(T > 2 ? T - 2 : 1) > (size_t)INT_MAX)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: bad workspace sizes T=%d C=%d", T,
                            C);
    wsizes z;
    size_t n = work_sizes(d, T, C, &z);
    w->mem = malloc((n ? n : 1) * sizeof(double));
    w->chain_status = malloc((size_t)C * sizeof(int));
    if (!w->mem || !w->chain_status) {
        gpdm_dyn_work_free(w);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "gen_dyn: out of memory (workspace of %zu "
                            "doubles)", n);
    }
    double *m = w->mem;
    w->Uh = m; m += z.uh;
    w->Kr = m; m += z.kr;
    w->Ks = m; m += z.kr;
    w->Sm = m; m += z.sm;
    w->R = m; m += z.r;
    w->B = m; m += z.r;
    w->Sd = m; m += z.sd;
    w->H = m; m += z.h;
    w->dU = m; m += z.du;
    w->tmp = m;
    w->T = T;
    w->C = C;
    w->M = T > 2 ? T - 2 : 0;
    w->Nd = d->Nd;
    w->q = d->q;
    for (int c = 0; c < C; c++) w->chain_status[c] = GPDM_OK;
    return GPDM_OK;
}

/* ---- energy ---------------------------------------------------------------------------- */

/* Joint form for one chain: S (lower, in Sm) -> factor, E, Beta, and with grad G = dE/dS
 * (full) in Sm. Returns 0 or a message code. */
static int chain_joint(int M, int q, double *Sm, const double *R, double *B, double *E,
                       int grad)
{
    if (gpdm_linalg_chol(M, Sm, M, 0.0, NULL, NULL, NULL)) return 1;
    double e = 0.5 * q * gpdm_linalg_chol_logdet(M, Sm, M);
    memcpy(B, R, (size_t)M * (size_t)q * sizeof *B);
    if (gpdm_linalg_chol_solve(M, q, Sm, M, B, M, NULL)) return 1;
    double tr = 0.0;
    for (size_t i = 0; i < (size_t)M * (size_t)q; i++) tr += R[i] * B[i];
    *E = e + 0.5 * tr;
    if (!grad) return 0;
    if (gpdm_linalg_chol_inverse(M, Sm, M, Sm, M, NULL)) return 1;
    /* G = q/2 S^-1 - 1/2 Beta Beta^T */
    cblas_dgemm(CblasColMajor, CblasNoTrans, CblasTrans, M, M, q, -0.5, B, M, B, M, 0.5 * q, Sm,
                M);
    return 0;
}

/* Markov form for one chain: E, Beta = R_t / S_tt, g (M values) = diag of dE/dS. */
static int chain_markov(int M, int q, const double *Sd, const double *R, double *B, double *E,
                        double *g)
{
    double e = 0.0;
    for (int m = 0; m < M; m++) {
        double s = Sd[m];
        if (!(s > 0.0) || !isfinite(s)) return 1;
        double r2 = 0.0;
        for (int k = 0; k < q; k++) r2 += R[IDX(m, k, M)] * R[IDX(m, k, M)];
        e += 0.5 * q * log(s) + 0.5 * r2 / s;
        for (int k = 0; k < q; k++) B[IDX(m, k, M)] = R[IDX(m, k, M)] / s;
        g[m] = 0.5 * q / s - 0.5 * r2 / (s * s);
    }
    *E = e;
    return 0;
}

static void chain_fail(gpdm_dyn_work *w, int c, int code, double *E, double *grad, size_t tq)
{
    w->chain_status[c] = code;
    E[c] = INFINITY;
    if (grad) memset(grad + (size_t)c * tq, 0, tq * sizeof *grad);
}

/* chain_fail with GPDM_ERR_NUMERIC, counted in *nfail; the batch's first failure records
 * "gen_dyn: chain C: WHAT" in err. */
static void batch_fail(gpdm_dyn_work *w, int c, const char *what, double *E, double *grad,
                       size_t tq, int *nfail, gpdm_err *err)
{
    chain_fail(w, c, GPDM_ERR_NUMERIC, E, grad, tq);
    if (!(*nfail)++) gpdm_err_set(err, GPDM_ERR_NUMERIC, "gen_dyn: chain %d: %s", c, what);
}

static int batch_check(const gpdm_dyn *d, gpdm_dyn_mode mode, const double *Xh, int C, int T,
                       const double *E, const gpdm_dyn_work *w, gpdm_err *err)
{
    int st = dyn_ok(d, err);
    if (st) return st;
    if (!Xh || !E || !w || !w->mem)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: NULL argument or workspace");
    if (mode != GPDM_DYN_JOINT && mode != GPDM_DYN_MARKOV)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: bad energy mode %d", (int)mode);
    if (C < 1 || T < 1 || C > w->C || T != w->T || w->Nd != d->Nd || w->q != d->q)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gen_dyn: batch C=%d T=%d does not fit the workspace (C<=%d, T=%d)",
                            C, T, w->C, w->T);
    return GPDM_OK;
}

/* The inputs u^_m = [x^_{m+1}; x^_m] of the trajectory xc into Uh (2q x M), and their
 * kernel columns against the training inputs into Kr (RBF part) and Ks (full), Nd x M each;
 * zeros instead when ok = 0 (xc is not finite). */
static void chain_inputs(const gpdm_dyn *d, const double *xc, int ok, int M, double *Uh,
                         double *Kr, double *Ks)
{
    const int Nd = d->Nd, q = d->q, q2 = 2 * q;
    for (int m = 0; m < M; m++) {
        double *u = Uh + IDX(0, m, q2), *kr = Kr + IDX(0, m, Nd), *ks = Ks + IDX(0, m, Nd);
        memcpy(u, xc + IDX(0, m + 1, q), (size_t)q * sizeof *u);
        memcpy(u + q, xc + IDX(0, m, q), (size_t)q * sizeof *u);
        if (ok) {
            kern_col(d, u, kr, ks);
        } else {
            memset(kr, 0, (size_t)Nd * sizeof *kr);
            memset(ks, 0, (size_t)Nd * sizeof *ks);
        }
    }
}

/* R = X^_out - K_*^T A (M x q) of the trajectory xc with kernel columns Ks (Nd x M). */
static void chain_resid(const gpdm_dyn *d, const double *xc, int M, const double *Ks, double *R)
{
    const int Nd = d->Nd, q = d->q;
    for (int k = 0; k < q; k++)
        for (int m = 0; m < M; m++) R[IDX(m, k, M)] = xc[IDX(k, m + 2, q)];
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, M, q, Nd, -1.0, Ks, Nd, d->A, Nd, 1.0,
                R, M);
}

/* K_** of the inputs Uh (2q x M) into Sm (M x M, both triangles; markov: the diagonal only),
 * noise on the diagonal. */
static void chain_kss(const gpdm_dyn *d, gpdm_dyn_mode mode, int M, const double *Uh, double *Sm)
{
    const int q2 = 2 * d->q;
    const double a1 = d->a[0], a2 = d->a[1], a3 = d->a[2], noise = 1.0 / d->a[3];
    for (int j = 0; j < M; j++)
        for (int i = j; i < (mode == GPDM_DYN_JOINT ? M : j + 1); i++) {
            const double *ui = Uh + IDX(0, i, q2), *uj = Uh + IDX(0, j, q2);
            double r2 = 0.0, dot = 0.0;
            for (int k = 0; k < q2; k++) {
                r2 += (ui[k] - uj[k]) * (ui[k] - uj[k]);
                dot += ui[k] * uj[k];
            }
            Sm[IDX(i, j, M)] = Sm[IDX(j, i, M)] =
                a1 * exp(-0.5 * a2 * r2) + a3 * dot + (i == j ? noise : 0.0);
        }
}

/* Chain c of the batch Xh: status reset, inputs and kernel columns, and (M > 0) R and K_**
 * in w. Returns 1 when its trajectory is finite. */
static int chain_prepare(const gpdm_dyn *d, gpdm_dyn_mode mode, const double *Xh, int c,
                         gpdm_dyn_work *w)
{
    const int Nd = d->Nd, q = d->q, q2 = 2 * q, M = w->M;
    const size_t tq = (size_t)w->T * (size_t)q;
    const double *xc = Xh + (size_t)c * tq;
    double *Uh = w->Uh + (size_t)c * q2 * M;
    double *Ks = w->Ks + IDX(0, (size_t)c * M, Nd);
    w->chain_status[c] = GPDM_OK;
    int ok = all_finite(xc, tq);
    chain_inputs(d, xc, ok, M, Uh, w->Kr + IDX(0, (size_t)c * M, Nd), Ks);
    if (!ok) return 0;
    if (M == 0) return 1;
    chain_resid(d, xc, M, Ks, w->R + (size_t)c * M * q);
    chain_kss(d, mode, M, Uh, w->Sm + (size_t)c * M * M);
    return 1;
}

/* The predictive covariance from V = L^-1 K_* (Nd x M): S = K_** - V^T V into Sm (lower
 * triangle; markov: not touched) and its diagonal into Sd. */
static void chain_schur(gpdm_dyn_mode mode, int Nd, int M, const double *V, double *Sm,
                        double *Sd)
{
    if (mode == GPDM_DYN_JOINT) {
        /* S = K_** - V^T V (lower triangle) */
        cblas_dsyrk(CblasColMajor, CblasLower, CblasTrans, M, Nd, -1.0, V, Nd, 1.0, Sm, M);
        for (int m = 0; m < M; m++) Sd[m] = Sm[IDX(m, m, M)];
    } else {
        for (int m = 0; m < M; m++) {
            const double *v = V + IDX(0, m, Nd);
            Sd[m] = Sm[IDX(m, m, M)] - cblas_ddot(Nd, v, 1, v, 1);
        }
    }
}

/* H = dE/dK_* = -2 P G - A Beta^T (Nd x M) from P = K_X^-1 K_*, Beta (B) and G = dE/dS
 * (joint: full, in Sm; markov: its diagonal g). */
static void chain_dkstar(const gpdm_dyn *d, gpdm_dyn_mode mode, int M, const double *P,
                         const double *B, const double *Sm, const double *g, double *H)
{
    const int Nd = d->Nd, q = d->q;
    cblas_dgemm(CblasColMajor, CblasNoTrans, CblasTrans, Nd, M, q, -1.0, d->A, Nd, B, M, 0.0, H,
                Nd);
    if (mode == GPDM_DYN_JOINT) {
        cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, Nd, M, M, -2.0, P, Nd, Sm, M, 1.0,
                    H, Nd);
    } else {
        for (int m = 0; m < M; m++)
            cblas_daxpy(Nd, -2.0 * g[m], P + IDX(0, m, Nd), 1, H + IDX(0, m, Nd), 1);
    }
}

/* dU (2q x M) = dE/dU^ through K_*: a3 U^T H + a2 U^T W - a2 u^_m colsum(W)_m with
 * W = H .* K_rbf (written over Kr; cs: M values of scratch). */
static void chain_du_kstar(const gpdm_dyn *d, int M, const double *Uh, const double *H,
                           double *Kr, double *cs, double *dU)
{
    const int Nd = d->Nd, q2 = 2 * d->q;
    const double a2 = d->a[1], a3 = d->a[2];
    for (int m = 0; m < M; m++) {
        double s = 0.0;
        for (int i = 0; i < Nd; i++) {
            double v = H[IDX(i, m, Nd)] * Kr[IDX(i, m, Nd)];
            Kr[IDX(i, m, Nd)] = v;
            s += v;
        }
        cs[m] = s;
    }
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, q2, M, Nd, a3, d->U, Nd, H, Nd, 0.0, dU,
                q2);
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, q2, M, Nd, a2, d->U, Nd, Kr, Nd, 1.0,
                dU, q2);
    for (int m = 0; m < M; m++)
        for (int k = 0; k < q2; k++) dU[IDX(k, m, q2)] -= a2 * cs[m] * Uh[IDX(k, m, q2)];
}

/* Adds to dU the K_** terms: off-diagonal (joint only, G in Sm) and the diagonal's 2 a3 u
 * (G's diagonal: Sm's, markov g). */
static void chain_du_kss(const gpdm_dyn *d, gpdm_dyn_mode mode, int M, const double *Uh,
                         const double *Sm, const double *g, double *dU)
{
    const int q2 = 2 * d->q;
    const double a1 = d->a[0], a2 = d->a[1], a3 = d->a[2];
    for (int m = 0; m < M; m++) {
        const double *um = Uh + IDX(0, m, q2);
        double gmm = mode == GPDM_DYN_JOINT ? Sm[IDX(m, m, M)] : g[m];
        for (int k = 0; k < q2; k++) dU[IDX(k, m, q2)] += 2.0 * a3 * gmm * um[k];
        if (mode != GPDM_DYN_JOINT) continue;
        for (int s = m + 1; s < M; s++) {
            const double *us = Uh + IDX(0, s, q2);
            double r2 = 0.0;
            for (int k = 0; k < q2; k++) r2 += (um[k] - us[k]) * (um[k] - us[k]);
            double gs = 2.0 * Sm[IDX(s, m, M)], kr = a1 * exp(-0.5 * a2 * r2);
            for (int k = 0; k < q2; k++) {
                double df = -a2 * kr * (um[k] - us[k]);
                dU[IDX(k, m, q2)] += gs * (df + a3 * us[k]);
                dU[IDX(k, s, q2)] += gs * (-df + a3 * um[k]);
            }
        }
    }
}

/* Onto the frames (gc: q x (M + 2), added to): x^_t is output of pair t-2, first half of
 * pair t-1's input and second half of pair t's (0-based frames, pair m has output frame
 * m + 2). */
static void chain_to_frames(int q, int M, const double *B, const double *dU, double *gc)
{
    const int q2 = 2 * q;
    for (int m = 0; m < M; m++) {
        for (int k = 0; k < q; k++) gc[IDX(k, m + 2, q)] += B[IDX(m, k, M)];
        if (m + 1 >= 2)
            for (int k = 0; k < q; k++) gc[IDX(k, m + 1, q)] += dU[IDX(k, m, q2)];
        if (m >= 2)
            for (int k = 0; k < q; k++) gc[IDX(k, m, q)] += dU[IDX(q + k, m, q2)];
    }
}

/* Chain c (prepared, S in w, K_* in w->Ks as P = K_X^-1 K_* when grad): E[c], and with grad
 * its gradient into grad's chain c; a failure marks the chain (batch_fail). */
static void chain_energy(const gpdm_dyn *d, gpdm_dyn_mode mode, int c, gpdm_dyn_work *w,
                         double *E, double *grad, int *nfail, gpdm_err *err)
{
    const int Nd = d->Nd, q = d->q, q2 = 2 * q, M = w->M;
    const size_t tq = (size_t)w->T * (size_t)q;
    const double *R = w->R + (size_t)c * M * q, *Uh = w->Uh + (size_t)c * q2 * M;
    double *B = w->B + (size_t)c * M * q, *Sm = w->Sm + (size_t)c * M * M;
    double *g = w->tmp + (size_t)q2 * M; /* markov: diag of G */
    double e = 0.0;
    int bad = mode == GPDM_DYN_JOINT ? chain_joint(M, q, Sm, R, B, &e, grad != NULL)
                                     : chain_markov(M, q, w->Sd + (size_t)c * M, R, B, &e, g);
    if (bad || !isfinite(e)) {
        batch_fail(w, c,
                   mode == GPDM_DYN_JOINT ? "S is not positive definite"
                                          : "a predictive variance is not > 0",
                   E, grad, tq, nfail, err);
        return;
    }
    E[c] = e;
    if (!grad) return;

    const double *P = w->Ks + IDX(0, (size_t)c * M, Nd);
    double *H = w->H, *Kr = w->Kr + IDX(0, (size_t)c * M, Nd), *dU = w->dU;
    chain_dkstar(d, mode, M, P, B, Sm, g, H);
    chain_du_kstar(d, M, Uh, H, Kr, w->tmp, dU);
    chain_du_kss(d, mode, M, Uh, Sm, g, dU);
    double *gc = grad + (size_t)c * tq;
    chain_to_frames(q, M, B, dU, gc);
    if (!all_finite(gc, tq)) batch_fail(w, c, "gradient not finite", E, grad, tq, nfail, err);
}

int gpdm_dyn_energy_batch(const gpdm_dyn *d, gpdm_dyn_mode mode, const double *Xh, int C,
                          int T, double *E, double *grad, gpdm_dyn_work *w, gpdm_err *err)
{
    int st = batch_check(d, mode, Xh, C, T, E, w, err);
    if (st) return st;
    const int Nd = d->Nd, q = d->q, M = w->M;
    const size_t tq = (size_t)T * (size_t)q, CM = (size_t)C * (size_t)M;
    int nfail = 0;
    if (grad) memset(grad, 0, (size_t)C * tq * sizeof *grad);

    /* inputs, K_* (Kr: RBF part, Ks: full), R = X^_out - K_*^T A and K_** for every chain */
    for (int c = 0; c < C; c++)
        if (!chain_prepare(d, mode, Xh, c, w))
            batch_fail(w, c, "non-finite trajectory", E, grad, tq, &nfail, err);
    if (M == 0) {
        for (int c = 0; c < C; c++)
            if (w->chain_status[c] == GPDM_OK) E[c] = 0.0;
        return nfail ? GPDM_ERR_NUMERIC : GPDM_OK;
    }

    /* V = L^-1 K_* over the whole batch at once */
    cblas_dtrsm(CblasColMajor, CblasLeft, CblasLower, CblasNoTrans, CblasNonUnit, Nd, (int)CM,
                1.0, d->L, Nd, w->Ks, Nd);
    for (int c = 0; c < C; c++)
        if (w->chain_status[c] == GPDM_OK)
            chain_schur(mode, Nd, M, w->Ks + IDX(0, (size_t)c * M, Nd),
                        w->Sm + (size_t)c * M * M, w->Sd + (size_t)c * M);
    /* P = L^-T V = K_X^-1 K_*, again for the whole batch */
    if (grad)
        cblas_dtrsm(CblasColMajor, CblasLeft, CblasLower, CblasTrans, CblasNonUnit, Nd, (int)CM,
                    1.0, d->L, Nd, w->Ks, Nd);

    for (int c = 0; c < C; c++)
        if (w->chain_status[c] == GPDM_OK) chain_energy(d, mode, c, w, E, grad, &nfail, err);
    return nfail ? GPDM_ERR_NUMERIC : GPDM_OK;
}

int gpdm_dyn_energy(const gpdm_dyn *d, gpdm_dyn_mode mode, const double *Xh, int T, double *E,
                    double *grad, gpdm_dyn_work *w, gpdm_err *err)
{
    return gpdm_dyn_energy_batch(d, mode, Xh, 1, T, E, grad, w, err);
}

/* ---- trajectory optimisation ----------------------------------------------------------- */

typedef struct opt_inst {
    const gpdm_dyn *d;
    gpdm_dyn_mode mode;
    int T;
    double *X, *G;
    gpdm_dyn_work *w;
} opt_inst;

static int opt_eval(void *instance, const double *x, double *f, double *g, int n)
{
    opt_inst *o = instance;
    size_t off = 2 * (size_t)o->d->q;
    memcpy(o->X + off, x, (size_t)n * sizeof *x);
    int st = gpdm_dyn_energy(o->d, o->mode, o->X, o->T, f, o->G, o->w, NULL);
    if (st) return st;
    memcpy(g, o->G + off, (size_t)n * sizeof *g);
    return 0;
}

int gpdm_dyn_optimise(const gpdm_dyn *d, gpdm_dyn_mode mode, const double *x1, const double *x2,
                      int T, const gpdm_opt_params *params, double *Xh, gpdm_dyn_opt_info *info,
                      gpdm_err *err)
{
    int st = dyn_ok(d, err);
    if (st) return st;
    if (!Xh) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: NULL argument");
    if ((st = gpdm_dyn_mean(d, x1, x2, T, Xh, NULL, NULL, err))) return st;
    return gpdm_dyn_optimise_from(d, mode, T, params, Xh, info, err);
}

int gpdm_dyn_optimise_from(const gpdm_dyn *d, gpdm_dyn_mode mode, int T,
                           const gpdm_opt_params *params, double *Xh, gpdm_dyn_opt_info *info,
                           gpdm_err *err)
{
    int st = dyn_ok(d, err);
    if (st) return st;
    if (!Xh) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: NULL argument");
    for (size_t i = 0; i < (size_t)T * d->q; i++)
        if (!isfinite(Xh[i]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_dyn: non-finite start trajectory");
    gpdm_dyn_opt_info loc;
    if (!info) info = &loc;
    memset(info, 0, sizeof *info);
    if (T <= 2) {
        info->opt.status = GPDM_OPT_CONVERGED_GRAD;
        return GPDM_OK;
    }
    const int q = d->q, n = (T - 2) * q;
    const size_t tq = (size_t)T * (size_t)q;
    gpdm_dyn_work w;
    if ((st = gpdm_dyn_work_init(&w, d, T, 1, err))) return st;
    double *buf = malloc((2 * tq + (size_t)n + gpdm_opt_scg_work_size(n)) * sizeof(double));
    if (!buf) {
        gpdm_dyn_work_free(&w);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "gen_dyn: out of memory (optimiser)");
    }
    opt_inst o = {d, mode, T, buf, buf + tq, &w};
    double *x = buf + 2 * tq, *ow = x + n;
    memcpy(o.X, Xh, tq * sizeof *Xh);
    memcpy(x, Xh + 2 * q, (size_t)n * sizeof *x);
    st = gpdm_dyn_energy(d, mode, Xh, T, &info->E_start, NULL, &w, err);
    if (!st) {
        double f = 0.0;
        st = gpdm_opt_scg_work(n, x, &f, opt_eval, NULL, &o, params, &info->opt, ow);
        /* SCG's contract: x is the best point evaluated (the start if none was) */
        memcpy(Xh + 2 * q, x, (size_t)n * sizeof *x);
        info->E_end = isfinite(info->opt.f) ? f : info->E_start;
        info->gnorm_inf = info->opt.gnorm_inf;
        if (st != GPDM_OK)
            gpdm_err_set(err, st, "gen_dyn: trajectory optimisation stopped: %s",
                         gpdm_opt_strstatus(info->opt.status));
    }
    free(buf);
    gpdm_dyn_work_free(&w);
    return st;
}
