/* precond: the banded Laplace preconditioner of the trajectory sampler (precond.h). */
#include "gen/precond.h"

#include <cblas.h>
#include <lapacke.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* the residues of the colouring: frames congruent mod this share a group */
static int colours(int window, int F) { return 2 * window + 1 < F ? 2 * window + 1 : F; }

int gpdm_precond_groups(int q, int window, int F)
{
    if (window > F - 1) window = F - 1;
    return colours(window, F) * q;
}

void gpdm_precond_free(gpdm_precond *p)
{
    if (!p) return;
    free(p->centre);
    free(p->L);
    free(p->delta);
    memset(p, 0, sizeof *p);
}

/* h_k of centre x (n values): GPDM_PRECOND_FD_REL (1 + rms over frames of coordinate k). */
static void fd_steps(const double *x, int n, int q, double *h /* OUT q */)
{
    const int F = n / q;
    for (int k = 0; k < q; k++) {
        double s = 0;
        for (int f = 0; f < F; f++) s += x[f * q + k] * x[f * q + k];
        h[k] = GPDM_PRECOND_FD_REL * (1 + sqrt(s / F));
    }
}

/* Group g = r q + k perturbs every variable (f, k) with f = r (mod W), W = colours(). */
static int in_group(int i, int q, int W, int g) { return i % q == g % q && (i / q) % W == g / q; }

static int group_of(int i, int q, int W) { return ((i / q) % W) * q + i % q; }

/* The band of H = d2(E/tau)/dx2 at one centre from the 2G gradients gp (+h) and gm (-h) of
 * its groups, into ab (lower band, ldab x n, zeroed outside the frame window). */
static void band_from_fd(const double *gp, const double *gm, const double *h, int n, int q, int kd,
                         int window, double tau, double *ab)
{
    const int ldab = kd + 1, W = colours(window, n / q);
    for (int c = 0; c < n; c++) {
        for (int d = 0; d <= kd; d++) {
            const int i = c + d;
            double v = 0;
            if (i < n && i / q - c / q <= window) {
                /* dg_i/dx_c from c's group, dg_c/dx_i from i's group */
                const int gc = group_of(c, q, W), gi = group_of(i, q, W);
                const double a = (gp[(size_t)gc * n + i] - gm[(size_t)gc * n + i]) / (2 * h[c % q]);
                const double b = (gp[(size_t)gi * n + c] - gm[(size_t)gi * n + c]) / (2 * h[i % q]);
                v = 0.5 * (a + b) / tau;
            }
            ab[d + (size_t)c * ldab] = v;
        }
    }
}

/* Gershgorin: a shift that makes the symmetric band (lower storage) diagonally dominant. */
static double gershgorin_shift(const double *ab, int n, int kd)
{
    const int ldab = kd + 1;
    double need = 0;
    for (int i = 0; i < n; i++) {
        double off = 0;
        for (int d = 1; d <= kd; d++) {
            if (i + d < n) off += fabs(ab[d + (size_t)i * ldab]);
            if (i - d >= 0) off += fabs(ab[d + (size_t)(i - d) * ldab]);
        }
        if (off - ab[(size_t)i * ldab] > need) need = off - ab[(size_t)i * ldab];
    }
    return need;
}

/* L L^T = band + delta I with the first delta of 0, 1e-10 dmax, 1e-9 dmax, ... dmax that
 * works, else the Gershgorin shift plus 1e-10 dmax (which always does). */
static int factor_band(double *ab, double *work, int n, int kd, double *delta, gpdm_err *err)
{
    const int ldab = kd + 1;
    const size_t sz = sizeof(double) * (size_t)ldab * n;
    double dmax = 0;
    for (int c = 0; c < n; c++)
        if (ab[(size_t)c * ldab] > dmax) dmax = ab[(size_t)c * ldab];
    if (!(dmax > 0) || !isfinite(dmax))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                            "preconditioner: the energy's Hessian has no positive diagonal entry");
    for (int k = -1; k <= 11; k++) {
        const double dl = k < 0 ? 0 : k < 11 ? dmax * pow(10, k - 10) : gershgorin_shift(ab, n, kd) + 1e-10 * dmax;
        memcpy(work, ab, sz);
        for (int c = 0; c < n; c++) work[(size_t)c * ldab] += dl;
        if (LAPACKE_dpbtrf(LAPACK_COL_MAJOR, 'L', n, kd, work, ldab) == 0) {
            memcpy(ab, work, sz);
            *delta = dl;
            return GPDM_OK;
        }
    }
    return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                        "preconditioner: the energy's Hessian band could not be factorised");
}

int gpdm_precond_build(gpdm_precond *p, int J, int n, int q, int window, const double *centres,
                       double tau, gpdm_hmc_energy efn, void *einst, int batch_centres,
                       gpdm_err *err)
{
    memset(p, 0, sizeof *p);
    if (J < 1 || q < 1 || n < q || n % q || window < 0 || !(tau > 0) || !efn ||
        batch_centres < 1 || !centres)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "preconditioner: bad arguments");
    const int F = n / q;
    if (window > F - 1) window = F - 1;
    const int G = gpdm_precond_groups(q, window, F), W = colours(window, F);
    p->J = J, p->n = n, p->q = q, p->tau = tau, p->window = window;
    p->kd = (window + 1) * q - 1 < n - 1 ? (window + 1) * q - 1 : n - 1;
    p->ldab = p->kd + 1;
    const int B = batch_centres < J ? batch_centres : J;
    const size_t rows = (size_t)B * 2 * G;
    p->centre = malloc(sizeof(double) * (size_t)J * n);
    p->L = malloc(sizeof(double) * (size_t)J * p->ldab * n);
    p->delta = calloc((size_t)J, sizeof(double));
    double *X = malloc(sizeof(double) * rows * n), *Gr = malloc(sizeof(double) * rows * n);
    double *E = malloc(sizeof(double) * rows), *h = malloc(sizeof(double) * (size_t)B * q);
    double *work = malloc(sizeof(double) * (size_t)p->ldab * n);
    int rc = GPDM_OK;
    if (!p->centre || !p->L || !p->delta || !X || !Gr || !E || !h || !work)
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "preconditioner: out of memory");
    if (!rc) memcpy(p->centre, centres, sizeof(double) * (size_t)J * n);
    for (int j0 = 0; !rc && j0 < J; j0 += B) {
        const int nb = J - j0 < B ? J - j0 : B;
        for (int b = 0; b < nb; b++) {
            const double *x = centres + (size_t)(j0 + b) * n;
            fd_steps(x, n, q, h + (size_t)b * q);
            for (int g = 0; g < 2 * G; g++) {
                double *r = X + ((size_t)b * 2 * G + g) * n;
                const double s = g < G ? 1 : -1;
                memcpy(r, x, sizeof(double) * n);
                for (int i = 0; i < n; i++)
                    if (in_group(i, q, W, g % G)) r[i] += s * h[(size_t)b * q + i % q];
            }
        }
        rc = efn(einst, nb * 2 * G, X, E, Gr);
        if (rc) {
            gpdm_err_set(err, rc, "preconditioner: energy callback failed");
            break;
        }
        for (size_t r = 0; r < (size_t)nb * 2 * G * n; r++)
            if (!isfinite(Gr[r]) || !isfinite(E[r / n])) {
                rc = gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                  "preconditioner: non-finite energy at a difference point of "
                                  "centre %d",
                                  j0 + (int)(r / n / (2 * G)));
                break;
            }
        for (int b = 0; !rc && b < nb; b++) {
            const double *gp = Gr + (size_t)b * 2 * G * n, *gm = gp + (size_t)G * n;
            double *ab = p->L + (size_t)(j0 + b) * p->ldab * n;
            band_from_fd(gp, gm, h + (size_t)b * q, n, q, p->kd, window, tau, ab);
            rc = factor_band(ab, work, n, p->kd, &p->delta[j0 + b], err);
        }
    }
    free(X);
    free(Gr);
    free(E);
    free(h);
    free(work);
    if (rc) gpdm_precond_free(p);
    return rc;
}

/* v (IN z, OUT x) = x*_j + L_j^-T v */
static void to_x_inplace(const gpdm_precond *p, int j, double *v)
{
    const int n = p->n;
    cblas_dtbsv(CblasColMajor, CblasLower, CblasTrans, CblasNonUnit, n, p->kd,
                p->L + (size_t)j * p->ldab * n, p->ldab, v, 1);
    const double *c = p->centre + (size_t)j * n;
    for (int i = 0; i < n; i++) v[i] += c[i];
}

void gpdm_precond_to_x(const gpdm_precond *p, int j, const double *z, double *x)
{
    memcpy(x, z, sizeof(double) * p->n);
    to_x_inplace(p, j, x);
}

/* v (IN x, OUT z) = L_j^T (v - x*_j) */
static void to_z_inplace(const gpdm_precond *p, int j, double *v)
{
    const int n = p->n;
    const double *c = p->centre + (size_t)j * n;
    for (int i = 0; i < n; i++) v[i] -= c[i];
    cblas_dtbmv(CblasColMajor, CblasLower, CblasTrans, CblasNonUnit, n, p->kd,
                p->L + (size_t)j * p->ldab * n, p->ldab, v, 1);
}

void gpdm_precond_to_z(const gpdm_precond *p, int j, const double *x, double *z)
{
    memcpy(z, x, sizeof(double) * p->n);
    to_z_inplace(p, j, z);
}

void gpdm_precond_grad_to_z(const gpdm_precond *p, int j, double *g)
{
    cblas_dtbsv(CblasColMajor, CblasLower, CblasNoTrans, CblasNonUnit, p->n, p->kd,
                p->L + (size_t)j * p->ldab * p->n, p->ldab, g, 1);
}

int gpdm_precond_energy_init(gpdm_precond_energy *w, const gpdm_precond *p, int C,
                             const int *chain_centre, gpdm_hmc_energy inner, void *inner_inst,
                             gpdm_err *err)
{
    memset(w, 0, sizeof *w);
    for (int c = 0; c < C; c++)
        if (chain_centre[c] < 0 || chain_centre[c] >= p->J)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "preconditioner: chain %d has no centre (%d of %d)", c,
                                chain_centre[c], p->J);
    w->p = p;
    w->chain_centre = chain_centre;
    w->inner = inner;
    w->inner_inst = inner_inst;
    w->C = C;
    w->x = malloc(sizeof(double) * (size_t)C * p->n);
    if (!w->x) return gpdm_err_set(err, GPDM_ERR_NOMEM, "preconditioner: out of memory");
    return GPDM_OK;
}

void gpdm_precond_energy_free(gpdm_precond_energy *w)
{
    if (!w) return;
    free(w->x);
    memset(w, 0, sizeof *w);
}

int gpdm_precond_energy_cb(void *inst, int C, const double *z, double *E, double *grad)
{
    gpdm_precond_energy *w = inst;
    if (C != w->C) return GPDM_ERR_INVALID;
    const int n = w->p->n;
    for (int c = 0; c < C; c++)
        gpdm_precond_to_x(w->p, w->chain_centre[c], z + (size_t)c * n, w->x + (size_t)c * n);
    int rc = w->inner(w->inner_inst, C, w->x, E, grad);
    if (rc) return rc;
    for (int c = 0; c < C; c++) {
        double *g = grad + (size_t)c * n;
        int ok = 1;
        for (int i = 0; i < n && ok; i++) ok = isfinite(g[i]);
        if (ok) gpdm_precond_grad_to_z(w->p, w->chain_centre[c], g); /* non-finite: a divergence */
    }
    return GPDM_OK;
}

void gpdm_precond_rows_to_x(const gpdm_precond *p, const int *chain_centre, int C, int rows_per,
                            double *v)
{
    const int n = p->n;
    for (int c = 0; c < C; c++)
        for (int k = 0; k < rows_per; k++)
            to_x_inplace(p, chain_centre[c], v + ((size_t)c * rows_per + k) * n);
}

void gpdm_precond_rows_to_z(const gpdm_precond *p, const int *chain_centre, int C, double *v)
{
    for (int c = 0; c < C; c++) to_z_inplace(p, chain_centre[c], v + (size_t)c * p->n);
}
