/* cli_info_model: the model part of `gpdm info` - summary of a .gpdm file and the value of
 * every term of L (gpdm_obj_terms_eval at the saved state; for a model learned with
 * --inducing the sparse L's, gpdm_sparse_model_terms: no N x N matrix), as text or JSON. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cli/cli.h"
#include "gen/cycle.h"
#include "core/gpdm_json.h"
#include "model/gpdm_model.h"
#include "model/gpdm_sparse.h"
#include "model/model_io.h"

typedef struct term_row {
    const char *name, *what;
    double v;
} term_row;

/* sparse: the terms of the sparse L (Sigma_Y, Sigma_X in place of K_Y, K_X). */
static int fill_terms(const gpdm_obj_terms *t, int sparse, term_row *r)
{
    int n = 0;
    r[n++] = (term_row){"y_logdet", sparse ? "D/2 ln|Sigma_Y|" : "D/2 ln|K_Y|", t->y_logdet};
    r[n++] = (term_row){"y_trace", sparse ? "1/2 tr(Sigma_Y^-1 Y W^2 Y^T)" : "1/2 tr(K_Y^-1 Y W^2 Y^T)",
                        t->y_trace};
    r[n++] = (term_row){"w_logdet", "-N ln|W|", t->w_logdet};
    r[n++] = (term_row){"w_prior", "sum w_k^2 / (2 kappa^2)", t->w_prior};
    r[n++] = (term_row){"x_logdet", sparse ? "lambda q/2 ln|Sigma_X|" : "lambda q/2 ln|K_X|",
                        t->x_logdet};
    r[n++] = (term_row){"x_trace",
                        sparse ? "lambda/2 tr(Sigma_X^-1 X_out X_out^T)"
                               : "lambda/2 tr(K_X^-1 X_out X_out^T)",
                        t->x_trace};
    r[n++] = (term_row){"x_start", "lambda sum_seq start priors", t->x_start};
    r[n++] = (term_row){"hyp_a", "sum ln a_j", t->hyp_a};
    r[n++] = (term_row){"hyp_b", "sum ln b_j", t->hyp_b};
    r[n++] = (term_row){"constant", "normalisation constants", t->constant};
    r[n++] = (term_row){"total", "L", t->total};
    return n;
}

static void wrange(const gpdm_model *m, double *lo, double *hi)
{
    *lo = *hi = m->w[0];
    for (int k = 1; k < m->D; k++) {
        if (m->w[k] < *lo) *lo = m->w[k];
        if (m->w[k] > *hi) *hi = m->w[k];
    }
}

/* Whether each training sequence closes into a loop (gen/cycle.h): text or JSON. */
static void model_cycles(const gpdm_model *m, gpdm_json *j /* NULL: text */)
{
    const double ft = m->codec.frame_time * m->codec.step > 0 ? m->codec.frame_time * m->codec.step
                                                             : 1.0 / 120;
    if (j) gpdm_json_arr_begin(j, "sequences");
    for (int q = 0; q < m->S; q++) {
        gpdm_cycle c;
        gpdm_err err;
        if (gpdm_cycle_find(m, q, ft, &c, &err)) continue;
        const int n = c.last - c.first + 1;
        if (!j) {
            if (c.cyclic)
                printf("cycle       sequence %d (%d frames): cyclic, frames %d..%d repeat (period "
                       "%.3g s, loop gap %.2f steps): loops for any length\n",
                       q + 1, n, c.loop_start - c.first, c.loop_end - c.first - 1, c.period_s,
                       c.gap_steps);
            else
                printf("cycle       sequence %d (%d frames, %.3g s): not cyclic (best loop gap %.3g "
                       "steps > %g): generated motions are at most as long as the clip\n",
                       q + 1, n, n * ft, c.gap_steps, GPDM_CYCLE_GAP);
            continue;
        }
        gpdm_json_obj_begin(j, NULL);
        gpdm_json_int(j, "frames", n);
        gpdm_json_num(j, "seconds", n * ft);
        gpdm_json_bool(j, "cyclic", c.cyclic);
        gpdm_json_int(j, "loop_start", c.loop_end < 0 ? -1 : c.loop_start - c.first);
        gpdm_json_int(j, "loop_end", c.loop_end < 0 ? -1 : c.loop_end - c.first);
        gpdm_json_num(j, "loop_gap_steps", c.gap_steps);
        gpdm_json_num(j, "period_s", c.period_s);
        gpdm_json_obj_end(j);
    }
    if (j) gpdm_json_arr_end(j);
}

int gpdm_cli_info_model(const char *path, int json)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_model m;
    gpdm_model_init(&m);
    int rc = gpdm_model_io_load(path, &m, &err);
    if (rc) return gpdm_cli_fail(&err);
    gpdm_obj_terms t;
    const int sparse = m.settings.inducing > 0;
    gpdm_sparse_opts so;
    gpdm_sparse_opts_init(&so, m.settings.inducing);
    gpdm_sparse_kind_parse(m.settings.sparse, &so.kind);
    gpdm_sparse_place_parse(m.settings.inducing_place, &so.place);
    rc = sparse ? gpdm_sparse_model_terms(&m, &so, &t, &err) : gpdm_model_terms(&m, &t, &err);
    if (rc) {
        gpdm_model_free(&m);
        return gpdm_cli_fail(&err);
    }
    term_row rows[16];
    int nr = fill_terms(&t, sparse, rows);
    double wlo, whi;
    wrange(&m, &wlo, &whi);
    const gpdm_learn_settings *s = &m.settings;
    if (!json) {
        printf("file        %s\n", path);
        printf("type        gpdm model (format %d)\n", GPDM_MODEL_VERSION);
        printf("skeleton    %s (%s)\n", m.skel_path, m.skel_abspath);
        printf("motions     %d:", m.nmotion);
        for (int i = 0; i < m.nmotion; i++)
            printf(" %s", m.motion_path[i]);
        printf("\n");
        printf("frames      N %d in %d sequence(s), %d dynamics pairs, subsample %d\n", m.N, m.S,
               t.Nd, m.codec.step);
        model_cycles(&m, NULL);
        printf("pose dim    D %d (of %d skeleton channels; dofs %s)\n", m.D, m.codec.nchan,
               s->dofs);
        printf("latent dim  q %d\n", m.q);
        printf("lambda      %.6g (%s)\n", m.lambda, s->lambda_spec);
        printf("W           %s, %d values in [%.4g, %.4g]\n", gpdm_model_wmode_name(m.w_mode), m.D,
               wlo, whi);
        printf("a           %.6g %.6g %.6g %.6g%s\n", m.a[0], m.a[1], m.a[2], m.a[3],
               m.fix_a ? " (some held)" : "");
        printf("b           %.6g %.6g %.6g%s\n", m.b[0], m.b[1], m.b[2],
               m.fix_b ? " (some held)" : "");
        printf(
            "learning    %d iterations (cap %d), %s, L %.10g -> %.10g, |g|_inf %.4g, backend %s\n",
            m.iterations, s->max_iter, m.stop_reason, m.objective_init, m.objective, m.gnorm_inf,
            s->backend);
        if (m.jitter_y > 0 || m.jitter_x > 0)
            printf("jitter      %.3g on K_Y, %.3g on K_X during learning\n", m.jitter_y,
                   m.jitter_x);
        if (sparse)
            printf("objective   sparse (%s, M = %d inducing points per GP): the terms below are "
                   "the sparse L's, as learned (docs/sparse.md)\n",
                   gpdm_sparse_kind_name(so.kind), so.M);
        printf("terms of L (now%s):\n", t.jitter_y > 0 || t.jitter_x > 0 ? ", with jitter" : "");
        for (int i = 0; i < nr; i++)
            printf("  %-9s %22.12f   %s\n", rows[i].name, rows[i].v, rows[i].what);
    } else {
        gpdm_json j;
        gpdm_json_init(&j, stdout);
        gpdm_json_obj_begin(&j, NULL);
        gpdm_json_str(&j, "file", path);
        gpdm_json_str(&j, "type", "model");
        gpdm_json_int(&j, "format_version", GPDM_MODEL_VERSION);
        gpdm_json_str(&j, "skeleton", m.skel_path);
        gpdm_json_str(&j, "skeleton_abs", m.skel_abspath);
        gpdm_json_arr_begin(&j, "motions");
        for (int i = 0; i < m.nmotion; i++)
            gpdm_json_str(&j, NULL, m.motion_path[i]);
        gpdm_json_arr_end(&j);
        gpdm_json_int(&j, "N", m.N);
        gpdm_json_int(&j, "D", m.D);
        gpdm_json_int(&j, "q", m.q);
        gpdm_json_int(&j, "S", m.S);
        gpdm_json_int(&j, "Nd", t.Nd);
        gpdm_json_int(&j, "subsample", m.codec.step);
        model_cycles(&m, &j);
        gpdm_json_int(&j, "channels", m.codec.nchan);
        gpdm_json_str(&j, "dofs", s->dofs);
        gpdm_json_num(&j, "lambda", m.lambda);
        gpdm_json_str(&j, "lambda_spec", s->lambda_spec);
        gpdm_json_str(&j, "w_mode", gpdm_model_wmode_name(m.w_mode));
        gpdm_json_num(&j, "w_min", wlo);
        gpdm_json_num(&j, "w_max", whi);
        gpdm_json_arr_begin(&j, "a");
        for (int i = 0; i < 4; i++)
            gpdm_json_num(&j, NULL, m.a[i]);
        gpdm_json_arr_end(&j);
        gpdm_json_arr_begin(&j, "b");
        for (int i = 0; i < 3; i++)
            gpdm_json_num(&j, NULL, m.b[i]);
        gpdm_json_arr_end(&j);
        gpdm_json_int(&j, "fix_a", (long)m.fix_a);
        gpdm_json_int(&j, "fix_b", (long)m.fix_b);
        gpdm_json_int(&j, "iterations", m.iterations);
        gpdm_json_int(&j, "max_iter", s->max_iter);
        gpdm_json_str(&j, "stop_reason", m.stop_reason);
        gpdm_json_num(&j, "objective_init", m.objective_init);
        gpdm_json_num(&j, "objective", m.objective);
        gpdm_json_num(&j, "gnorm_inf", m.gnorm_inf);
        gpdm_json_str(&j, "backend", s->backend);
        gpdm_json_num(&j, "jitter_y", m.jitter_y);
        gpdm_json_num(&j, "jitter_x", m.jitter_x);
        gpdm_json_str(&j, "terms_form", sparse ? "sparse" : "exact");
        gpdm_json_int(&j, "inducing", m.settings.inducing);
        gpdm_json_str(&j, "sparse", sparse ? gpdm_sparse_kind_name(so.kind) : "");
        gpdm_json_obj_begin(&j, "terms");
        for (int i = 0; i < nr; i++)
            gpdm_json_num(&j, rows[i].name, rows[i].v);
        gpdm_json_num(&j, "jitter_y", t.jitter_y);
        gpdm_json_num(&j, "jitter_x", t.jitter_x);
        gpdm_json_obj_end(&j);
        gpdm_json_obj_end(&j);
        fputc('\n', stdout);
    }
    gpdm_model_free(&m);
    return 0;
}
