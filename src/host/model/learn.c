/* learn: motions -> pose data -> PCA -> SCG over a backend, with the closed-form W update. */
#define _XOPEN_SOURCE 700 /* realpath */
#include "model/learn.h"

#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "model/backend.h"
#include "mocap/mocap.h"
#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_bvh.h"
#include "mocap/mocap_retarget.h"
#include "model/gpdm_sparse.h"
#include "model/opt.h"
#include "model/pca.h"

/* ---- loading --------------------------------------------------------------------------- */

void gpdm_learn_motions_free(gpdm_motion **motions, int n)
{
    if (!motions || !*motions) return;
    for (int i = 0; i < n; i++)
        gpdm_motion_free(&(*motions)[i]);
    free(*motions);
    *motions = NULL;
}

/* 1 when a and b name the same existing file (or the same string). */
static int same_path(const char *a, const char *b)
{
    if (!strcmp(a, b)) return 1;
    struct stat sa, sb;
    return !stat(a, &sa) && !stat(b, &sb) && sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

static double fps_of(const gpdm_motion *m)
{
    return m->frame_time > 0 ? 1.0 / m->frame_time : 0;
}

/* The ASF of AMC motion amc: given, else SUBJECT.asf beside SUBJECT_TRIAL.amc, into buf. */
static int asf_of(const char *given, const char *amc, char *buf, size_t n, gpdm_err *err)
{
    if (given) {
        if (gpdm_mocap_format_of(given) != GPDM_FMT_ASF)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: not an .asf skeleton file", given);
        snprintf(buf, n, "%s", given);
        return GPDM_OK;
    }
    if (!gpdm_mocap_guess_asf(amc, buf, n)) {
        char miss[4096];
        snprintf(miss, sizeof miss, "%s", buf[0] ? buf : "no SUBJECT.asf");
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "%s: no skeleton given (-a SKEL.asf) and %s not found", amc, miss);
    }
    return GPDM_OK;
}

/* Motion i (path, its ASF asf when AMC) on its own skeleton: the model's (*own = skel, when
 * it is motion 0 or shares motion 0's ASF file) or one read into *si. */
static int load_one(int i, const char *path, gpdm_mocap_format f, const char *asf, const char *asf0,
                    gpdm_skel *skel, gpdm_skel *si, const gpdm_skel **own, gpdm_motion *m,
                    gpdm_err *err)
{
    int rc;
    if (f == GPDM_FMT_AMC) {
        if (i == 0 || !same_path(asf, asf0)) {
            gpdm_skel *dst = i == 0 ? skel : si;
            rc = gpdm_asf_read(asf, dst, err);
            if (rc) return rc;
            *own = dst;
        } else {
            *own = skel;
        }
        return gpdm_amc_read(path, *own, m, err);
    }
    gpdm_skel *dst = i == 0 ? skel : si;
    *own = dst;
    return gpdm_bvh_read(path, dst, m, err);
}

int gpdm_learn_load_each(const char *const *skel_paths, const char *const *paths, int n, double fps,
                         int fps_bvh_too, gpdm_skel *skel, gpdm_motion **out, double *scale,
                         gpdm_err *err)
{
    memset(skel, 0, sizeof *skel);
    *out = NULL;
    if (n < 1 || !paths) return gpdm_err_set(err, GPDM_ERR_INVALID, "no training motion given");
    if (fps != 0 && (!(fps > 0) || !isfinite(fps) || fps > 1e6))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "frame rate %g (must be > 0)", fps);
    gpdm_mocap_format f0 = gpdm_mocap_format_of(paths[0]);
    for (int i = 0; i < n; i++) {
        gpdm_mocap_format f = gpdm_mocap_format_of(paths[i]);
        if (f != GPDM_FMT_AMC && f != GPDM_FMT_BVH)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "%s: not a motion file (expected .amc with an .asf, or .bvh)",
                                paths[i]);
        if (f != f0)
            return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                                "%s: cannot mix AMC and BVH motions in one model (%s is %s): an "
                                "ASF skeleton and a BVH hierarchy never share one pose vector",
                                paths[i], paths[0], f0 == GPDM_FMT_AMC ? "AMC" : "BVH");
    }
    gpdm_motion *ms = calloc((size_t)n, sizeof *ms);
    if (!ms) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    char asf0[4096] = "", asf[4096] = "";
    int rc = GPDM_OK;
    for (int i = 0; i < n && !rc; i++) {
        if (f0 == GPDM_FMT_AMC) {
            rc = asf_of(skel_paths ? skel_paths[i] : NULL, paths[i], asf, sizeof asf, err);
            if (rc) break;
            if (i == 0) memcpy(asf0, asf, sizeof asf0);
        }
        gpdm_skel si = {0};
        const gpdm_skel *own = NULL;
        gpdm_motion m = {0};
        rc = load_one(i, paths[i], f0, asf, asf0, skel, &si, &own, &m, err);
        if (!rc && fps > 0 && (f0 == GPDM_FMT_AMC || fps_bvh_too)) m.frame_time = 1.0 / fps;
        double s = 1.0;
        if (!rc && i == 0) {
            ms[0] = m;
            memset(&m, 0, sizeof m);
        } else if (!rc) {
            char why[300], a[4200], b[4200];
            snprintf(a, sizeof a, "%s%s%s", paths[i], f0 == GPDM_FMT_AMC ? " on " : "",
                     f0 == GPDM_FMT_AMC ? asf : "");
            snprintf(b, sizeof b, "%s%s%s", paths[0], f0 == GPDM_FMT_AMC ? " on " : "",
                     f0 == GPDM_FMT_AMC ? asf0 : "");
            if (own != skel && !gpdm_retarget_check(skel, own, why, sizeof why)) {
                rc = gpdm_err_set(err, GPDM_ERR_MISMATCH,
                                  "%s: not the skeleton of %s (%s); the motions of one model "
                                  "must share one pose vector: the same joint names, hierarchy "
                                  "and channels (bone lengths may differ)",
                                  a, b, why);
            } else if (fabs(m.frame_time - ms[0].frame_time) > 1e-9 * ms[0].frame_time) {
                rc = gpdm_err_set(err, GPDM_ERR_MISMATCH,
                                  "%s: %.6g fps, not the %.6g fps of %s; the motions of one model "
                                  "need one frame rate (--fps F sets it for every motion)",
                                  a, fps_of(&m), fps_of(&ms[0]), b);
            } else if (own == skel) {
                ms[i] = m;
                memset(&m, 0, sizeof m);
            } else {
                rc = gpdm_retarget_motion(skel, own, &m, &ms[i], &s, err);
            }
        }
        if (!rc && scale) scale[i] = s;
        gpdm_motion_free(&m);
        gpdm_skel_free(&si);
    }
    if (rc) {
        gpdm_learn_motions_free(&ms, n);
        gpdm_skel_free(skel);
        return rc;
    }
    *out = ms;
    return GPDM_OK;
}

int gpdm_learn_load(const char *skel_path, const char *const *paths, int n, double fps,
                    int fps_bvh_too, gpdm_skel *skel, gpdm_motion **out, gpdm_err *err)
{
    memset(skel, 0, sizeof *skel);
    *out = NULL;
    if (n < 1 || !paths) return gpdm_err_set(err, GPDM_ERR_INVALID, "no training motion given");
    /* one skeleton for every AMC motion: the one given, else the first motion's SUBJECT.asf */
    char guess[4096] = "";
    if (!skel_path && gpdm_mocap_format_of(paths[0]) == GPDM_FMT_AMC &&
        gpdm_mocap_guess_asf(paths[0], guess, sizeof guess))
        skel_path = guess;
    const char **sp = malloc((size_t)n * sizeof *sp);
    if (!sp) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    for (int i = 0; i < n; i++)
        sp[i] = skel_path;
    int rc = gpdm_learn_load_each(sp, paths, n, fps, fps_bvh_too, skel, out, NULL, err);
    free(sp);
    return rc;
}

/* ---- settings -------------------------------------------------------------------------- */

int gpdm_learn_lambda_parse(const char *spec, int D, int q, double *lambda, gpdm_err *err)
{
    if (!spec || !*spec || !strcmp(spec, "balanced")) {
        if (D < 1 || q < 1) return gpdm_err_set(err, GPDM_ERR_INVALID, "lambda: bad sizes");
        *lambda = (double)D / (double)q;
        return GPDM_OK;
    }
    double v;
    if (!gpdm_parse_double(spec, &v) || v < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "lambda '%s': expected 'balanced' or a finite number >= 0", spec);
    *lambda = v;
    return GPDM_OK;
}

int gpdm_learn_settings_check(const gpdm_learn_settings *s, gpdm_err *err)
{
    double lam;
    if (s->q < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "latent dimension q = %d (must be >= 1)", s->q);
    if (s->subsample < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "subsampling %d (must be >= 1)", s->subsample);
    if (s->max_iter < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "iterations %d (must be >= 0)", s->max_iter);
    if (s->w_every < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "W update interval %d (must be >= 0)",
                            s->w_every);
    if (!(s->gtol >= 0) || !isfinite(s->gtol))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gradient tolerance %g (must be >= 0)", s->gtol);
    if (!(s->ftol >= 0) || !isfinite(s->ftol))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "objective tolerance %g (must be >= 0)",
                            s->ftol);
    if (!(s->fps > 0) || !isfinite(s->fps))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "frame rate %g (must be > 0)", s->fps);
    for (int j = 0; j < 4; j++)
        if (!(s->a0[j] > 0) || !isfinite(s->a0[j]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "a%d = %g (must be > 0)", j + 1, s->a0[j]);
    for (int j = 0; j < 3; j++)
        if (!(s->b0[j] > 0) || !isfinite(s->b0[j]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "b%d = %g (must be > 0)", j + 1, s->b0[j]);
    /* outside the clamps L is flat in ln h (gradient 0): a start there could never move */
    for (int j = 0; j < 7; j++) {
        double v = j < 4 ? s->a0[j] : s->b0[j - 4];
        if (v < GPDM_OBJ_HYP_MIN || v > GPDM_OBJ_HYP_MAX)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "%c%d = %g is outside [%g, %g], the range the objective clamps "
                                "hyperparameters to",
                                j < 4 ? 'a' : 'b', j < 4 ? j + 1 : j - 3, v, GPDM_OBJ_HYP_MIN,
                                GPDM_OBJ_HYP_MAX);
    }
    if (s->fix_a > 0xF || s->fix_b > 0x7)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "bad fixed-hyperparameter mask");
    if (strcmp(s->backend, "ref") && strcmp(s->backend, "cl") && strcmp(s->backend, "auto"))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "backend '%s' (auto, ref or cl)", s->backend);
    if (strcmp(s->optimizer, "scg") && strcmp(s->optimizer, "lbfgs"))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "optimizer '%s' (scg or lbfgs)", s->optimizer);
    if (s->inducing < 0 || (s->inducing > 0 && s->inducing < 2 * s->q + 1))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "%d inducing points (0 = the exact objective, else at least 2q + 1 "
                            "= %d: the dynamics inputs have 2q = %d dimensions)",
                            s->inducing, 2 * s->q + 1, 2 * s->q);
    if (strcmp(s->sparse, "dtc") && strcmp(s->sparse, "fitc"))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sparse form '%s' (dtc or fitc)", s->sparse);
    gpdm_sparse_place pl;
    if (!gpdm_sparse_place_parse(s->inducing_place, &pl))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "inducing placement '%s' (even or spread)",
                            s->inducing_place);
    if (s->plateau_k < 0 || !(s->plateau_tol >= 0) || !isfinite(s->plateau_tol) ||
        (s->plateau_k > 0 && !(s->plateau_tol > 0)))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "plateau rule %d,%g (K >= 1 and TOL > 0, or K = 0 for off)",
                            s->plateau_k, s->plateau_tol);
    return gpdm_learn_lambda_parse(s->lambda_spec, 1, 1, &lam, err);
}

/* ---- init ------------------------------------------------------------------------------ */

/* The sparse objective's options of settings s (s->inducing > 0). */
static void learn_sparse_opts(const gpdm_learn_settings *s, gpdm_sparse_opts *o)
{
    gpdm_sparse_opts_init(o, s->inducing);
    gpdm_sparse_kind_parse(s->sparse, &o->kind);
    gpdm_sparse_place_parse(s->inducing_place, &o->place);
}

int gpdm_learn_init(gpdm_model *m, const gpdm_skel *s, const gpdm_motion *const *motions, int n,
                    const gpdm_learn_settings *set, gpdm_err *err)
{
    gpdm_model_free(m);
    gpdm_model_init(m);
    int rc = gpdm_learn_settings_check(set, err);
    if (rc) return rc;
    m->settings = *set;

    gpdm_pose_dofset ds;
    gpdm_pose_dofset_init(&ds);
    gpdm_pose_data pd;
    gpdm_pose_data_init(&pd);
    double *var = NULL;
    gpdm_motion *views = NULL;
    const gpdm_motion **vp = NULL;
    rc = gpdm_pose_dofset_parse(s, set->dofs[0] ? set->dofs : "default", &ds, err);
    if (rc) goto done;
    gpdm_pose_config cfg;
    gpdm_pose_config_init(&cfg);
    cfg.dofset = &ds;
    cfg.step = set->subsample;
    /* a leading rest pose and the blend out of it (mocap.h LEAD REST) are left out unless
     * keep_first: the sequence is viewed from its first frame after them (no copy) */
    views = malloc((size_t)(n > 0 ? n : 1) * sizeof *views);
    vp = malloc((size_t)(n > 0 ? n : 1) * sizeof *vp);
    if (!views || !vp) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
        goto done;
    }
    int lead = 0;
    for (int i = 0; i < n; i++) {
        views[i] = *motions[i];
        int k = set->keep_first ? 0 : gpdm_motion_lead_rest(s, motions[i], NULL);
        views[i].nframes -= k;
        views[i].data += (size_t)k * (size_t)views[i].nchan;
        lead += k;
        vp[i] = &views[i];
    }
    rc = gpdm_pose_encode(s, vp, n, &cfg, &m->codec, &pd, err);
    if (rc) goto done;
    for (int i = 0; i < pd.nseq; i++)
        if (pd.starts[i + 1] - pd.starts[i] < 2) {
            rc = gpdm_err_set(err, GPDM_ERR_INVALID,
                              "motion %d has %d frame(s) after subsampling by %d; a sequence "
                              "needs at least 2",
                              i + 1, pd.starts[i + 1] - pd.starts[i], set->subsample);
            goto done;
        }
    if (set->q > pd.D) {
        rc = gpdm_err_set(err, GPDM_ERR_INVALID,
                          "latent dimension q = %d is larger than the pose dimension D = %d",
                          set->q, pd.D);
        goto done;
    }
    {
        gpdm_pose_codec keep = m->codec; /* gpdm_model_alloc does not touch the codec */
        rc = gpdm_model_alloc(m, pd.N, pd.D, set->q, pd.nseq, n, err);
        m->codec = keep;
    }
    if (rc) goto done;
    m->lead_rest = lead;
    if (m->settings.inducing >= pd.N) m->settings.inducing = 0; /* M >= N: the exact L */
    if (m->settings.inducing == 0) /* no inducing points were placed */
        snprintf(m->settings.inducing_place, sizeof m->settings.inducing_place, "even");
    memcpy(m->Y, pd.Y, (size_t)pd.N * (size_t)pd.D * sizeof *m->Y);
    memcpy(m->starts, pd.starts, ((size_t)pd.nseq + 1) * sizeof *m->starts);
    rc = gpdm_learn_lambda_parse(set->lambda_spec, pd.D, set->q, &m->lambda, err);
    if (rc) goto done;
    m->w_mode = !set->use_w        ? GPDM_OBJ_W_OFF
                : set->w_every > 0 ? GPDM_OBJ_W_FIXED
                                   : GPDM_OBJ_W_LEARN;
    m->fix_a = set->fix_a;
    m->fix_b = set->fix_b;
    if (m->lambda == 0) m->fix_a = 0xF;
    if (m->w_mode != GPDM_OBJ_W_OFF) m->fix_b |= 1u;
    m->kappa2 = GPDM_OBJ_KAPPA2_DEFAULT;
    memcpy(m->a, set->a0, sizeof m->a);
    memcpy(m->b, set->b0, sizeof m->b);
    var = malloc((size_t)set->q * sizeof *var);
    if (!var) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
        goto done;
    }
    rc = gpdm_pca_init(m->Y, m->N, m->D, m->N, m->q, m->X, var, err);
    if (rc) goto done;
    gpdm_obj_terms t;
    if (m->settings.inducing > 0) {
        gpdm_sparse_opts so;
        learn_sparse_opts(&m->settings, &so);
        rc = gpdm_sparse_model_terms(m, &so, &t, err);
    } else {
        rc = gpdm_model_terms(m, &t, err);
    }
    if (rc) goto done;
    m->objective_init = m->objective = t.total;
    m->jitter_y = t.jitter_y;
    m->jitter_x = t.jitter_x;
    snprintf(m->stop_reason, sizeof m->stop_reason, "not-run");
done:
    free(views);
    free(vp);
    free(var);
    gpdm_pose_data_free(&pd);
    gpdm_pose_dofset_free(&ds);
    if (rc) gpdm_model_free(m);
    return rc;
}

/* ---- run ------------------------------------------------------------------------------- */

typedef struct run_ctx {
    gpdm_obj_backend *be;
    gpdm_err last_fail; /* message of the last failed evaluation */
    double jy, jx;      /* largest jitter of a successful evaluation */
    int offset;         /* iterations of earlier chunks */
    int w_updates;
    gpdm_learn_progress progress;
    void *ctx;
    /* hooks (learn.h, gpdm_learn_run_hooked) */
    const gpdm_learn_hooks *hk;
    gpdm_model *m;
    const gpdm_obj_problem *p;
    const double *theta;    /* SCG's x: the best point of the current chunk */
    double best_f, best_g;  /* its f and |g|_inf (SCG's keep_best rule, mirrored) */
    int eval0, fail0;       /* evaluations of earlier chunks */
    double beta;            /* SCG scale parameter of the last report */
    /* plateau rule (settings.plateau_k, plateau_tol): L at the last k + 1 iterations */
    int plateau_k;
    double plateau_tol;
    double *plateau_f;      /* ring of k + 1 values, by cumulative iteration */
    int plateau_n;          /* iterations recorded since the run (or resume) began */
    int plateau_hit;        /* the rule asked the optimiser to stop */
    int user_stop;          /* progress or snapshot asked to stop */
    /* learning curve (gpdm_model.h LEARNING CURVE): a row per iteration into m->curve */
    double *rms_work;       /* gpdm_model_recon_rms workspace (exact objective) */
    gpdm_sparse_work *sw;   /* settings.inducing > 0: the sparse objective's workspace for the
                               curve's RMS and the closed-form W update (no N x N matrix) */
    double rms, rms_f;      /* the last RMS and the best f it was computed at */
    int curve_off;          /* recording failed (out of memory): no curve is kept */
    char backend_note[96];  /* the backend that runs, and why when chosen by "auto" */
} run_ctx;

/* The "auto" backend (learn.h BACKEND): the OpenCL one (cl_name: "cl", or "sparse-cl" /
 * "sparse-fitc-cl" for the sparse objective) when the problem is large enough for the OpenCL
 * path to pay and a GPU (any device but a CPU) with fp64 opens, else its reference (ref_name:
 * "ref", "sparse", "sparse-fitc"); why into note. Only a missing or unusable OpenCL falls back
 * (any other failure of the OpenCL backend is an error, as with --backend cl). */
static int create_auto(const gpdm_obj_problem *p, const gpdm_backend_opts *bo,
                       const char *ref_name, const char *cl_name, gpdm_obj_backend **be,
                       char *note, size_t cap, gpdm_err *err)
{
    if (p->N < GPDM_LEARN_AUTO_CL_MIN_N) {
        snprintf(note, cap, "%s (auto: N %d < %d)", ref_name, p->N, GPDM_LEARN_AUTO_CL_MIN_N);
        return gpdm_obj_backend_create(ref_name, p, bo, be, err);
    }
    gpdm_err e = {0};
    int rc = gpdm_obj_backend_create(cl_name, p, bo, be, &e);
    if (rc == GPDM_OK && !gpdm_obj_backend_cpu_device(*be)) {
        snprintf(note, cap, "%s (auto: N %d >= %d, OpenCL GPU)", cl_name, p->N,
                 GPDM_LEARN_AUTO_CL_MIN_N);
        return GPDM_OK;
    }
    if (rc == GPDM_OK) { /* a CPU device: the reference on the same cores is faster */
        gpdm_obj_backend_free(be);
        snprintf(note, cap, "%s (auto: the OpenCL device is a CPU)", ref_name);
        return gpdm_obj_backend_create(ref_name, p, bo, be, err);
    }
    if (rc != GPDM_ERR_NO_OPENCL && rc != GPDM_ERR_UNSUPPORTED) {
        if (err) *err = e;
        return rc;
    }
    gpdm_obj_backend_free(be);
    snprintf(note, cap, "%s (auto: no usable OpenCL device)", ref_name);
    return gpdm_obj_backend_create(ref_name, p, bo, be, err);
}

/* Reconstruction RMS at theta (the optimiser's best point), recomputed only when the best f
 * changed since the last time (a rejected step leaves the point as it was). When the
 * backend's last evaluation was at theta (the usual case: an accepted trial step is the last
 * point evaluated) its K_Y^-1 Y gives it without a factorisation; else it is computed. -1:
 * failed. */
static double curve_rms(run_ctx *c, const double *theta, double f)
{
    if (c->rms_f == f && c->rms != -2) return c->rms;
    gpdm_model_set_theta(c->m, c->p, theta);
    double r, jy = 0;
    int ld = 0, rc;
    const double *By = c->sw ? NULL : gpdm_obj_backend_solved_y(c->be, theta, &ld, &jy);
    if (By)
        rc = gpdm_model_recon_rms_solved(c->m, By, ld, jy, &r, NULL);
    else
        rc = c->sw ? gpdm_sparse_model_rms(c->m, c->sw, &r, NULL)
                   : gpdm_model_recon_rms(c->m, c->rms_work, &r, NULL);
    c->rms = rc == GPDM_OK ? r : -1;
    c->rms_f = f;
    return c->rms;
}

/* Appends (or, replace = 1, overwrites the last row with) a curve row. */
static void curve_row(run_ctx *c, int iteration, double f, double gnorm, double rms, int replace)
{
    gpdm_model *m = c->m;
    if (c->curve_off) return;
    if (replace && m->curve_n > 0 &&
        m->curve[(size_t)(m->curve_n - 1) * GPDM_MODEL_CURVE_COLS] == iteration) {
        double *r = m->curve + (size_t)(m->curve_n - 1) * GPDM_MODEL_CURVE_COLS;
        r[1] = f;
        r[2] = gnorm;
        r[3] = rms;
        return;
    }
    if (gpdm_model_curve_push(m, iteration, f, gnorm, rms, NULL)) {
        c->curve_off = 1;
        gpdm_model_curve_clear(m);
    }
}

/* Records L after the next iteration; 1 when L fell by less than tol * max(1, |L|) over
 * the last k iterations (needs k + 1 values). */
static int plateau_step(run_ctx *c, double f)
{
    if (c->plateau_k <= 0 || !c->plateau_f) return 0;
    int k = c->plateau_k;
    c->plateau_f[c->plateau_n % (k + 1)] = f;
    c->plateau_n++;
    if (c->plateau_n < k + 1) return 0;
    double f_then = c->plateau_f[c->plateau_n % (k + 1)]; /* k iterations ago */
    if (f_then - f < c->plateau_tol * fmax(1.0, fabs(f))) c->plateau_hit = 1;
    return c->plateau_hit;
}

static int run_eval(void *inst, const double *x, double *f, double *g, int n)
{
    run_ctx *c = inst;
    gpdm_err e;
    gpdm_err_clear(&e);
    int rc = gpdm_obj_backend_eval(c->be, x, f, g, &e);
    if (c->hk && c->hk->eval_filter) rc = c->hk->eval_filter(c->hk->filter_ctx, x, n, f, g, rc);
    if (rc) {
        if (!e.msg[0]) gpdm_err_set(&e, rc, "evaluation failed (%s)", gpdm_strerror(rc));
        c->last_fail = e;
        return rc;
    }
    int finite = isfinite(*f);
    double gn = 0;
    for (int i = 0; i < n && finite; i++) {
        if (!isfinite(g[i])) finite = 0;
        if (fabs(g[i]) > gn) gn = fabs(g[i]);
    }
    if (!finite) { /* SCG rejects it too; say why */
        gpdm_err_set(&c->last_fail, GPDM_ERR_NUMERIC, "non-finite objective or gradient");
        return GPDM_ERR_NUMERIC;
    }
    double jy, jx;
    gpdm_obj_backend_jitter(c->be, &jy, &jx);
    if (jy > c->jy) c->jy = jy;
    if (jx > c->jx) c->jx = jx;
    if (*f < c->best_f || (*f == c->best_f && gn < c->best_g)) {
        c->best_f = *f;
        c->best_g = gn;
    }
    return 0;
}

static int run_progress(void *inst, const gpdm_opt_report *r)
{
    run_ctx *c = inst;
    c->beta = r->beta;
    curve_row(c, c->offset + r->iteration, r->f, r->gnorm_inf, curve_rms(c, c->theta, c->best_f),
              0);
    int plat = plateau_step(c, r->f);
    int every = c->hk ? c->hk->snapshot_every : 0;
    if (!c->progress && !(every > 0 && c->hk->snapshot)) return plat;
    gpdm_learn_report lr;
    lr.iteration = c->offset + r->iteration;
    lr.f = r->f;
    lr.gnorm_inf = r->gnorm_inf;
    lr.step_inf = r->step_inf;
    lr.accepted = r->accepted;
    lr.w_updates = c->w_updates;
    lr.jitter_y = c->jy;
    lr.jitter_x = c->jx;
    lr.beta = r->beta;
    lr.n_eval = c->eval0 + r->n_eval;
    lr.n_failed = c->fail0 + r->n_failed;
    int stop = c->progress ? c->progress(c->ctx, &lr) : 0;
    if (every > 0 && c->hk->snapshot && lr.iteration % every == 0) {
        gpdm_model *m = c->m;
        gpdm_model_set_theta(m, c->p, c->theta);
        m->objective = c->best_f;
        m->gnorm_inf = c->best_g;
        m->iterations = lr.iteration;
        m->jitter_y = c->jy;
        m->jitter_x = c->jx;
        snprintf(m->stop_reason, sizeof m->stop_reason, "%s",
                 gpdm_opt_strstatus(GPDM_OPT_RUNNING));
        if (c->hk->snapshot(c->hk->snapshot_ctx, m, &lr)) stop = 1;
    }
    if (stop) c->user_stop = 1;
    return stop || plat;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* 1 when all N latent points are equal (to 1e-12 relative): the objective's X-gradient is
 * then exactly 0 at X = 0 (a saddle learning never leaves) and K_X, K_Y are rank one. */
static int x_degenerate(const gpdm_model *m)
{
    double spread = 0, mag = 0;
    for (int d = 0; d < m->q; d++) {
        const double *x = m->X + (size_t)d * (size_t)m->N;
        mag = fmax(mag, fabs(x[0]));
        for (int i = 1; i < m->N; i++)
            spread = fmax(spread, fabs(x[i] - x[0]));
    }
    return spread <= 1e-12 * fmax(1.0, mag);
}

static double inf_norm(const double *v, size_t n)
{
    double m = 0;
    for (size_t i = 0; i < n; i++)
        if (fabs(v[i]) > m) m = fabs(v[i]);
    return m;
}

int gpdm_learn_run(gpdm_model *m, gpdm_learn_progress progress, void *ctx, gpdm_learn_result *res,
                   gpdm_err *err)
{
    return gpdm_learn_run_hooked(m, NULL, progress, ctx, res, err);
}

/* X of m degenerate: starts it again from PCA of Y; an error when that is degenerate too. */
static int reinit_x(gpdm_model *m, gpdm_err *err)
{
    double *var = malloc((size_t)m->q * sizeof *var);
    if (!var) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    int rc = gpdm_pca_init(m->Y, m->N, m->D, m->N, m->q, m->X, var, err);
    free(var);
    if (rc) return rc;
    if (x_degenerate(m))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                            "learn: the latent trajectory is degenerate (all %d points "
                            "equal) and PCA of the poses cannot spread it",
                            m->N);
    return GPDM_OK;
}

/* The run's buffers: theta and its gradient g (n each), a saved W (D), the optimiser's
 * workspace, and the reference workspace for the W update (W_FIXED only). */
typedef struct run_bufs {
    double *theta, *g, *wsave, *opt;
    gpdm_obj_work ww;
} run_bufs;

/* Fills c for a run of m on p (all else zero). */
static void run_ctx_init(run_ctx *c, gpdm_model *m, const gpdm_obj_problem *p,
                         const gpdm_learn_hooks *hooks, gpdm_learn_progress progress, void *ctx)
{
    memset(c, 0, sizeof *c);
    c->progress = progress;
    c->ctx = ctx;
    c->hk = hooks;
    c->m = m;
    c->p = p;
    c->best_f = c->best_g = HUGE_VAL;
    c->rms = -2; /* none computed yet */
    c->plateau_k = m->settings.plateau_k;
    c->plateau_tol = m->settings.plateau_tol;
}

/* Allocates b (zeroed first, so run_free can always release it) and c's buffers, creates
 * the backend, and fills b->theta from the model. */
static int run_setup(run_ctx *c, run_bufs *b, int n, int use_lbfgs, gpdm_err *err)
{
    const gpdm_model *m = c->m;
    const gpdm_learn_settings *set = &m->settings;
    size_t np = (size_t)n;
    memset(b, 0, sizeof *b);
    b->theta = malloc(np * sizeof *b->theta);
    b->g = malloc(np * sizeof *b->g);
    b->wsave = malloc((size_t)m->D * sizeof *b->wsave);
    size_t nwork = use_lbfgs ? gpdm_opt_lbfgs_work_size(n, NULL) : gpdm_opt_scg_work_size(n);
    b->opt = malloc(nwork * sizeof *b->opt);
    if (c->plateau_k > 0) c->plateau_f = malloc(((size_t)c->plateau_k + 1) * sizeof *c->plateau_f);
    const int sparse = set->inducing > 0; /* the sparse objective: no N x N matrix anywhere */
    if (sparse)
        c->sw = calloc(1, sizeof *c->sw);
    else
        c->rms_work = malloc(gpdm_model_recon_rms_work_size(m) * sizeof *c->rms_work);
    if (!b->theta || !b->g || !b->wsave || !b->opt || (c->plateau_k > 0 && !c->plateau_f) ||
        !(sparse ? (void *)c->sw : (void *)c->rms_work))
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "learn: out of memory (%d parameters)", n);
    gpdm_backend_opts bo = {set->device[0] ? set->device : NULL, 0, set->inducing, 0};
    int rc = GPDM_OK;
    const char *ref_name = "ref", *cl_name = "cl"; /* the exact objective's two backends */
    if (sparse) {
        gpdm_sparse_opts so;
        learn_sparse_opts(set, &so);
        bo.inducing_place = (int)so.place;
        rc = gpdm_sparse_work_init(c->sw, c->p, &so, err);
        ref_name = so.kind == GPDM_SPARSE_FITC ? "sparse-fitc" : "sparse";
        cl_name = so.kind == GPDM_SPARSE_FITC ? "sparse-fitc-cl" : "sparse-cl";
    }
    if (!rc && !strcmp(set->backend, "auto"))
        rc = create_auto(c->p, &bo, ref_name, cl_name, &c->be, c->backend_note,
                         sizeof c->backend_note, err);
    else if (!rc)
        rc = gpdm_obj_backend_create(strcmp(set->backend, "cl") ? ref_name : cl_name, c->p, &bo,
                                     &c->be, err);
    if (rc) return rc;
    if (!c->backend_note[0])
        snprintf(c->backend_note, sizeof c->backend_note, "%s", gpdm_obj_backend_name(c->be));
    if (gpdm_obj_backend_set_threads(c->be, set->threads) > 1) { /* settings.threads */
        size_t nl = strlen(c->backend_note);
        snprintf(c->backend_note + nl, sizeof c->backend_note - nl, ", 2 threads");
    }
    if (m->w_mode == GPDM_OBJ_W_FIXED && !sparse) {
        rc = gpdm_obj_work_init(&b->ww, c->p, err);
        if (rc) return rc;
    }
    rc = gpdm_model_theta(m, c->p, b->theta, err);
    if (rc) return rc;
    c->theta = b->theta;
    return GPDM_OK;
}

static void run_free(run_ctx *c, run_bufs *b)
{
    gpdm_obj_backend_free(&c->be);
    gpdm_obj_work_free(&b->ww);
    free(b->theta);
    free(b->g);
    free(b->wsave);
    free(b->opt);
    free(c->plateau_f);
    free(c->rms_work);
    if (c->sw) gpdm_sparse_work_free(c->sw);
    free(c->sw);
}

/* Evaluates the start point into *f, b->g and r (f_init, gnorm_inf, status), and starts the
 * curve: a fresh run at iteration 0 (this point); a resumed one goes on from the loaded
 * curve, whose rows past the saved state (none normally) are dropped. */
static int run_start(run_ctx *c, run_bufs *b, int resume, int n, double *f,
                     gpdm_learn_result *r, gpdm_err *err)
{
    gpdm_model *m = c->m;
    int rc = run_eval(c, b->theta, f, b->g, n);
    if (rc)
        return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                            "learn: the objective cannot be evaluated at the "
                            "start point: %s",
                            c->last_fail.msg[0] ? c->last_fail.msg : gpdm_strerror(rc));
    r->f_init = *f;
    r->gnorm_inf = inf_norm(b->g, (size_t)n);
    const int it0 = resume ? m->iterations : 0;
    if (!resume || r->x_reinit) gpdm_model_curve_clear(m);
    while (m->curve_n > 0 && m->curve[(size_t)(m->curve_n - 1) * GPDM_MODEL_CURVE_COLS] > it0)
        m->curve_n--;
    int have = m->curve_n > 0 && m->curve[(size_t)(m->curve_n - 1) * GPDM_MODEL_CURVE_COLS] == it0;
    if (!have) curve_row(c, it0, *f, r->gnorm_inf, curve_rms(c, b->theta, *f), 0);
    r->status = GPDM_OPT_MAX_ITER;
    if (m->settings.max_iter > 0 && r->gnorm_inf <= m->settings.gtol)
        r->status = GPDM_OPT_CONVERGED_GRAD;
    return GPDM_OK;
}

/* One optimiser call over at most chunk iterations from done_iter (b->theta, *f in and out);
 * adds its counts to r. Returns the optimiser's status, a plateau stop mapped to GPDM_OK
 * (then ores->status says so). */
static int run_chunk(run_ctx *c, run_bufs *b, int n, int use_lbfgs, int chunk, int done_iter,
                     int first, double *f, gpdm_opt_result *ores, gpdm_learn_result *r)
{
    const gpdm_learn_settings *set = &c->m->settings;
    const gpdm_learn_hooks *hooks = c->hk;
    gpdm_opt_params op;
    gpdm_opt_params_init(&op);
    op.max_iter = set->max_iter - done_iter < chunk ? set->max_iter - done_iter : chunk;
    op.gtol = set->gtol;
    op.ftol = set->ftol;
    if (first && !use_lbfgs && hooks && hooks->beta_init > 0 && hooks->beta_init <= 1e100)
        op.beta_init = hooks->beta_init;
    c->offset = done_iter;
    c->eval0 = r->n_eval;
    c->fail0 = r->n_failed;
    c->best_f = c->best_g = HUGE_VAL; /* SCG's best point starts again with each call */
    int orc = use_lbfgs ? gpdm_opt_lbfgs_work(n, b->theta, f, run_eval, run_progress, c, &op,
                                              ores, b->opt)
                        : gpdm_opt_scg_work(n, b->theta, f, run_eval, run_progress, c, &op, ores,
                                            b->opt);
    if (orc == GPDM_ERR_CANCELLED && c->plateau_hit && !c->user_stop) {
        orc = GPDM_OK; /* the plateau rule stopped it, not the caller */
        ores->status = GPDM_OPT_CONVERGED_PLATEAU;
    }
    r->n_eval += ores->n_eval;
    r->n_failed += ores->n_failed;
    return orc;
}

/* The closed-form W update at b->theta after chunk ending at done_iter, kept only when L
 * does not rise (then *f, r->gnorm_inf, the W update count and the curve's row follow it). */
static void run_w_update(run_ctx *c, run_bufs *b, int n, int done_iter, double *f,
                         gpdm_learn_result *r)
{
    gpdm_model *m = c->m;
    gpdm_err e;
    gpdm_err_clear(&e);
    memcpy(b->wsave, m->w, (size_t)m->D * sizeof *b->wsave);
    double f2 = *f;
    int wrc = c->sw ? gpdm_sparse_w_update(c->p, b->theta, m->w, c->sw, &e)
                    : gpdm_obj_w_update(c->p, b->theta, m->w, &b->ww, &e);
    if (!wrc) wrc = run_eval(c, b->theta, &f2, b->g, n);
    if (!wrc && f2 <= *f) {
        c->w_updates = ++r->w_updates;
        *f = f2;
        r->gnorm_inf = inf_norm(b->g, (size_t)n);
        /* the curve's row of this iteration: L with the new W */
        c->rms = -2;
        curve_row(c, done_iter, *f, r->gnorm_inf, curve_rms(c, b->theta, *f), 1);
    } else {
        memcpy(m->w, b->wsave, (size_t)m->D * sizeof *b->wsave);
    }
}

/* The optimisation from the evaluated start: optimiser chunks (one, or w_every iterations
 * each with a closed-form W update after each) until a stopping rule or the cap;
 * *done_iter counts the iterations in all, *f the final L, r the rest. */
static int run_chunks(run_ctx *c, run_bufs *b, int n, int use_lbfgs, int *done_iter, double *f,
                      gpdm_learn_result *r, gpdm_err *err)
{
    gpdm_model *m = c->m;
    const gpdm_learn_settings *set = &m->settings;
    int chunk = (m->w_mode == GPDM_OBJ_W_FIXED) ? set->w_every : set->max_iter;
    int first = 1;
    while (*done_iter < set->max_iter && r->status != GPDM_OPT_CONVERGED_GRAD) {
        double f_before = *f;
        gpdm_opt_result ores;
        int orc = run_chunk(c, b, n, use_lbfgs, chunk, *done_iter, first, f, &ores, r);
        first = 0;
        *done_iter += ores.iterations;
        if (orc == GPDM_ERR_INVALID || orc == GPDM_ERR_NOMEM)
            return gpdm_err_set(err, orc, "learn: optimiser refused (%s)",
                                gpdm_opt_strstatus(ores.status));
        if (ores.status == GPDM_OPT_START_FAILED) /* cannot happen after our own check */
            return gpdm_err_set(err, GPDM_ERR_NUMERIC, "learn: evaluation failed: %s",
                                c->last_fail.msg);
        r->gnorm_inf = ores.gnorm_inf;
        r->status = ores.status;
        gpdm_model_set_theta(m, c->p, b->theta);
        if (orc == GPDM_ERR_CANCELLED || ores.status == GPDM_OPT_EVAL_FAILED ||
            ores.status == GPDM_OPT_CONVERGED_PLATEAU)
            break;
        if (ores.iterations == 0) break;
        if (m->w_mode != GPDM_OBJ_W_FIXED) break; /* one SCG run does it all */
        run_w_update(c, b, n, *done_iter, f, r);
        /* stopping rule over the chunk, W update included */
        if (r->gnorm_inf <= set->gtol) {
            r->status = GPDM_OPT_CONVERGED_GRAD;
            break;
        }
        if (f_before - *f <= set->ftol * fmax(1.0, fabs(*f))) {
            r->status = GPDM_OPT_CONVERGED_F;
            break;
        }
        r->status = GPDM_OPT_MAX_ITER; /* unless another chunk stops it */
    }
    return GPDM_OK;
}

/* Records the end of the run (done_iter iterations, final L f) in r and m; the cancel
 * error when it was cancelled. */
static int run_finish(run_ctx *c, const run_bufs *b, int done_iter, double f,
                      gpdm_learn_result *r, gpdm_err *err)
{
    gpdm_model *m = c->m;
    if (r->status == GPDM_OPT_RUNNING) r->status = GPDM_OPT_MAX_ITER;
    r->iterations = done_iter;
    r->f_final = f;
    r->w_updates = c->w_updates;
    r->jitter_y = c->jy;
    r->jitter_x = c->jx;
    r->beta = c->beta;
    m->objective = f;
    m->gnorm_inf = r->gnorm_inf;
    m->iterations = done_iter;
    /* the last row is the saved state (the optimiser keeps its best point, which can lie a
     * hair below its last report when a curvature probe was the best) */
    if (m->curve_n > 0 &&
        m->curve[(size_t)(m->curve_n - 1) * GPDM_MODEL_CURVE_COLS] == done_iter) {
        c->rms = -2;
        curve_row(c, done_iter, f, r->gnorm_inf, curve_rms(c, b->theta, f), 1);
    }
    m->jitter_y = c->jy;
    m->jitter_x = c->jx;
    snprintf(m->stop_reason, sizeof m->stop_reason, "%s", gpdm_opt_strstatus(r->status));
    return r->status == GPDM_OPT_CANCELLED ? gpdm_err_set(err, GPDM_ERR_CANCELLED,
                                                          "learning cancelled "
                                                          "after %d iterations",
                                                          done_iter)
                                           : GPDM_OK;
}

int gpdm_learn_run_hooked(gpdm_model *m, const gpdm_learn_hooks *hooks, gpdm_learn_progress progress,
                          void *ctx, gpdm_learn_result *res, gpdm_err *err)
{
    gpdm_learn_result r;
    memset(&r, 0, sizeof r);
    int rc = gpdm_model_check(m, err);
    if (rc) return rc;
    int resume = hooks && hooks->resume;
    if (resume && (m->iterations < 0 || hooks->w_updates < 0))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "learn: resume from iteration %d, %d W updates",
                            m->iterations, hooks->w_updates);
    gpdm_obj_problem p;
    gpdm_model_problem(m, &p);
    rc = gpdm_obj_problem_check(&p, err);
    if (rc) return rc;
    if (m->N > 1 && x_degenerate(m)) { /* recover: start again from PCA of Y */
        if ((rc = reinit_x(m, err))) return rc;
        r.x_reinit = 1;
    }
    size_t np = gpdm_obj_nparams(&p);
    if (np > (size_t)INT_MAX / 8)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "model too large (%zu parameters)", np);
    int n = (int)np;
    double t0 = now_s();

    run_ctx c;
    run_ctx_init(&c, m, &p, hooks, progress, ctx);
    if (resume) c.w_updates = r.w_updates = hooks->w_updates;
    int use_lbfgs = !strcmp(m->settings.optimizer, "lbfgs");
    run_bufs b;
    double f;
    int done_iter = resume ? m->iterations : 0;
    rc = run_setup(&c, &b, n, use_lbfgs, err);
    if (!rc) rc = run_start(&c, &b, resume, n, &f, &r, err);
    if (!rc) rc = run_chunks(&c, &b, n, use_lbfgs, &done_iter, &f, &r, err);
    if (!rc) rc = run_finish(&c, &b, done_iter, f, &r, err);

    r.seconds = now_s() - t0;
    snprintf(r.backend, sizeof r.backend, "%s", c.backend_note);
    size_t len = strnlen(c.last_fail.msg, sizeof r.last_fail - 1); /* cut: msg is longer */
    memcpy(r.last_fail, c.last_fail.msg, len);
    r.last_fail[len] = '\0';
    if (res) *res = r;
    run_free(&c, &b);
    return rc;
}

/* ---- everything ------------------------------------------------------------------------ */

int gpdm_learn_files(const char *skel_path, const char *const *paths, int n,
                     const gpdm_learn_settings *set, int fps_given, gpdm_learn_progress progress,
                     void *ctx, gpdm_model *m, gpdm_learn_result *res, gpdm_err *err)
{
    return gpdm_learn_files_hooked(skel_path, paths, n, set, fps_given, NULL, progress, ctx, m,
                                   res, err);
}

int gpdm_learn_files_hooked(const char *skel_path, const char *const *paths, int n,
                            const gpdm_learn_settings *set, int fps_given,
                            const gpdm_learn_hooks *hooks, gpdm_learn_progress progress,
                            void *ctx, gpdm_model *m, gpdm_learn_result *res, gpdm_err *err)
{
    gpdm_model_free(m);
    /* one skeleton for every AMC motion (gpdm_learn_load) */
    char guess[4096] = "";
    if (!skel_path && n >= 1 && paths && gpdm_mocap_format_of(paths[0]) == GPDM_FMT_AMC &&
        gpdm_mocap_guess_asf(paths[0], guess, sizeof guess))
        skel_path = guess;
    const char **sp = malloc((size_t)(n > 0 ? n : 1) * sizeof *sp);
    if (!sp) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    for (int i = 0; i < n; i++)
        sp[i] = skel_path;
    int rc = gpdm_learn_files_each(sp, paths, n, set, fps_given, hooks, progress, ctx, m, res,
                                   NULL, err);
    free(sp);
    return rc;
}

int gpdm_learn_files_each(const char *const *skel_paths, const char *const *paths, int n,
                          const gpdm_learn_settings *set, int fps_given,
                          const gpdm_learn_hooks *hooks, gpdm_learn_progress progress,
                          void *ctx, gpdm_model *m, gpdm_learn_result *res, double *scale,
                          gpdm_err *err)
{
    gpdm_model_free(m);
    int rc = gpdm_learn_settings_check(set, err);
    if (rc) return rc;
    gpdm_skel s;
    gpdm_motion *ms = NULL;
    rc = gpdm_learn_load_each(skel_paths, paths, n, set->fps, fps_given, &s, &ms, scale, err);
    if (rc) return rc;
    const gpdm_motion **mp = malloc((size_t)n * sizeof *mp);
    if (!mp) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
        goto done;
    }
    for (int i = 0; i < n; i++)
        mp[i] = &ms[i];
    rc = gpdm_learn_init(m, &s, mp, n, set, err);
    if (rc) goto done;
    const char *given = skel_paths ? skel_paths[0] : NULL;
    const char *sp = s.kind != GPDM_SKEL_ASF ? paths[0] : given ? given : s.source;
    snprintf(m->skel_path, sizeof m->skel_path, "%s", sp);
    char *abs = realpath(sp, NULL);
    snprintf(m->skel_abspath, sizeof m->skel_abspath, "%s", abs ? abs : sp);
    free(abs);
    for (int i = 0; i < n; i++)
        snprintf(m->motion_path[i], sizeof m->motion_path[i], "%s", paths[i]);
    rc = gpdm_learn_run_hooked(m, hooks, progress, ctx, res, err);
    if (rc && rc != GPDM_ERR_CANCELLED) gpdm_model_free(m);
done:
    free(mp);
    gpdm_learn_motions_free(&ms, n);
    gpdm_skel_free(&s);
    return rc;
}
