/* hmc_adapt: jitter, step-size search decisions, dual averaging, mass windows, results
 * (moved out of hmc.c unchanged so that hmc_cl.c runs the same code). */
#include "gen/hmc_adapt.h"

#include <math.h>
#include <string.h>

#include "core/gpdm_rng.h"

/* ---- jitter ------------------------------------------------------------------------------ */

int gpdm_hmc_jitter(gpdm_hmc *h, uint32_t it)
{
    const gpdm_hmc_opts *o = &h->opts;
    int Lmin = (int)floor(o->L * (1 - o->L_jitter) + 0.5), Lmax;
    if (Lmin < 1) Lmin = 1;
    Lmax = (int)floor(o->L * (1 + o->L_jitter) + 0.5);
    if (Lmax < Lmin) Lmax = Lmin;
    int steps = 0;
    for (int c = 0; c < h->C; c++) {
        gpdm_rng r = gpdm_rng_make(o->seed, (uint32_t)c);
        h->Lc[c] = gpdm_rng_int(r, it, GPDM_RNG_JITTER_STEPS, 0, Lmin, Lmax);
        double u = gpdm_rng_uniform(r, it, GPDM_RNG_JITTER_STEPS, 1);
        h->epsc[c] = h->eps[c] * (1 + o->eps_jitter * (2 * u - 1));
        if (h->Lc[c] > steps) steps = h->Lc[c];
    }
    return steps;
}

/* ---- step-size search (Stan base_hmc::init_stepsize, batched) --------------------------- */

void gpdm_hmc_search_reset(gpdm_hmc *h)
{
    for (int c = 0; c < h->C; c++)
        h->sdone[c] = 0;
}

int gpdm_hmc_search_begin(gpdm_hmc *h)
{
    int any = 0;
    for (int c = 0; c < h->C; c++) {
        h->active[c] = !h->sdone[c];
        if (h->active[c]) any = 1;
    }
    return any;
}

int gpdm_hmc_search_decide(gpdm_hmc *h, int attempt, gpdm_err *err)
{
    const int C = h->C, per = h->opts.per_chain;
    const double lim = log(0.8);
    double mean_a = 0;
    for (int c = 0; c < C; c++) {
        if (!h->active[c]) continue;
        const double dH = h->astat[c]; /* log acceptance probability */
        mean_a += dH >= 0 ? 1.0 : exp(dH);
    }
    mean_a /= C;
    const double shared = log(mean_a);
    for (int c = 0; c < C; c++) {
        if (!h->active[c]) continue;
        const double s = per ? h->astat[c] : shared;
        if (attempt == 0) {
            h->sdir[c] = s > lim ? 1 : -1;
            continue;
        }
        if ((h->sdir[c] == 1 && !(s > lim)) || (h->sdir[c] == -1 && !(s < lim))) {
            h->sdone[c] = 1;
            continue;
        }
        h->eps[c] = h->sdir[c] == 1 ? 2 * h->eps[c] : 0.5 * h->eps[c];
        if (!(h->eps[c] <= 1e7) || !(h->eps[c] >= 1e-300))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                "hmc: step-size search for chain %d left [1e-300, 1e7] "
                                "(eps %g): is the energy flat or broken?",
                                c, h->eps[c]);
    }
    return GPDM_OK;
}

/* ---- dual averaging (Stan stepsize_adaptation, Hoffman & Gelman Algorithm 5) ------------- */

void gpdm_hmc_da_restart(gpdm_hmc *h)
{
    const int G = h->opts.per_chain ? h->C : 1;
    for (int g = 0; g < G; g++) {
        h->da_mu[g] = log(10.0 * h->eps[g]);
        h->da_hbar[g] = 0;
        h->da_lbar[g] = 0;
        h->da_m[g] = 0;
    }
}

void gpdm_hmc_da_learn(gpdm_hmc *h, int g, double stat)
{
    const gpdm_hmc_opts *o = &h->opts;
    if (stat > 1) stat = 1;
    int m = ++h->da_m[g];
    double eta = 1.0 / (m + o->da_t0);
    h->da_hbar[g] = (1 - eta) * h->da_hbar[g] + eta * (o->target_accept - stat);
    double le = h->da_mu[g] - h->da_hbar[g] * sqrt((double)m) / o->da_gamma;
    double xe = pow((double)m, -o->da_kappa);
    h->da_lbar[g] = (1 - xe) * h->da_lbar[g] + xe * le;
    h->eps[g] = exp(le);
}

/* ---- Stan's windowed adaptation schedule (windowed_adaptation.hpp) ---------------------- */

void gpdm_hmc_window_setup(gpdm_hmc *h)
{
    int nw = h->opts.n_warmup;
    int init = 75, term = 50, base = 25;
    if (nw < 20) { /* no mass adaptation */
        h->win_init = nw + 1;
        h->win_term = 0;
        h->win_size = 0;
        h->win_next = -1;
        h->win_counter = 0;
        return;
    }
    if (init + term + base > nw) {
        init = (int)(0.15 * nw);
        term = (int)(0.1 * nw);
        base = nw - (init + term);
    }
    h->win_init = init;
    h->win_term = term;
    h->win_size = base;
    h->win_next = init + base - 1;
    h->win_counter = 0;
}

int gpdm_hmc_window_in(const gpdm_hmc *h)
{
    int nw = h->opts.n_warmup;
    return h->win_counter >= h->win_init && h->win_counter < nw - h->win_term &&
           h->win_counter != nw;
}

int gpdm_hmc_window_end(const gpdm_hmc *h)
{
    return h->win_counter == h->win_next && h->win_counter != h->opts.n_warmup;
}

void gpdm_hmc_window_next(gpdm_hmc *h)
{
    int nw = h->opts.n_warmup, last = nw - h->win_term - 1;
    if (h->win_next == last) return;
    h->win_size *= 2;
    h->win_next = h->win_counter + h->win_size;
    if (h->win_next != last && h->win_next + 2 * h->win_size >= nw - h->win_term)
        h->win_next = last;
}

/* ---- mass matrix ------------------------------------------------------------------------- */

void gpdm_hmc_welford_add(gpdm_hmc *h)
{
    const size_t cn = (size_t)h->C * h->n;
    h->w_count++;
    const double k = h->w_count;
    for (size_t j = 0; j < cn; j++) {
        double d = h->x[j] - h->w_mean[j];
        h->w_mean[j] += d / k;
        h->w_m2[j] += d * (h->x[j] - h->w_mean[j]);
    }
}

void gpdm_hmc_mass_update(gpdm_hmc *h)
{
    const int C = h->C, n = h->n;
    const double k = h->w_count;
    if (h->w_count >= 2) {
        if (h->opts.per_chain) {
            for (size_t j = 0; j < (size_t)C * n; j++) {
                double var = h->w_m2[j] / (k - 1);
                h->minv[j] = (k / (k + 5)) * var + 1e-3 * (5 / (k + 5));
            }
        } else {
            const double tot = k * C;
            for (int i = 0; i < n; i++) {
                double gm = 0, ss = 0;
                for (int c = 0; c < C; c++)
                    gm += h->w_mean[(size_t)c * n + i];
                gm /= C;
                for (int c = 0; c < C; c++) {
                    double d = h->w_mean[(size_t)c * n + i] - gm;
                    ss += h->w_m2[(size_t)c * n + i] + k * d * d;
                }
                double var = ss / (tot - 1);
                double v = (tot / (tot + 5)) * var + 1e-3 * (5 / (tot + 5));
                for (int c = 0; c < C; c++)
                    h->minv[(size_t)c * n + i] = v;
            }
        }
    }
    memset(h->w_mean, 0, sizeof(double) * (size_t)C * n);
    memset(h->w_m2, 0, sizeof(double) * (size_t)C * n);
    h->w_count = 0;
}

/* ---- the warm-up sequence ---------------------------------------------------------------- */

static void share_eps(gpdm_hmc *h)
{
    if (!h->opts.per_chain)
        for (int c = 1; c < h->C; c++)
            h->eps[c] = h->eps[0];
}

int gpdm_hmc_adapt_start(gpdm_hmc *h, const gpdm_hmc_hooks *k, gpdm_err *err)
{
    if (h->opts.eps_search) {
        int st = k->search(k->inst, h, 0, err);
        if (st != GPDM_OK) return st;
        share_eps(h);
    }
    gpdm_hmc_da_restart(h);
    return GPDM_OK;
}

int gpdm_hmc_adapt_warmup(gpdm_hmc *h, int it, double mean_a, const gpdm_hmc_hooks *k,
                          gpdm_err *err)
{
    const gpdm_hmc_opts *o = &h->opts;
    const int C = h->C, nw = o->n_warmup;
    int st;
    if (h->warm_astat) memcpy(h->warm_astat, h->astat, sizeof(double) * (size_t)C);
    if (o->adapt_eps) {
        if (o->per_chain) {
            for (int c = 0; c < C; c++)
                gpdm_hmc_da_learn(h, c, h->astat[c]);
        } else {
            gpdm_hmc_da_learn(h, 0, mean_a);
            share_eps(h);
        }
    }
    if (o->adapt_mass) {
        if (gpdm_hmc_window_in(h)) {
            st = k->welford(k->inst, h, err);
            if (st != GPDM_OK) return st;
        }
        int update = gpdm_hmc_window_end(h);
        if (update) {
            gpdm_hmc_window_next(h);
            st = k->mass(k->inst, h, err);
            if (st != GPDM_OK) return st;
        }
        h->win_counter++;
        if (update) {
            st = k->search(k->inst, h, (uint32_t)(it + 1), err);
            if (st != GPDM_OK) return st;
            share_eps(h);
            gpdm_hmc_da_restart(h);
        }
    }
    if (it == nw - 1 && o->adapt_eps) { /* end of warm-up: eps = exp(log_eps_bar) */
        const int G = o->per_chain ? C : 1;
        for (int g = 0; g < G; g++)
            if (h->da_m[g] > 0) h->eps[g] = exp(h->da_lbar[g]);
        share_eps(h);
    }
    return GPDM_OK;
}

/* ---- results ----------------------------------------------------------------------------- */

const double *gpdm_hmc_iter_accept(const gpdm_hmc *h)
{
    if (!h || h->iter < 1) return NULL;
    return h->iter - 1 < h->opts.n_warmup ? h->warm_astat : h->astat;
}

void gpdm_hmc_finish_results(gpdm_hmc *h)
{
    gpdm_hmc_result *r = &h->res;
    const int C = h->C;
    const int k = h->iter - h->opts.n_warmup;
    double sum = 0, sum_inv = 0, sum_stat = 0, eps_sum = 0;
    int zero = 0;
    long tot = 0;
    for (int c = 0; c < C; c++) {
        r->accept_rate[c] = k > 0 ? (double)h->accepted[c] / k : 0;
        r->accept_stat[c] = k > 0 ? h->astat_sum[c] / k : 0;
        sum += r->accept_rate[c];
        sum_stat += r->accept_stat[c];
        if (r->accept_rate[c] > 0)
            sum_inv += 1 / r->accept_rate[c];
        else
            zero = 1;
        tot += r->divergences[c];
        r->eps_chain[c] = h->eps[c];
        eps_sum += h->eps[c];
    }
    r->mean_accept = sum / C;
    r->mean_accept_stat = sum_stat / C;
    r->hmean_accept = zero ? 0 : C / sum_inv;
    r->total_divergences = tot;
    r->eps = eps_sum / C;
    memcpy(r->inv_mass, h->minv, sizeof(double) * (size_t)C * h->n);
    r->iterations_done = h->iter;
}
