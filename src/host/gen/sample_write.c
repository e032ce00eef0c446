/* sample_write: the sampling result as files (sample.h): placement of each motion, decoding
 * poses to skeleton motions, the skeleton a model's motions are written on, and the output
 * folder (BVH/AMC per motion, latent.csv, sample.json). */
#include "gen/sample.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/gpdm_io.h"
#include "core/gpdm_json.h"
#include "gen/sample_impl.h"
#include "mocap/mocap.h"
#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_bvh.h"
#include "mocap/mocap_convert.h"
#include "mocap/pose.h"

/* ---- placement, decoding, skeleton ------------------------------------------------------ */

void gpdm_sample_place_of(const gpdm_model *m, const gpdm_skel *skel, const gpdm_sample_settings *s,
                          int c, double *x, double *z, double *heading_deg)
{
    if (s->placement) {
        *x = s->placement[3 * c];
        *z = s->placement[3 * c + 1];
        *heading_deg = s->placement[3 * c + 2];
        return;
    }
    *x = m->codec.root_start[0];
    *z = m->codec.root_start[2];
    *heading_deg = 0;
    if (s->place == GPDM_SAMPLE_PLACE_LINE) {
        double sp = s->spacing > 0 ? s->spacing : (skel ? gpdm_skel_height(skel) : 1.0);
        *x += (double)c * sp;
    }
}

int gpdm_sample_decode(const gpdm_model *m, const gpdm_skel *skel, const gpdm_sample_result *res,
                       int o, gpdm_motion *out, gpdm_err *err)
{
    if (!m || !skel || !res || !res->poses || o < 0 || o >= res->M || !out)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: bad decode arguments");
    gpdm_pose_decode_opts op;
    gpdm_pose_decode_opts_init(&m->codec, &op);
    op.start_x = res->motion[o].start_x;
    op.start_z = res->motion[o].start_z;
    op.heading_deg = res->motion[o].heading_deg;
    op.rewrap = 1;
    const int T = res->T, D = res->D;
    const size_t ld = (size_t)res->M * T;
    /* the decoder adds the pose mean itself: hand it the mean-subtracted poses */
    double *Y = malloc((size_t)T * D * sizeof *Y);
    if (!Y) return gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
    for (int j = 0; j < D; j++)
        for (int t = 0; t < T; t++)
            Y[t + (size_t)j * T] = res->poses[(size_t)o * T + t + j * ld] - m->codec.col_mean[j];
    int rc = gpdm_pose_decode(&m->codec, skel, Y, T, T, &op, out, err);
    free(Y);
    if (rc) return rc;
    if (!gpdm_sample_all_finite(out->data, (size_t)out->nframes * out->nchan, 1, 1)) {
        gpdm_motion_free(out);
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "sample: motion %d decodes to non-finite values",
                            o);
    }
    return GPDM_OK;
}

static int codec_matches(const gpdm_model *m, const gpdm_skel *s, const char *path, gpdm_err *err)
{
    if (s->nchan != m->codec.nchan)
        return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                            "%s: skeleton has %d channels, the model's pose codec %d", path,
                            s->nchan, m->codec.nchan);
    for (int c = 0; c < s->nchan; c++) {
        char nm[GPDM_POSE_NAME_MAX];
        gpdm_pose_chan_name(s, c, nm, sizeof nm);
        if (strcmp(nm, m->codec.chan_name[c]))
            return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                                "%s: channel %d is '%s', the model's pose codec has '%s'", path, c,
                                nm, m->codec.chan_name[c]);
    }
    return GPDM_OK;
}

static int load_skel_file(const char *path, gpdm_skel *skel, gpdm_err *err)
{
    if (gpdm_mocap_format_of(path) == GPDM_FMT_BVH) {
        gpdm_motion mm;
        memset(&mm, 0, sizeof mm);
        int rc = gpdm_bvh_read(path, skel, &mm, err);
        gpdm_motion_free(&mm);
        return rc;
    }
    return gpdm_asf_read(path, skel, err);
}

int gpdm_sample_load_skeleton(const gpdm_model *m, const char *model_path, const char *override,
                              gpdm_skel *skel, char *used, gpdm_err *err)
{
    memset(skel, 0, sizeof *skel);
    char cand[3][GPDM_MODEL_PATH_MAX + 8];
    int nc = 0;
    if (override) {
        snprintf(cand[nc++], sizeof cand[0], "%s", override);
    } else {
        if (m->skel_path[0]) snprintf(cand[nc++], sizeof cand[0], "%s", m->skel_path);
        if (m->skel_path[0] && m->skel_path[0] != '/' && model_path && strchr(model_path, '/')) {
            int dl = (int)(strrchr(model_path, '/') - model_path);
            if ((size_t)dl + 1 + strlen(m->skel_path) < sizeof cand[0])
                snprintf(cand[nc++], sizeof cand[0], "%.*s/%s", dl, model_path, m->skel_path);
        }
        if (m->skel_abspath[0]) snprintf(cand[nc++], sizeof cand[0], "%s", m->skel_abspath);
    }
    if (nc == 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: the model names no skeleton",
                            model_path ? model_path : "model");
    int pick = -1;
    for (int i = 0; i < nc && pick < 0; i++)
        if (access(cand[i], R_OK) == 0) pick = i;
    if (pick < 0)
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot read the skeleton (%s%s%s)",
                            model_path ? model_path : "model", cand[0],
                            nc > 1 ? ", tried also " : "", nc > 1 ? cand[nc - 1] : "");
    int rc = load_skel_file(cand[pick], skel, err);
    if (rc) return rc;
    rc = codec_matches(m, skel, cand[pick], err);
    if (rc) {
        gpdm_skel_free(skel);
        return rc;
    }
    if (used) {
        size_t len = strnlen(cand[pick], GPDM_MODEL_PATH_MAX - 1);
        memcpy(used, cand[pick], len);
        used[len] = '\0';
    }
    return GPDM_OK;
}

/* ---- output ------------------------------------------------------------------------------ */

void gpdm_sample_file_name(const gpdm_sample_result *res, int o, const char *ext, char *buf,
                           size_t n)
{
    const int per = res->M / (res->C > 0 ? res->C : 1);
    if (per <= 1)
        snprintf(buf, n, "chain_%03d.%s", res->motion[o].chain, ext);
    else
        snprintf(buf, n, "chain_%03d_d%02d.%s", res->motion[o].chain, o % per, ext);
}

static int write_latent(const char *path, const gpdm_sample_result *res, gpdm_err *err)
{
    gpdm_afile f;
    int rc = gpdm_afile_open(&f, path, err);
    if (rc) return rc;
    fprintf(f.fp, "chain,draw,frame");
    for (int k = 0; k < res->q; k++)
        fprintf(f.fp, ",x%d", k + 1);
    fprintf(f.fp, ",sigma2_y,nearest_deg\n");
    for (int o = 0; o < res->M; o++)
        for (int t = 0; t < res->T; t++) {
            const size_t p = (size_t)o * res->T + t;
            fprintf(f.fp, "%d,%d,%d", res->motion[o].chain, res->motion[o].draw, t + 1);
            for (int k = 0; k < res->q; k++)
                fprintf(f.fp, ",%.17g", res->latent[p * res->q + k]);
            fprintf(f.fp, ",%.17g,%.17g\n", res->sigma2[p], res->nearest[p]);
        }
    return gpdm_afile_commit(&f, err);
}

static void json_stat(gpdm_json *j, const char *key, gpdm_sample_stat s)
{
    gpdm_json_obj_begin(j, key);
    gpdm_json_num(j, "mean", s.mean);
    gpdm_json_num(j, "sd", s.sd);
    gpdm_json_num(j, "min", s.min);
    gpdm_json_num(j, "max", s.max);
    gpdm_json_obj_end(j);
}

void gpdm_sample_budget_json(struct gpdm_json *j, const gpdm_sample_budget *b, const char *counts)
{
    gpdm_json_obj_begin(j, "time_budget");
    gpdm_json_num(j, "budget_s", b->budget_s);
    gpdm_json_int(j, "wanted_warmup", b->want_warmup);
    gpdm_json_int(j, "wanted_iters", b->want_iters);
    gpdm_json_int(j, "warmup", b->warmup);
    gpdm_json_int(j, "iters", b->iters);
    gpdm_json_bool(j, "trimmed", b->trimmed);
    gpdm_json_bool(j, "fits", b->fits);
    gpdm_json_int(j, "floor_warmup", GPDM_SAMPLE_BUDGET_MIN_WARMUP);
    gpdm_json_int(j, "floor_iters", GPDM_SAMPLE_BUDGET_MIN_ITERS);
    gpdm_json_num(j, "eval_warmup_chains_s", b->eval_warm_s);
    gpdm_json_num(j, "eval_all_chains_s", b->eval_all_s);
    gpdm_json_int(j, "evals_per_iteration", b->evals_per_iter);
    gpdm_json_num(j, "spent_before_hmc_s", b->spent_s);
    gpdm_json_num(j, "predicted_s", b->predicted_s);
    gpdm_json_num(j, "actual_s", b->actual_s);
    gpdm_json_str(j, "counts", counts ? counts : "");
    gpdm_json_obj_end(j);
}

static void json_settings(gpdm_json *j, const gpdm_sample_settings *s,
                          const gpdm_sample_result *res)
{
    gpdm_json_obj_begin(j, "settings");
    gpdm_json_int(j, "chains", s->chains);
    gpdm_json_int(j, "frames", s->frames);
    gpdm_json_num(j, "tau", res->tau); /* as run (settings.tau_of may set it) */
    char seed[32];
    snprintf(seed, sizeof seed, "%llu", (unsigned long long)s->seed);
    gpdm_json_str(j, "seed", seed);
    if (s->start_frame == GPDM_SAMPLE_START_RANDOM)
        gpdm_json_str(j, "start_frame", "random");
    else if (s->start_frames || s->start_frame == GPDM_SAMPLE_START_SEQUENCES)
        gpdm_json_str(j, "start_frame", s->start_frames ? "per chain" : "sequences");
    else
        gpdm_json_int(j, "start_frame", s->start_frame);
    gpdm_json_str(j, "preset", gpdm_sample_preset_name(s->preset));
    gpdm_json_int(j, "warmup", res->warmup); /* as run: the settings', or the time budget's */
    gpdm_json_int(j, "iters", res->iters);
    gpdm_json_int(j, "leapfrog", s->leapfrog);
    gpdm_json_int(j, "pool", s->pool);
    gpdm_json_str(j, "precond", gpdm_sample_precond_name(s->precond));
    gpdm_json_num(j, "time_budget_s", s->time_budget);
    gpdm_json_str(j, "mode", s->mode == GPDM_DYN_MARKOV ? "markov" : "joint");
    gpdm_gen_pred_json(j, &res->predictor);
    gpdm_json_str(j, "backend", s->backend == GPDM_SAMPLE_CL ? "cl" : "ref");
    gpdm_json_str(j, "device", s->device);
    gpdm_json_str(j, "format",
                  s->formats == (GPDM_SAMPLE_FMT_BVH | GPDM_SAMPLE_FMT_AMC)
                      ? "both"
                      : (s->formats == GPDM_SAMPLE_FMT_AMC ? "amc" : "bvh"));
    gpdm_json_bool(j, "per_chain_adaptation", s->per_chain);
    gpdm_json_bool(j, "adapt_mass", s->adapt_mass && res->warmup >= GPDM_SAMPLE_MASS_MIN_WARMUP);
    gpdm_json_num(j, "perturb", s->perturb);
    gpdm_json_int(j, "opt_iters", s->opt_iters);
    gpdm_json_str(j, "placement",
                  s->placement ? "given" : (s->place == GPDM_SAMPLE_PLACE_LINE ? "line" : "same"));
    gpdm_json_num(j, "spacing", s->spacing);
    gpdm_json_bool(j, "keep_draws", s->keep_draws);
    gpdm_json_int(j, "draws_out", s->draws_out);
    gpdm_json_num(j, "smooth", s->smooth);
    gpdm_json_str(j, "init", s->init == GPDM_SAMPLE_INIT_TRAINING ? "training" : "mean");
    gpdm_json_obj_end(j);
}

/* model sizes, the trajectory optimisation per start, HMC totals */
static void json_runs(gpdm_json *j, const gpdm_model *m, const gpdm_sample_result *res)
{
    gpdm_json_obj_begin(j, "model_sizes");
    gpdm_json_int(j, "N", m->N);
    gpdm_json_int(j, "D", m->D);
    gpdm_json_int(j, "q", m->q);
    gpdm_json_int(j, "S", m->S);
    gpdm_json_int(j, "variables_per_chain", res->n);
    gpdm_json_obj_end(j);
    gpdm_json_arr_begin(j, "optimise");
    for (int i = 0; i < res->nopt; i++) {
        gpdm_json_obj_begin(j, NULL);
        gpdm_json_int(j, "start_frame", res->opt_frame[i]);
        gpdm_json_num(j, "E_mean_prediction", res->opt_E0[i]);
        gpdm_json_num(j, "E_optimised", res->opt_E[i]);
        gpdm_json_int(j, "iterations", res->opt_iters[i]);
        gpdm_json_obj_end(j);
    }
    gpdm_json_arr_end(j);
    gpdm_json_obj_begin(j, "hmc");
    gpdm_json_num(j, "mean_accept", res->hmc.mean_accept);
    gpdm_json_num(j, "hmean_accept", res->hmc.hmean_accept);
    gpdm_json_num(j, "mean_accept_stat", res->hmc.mean_accept_stat);
    long wdiv = 0;
    for (int c = 0; c < res->C; c++)
        wdiv += res->chain[c].warmup_divergences;
    gpdm_json_int(j, "divergences", res->hmc.total_divergences);
    gpdm_json_int(j, "warmup_divergences", wdiv);
    gpdm_json_num(j, "eps_final", res->hmc.eps);
    gpdm_json_int(j, "energy_calls", res->hmc.energy_calls);
    /* chain-evaluations: what the run cost, the pooled warm-up's pilot included */
    gpdm_json_int(j, "chain_evaluations",
                  res->hmc.energy_calls * (long)res->C + res->pool_calls * (long)res->pool_chains);
    if (res->pool_chains > 0) {
        gpdm_json_int(j, "pool_chains", res->pool_chains);
        gpdm_json_int(j, "pool_energy_calls", res->pool_calls);
        gpdm_json_num(j, "pool_eps", res->pool_eps);
    }
    gpdm_json_obj_end(j);
}

/* convergence diagnostics, pose confidence and nearest training pose statistics */
static void json_diagnostics(gpdm_json *j, const gpdm_sample_settings *s,
                             const gpdm_sample_result *res)
{
    gpdm_json_obj_begin(j, "diagnostics");
    gpdm_json_int(j, "kept_draws_per_chain", res->K);
    gpdm_json_bool(j, "same_target", s->start_frame >= 0 && !s->start_frames);
    gpdm_json_obj_begin(j, "log_density");
    gpdm_json_num(j, "rhat", res->rhat_logp);
    gpdm_json_num(j, "rhat_basic", res->rhat_basic_logp);
    gpdm_json_num(j, "ess_bulk", res->ess_bulk_logp);
    gpdm_json_num(j, "ess_tail", res->ess_tail_logp);
    gpdm_json_obj_end(j);
    gpdm_json_obj_begin(j, "worst_rhat_latent");
    gpdm_json_num(j, "rhat", res->rhat_worst);
    gpdm_json_int(j, "frame", res->rhat_worst_frame);
    gpdm_json_int(j, "dim", res->rhat_worst_dim);
    gpdm_json_obj_end(j);
    gpdm_json_obj_begin(j, "min_ess_bulk_latent");
    gpdm_json_num(j, "ess_bulk", res->ess_bulk_min);
    gpdm_json_int(j, "frame", res->ess_min_frame);
    gpdm_json_int(j, "dim", res->ess_min_dim);
    gpdm_json_obj_end(j);
    gpdm_json_obj_end(j);
    gpdm_json_obj_begin(j, "confidence_sigma2");
    json_stat(j, "frames", res->sigma2_stat);
    json_stat(j, "motion_means", res->chain_sigma2_stat);
    gpdm_json_obj_end(j);
    gpdm_json_obj_begin(j, "nearest_training_pose_deg");
    json_stat(j, "frames", res->nearest_stat);
    json_stat(j, "motion_means", res->chain_nearest_stat);
    gpdm_json_obj_end(j);
    gpdm_json_int(j, "fallbacks", res->fallbacks);
}

static void json_chains(gpdm_json *j, const gpdm_sample_result *res)
{
    gpdm_json_arr_begin(j, "chains");
    for (int c = 0; c < res->C; c++) {
        const gpdm_sample_chain *ch = &res->chain[c];
        gpdm_json_obj_begin(j, NULL);
        gpdm_json_int(j, "chain", c);
        gpdm_json_int(j, "start_frame", ch->start_frame);
        gpdm_json_num(j, "accept_rate", ch->accept_rate);
        gpdm_json_num(j, "accept_stat", ch->accept_stat);
        gpdm_json_num(j, "eps", ch->eps);
        gpdm_json_int(j, "divergences", ch->divergences);
        gpdm_json_int(j, "warmup_divergences", ch->warmup_divergences);
        gpdm_json_obj_end(j);
    }
    gpdm_json_arr_end(j);
}

static void json_motions(gpdm_json *j, const gpdm_sample_settings *s, const gpdm_sample_result *res)
{
    gpdm_json_arr_begin(j, "motions");
    for (int o = 0; o < res->M; o++) {
        const gpdm_sample_motion *mo = &res->motion[o];
        char fb[64], fa[64];
        gpdm_sample_file_name(res, o, "bvh", fb, sizeof fb);
        gpdm_sample_file_name(res, o, "amc", fa, sizeof fa);
        gpdm_json_obj_begin(j, NULL);
        gpdm_json_int(j, "chain", mo->chain);
        gpdm_json_int(j, "draw", mo->draw);
        gpdm_json_arr_begin(j, "files");
        if (s->formats & GPDM_SAMPLE_FMT_BVH) gpdm_json_str(j, NULL, fb);
        if (s->formats & GPDM_SAMPLE_FMT_AMC) gpdm_json_str(j, NULL, fa);
        gpdm_json_arr_end(j);
        gpdm_json_str(j, "fallback",
                      mo->fallback == 0 ? "none"
                                        : (mo->fallback == 1 ? "earlier-draw" : "optimised-start"));
        gpdm_json_num(j, "start_x", mo->start_x);
        gpdm_json_num(j, "start_z", mo->start_z);
        gpdm_json_num(j, "heading_deg", mo->heading_deg);
        gpdm_json_num(j, "E", mo->E);
        gpdm_json_num(j, "sigma2_mean", mo->sigma2_mean);
        gpdm_json_num(j, "sigma2_max", mo->sigma2_max);
        gpdm_json_num(j, "nearest_mean_deg", mo->nearest_mean);
        gpdm_json_num(j, "nearest_max_deg", mo->nearest_max);
        gpdm_json_obj_end(j);
    }
    gpdm_json_arr_end(j);
}

static int write_json(const char *path, const char *model_path, const char *skel_path,
                      const gpdm_model *m, const gpdm_sample_settings *s,
                      const gpdm_sample_result *res, double t_write, gpdm_err *err)
{
    gpdm_afile f;
    int rc = gpdm_afile_open(&f, path, err);
    if (rc) return rc;
    gpdm_json j;
    gpdm_json_init(&j, f.fp);
    gpdm_json_obj_begin(&j, NULL);
    gpdm_json_str(&j, "type", "sample");
    gpdm_json_int(&j, "version", 1);
    gpdm_json_str(&j, "model", model_path ? model_path : "");
    gpdm_json_str(&j, "skeleton", skel_path ? skel_path : "");
    json_settings(&j, s, res);
    json_runs(&j, m, res);
    json_diagnostics(&j, s, res);
    json_chains(&j, res);
    json_motions(&j, s, res);
    gpdm_json_str(&j, "backend_used", res->backend_desc);
    /* next to last: its seconds differ between runs, like the timings */
    if (res->budget.budget_s > 0)
        gpdm_sample_budget_json(&j, &res->budget,
                                "from the start to the end of HMC; the reconstruction is not "
                                "counted");
    /* timings last: the only member that differs between two runs with the same seed */
    gpdm_json_obj_begin(&j, "timings");
    gpdm_json_num(&j, "dynamics_s", res->t_dyn);
    gpdm_json_num(&j, "optimise_s", res->t_opt);
    gpdm_json_num(&j, "hmc_s", res->t_hmc);
    if (s->pool > 0) gpdm_json_num(&j, "pool_warmup_s", res->t_pool);
    if (s->precond) gpdm_json_num(&j, "precond_s", res->t_precond);
    gpdm_json_num(&j, "diagnostics_s", res->t_diag);
    gpdm_json_num(&j, "reconstruct_s", res->t_recon);
    gpdm_json_num(&j, "write_s", t_write);
    gpdm_json_num(&j, "total_s", res->t_total + t_write);
    gpdm_json_obj_end(&j);
    gpdm_json_obj_end(&j);
    fputc('\n', f.fp);
    return gpdm_afile_commit(&f, err);
}

int gpdm_sample_write(const char *dir, const char *model_path, const char *skel_path,
                      const gpdm_model *m, const gpdm_skel *skel, const gpdm_sample_settings *s,
                      gpdm_sample_result *res, gpdm_err *err)
{
    if (!dir || !m || !skel || !s || !res || !res->poses)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: nothing to write");
    if ((s->formats & GPDM_SAMPLE_FMT_AMC) && skel->kind != GPDM_SKEL_ASF)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sample: AMC output needs an ASF skeleton (this model's is BVH)");
    const double t0 = gpdm_sample_now_s();
    int rc = gpdm_mkdir_p(dir, "sample", err);
    if (rc) return rc;
    for (int o = 0; o < res->M; o++)
        gpdm_sample_place_of(m, skel, s, res->motion[o].chain, &res->motion[o].start_x,
                             &res->motion[o].start_z, &res->motion[o].heading_deg);
    /* decode everything first: a motion that cannot be decoded stops the write before any
     * motion file exists */
    gpdm_motion *mot = calloc((size_t)res->M, sizeof *mot);
    if (!mot) return gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
    for (int o = 0; o < res->M && !rc; o++)
        rc = gpdm_sample_decode(m, skel, res, o, &mot[o], err);
    const size_t dl = strlen(dir);
    char path[GPDM_MODEL_PATH_MAX + 64];
    for (int o = 0; o < res->M && !rc; o++) {
        char name[64];
        if (s->formats & GPDM_SAMPLE_FMT_BVH) {
            gpdm_sample_file_name(res, o, "bvh", name, sizeof name);
            snprintf(path, sizeof path, "%.*s/%s", (int)dl, dir, name);
            gpdm_skel bs;
            gpdm_motion bm;
            rc = gpdm_convert_to_bvh(skel, &mot[o], 1.0, &bs, &bm, err);
            if (!rc) {
                rc = gpdm_bvh_write(path, &bs, &bm, err);
                gpdm_skel_free(&bs);
                gpdm_motion_free(&bm);
            }
        }
        if (!rc && (s->formats & GPDM_SAMPLE_FMT_AMC)) {
            gpdm_sample_file_name(res, o, "amc", name, sizeof name);
            snprintf(path, sizeof path, "%.*s/%s", (int)dl, dir, name);
            rc = gpdm_amc_write(path, skel, &mot[o], err);
        }
    }
    for (int o = 0; o < res->M; o++)
        gpdm_motion_free(&mot[o]);
    free(mot);
    if (rc) return rc;
    snprintf(path, sizeof path, "%.*s/latent.csv", (int)dl, dir);
    rc = write_latent(path, res, err);
    if (rc) return rc;
    res->t_write = gpdm_sample_now_s() - t0;
    snprintf(path, sizeof path, "%.*s/sample.json", (int)dl, dir);
    return write_json(path, model_path, skel_path, m, s, res, res->t_write, err);
}
