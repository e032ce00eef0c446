/* crowd_viz: the previews of a crowd run (gpdm_crowd_previews, crowd.h): latent figures 2
 * and 3, motion filmstrip and video, crowd stills and videos, HMC warm-up and sigma_Y^2. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "crowd/crowd.h"
#include "model/pca.h"
#include "mocap/pose.h"
#include "viz/viz.h"

#define LATENT_SAMPLES 10
#define STRIP_SAMPLES  3
#define SIGMA2_AGENTS  6

/* Track of motion m on skel scaled to metres (scale = metres per unit), labelled. */
static int track_m(gpdm_viz_track *t, const gpdm_skel *skel, const gpdm_motion *m, double scale,
                   int color, const char *label, gpdm_err *err)
{
    int rc = gpdm_viz_track_fk(t, skel, m, err);
    if (rc) return rc;
    if (scale != 1)
        for (size_t k = 0; k < (size_t)t->nframes * t->njoints * 3; k++)
            t->pos[k] *= scale;
    t->unit_m = 1;
    t->color = color;
    snprintf(t->label, sizeof t->label, "%s", label);
    return GPDM_OK;
}

/* Undo agent a's placement: turn by -heading about its first root, move the root to x = z = 0. */
static void unplace(gpdm_viz_track *t, double heading)
{
    gpdm_viz_track_place(t, -heading, 0, 0);
    const double *r = gpdm_viz_track_joint(t, 0, 0);
    double dx = -r[0], dz = -r[2];
    gpdm_viz_track_place(t, 0, dx, dz);
}

static int cmp_dbl(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Quantiles 10 %, 50 %, 90 % over the n agents of a chain-major trace (n x nw) at every
 * iteration (linear interpolation between order statistics; non-finite values left out). */
static void trace_quantiles(const double *v, int n, int nw, double *tmp, double *q10, double *q50,
                            double *q90)
{
    for (int k = 0; k < nw; k++) {
        int m = 0;
        for (int i = 0; i < n; i++) {
            double x = v[(size_t)i * nw + k];
            if (isfinite(x)) tmp[m++] = x;
        }
        if (!m) {
            q10[k] = q50[k] = q90[k] = NAN;
            continue;
        }
        qsort(tmp, (size_t)m, sizeof *tmp, cmp_dbl);
        double *out[3] = {q10 + k, q50 + k, q90 + k};
        const double p[3] = {0.1, 0.5, 0.9};
        for (int j = 0; j < 3; j++) {
            double h = p[j] * (m - 1);
            int lo = (int)floor(h);
            int hi = lo + 1 < m ? lo + 1 : lo;
            *out[j] = tmp[lo] + (h - lo) * (tmp[hi] - tmp[lo]);
        }
    }
}

#define WARMUP_AGENTS 3

/* Acceptance statistic (top) and step size (bottom, log) through warm-up, across the agents'
 * chains (each adapts its own step size): median, the 10-90 % band, and the first few
 * agents' own traces as thin lines in their colours. */
static int warmup_plot(const char *path, const gpdm_crowd *c, gpdm_err *err)
{
    const int W = 760, H = 680, nw = c->nwarm, n = c->warm_chains;
    double *buf = malloc(sizeof(double) * ((size_t)6 * nw + (size_t)n));
    if (!buf) return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    double *aq[3] = {buf, buf + nw, buf + 2 * (size_t)nw};
    double *eq[3] = {buf + 3 * (size_t)nw, buf + 4 * (size_t)nw, buf + 5 * (size_t)nw};
    double *tmp = buf + 6 * (size_t)nw;
    trace_quantiles(c->warm_accept, n, nw, tmp, aq[0], aq[1], aq[2]);
    trace_quantiles(c->warm_eps, n, nw, tmp, eq[0], eq[1], eq[2]);
    gpdm_viz_canvas cv;
    int rc = gpdm_viz_canvas_open(&cv, path, W, H, err);
    if (rc) {
        free(buf);
        return rc;
    }
    const int na = n < WARMUP_AGENTS ? n : WARMUP_AGENTS;
    gpdm_viz_series s[1 + WARMUP_AGENTS];
    char lab[1 + WARMUP_AGENTS][64];
    for (int pass = 0; pass < 2; pass++) {
        double **q = pass ? eq : aq;
        const double *tr = pass ? c->warm_eps : c->warm_accept;
        const int pooled = c->res.pool_chains > 0;
        snprintf(lab[0], sizeof lab[0], "median and 10-90%% band of %d %s", n,
                 pooled ? "pilot chains (pooled warm-up)" : "agents");
        s[0] = (gpdm_viz_series){.y = q[1],
                                 .n = nw,
                                 .x0 = 1,
                                 .dx = 1,
                                 .label = lab[0],
                                 .color = GPDM_VIZ_COLOR_TRAIN,
                                 .width = 2.4,
                                 .lo = q[0],
                                 .hi = q[2]};
        for (int i = 0; i < na; i++) {
            snprintf(lab[1 + i], sizeof lab[1 + i], "%s %d", pooled ? "pilot" : "agent", i);
            s[1 + i] = (gpdm_viz_series){.y = tr + (size_t)i * nw,
                                         .n = nw,
                                         .x0 = 1,
                                         .dx = 1,
                                         .label = lab[1 + i],
                                         .color = gpdm_crowd_color(i),
                                         .width = 1};
        }
        gpdm_viz_plot_opts o;
        gpdm_viz_plot_opts_init(&o);
        o.xlabel = "warm-up iteration";
        if (!pass) {
            o.title = "HMC warm-up: acceptance statistic per chain";
            o.ylabel = "acceptance";
            o.ymin = 0;
            o.ymax = 1.05;
            o.hline = 0.8;
            o.hline_label = "target 0.8";
        } else {
            o.title = "HMC warm-up: leapfrog step size (adapted per chain)";
            o.ylabel = "step size";
            o.logy = 1;
            o.legend = 0;
        }
        gpdm_viz_plot_draw(cv.cr, (gpdm_viz_rect){0, pass * H / 2.0, W, H / 2.0}, &o, s, 1 + na,
                           NULL);
    }
    free(buf);
    return gpdm_viz_canvas_commit(&cv, err);
}

#define PREVIEW_PATH_MAX 4200 /* DIR/previews/NAME */

static int path_in(char *buf, size_t n, const char *dir, const char *name)
{
    int k = snprintf(buf, n, "%s/previews/%s", dir, name);
    return k > 0 && (size_t)k < n;
}

/* figure 2: PCA start (the learner's own initialisation, recomputed into Xinit, N x q) vs
 * learned X, PNG and SVG */
static int latent_init_learned(const char *dir, const gpdm_model *m, double *Xinit, gpdm_err *err)
{
    const int q = m->q;
    int rc = gpdm_pca_init(m->Y, m->N, m->D, m->N, q, Xinit, NULL, err);
    if (rc) return rc;
    gpdm_viz_traj init = {
        Xinit, m->N, q, m->N, m->starts, m->S, "PCA initialisation", GPDM_VIZ_COLOR_TRAIN, 1, 0};
    gpdm_viz_traj learned = {m->X, m->N, q, m->N, m->starts, m->S, "learned GPDM", 0, 1, 0};
    char title[160], path[PREVIEW_PATH_MAX];
    snprintf(title, sizeof title, "Latent space: PCA start and learned trajectory (N %d, q %d)",
             m->N, q);
    const char *ext[2] = {"png", "svg"};
    for (int e = 0; e < 2 && !rc; e++) {
        char nm[64];
        snprintf(nm, sizeof nm, "latent_init_learned.%s", ext[e]);
        path_in(path, sizeof path, dir, nm);
        rc = gpdm_viz_plot_latent_compare(path, title, &init, &learned, err);
    }
    return rc;
}

/* figure 3: HMC samples over the training trajectory, one colour per chain, PNG and SVG (Xs:
 * room for LATENT_SAMPLES latent paths, len x q each) */
static int latent_samples(const char *dir, const gpdm_model *m, const gpdm_crowd *c, double *Xs,
                          gpdm_err *err)
{
    const int n = c->n, q = m->q, len = c->len;
    const int ns = n < LATENT_SAMPLES ? n : LATENT_SAMPLES;
    gpdm_viz_traj samp[LATENT_SAMPLES];
    char slab[LATENT_SAMPLES][32];
    for (int i = 0; i < ns; i++) {
        for (int t = 0; t < len; t++)
            for (int d = 0; d < q; d++)
                Xs[(size_t)i * len * q + t + (size_t)d * len] =
                    c->res.latent[((size_t)i * c->res.T + t) * q + d]; /* res.T >= len */
        snprintf(slab[i], sizeof slab[i], "agent %d", i);
        samp[i] = (gpdm_viz_traj){Xs + (size_t)i * len * q, len, q, len, NULL, 0, slab[i],
                                  gpdm_crowd_color(i),      0,   0};
    }
    gpdm_viz_traj train_tr = {
        m->X, m->N, q, m->N, m->starts, m->S, "training", GPDM_VIZ_COLOR_TRAIN, 0, 0};
    char title[160], path[PREVIEW_PATH_MAX];
    snprintf(title, sizeof title,
             "HMC samples (%d of %d chains, %d frames) over the training "
             "trajectory",
             ns, n, len);
    const char *ext[2] = {"png", "svg"};
    int rc = GPDM_OK;
    for (int e = 0; e < 2 && !rc; e++) {
        char nm[64];
        snprintf(nm, sizeof nm, "latent_samples.%s", ext[e]);
        path_in(path, sizeof path, dir, nm);
        rc = gpdm_viz_plot_latent_samples(path, title, &train_tr, samp, ns, err);
    }
    return rc;
}

/* tr[i]: the placed crowd's agent i (metres) */
static int crowd_tracks(gpdm_viz_track *tr, const gpdm_crowd *c, gpdm_err *err)
{
    int rc = GPDM_OK;
    for (int i = 0; i < c->n && !rc; i++) {
        char lab[32];
        snprintf(lab, sizeof lab, "agent %d", i);
        rc = track_m(&tr[i], &c->skel, &c->motion[i], 1, gpdm_crowd_color(i), lab, err);
    }
    return rc;
}

/* motions side by side into strip[0..nst): the training clip (decoded from the model's Y,
 * first sequence, into train) and the first sampled motions, each turned back to heading 0
 * and started at the origin; drawn into motions.png */
static int motions_strip(const char *dir, const gpdm_model *m, const gpdm_skel *model_skel,
                         const gpdm_crowd *c, gpdm_motion *train, gpdm_viz_track *strip, int nst,
                         gpdm_err *err)
{
    int rc = gpdm_pose_decode(&m->codec, model_skel, m->Y, m->starts[1] - m->starts[0], m->N, NULL,
                              train, err);
    if (rc) return rc;
    rc = track_m(&strip[0], model_skel, train, c->unit_m, GPDM_VIZ_COLOR_TRAIN, "training clip",
                 err);
    if (rc) return rc;
    const double *r = gpdm_viz_track_joint(&strip[0], 0, 0);
    gpdm_viz_track_place(&strip[0], 0, -r[0], -r[2]);
    for (int i = 1; i < nst && !rc; i++) {
        char lab[64];
        snprintf(lab, sizeof lab, "sampled: agent %d", i - 1);
        rc = track_m(&strip[i], &c->skel, &c->motion[i - 1], 1, gpdm_crowd_color(i - 1), lab, err);
        if (!rc) unplace(&strip[i], c->place.agent[i - 1].heading_deg);
    }
    if (rc) return rc;
    gpdm_viz_strip_opts so;
    gpdm_viz_strip_opts_init(&so);
    so.title = "Training clip and sampled motions";
    so.height = 220;
    char path[PREVIEW_PATH_MAX];
    path_in(path, sizeof path, dir, "motions.png");
    return gpdm_viz_filmstrip_write(path, strip, nst, &so, err);
}

/* crowd stills at the last frame, from above and three-quarter: trails show the whole clip */
static int crowd_stills(const char *dir, const gpdm_crowd *c, const gpdm_viz_track *tr,
                        gpdm_err *err)
{
    const int n = c->n;
    gpdm_viz_crowd_opts co;
    gpdm_viz_crowd_opts_init(&co);
    co.frame = c->T - 1;
    co.width = 1200;
    co.height = 800;
    co.view = GPDM_VIEW_TOP;
    co.perspective = 0;
    char title[160], path[PREVIEW_PATH_MAX];
    snprintf(title, sizeof title,
             "Crowd of %d from above (%s layout; closest pair %.2f m, minimum %.2f m)", n,
             gpdm_crowd_layout_name(c->layout), c->closest, c->min_dist);
    co.title = title;
    path_in(path, sizeof path, dir, "crowd_top.png");
    int rc = gpdm_viz_crowd_write(path, tr, n, &co, err);
    if (rc) return rc;
    co.view = GPDM_VIEW_THREE_QUARTER;
    co.perspective = 1;
    snprintf(title, sizeof title, "Crowd of %d, three-quarter view", n);
    path_in(path, sizeof path, dir, "crowd_three_quarter.png");
    return gpdm_viz_crowd_write(path, tr, n, &co, err);
}

/* the learning curve the model's file holds (gpdm_model.h; m->curve_n > 0), PNG and SVG */
static int learning_curve(const char *dir, const gpdm_model *m, gpdm_err *err)
{
    gpdm_viz_learning lc = {m->curve, m->curve + 1, m->curve + 3, m->curve_n,
                            GPDM_MODEL_CURVE_COLS};
    char title[160], path[PREVIEW_PATH_MAX];
    snprintf(title, sizeof title, "Learning curve (%d iterations, %s)", m->iterations,
             m->settings.optimizer);
    const char *ext[2] = {"png", "svg"};
    int rc = GPDM_OK;
    for (int e = 0; e < 2 && !rc; e++) {
        char nm[64];
        snprintf(nm, sizeof nm, "learning_curve.%s", ext[e]);
        path_in(path, sizeof path, dir, nm);
        rc = gpdm_viz_plot_learning(path, &lc, title, err);
    }
    return rc;
}

/* HMC warm-up (across the chains, when recorded) and sigma_Y^2 of a few agents */
static int chain_plots(const char *dir, const gpdm_crowd *c, gpdm_err *err)
{
    const int n = c->n;
    char path[PREVIEW_PATH_MAX];
    if (c->nwarm > 0 && c->warm_accept) {
        path_in(path, sizeof path, dir, "hmc_warmup.png");
        int rc = warmup_plot(path, c, err);
        if (rc) return rc;
    }
    path_in(path, sizeof path, dir, "sigma2.png");
    return gpdm_viz_plot_sigma2(path, c->res.sigma2, c->res.T, n < SIGMA2_AGENTS ? n : SIGMA2_AGENTS,
                                1.0 / c->frame_time, err);
}

/* the motions' and the crowd's MP4s; without ffmpeg none, *skipped = 4 and GPDM_OK (the
 * stills are there) */
static int videos_write(const char *dir, const gpdm_crowd *c, const gpdm_viz_track *strip, int nst,
                        const gpdm_viz_track *tr, int *skipped, gpdm_err *err)
{
    const int n = c->n;
    char title[160], path[PREVIEW_PATH_MAX];
    gpdm_viz_anim_opts ao;
    gpdm_viz_anim_opts_init(&ao);
    ao.title = "Training clip and sampled motions";
    path_in(path, sizeof path, dir, "motions.mp4");
    int rc = gpdm_viz_anim_motions(path, strip, nst, &ao, err);
    if (rc == GPDM_ERR_UNSUPPORTED) {
        if (skipped) *skipped = 4;
        return GPDM_OK;
    }
    if (rc) return rc;
    gpdm_viz_anim_opts_init(&ao);
    ao.width = 960;
    ao.height = 540;
    ao.view = GPDM_VIEW_THREE_QUARTER;
    ao.perspective = 1;
    snprintf(title, sizeof title, "Crowd of %d, three-quarter view", n);
    ao.title = title;
    path_in(path, sizeof path, dir, "crowd_three_quarter.mp4");
    rc = gpdm_viz_anim_crowd(path, tr, n, &ao, err);
    if (rc) return rc;
    ao.view = GPDM_VIEW_TOP;
    ao.perspective = 0;
    snprintf(title, sizeof title, "Crowd of %d from above", n);
    path_in(path, sizeof path, dir, "crowd_top.mp4");
    return gpdm_viz_anim_crowd(path, tr, n, &ao, err);
}

int gpdm_crowd_previews(const char *dir, const gpdm_model *m, const gpdm_skel *model_skel,
                        const gpdm_crowd *c, int videos, int *skipped, gpdm_err *err)
{
    if (skipped) *skipped = 0;
    if (!dir || !m || !model_skel || !c || !c->motion || c->n < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: nothing to preview");
    char path[PREVIEW_PATH_MAX];
    if (!path_in(path, sizeof path, dir, ""))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: output folder name too long");
    mkdir(path, 0777); /* exists or fails: the first write reports it */
    const int n = c->n, q = m->q, len = c->len;
    const int nst = 1 + (n < STRIP_SAMPLES ? n : STRIP_SAMPLES);
    int rc = GPDM_OK;
    gpdm_viz_track *tr = calloc((size_t)n, sizeof *tr);
    gpdm_viz_track strip[1 + STRIP_SAMPLES];
    memset(strip, 0, sizeof strip);
    double *Xinit = malloc(sizeof(double) * (size_t)m->N * q);
    double *Xs = malloc(sizeof(double) * (size_t)len * q * LATENT_SAMPLES);
    gpdm_motion train;
    memset(&train, 0, sizeof train);
    if (!tr || !Xinit || !Xs) rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    if (!rc) rc = latent_init_learned(dir, m, Xinit, err);
    if (!rc) rc = latent_samples(dir, m, c, Xs, err);
    if (!rc) rc = crowd_tracks(tr, c, err);
    if (!rc) rc = motions_strip(dir, m, model_skel, c, &train, strip, nst, err);
    if (!rc) rc = crowd_stills(dir, c, tr, err);
    if (!rc && m->curve_n > 0) rc = learning_curve(dir, m, err);
    if (!rc) rc = chain_plots(dir, c, err);
    if (!rc && videos) rc = videos_write(dir, c, strip, nst, tr, skipped, err);
    if (tr)
        for (int i = 0; i < n; i++)
            gpdm_viz_track_free(&tr[i]);
    free(tr);
    for (int i = 0; i < 1 + STRIP_SAMPLES; i++)
        gpdm_viz_track_free(&strip[i]);
    gpdm_motion_free(&train);
    free(Xinit);
    free(Xs);
    return rc;
}
