/* recon: reference reconstruction y^(x) = mean + B^T k_Y(x) and sigma_Y^2(x) (recon.h). */
#include "gen/recon.h"

#include <cblas.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/gpdm_linalg.h"
#include "model/kern_rbf.h"

void gpdm_recon_free(gpdm_recon *r)
{
    if (!r) return;
    free(r->mem);
    memset(r, 0, sizeof *r);
}

/* Checks, clamped b, kxx and the buffers of a predictor over N points, with X, mean and w
 * copied (mean, w NULL: 0 and 1); B and L are the caller's to fill. */
static int recon_setup(gpdm_recon *r, const double *X, int N, int q, int D, const double b_in[3],
                       const double *mean, const double *w, gpdm_err *err)
{
    if (!r) return gpdm_err_set(err, GPDM_ERR_INVALID, "recon: no output");
    memset(r, 0, sizeof *r);
    if (!X || !b_in || N < 1 || q < 1 || D < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "recon: bad arguments (N %d, q %d, D %d)", N, q,
                            D);
    for (int i = 0; i < 3; i++)
        if (!isfinite(b_in[i]) || !(b_in[i] > 0))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "recon: b%d = %g must be finite and > 0",
                                i + 1, b_in[i]);
    const size_t n = (size_t)N, d = (size_t)D, qq = (size_t)q;
    r->N = N;
    r->D = D;
    r->q = q;
    for (int i = 0; i < 3; i++) {
        double b = b_in[i];
        if (b < GPDM_OBJ_HYP_MIN) b = GPDM_OBJ_HYP_MIN;
        if (b > GPDM_OBJ_HYP_MAX) b = GPDM_OBJ_HYP_MAX;
        r->b[i] = b;
    }
    r->kxx = r->b[0] + 1.0 / r->b[2];
    size_t total = n * qq + n * n + n * d + 2 * d + n /* chol scratch */;
    r->mem = malloc(total * sizeof *r->mem);
    if (!r->mem) {
        gpdm_recon_free(r);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "recon: out of memory (N %d, D %d)", N, D);
    }
    r->X = r->mem;
    r->L = r->X + n * qq;
    r->B = r->L + n * n;
    r->mean = r->B + n * d;
    r->w = r->mean + d;
    memcpy(r->X, X, n * qq * sizeof *r->X);
    for (size_t j = 0; j < d; j++) {
        r->mean[j] = mean ? mean[j] : 0.0;
        r->w[j] = w ? w[j] : 1.0;
    }
    for (size_t i = 0; i < n * qq; i++)
        if (!isfinite(r->X[i])) return gpdm_err_set(err, GPDM_ERR_NUMERIC, "recon: X not finite");
    for (size_t j = 0; j < d; j++)
        if (!isfinite(r->mean[j]))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC, "recon: pose mean not finite");
    return GPDM_OK;
}

/* GPDM_ERR_NUMERIC (naming what) unless the n x D weights B are finite. */
static int weights_check(const gpdm_recon *r, const char *what, gpdm_err *err)
{
    for (size_t i = 0; i < (size_t)r->N * (size_t)r->D; i++)
        if (!isfinite(r->B[i])) return gpdm_err_set(err, GPDM_ERR_NUMERIC, "recon: %s", what);
    return GPDM_OK;
}

int gpdm_recon_init_data(gpdm_recon *r, const double *X, int N, int q, const double *Y, int D,
                         const double b_in[3], const double *mean, const double *w, gpdm_err *err)
{
    if (!Y) return gpdm_err_set(err, GPDM_ERR_INVALID, "recon: bad arguments (no Y)");
    int rc = recon_setup(r, X, N, q, D, b_in, mean, w, err);
    if (!rc) {
        double *scr = r->w + D;
        memcpy(r->B, Y, (size_t)N * (size_t)D * sizeof *r->B);
        rc = gpdm_kern_rbf_compute(r->X, N, q, r->b, r->L, N, err);
        if (!rc) rc = gpdm_linalg_chol(N, r->L, N, GPDM_LINALG_JITTER_MAX_REL, scr, &r->jitter, err);
        if (!rc) rc = gpdm_linalg_chol_solve(N, D, r->L, N, r->B, N, err);
        if (!rc) rc = weights_check(r, "K_Y^-1 Y is not finite", err);
    }
    if (rc) gpdm_recon_free(r);
    return rc;
}

int gpdm_recon_init_predictor(gpdm_recon *r, const double *X, int n, int q, const double *L,
                              const double *B, int D, const double b[3], const double *mean,
                              const double *w, double jitter, gpdm_err *err)
{
    if (!L || !B) return gpdm_err_set(err, GPDM_ERR_INVALID, "recon: bad arguments (no L or B)");
    int rc = recon_setup(r, X, n, q, D, b, mean, w, err);
    if (!rc) {
        r->inducing = n;
        r->jitter = jitter;
        memcpy(r->B, B, (size_t)n * (size_t)D * sizeof *r->B);
        int ok = 1;
        for (int j = 0; j < n; j++) {
            for (int i = 0; i < n; i++) {
                const double v = i >= j ? L[i + (size_t)j * n] : 0.0;
                r->L[i + (size_t)j * n] = v;
                ok &= isfinite(v);
            }
            ok &= r->L[j + (size_t)j * n] > 0.0;
        }
        rc = ok ? weights_check(r, "predictor weights not finite", err)
                : gpdm_err_set(err, GPDM_ERR_NUMERIC,
                               "recon: predictor factor not finite or its diagonal not > 0");
    }
    if (rc) gpdm_recon_free(r);
    return rc;
}

int gpdm_recon_init(gpdm_recon *r, const gpdm_model *m, gpdm_err *err)
{
    if (!r) return gpdm_err_set(err, GPDM_ERR_INVALID, "recon: no output");
    memset(r, 0, sizeof *r);
    int rc = gpdm_model_check(m, err);
    if (rc) return rc;
    return gpdm_recon_init_data(r, m->X, m->N, m->q, m->Y, m->D, m->b, m->codec.col_mean, m->w,
                                err);
}

int gpdm_recon_eval(const gpdm_recon *r, const double *Xp, int P, double *Y, int ldy,
                    double *sigma2, gpdm_err *err)
{
    if (!r || !r->mem || !Xp || !Y || P < 1 || ldy < P)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "recon: bad arguments (P %d, ldy %d)", P, ldy);
    const int N = r->N, D = r->D, q = r->q;
    for (size_t i = 0; i < (size_t)P * (size_t)q; i++)
        if (!isfinite(Xp[i]))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC, "recon: latent point %zu is not finite",
                                i / (size_t)q);
    const int chunk = P < GPDM_RECON_CHUNK ? P : GPDM_RECON_CHUNK;
    /* Kt: chunk x N, column-major ld chunk: Kt[p + i*chunk] = k_Y(x_p, x_i) */
    double *Kt = malloc((size_t)chunk * (size_t)N * sizeof *Kt);
    if (!Kt) return gpdm_err_set(err, GPDM_ERR_NOMEM, "recon: out of memory (%d points)", P);
    const double b1 = r->b[0], hb2 = 0.5 * r->b[1], floor_s2 = 1.0 / r->b[2];
    int rc = GPDM_OK;
    for (int p0 = 0; p0 < P; p0 += chunk) {
        const int np = P - p0 < chunk ? P - p0 : chunk;
        for (int i = 0; i < N; i++)
            for (int p = 0; p < np; p++) {
                const double *x = Xp + (size_t)(p0 + p) * (size_t)q;
                double r2 = 0;
                for (int k = 0; k < q; k++) {
                    const double t = x[k] - r->X[i + (size_t)k * N];
                    r2 += t * t;
                }
                Kt[p + (size_t)i * chunk] = b1 * exp(-hb2 * r2);
            }
        /* Y[p0.., :] = Kt B + mean */
        for (int j = 0; j < D; j++) {
            double *col = Y + p0 + (size_t)j * (size_t)ldy;
            for (int p = 0; p < np; p++) col[p] = r->mean[j];
        }
        cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, np, D, N, 1.0, Kt, chunk, r->B, N,
                    1.0, Y + p0, ldy);
        if (sigma2) {
            /* V = Kt L^-T (each row p: L^-1 k_Y(x_p)), then sigma^2 = kxx - |V_p|^2 */
            cblas_dtrsm(CblasColMajor, CblasRight, CblasLower, CblasTrans, CblasNonUnit, np, N, 1.0,
                        r->L, N, Kt, chunk);
            for (int p = 0; p < np; p++) sigma2[p0 + p] = 0;
            for (int i = 0; i < N; i++)
                for (int p = 0; p < np; p++) {
                    const double v = Kt[p + (size_t)i * chunk];
                    sigma2[p0 + p] += v * v;
                }
            for (int p = 0; p < np; p++) {
                double s = r->kxx - sigma2[p0 + p];
                sigma2[p0 + p] = s > floor_s2 ? s : floor_s2;
            }
        }
    }
    free(Kt);
    for (int j = 0; j < D && !rc; j++)
        for (int p = 0; p < P; p++)
            if (!isfinite(Y[p + (size_t)j * (size_t)ldy])) {
                rc = gpdm_err_set(err, GPDM_ERR_NUMERIC, "recon: pose of point %d is not finite", p);
                break;
            }
    if (!rc && sigma2)
        for (int p = 0; p < P; p++)
            if (!isfinite(sigma2[p])) {
                rc = gpdm_err_set(err, GPDM_ERR_NUMERIC, "recon: sigma^2 of point %d is not finite",
                                  p);
                break;
            }
    return rc;
}
