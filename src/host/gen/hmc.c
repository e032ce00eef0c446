/* hmc: batched HMC with dual-averaging step size and windowed diagonal mass matrix (the
 * adaptation itself lives in hmc_adapt.c, shared with the OpenCL driver hmc_cl.c). */
#include "gen/hmc.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/gpdm_rng.h"
#include "gen/hmc_adapt.h"

void gpdm_hmc_opts_init(gpdm_hmc_opts *o)
{
    memset(o, 0, sizeof *o);
    o->seed = 1;
    o->n_warmup = 500;
    o->n_iter = 500;
    o->L = 32;
    o->L_jitter = 0.2;
    o->eps_jitter = 0.0;
    o->eps0 = 1.0;
    o->eps_search = 1;
    o->adapt_eps = 1;
    o->adapt_mass = 0;
    o->per_chain = 0;
    o->target_accept = 0.8;
    o->da_gamma = 0.05;
    o->da_t0 = 10.0;
    o->da_kappa = 0.75;
    o->tau = 1.0;
    o->max_delta_H = 1000.0;
    o->inv_mass = NULL;
    o->keep_draws = 1;
}

#define FREE(p) (free(p), (p) = NULL)

static void result_free(gpdm_hmc_result *r)
{
    FREE(r->accept_rate);
    FREE(r->accept_stat);
    FREE(r->divergences);
    FREE(r->warmup_divergences);
    FREE(r->eps_chain);
    FREE(r->inv_mass);
    FREE(r->draws);
    FREE(r->energies);
}

void gpdm_hmc_free(gpdm_hmc *h)
{
    if (!h) return;
    FREE(h->x);
    FREE(h->E);
    FREE(h->grad);
    FREE(h->xp);
    FREE(h->Ep);
    FREE(h->gp);
    FREE(h->p);
    FREE(h->minv);
    FREE(h->eps);
    FREE(h->epsc);
    FREE(h->H0);
    FREE(h->astat);
    FREE(h->warm_astat);
    FREE(h->Lc);
    FREE(h->sdir);
    FREE(h->active);
    FREE(h->sdone);
    FREE(h->da_mu);
    FREE(h->da_hbar);
    FREE(h->da_lbar);
    FREE(h->da_m);
    FREE(h->w_mean);
    FREE(h->w_m2);
    FREE(h->accepted);
    FREE(h->astat_sum);
    result_free(&h->res);
    memset(h, 0, sizeof *h);
}

/* ---- leapfrog pieces -------------------------------------------------------------------- */

double gpdm_hmc_hamiltonian(const gpdm_hmc *h, int c, double E, const double *p)
{
    const double *m = h->minv + (size_t)c * h->n;
    double k = 0;
    for (int i = 0; i < h->n; i++)
        k += p[i] * p[i] * m[i];
    return E / h->opts.tau + 0.5 * k;
}

/* p_c -= s * gp_c / tau, x_c += eps m p_c  (the first half kick and the drift) */
static void kick_drift(gpdm_hmc *h, int c, double eps)
{
    const int n = h->n;
    const double s = 0.5 * eps / h->opts.tau;
    double *p = h->p + (size_t)c * n, *x = h->xp + (size_t)c * n;
    const double *g = h->gp + (size_t)c * n, *m = h->minv + (size_t)c * n;
    for (int i = 0; i < n; i++)
        p[i] -= s * g[i];
    for (int i = 0; i < n; i++)
        x[i] += eps * m[i] * p[i];
}

static void kick(gpdm_hmc *h, int c, double eps)
{
    const int n = h->n;
    const double s = 0.5 * eps / h->opts.tau;
    double *p = h->p + (size_t)c * n;
    const double *g = h->gp + (size_t)c * n;
    for (int i = 0; i < n; i++)
        p[i] -= s * g[i];
}

static int call_energy(gpdm_hmc *h, gpdm_err *err)
{
    int rc = h->energy(h->inst, h->C, h->xp, h->Ep, h->gp);
    h->res.energy_calls++;
    if (rc != 0)
        return gpdm_err_set(err, rc, "hmc: energy callback failed (%d) at iteration %d", rc,
                            h->iter);
    return GPDM_OK;
}

static int finite_state(const gpdm_hmc *h, int c)
{
    if (!isfinite(h->Ep[c])) return 0;
    const double *g = h->gp + (size_t)c * h->n;
    for (int i = 0; i < h->n; i++)
        if (!isfinite(g[i])) return 0;
    return 1;
}

/* p_c = z / sqrt(m), z = normals 0..n-1 of (iteration, purpose) for chain c. */
static void draw_momentum(gpdm_hmc *h, int c, uint32_t it, uint32_t purpose)
{
    const int n = h->n;
    double *p = h->p + (size_t)c * n;
    const double *m = h->minv + (size_t)c * n;
    gpdm_rng_normals(gpdm_rng_make(h->opts.seed, (uint32_t)c), it, purpose, 0, n, p);
    for (int i = 0; i < n; i++)
        p[i] /= sqrt(m[i]);
}

static void start_trajectory(gpdm_hmc *h, int c)
{
    const size_t o = (size_t)c * h->n;
    memcpy(h->xp + o, h->x + o, sizeof(double) * h->n);
    memcpy(h->gp + o, h->grad + o, sizeof(double) * h->n);
    h->Ep[c] = h->E[c];
}

int gpdm_hmc_leapfrog(gpdm_hmc *h, int L, const double *eps, double *x, double *p, double *E,
                      double *grad, gpdm_err *err)
{
    if (!h || !h->x || L < 0 || !eps || !x || !p || !E || !grad)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_leapfrog: bad arguments");
    const size_t cn = (size_t)h->C * h->n;
    memcpy(h->xp, x, sizeof(double) * cn);
    memcpy(h->gp, grad, sizeof(double) * cn);
    memcpy(h->p, p, sizeof(double) * cn);
    memcpy(h->Ep, E, sizeof(double) * h->C);
    for (int s = 0; s < L; s++) {
        for (int c = 0; c < h->C; c++)
            kick_drift(h, c, eps[c]);
        int st = call_energy(h, err);
        if (st != GPDM_OK) return st;
        for (int c = 0; c < h->C; c++)
            kick(h, c, eps[c]);
    }
    memcpy(x, h->xp, sizeof(double) * cn);
    memcpy(grad, h->gp, sizeof(double) * cn);
    memcpy(p, h->p, sizeof(double) * cn);
    memcpy(E, h->Ep, sizeof(double) * h->C);
    return GPDM_OK;
}

/* ---- step-size search (Stan base_hmc::init_stepsize, batched) --------------------------- */

static int eps_search(gpdm_hmc *h, uint32_t it, gpdm_err *err)
{
    const int C = h->C;
    gpdm_hmc_search_reset(h);
    for (int attempt = 0; attempt < GPDM_HMC_SEARCH_ATTEMPTS; attempt++) {
        const uint32_t purpose = GPDM_RNG_SUB(GPDM_RNG_EPS_INIT, attempt);
        if (!gpdm_hmc_search_begin(h)) break;
        for (int c = 0; c < C; c++) {
            if (!h->active[c]) continue;
            start_trajectory(h, c);
            draw_momentum(h, c, it, purpose);
            h->H0[c] = gpdm_hmc_hamiltonian(h, c, h->E[c], h->p + (size_t)c * h->n);
            kick_drift(h, c, h->eps[c]);
        }
        int st = call_energy(h, err);
        if (st != GPDM_OK) return st;
        for (int c = 0; c < C; c++) {
            if (!h->active[c]) continue;
            double dH = -INFINITY;
            if (finite_state(h, c)) {
                kick(h, c, h->eps[c]);
                double H1 = gpdm_hmc_hamiltonian(h, c, h->Ep[c], h->p + (size_t)c * h->n);
                if (isfinite(H1)) dH = h->H0[c] - H1;
            }
            h->astat[c] = dH; /* borrowed: log acceptance probability */
        }
        st = gpdm_hmc_search_decide(h, attempt, err);
        if (st != GPDM_OK) return st;
    }
    return GPDM_OK;
}

/* ---- the reference's hooks for the shared warm-up sequence (hmc_adapt.h) ------------------ */

static int hook_welford(void *inst, gpdm_hmc *h, gpdm_err *err)
{
    (void)inst, (void)err;
    gpdm_hmc_welford_add(h);
    return GPDM_OK;
}

static int hook_mass(void *inst, gpdm_hmc *h, gpdm_err *err)
{
    (void)inst, (void)err;
    gpdm_hmc_mass_update(h);
    return GPDM_OK;
}

static int hook_search(void *inst, gpdm_hmc *h, uint32_t it, gpdm_err *err)
{
    (void)inst;
    return eps_search(h, it, err);
}

static const gpdm_hmc_hooks host_hooks = {NULL, hook_welford, hook_mass, hook_search};

/* ---- init -------------------------------------------------------------------------------- */

static int check_opts(const gpdm_hmc_opts *o, int C, int n, gpdm_err *err)
{
    const char *bad = NULL;
    if (C < 1 || n < 1)
        bad = "C >= 1 and n >= 1";
    else if ((double)C * n > 1e9)
        bad = "C n <= 1e9";
    else if (o->n_warmup < 0 || o->n_iter < 0)
        bad = "n_warmup, n_iter >= 0";
    else if ((double)o->n_warmup + o->n_iter >= 2147483647.0)
        bad = "n_warmup + n_iter < 2^31";
    else if (o->L < 1 || o->L > 1000000)
        bad = "1 <= L <= 1e6";
    else if (!(o->L_jitter >= 0 && o->L_jitter < 1))
        bad = "0 <= L_jitter < 1";
    else if (!(o->eps_jitter >= 0 && o->eps_jitter < 1))
        bad = "0 <= eps_jitter < 1";
    else if (!(o->eps0 > 0 && o->eps0 <= 1e7))
        bad = "0 < eps0 <= 1e7";
    else if (!(o->target_accept > 0 && o->target_accept < 1))
        bad = "0 < target_accept < 1";
    else if (!(o->da_gamma > 0 && o->da_t0 >= 0 && o->da_kappa > 0 && o->da_kappa <= 1))
        bad = "da_gamma > 0, da_t0 >= 0, 0 < da_kappa <= 1";
    else if (!(o->tau > 0 && isfinite(o->tau)))
        bad = "tau > 0";
    else if (!(o->max_delta_H > 0))
        bad = "max_delta_H > 0";
    else if (o->keep_draws && (double)C * n * o->n_iter > 2e9)
        bad = "C n n_iter <= 2e9 kept values";
    if (!bad && o->inv_mass)
        for (int i = 0; i < n && !bad; i++)
            if (!(o->inv_mass[i] > 0 && isfinite(o->inv_mass[i]))) bad = "inv_mass[i] > 0, finite";
    if (bad) return gpdm_err_set(err, GPDM_ERR_INVALID, "hmc: invalid options: need %s", bad);
    return GPDM_OK;
}

int gpdm_hmc_init(gpdm_hmc *h, int C, int n, const gpdm_hmc_opts *opts, gpdm_hmc_energy energy,
                  void *inst, const double *x0, gpdm_err *err)
{
    if (!h) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_init: NULL h");
    memset(h, 0, sizeof *h);
    if (!opts || !energy || !x0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_init: NULL opts, energy or x0");
    int st = check_opts(opts, C, n, err);
    if (st != GPDM_OK) return st;
    h->C = C;
    h->n = n;
    h->opts = *opts;
    h->opts.inv_mass = NULL; /* copied into minv; the caller's array is not kept */
    h->energy = energy;
    h->inst = inst;
    const size_t cn = (size_t)C * n, K = (size_t)opts->n_iter;
    const int G = opts->per_chain ? C : 1;
    int ok = 1;
#define ALLOC(p, count)                                                                            \
    ok &= ((p) = calloc((size_t)(count) > 0 ? (size_t)(count) : 1, sizeof *(p))) != NULL
    ALLOC(h->x, cn);
    ALLOC(h->E, C);
    ALLOC(h->grad, cn);
    ALLOC(h->xp, cn);
    ALLOC(h->Ep, C);
    ALLOC(h->gp, cn);
    ALLOC(h->p, cn);
    ALLOC(h->minv, cn);
    ALLOC(h->eps, C);
    ALLOC(h->epsc, C);
    ALLOC(h->H0, C);
    ALLOC(h->astat, C);
    ALLOC(h->warm_astat, C);
    ALLOC(h->Lc, C);
    ALLOC(h->sdir, C);
    ALLOC(h->active, C);
    ALLOC(h->sdone, C);
    ALLOC(h->da_mu, G);
    ALLOC(h->da_hbar, G);
    ALLOC(h->da_lbar, G);
    ALLOC(h->da_m, G);
    ALLOC(h->w_mean, cn);
    ALLOC(h->w_m2, cn);
    ALLOC(h->accepted, C);
    ALLOC(h->astat_sum, C);
    ALLOC(h->res.accept_rate, C);
    ALLOC(h->res.accept_stat, C);
    ALLOC(h->res.divergences, C);
    ALLOC(h->res.warmup_divergences, C);
    ALLOC(h->res.eps_chain, C);
    ALLOC(h->res.inv_mass, cn);
    if (opts->keep_draws && K > 0) {
        ALLOC(h->res.draws, cn * K);
        ALLOC(h->res.energies, (size_t)C * K);
    }
#undef ALLOC
    if (!ok) {
        gpdm_hmc_free(h);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "hmc: out of memory (%d chains x %d)", C, n);
    }
    h->res.C = C;
    h->res.n = n;
    h->res.K = opts->n_iter;
    memcpy(h->x, x0, sizeof(double) * cn);
    for (int c = 0; c < C; c++) {
        h->eps[c] = opts->eps0;
        for (int i = 0; i < n; i++)
            h->minv[(size_t)c * n + i] = opts->inv_mass ? opts->inv_mass[i] : 1.0;
    }
    gpdm_hmc_window_setup(h);
    memcpy(h->xp, h->x, sizeof(double) * cn);
    st = call_energy(h, err);
    if (st == GPDM_OK) {
        memcpy(h->E, h->Ep, sizeof(double) * C);
        memcpy(h->grad, h->gp, sizeof(double) * cn);
        for (int c = 0; c < C && st == GPDM_OK; c++) {
            int fin = finite_state(h, c);
            for (int i = 0; i < n && fin; i++)
                fin = isfinite(h->x[(size_t)c * n + i]);
            if (!fin)
                st = gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                  "hmc: chain %d: start point, energy or gradient not finite", c);
        }
    }
    if (st != GPDM_OK) {
        gpdm_hmc_free(h);
        return st;
    }
    return GPDM_OK;
}

/* ---- one transition ---------------------------------------------------------------------- */

static int transition(gpdm_hmc *h, uint32_t it, double *mean_a, long *ndiv, int warmup,
                      gpdm_err *err)
{
    const gpdm_hmc_opts *o = &h->opts;
    const int C = h->C, n = h->n;
    const int steps = gpdm_hmc_jitter(h, it);
    for (int c = 0; c < C; c++) {
        start_trajectory(h, c);
        draw_momentum(h, c, it, GPDM_RNG_MOMENTUM);
        h->H0[c] = gpdm_hmc_hamiltonian(h, c, h->E[c], h->p + (size_t)c * n);
        h->active[c] = 1;
        h->astat[c] = 0;
    }
    long div = 0;
    for (int s = 1; s <= steps; s++) {
        for (int c = 0; c < C; c++)
            if (h->active[c]) kick_drift(h, c, h->epsc[c]);
        int st = call_energy(h, err);
        if (st != GPDM_OK) return st;
        for (int c = 0; c < C; c++) {
            if (!h->active[c]) continue;
            double H1 = NAN;
            if (finite_state(h, c)) {
                kick(h, c, h->epsc[c]);
                H1 = gpdm_hmc_hamiltonian(h, c, h->Ep[c], h->p + (size_t)c * n);
            }
            if (!(H1 - h->H0[c] <= o->max_delta_H)) { /* divergent (NaN included) */
                h->active[c] = 0;
                h->astat[c] = 0;
                div++;
                if (warmup)
                    h->res.warmup_divergences[c]++;
                else
                    h->res.divergences[c]++;
                memcpy(h->xp + (size_t)c * n, h->x + (size_t)c * n, sizeof(double) * n);
                continue;
            }
            if (s < h->Lc[c]) continue;
            h->active[c] = 0;
            double dH = h->H0[c] - H1;
            double a = dH >= 0 ? 1.0 : exp(dH);
            h->astat[c] = a;
            double u =
                gpdm_rng_uniform(gpdm_rng_make(o->seed, (uint32_t)c), it, GPDM_RNG_ACCEPT, 0);
            int acc = u < a;
            if (acc) {
                memcpy(h->x + (size_t)c * n, h->xp + (size_t)c * n, sizeof(double) * n);
                memcpy(h->grad + (size_t)c * n, h->gp + (size_t)c * n, sizeof(double) * n);
                h->E[c] = h->Ep[c];
            }
            if (!warmup) h->accepted[c] += acc;
        }
    }
    double m = 0;
    for (int c = 0; c < C; c++)
        m += h->astat[c];
    *mean_a = m / C;
    *ndiv = div;
    return GPDM_OK;
}

int gpdm_hmc_step(gpdm_hmc *h, gpdm_hmc_report *rep, gpdm_err *err)
{
    if (!h || !h->x) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_step: not initialised");
    const gpdm_hmc_opts *o = &h->opts;
    const int C = h->C, n = h->n, nw = o->n_warmup;
    if (h->iter >= nw + o->n_iter)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_step: all %d iterations done",
                            nw + o->n_iter);
    const int it = h->iter, warm = it < nw;
    int st;
    if (it == 0) {
        st = gpdm_hmc_adapt_start(h, &host_hooks, err);
        if (st != GPDM_OK) return st;
    }
    double mean_a;
    long ndiv;
    st = transition(h, (uint32_t)it, &mean_a, &ndiv, warm, err);
    if (st != GPDM_OK) return st;
    double eps_mean = 0;
    for (int c = 0; c < C; c++)
        eps_mean += h->epsc[c];
    eps_mean /= C;

    if (warm) {
        st = gpdm_hmc_adapt_warmup(h, it, mean_a, &host_hooks, err);
        if (st != GPDM_OK) return st;
    } else {
        const int k = it - nw;
        for (int c = 0; c < C; c++)
            h->astat_sum[c] += h->astat[c];
        if (h->res.draws) {
            for (int c = 0; c < C; c++) {
                memcpy(h->res.draws + ((size_t)c * o->n_iter + k) * n, h->x + (size_t)c * n,
                       sizeof(double) * n);
                h->res.energies[(size_t)c * o->n_iter + k] = h->E[c];
            }
        }
    }
    h->iter++;
    gpdm_hmc_finish_results(h);
    if (rep) {
        rep->iteration = it;
        rep->warmup = warm;
        rep->mean_accept = mean_a;
        rep->eps = eps_mean;
        rep->divergences = ndiv;
        long tot = 0;
        for (int c = 0; c < C; c++)
            tot += h->res.divergences[c] + h->res.warmup_divergences[c];
        rep->total_divergences = tot;
    }
    return GPDM_OK;
}

int gpdm_hmc_run(gpdm_hmc *h, gpdm_err *err)
{
    if (!h || !h->x) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_run: not initialised");
    const int total = h->opts.n_warmup + h->opts.n_iter;
    while (h->iter < total) {
        gpdm_hmc_report rep;
        int st = gpdm_hmc_step(h, &rep, err);
        if (st != GPDM_OK) return st;
        if (h->opts.progress && h->opts.progress(h->opts.progress_inst, &rep) != 0)
            return gpdm_err_set(err, GPDM_ERR_CANCELLED, "hmc: cancelled at iteration %d",
                                rep.iteration);
    }
    return GPDM_OK;
}

void gpdm_hmc_perturb(uint64_t seed, int C, int n, const double *centre, double scale,
                      const double *dim_scale, double *x0)
{
    for (int c = 0; c < C; c++) {
        double *x = x0 + (size_t)c * n;
        gpdm_rng_normals(gpdm_rng_make(seed, (uint32_t)c), 0, GPDM_RNG_INIT_PERTURB, 0, n, x);
        for (int i = 0; i < n; i++)
            x[i] = centre[i] + scale * (dim_scale ? dim_scale[i] : 1.0) * x[i];
    }
}
