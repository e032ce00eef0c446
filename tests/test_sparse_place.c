/* test_sparse_place: the placement of the sparse objective's tied inducing points
 * (model/gpdm_sparse.h gpdm_sparse_place_sets, docs/sparse.md section 12).
 *  (1) both placements over shapes with S = 1..4 sequences (one of 2 frames: no pairs) and
 *      M = 1 .. N + 3: strictly increasing distinct indices within range, the same on a second
 *      call, every sequence (with pairs, for J) holding at least one point when M >= S, the
 *      sizes min(M, N) and min(M, N_d), and M >= N (N_d) every point;
 *  (2) a constructed case - a long sequence repeating one 40-frame cycle ten times and a short
 *      one of 40 distinct poses far from it, then the same two parts as ONE sequence - spread
 *      gives the short part more frames and pairs than even does;
 *  (3) spread at M = N is the exact objective: L equal to gpdm_obj_eval's to 1e-9, and at
 *      M < N the workspace's sets are gpdm_sparse_place_sets';
 *  (4) names and bad values: parse, opts_check, gpdm_sparse_place_sets, the learning settings;
 *  (5) a model learned with --inducing-placement spread on two CMU clips round-trips its
 *      learn.inducing_placement through the model file with the same sparse L, and the sampling
 *      predictor (gen/gen_pred.h) takes it; a file without
 *      the key reads as even; a bad value is one error naming its line. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gen/gen_pred.h"
#include "model/gpdm_model.h"
#include "model/gpdm_objective.h"
#include "model/gpdm_sparse.h"
#include "model/learn.h"
#include "model/model_io.h"
#include "test_util.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

/* ---- problems -------------------------------------------------------------------------- */

typedef struct prob {
    int starts[8];
    double *Y;
    gpdm_obj_problem p;
} prob;

/* N x D random poses (uniform, seeded) over S sequences starting at starts. */
static void prob_random(prob *t, int N, int D, int S, const int *starts, uint64_t seed)
{
    gpdm_obj_problem_defaults(&t->p);
    memcpy(t->starts, starts, (size_t)S * sizeof *starts);
    t->Y = malloc((size_t)N * (size_t)D * sizeof *t->Y);
    for (size_t i = 0; i < (size_t)N * (size_t)D; i++)
        t->Y[i] = test_urand(&seed);
    t->p.Y = t->Y, t->p.ldy = N, t->p.N = N, t->p.D = D, t->p.q = 2, t->p.S = S;
    t->p.starts = t->starts;
}

/* 400 frames repeating one 40-frame circle ten times (D 2), then 40 frames along a line far
 * from it, in one sequence (S = 1) or as two (S = 2). */
static void prob_cycle_plus_short(prob *t, int S)
{
    const int starts[2] = {0, 400};
    prob_random(t, 440, 2, S, starts, 1);
    for (int i = 0; i < 400; i++) {
        const double ph = 2 * 3.14159265358979323846 * (i % 40) / 40.0;
        t->Y[IDX(i, 0, 440)] = cos(ph);
        t->Y[IDX(i, 1, 440)] = sin(ph);
    }
    for (int i = 400; i < 440; i++) {
        t->Y[IDX(i, 0, 440)] = 3.0 + 0.5 * (i - 400);
        t->Y[IDX(i, 1, 440)] = -2.0;
    }
}

/* ---- (1) the sets' properties ---------------------------------------------------------- */

/* Sequence of frame f (-1 if none). */
static int seq_of(const gpdm_obj_problem *p, int f)
{
    for (int s = p->S - 1; s >= 0; s--)
        if (f >= p->starts[s]) return s;
    return -1;
}

/* Frame of pair j (pairs ordered by frame, the first two frames of each sequence having none). */
static int pair_frame(const gpdm_obj_problem *p, int j)
{
    for (int s = 0; s < p->S; s++) {
        const int end = s + 1 < p->S ? p->starts[s + 1] : p->N;
        const int np = end - p->starts[s] - 2;
        if (j < np) return p->starts[s] + 2 + j;
        j -= np;
    }
    return -1;
}

/* idx (m values): strictly increasing in [0, n); with cover, every sequence that has points
 * (frames: all; pairs: those with 3 frames or more) holds one. */
static int set_ok(const gpdm_obj_problem *p, const int *idx, int m, int n, int pairs, int cover)
{
    int ok = m > 0 && idx[0] >= 0 && idx[m - 1] < n, hit[8] = {0};
    for (int j = 1; j < m; j++)
        ok &= idx[j] > idx[j - 1];
    for (int j = 0; j < m && ok; j++)
        hit[seq_of(p, pairs ? pair_frame(p, idx[j]) : idx[j])] = 1;
    for (int s = 0; s < p->S && cover; s++) {
        const int end = s + 1 < p->S ? p->starts[s + 1] : p->N;
        if (end - p->starts[s] > (pairs ? 2 : 0)) ok &= hit[s];
    }
    return ok;
}

static int is_identity(const int *idx, int n)
{
    for (int j = 0; j < n; j++)
        if (idx[j] != j) return 0;
    return 1;
}

static void test_properties(void)
{
    static const int shapes[4][5] = {{1, 0}, {2, 0, 2}, {3, 0, 17, 19}, {4, 0, 5, 30, 33}};
    const int N = 41;
    for (int sh = 0; sh < 4; sh++) {
        prob t;
        const int S = shapes[sh][0];
        prob_random(&t, N, 3, S, shapes[sh] + 1, 10 + (uint64_t)sh);
        const int Nd = N - 2 * S;
        int npseq = 0; /* sequences with pairs */
        for (int s = 0; s < S; s++)
            npseq += (s + 1 < S ? t.starts[s + 1] : N) - t.starts[s] > 2;
        for (int pl = 0; pl < 2; pl++)
            for (int M = 1; M <= N + 3; M++) {
                int I[64], J[64], I2[64], J2[64];
                const int my = M < N ? M : N, mx = M < Nd ? M : Nd;
                int rc = gpdm_sparse_place_sets(&t.p, M, (gpdm_sparse_place)pl, I, J);
                rc |= gpdm_sparse_place_sets(&t.p, M, (gpdm_sparse_place)pl, I2, J2);
                CHECK(rc == GPDM_OK, "place_sets status %d", rc);
                CHECK(!memcmp(I, I2, (size_t)my * sizeof *I) &&
                          !memcmp(J, J2, (size_t)mx * sizeof *J),
                      "%s, S %d, M %d: not deterministic", pl ? "spread" : "even", S, M);
                /* even may leave a sequence out (shares by length); spread seeds them all */
                CHECK(set_ok(&t.p, I, my, N, 0, pl && M >= S),
                      "%s, S %d, M %d: frames not increasing / out of range / a sequence empty",
                      pl ? "spread" : "even", S, M);
                CHECK(set_ok(&t.p, J, mx, Nd, 1, pl && M >= npseq),
                      "%s, S %d, M %d: pairs not increasing / out of range / a sequence empty",
                      pl ? "spread" : "even", S, M);
                if (M >= N)
                    CHECK(is_identity(I, N), "%s, M %d >= N: not every frame",
                          pl ? "spread" : "even", M);
                if (M >= Nd)
                    CHECK(is_identity(J, Nd), "%s, M %d >= N_d: not every pair",
                          pl ? "spread" : "even", M);
            }
        free(t.Y);
    }
}

/* ---- (2) rare poses get points --------------------------------------------------------- */

static int count_at_least(const int *idx, int m, int from)
{
    int c = 0;
    for (int j = 0; j < m; j++)
        c += idx[j] >= from;
    return c;
}

static void test_rare_poses(void)
{
    for (int S = 1; S <= 2; S++) {
        prob t;
        prob_cycle_plus_short(&t, S);
        const int M = 20, first_pair = 398; /* the pairs of frames >= 400, for S 1 and 2 */
        int Ie[20], Je[20], Is[20], Js[20];
        gpdm_sparse_place_sets(&t.p, M, GPDM_SPARSE_PLACE_EVEN, Ie, Je);
        gpdm_sparse_place_sets(&t.p, M, GPDM_SPARSE_PLACE_SPREAD, Is, Js);
        const int ce = count_at_least(Ie, M, 400), cs = count_at_least(Is, M, 400);
        const int pe = count_at_least(Je, M, first_pair), ps = count_at_least(Js, M, first_pair);
        printf("S %d, M %d: short part (40 of 440 frames) holds %d frames, %d pairs (even); "
               "%d frames, %d pairs (spread)\n",
               S, M, ce, pe, cs, ps);
        CHECK(cs > ce && ps > pe,
              "S %d: spread gives the short part %d frames, %d pairs; even %d, %d", S, cs, ps, ce,
              pe);
        /* the cycle's 40 poses repeat: spread never takes the same pose twice */
        int dup = 0;
        for (int a = 0; a < M; a++)
            for (int b = a + 1; b < M; b++)
                dup += Is[a] < 400 && Is[b] < 400 && Is[a] % 40 == Is[b] % 40;
        CHECK(dup == 0, "S %d: spread took %d repeated poses of the cycle", S, dup);
        free(t.Y);
    }
}

/* ---- (3) M = N equals the exact objective ----------------------------------------------- */

static void test_exact_at_full(void)
{
    prob t;
    const int starts[2] = {0, 13}, N = 30, q = 2;
    prob_random(&t, N, 4, 2, starts, 77);
    t.p.q = q;
    gpdm_err err;
    gpdm_err_clear(&err);
    double *X = malloc((size_t)N * q * sizeof *X), w[4] = {1, 1.2, 0.8, 1.1};
    uint64_t seed = 5;
    for (int i = 0; i < N * q; i++)
        X[i] = test_urand(&seed);
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(&t.p, &lay);
    double *theta = malloc(lay.n * sizeof *theta), *g = malloc(lay.n * sizeof *g);
    int rc = gpdm_obj_pack(&t.p, X, N, t.p.a, t.p.b, w, theta, &err);
    CHECK(rc == 0, "pack: %s", err.msg);
    gpdm_obj_work ew;
    double fe = 0, fs = 0;
    rc = gpdm_obj_work_init(&ew, &t.p, &err) || gpdm_obj_eval(&t.p, theta, &fe, NULL, &ew, &err);
    CHECK(rc == 0, "exact L: %s", err.msg);
    gpdm_obj_work_free(&ew);
    for (int M = N; M <= N + 2; M++) {
        gpdm_sparse_opts o;
        gpdm_sparse_opts_init(&o, M);
        o.place = GPDM_SPARSE_PLACE_SPREAD;
        o.jitter_rel = 0;
        gpdm_sparse_work sw;
        rc = gpdm_sparse_work_init(&sw, &t.p, &o, &err) ||
             gpdm_sparse_eval(&t.p, theta, &fs, g, &sw, &err);
        CHECK(rc == 0 && fabs(fs - fe) <= 1e-9 * fabs(fe), "spread M %d: L %.17g, exact %.17g (%s)",
              M, fs, fe, err.msg);
        gpdm_sparse_work_free(&sw);
    }
    int I[30], J[30];
    gpdm_sparse_opts o;
    gpdm_sparse_opts_init(&o, 9);
    o.place = GPDM_SPARSE_PLACE_SPREAD;
    gpdm_sparse_work sw;
    rc = gpdm_sparse_work_init(&sw, &t.p, &o, &err);
    gpdm_sparse_place_sets(&t.p, 9, GPDM_SPARSE_PLACE_SPREAD, I, J);
    CHECK(rc == 0 && !memcmp(sw.iy, I, 9 * sizeof *I) && !memcmp(sw.jx, J, 9 * sizeof *J),
          "the workspace's sets are gpdm_sparse_place_sets'");
    rc = gpdm_sparse_eval(&t.p, theta, &fs, g, &sw, &err);
    CHECK(rc == 0 && isfinite(fs), "spread M 9: L %g (%s)", fs, err.msg);
    gpdm_sparse_work_free(&sw);
    free(X);
    free(theta);
    free(g);
    free(t.Y);
}

/* ---- (4) names and bad values ---------------------------------------------------------- */

static void test_names(void)
{
    gpdm_sparse_place pl = GPDM_SPARSE_PLACE_EVEN;
    CHECK(gpdm_sparse_place_parse("spread", &pl) && pl == GPDM_SPARSE_PLACE_SPREAD, "parse spread");
    CHECK(gpdm_sparse_place_parse("even", &pl) && pl == GPDM_SPARSE_PLACE_EVEN, "parse even");
    CHECK(!gpdm_sparse_place_parse("Spread", &pl) && !gpdm_sparse_place_parse("", &pl) &&
              !gpdm_sparse_place_parse(NULL, &pl),
          "bad words refused");
    CHECK(!strcmp(gpdm_sparse_place_name(GPDM_SPARSE_PLACE_SPREAD), "spread") &&
              !strcmp(gpdm_sparse_place_name(GPDM_SPARSE_PLACE_EVEN), "even"),
          "names");
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_sparse_opts o;
    gpdm_sparse_opts_init(&o, 5);
    CHECK(o.place == GPDM_SPARSE_PLACE_EVEN, "opts default even");
    o.place = (gpdm_sparse_place)7;
    CHECK(gpdm_sparse_opts_check(&o, &err) == GPDM_ERR_INVALID &&
              strstr(err.msg, "unknown inducing placement 7") && !strchr(err.msg, '\n'),
          "opts_check: '%s'", err.msg);
    prob t;
    const int starts[1] = {0};
    prob_random(&t, 10, 2, 1, starts, 3);
    int I[10];
    CHECK(gpdm_sparse_place_sets(&t.p, 4, (gpdm_sparse_place)7, I, NULL) == GPDM_ERR_INVALID,
          "place_sets refuses an unknown placement");
    free(t.Y);
    gpdm_learn_settings set;
    gpdm_learn_settings_init(&set);
    CHECK(!strcmp(set.inducing_place, GPDM_LEARN_INDUCING_PLACE), "settings default");
    snprintf(set.inducing_place, sizeof set.inducing_place, "clock");
    gpdm_err_clear(&err);
    CHECK(gpdm_learn_settings_check(&set, &err) == GPDM_ERR_INVALID &&
              strstr(err.msg, "inducing placement 'clock' (even or spread)"),
          "settings check: '%s'", err.msg);
}

/* ---- (5) the model file ---------------------------------------------------------------- */

/* Copies file src to dst with the line starting "key " replaced by repl (NULL: deleted). */
static int edit_key(const char *src, const char *dst, const char *key, const char *repl)
{
    size_t n = 0;
    char *text = test_read_file(src, &n);
    FILE *f = text ? fopen(dst, "wb") : NULL;
    if (!f) {
        free(text);
        return 1;
    }
    const size_t kl = strlen(key);
    for (char *l = text; *l;) {
        char *e = strchr(l, '\n');
        const size_t len = e ? (size_t)(e - l) + 1 : strlen(l);
        if (!strncmp(l, key, kl) && l[kl] == ' ') {
            if (repl) fprintf(f, "%s\n", repl);
        } else {
            fwrite(l, 1, len, f);
        }
        l += len;
    }
    fclose(f);
    free(text);
    return 0;
}

static double sparse_L(const gpdm_model *m, gpdm_err *err)
{
    gpdm_sparse_opts o;
    gpdm_sparse_opts_init(&o, m->settings.inducing);
    gpdm_sparse_place_parse(m->settings.inducing_place, &o.place);
    gpdm_obj_terms t;
    return gpdm_sparse_model_terms(m, &o, &t, err) ? NAN : t.total;
}

static void test_model_file(void)
{
    test_require_data();
    const char *dir = test_tmpdir();
    gpdm_err err;
    gpdm_err_clear(&err);
    const char *mots[] = {test_data("cmu/07_01.amc"), test_data("cmu/07_02.amc")};
    gpdm_learn_settings set;
    gpdm_learn_settings_init(&set);
    set.subsample = 8, set.max_iter = 3, set.inducing = 12;
    snprintf(set.inducing_place, sizeof set.inducing_place, "spread");
    gpdm_model m, m2;
    gpdm_model_init(&m);
    gpdm_model_init(&m2);
    int rc =
        gpdm_learn_files(test_data("cmu/07.asf"), mots, 2, &set, 0, NULL, NULL, &m, NULL, &err);
    if (!CHECK(rc == 0, "learn: %s", err.msg)) return;
    char p1[600], p2[600];
    snprintf(p1, sizeof p1, "%s/spread.gpdm", dir);
    snprintf(p2, sizeof p2, "%s/edit.gpdm", dir);
    CHECK(gpdm_model_io_save(p1, &m, &err) == 0, "save: %s", err.msg);
    size_t n = 0;
    char *text = test_read_file(p1, &n);
    CHECK(text && strstr(text, "\nlearn.inducing_placement spread\n"), "key written");
    free(text);
    rc = gpdm_model_io_load(p1, &m2, &err);
    CHECK(rc == 0 && !strcmp(m2.settings.inducing_place, "spread"), "loaded placement '%s' (%s)",
          m2.settings.inducing_place, err.msg);
    const double L1 = sparse_L(&m, &err), L2 = sparse_L(&m2, &err);
    CHECK(L1 == L2 && fabs(L1 - m.objective) <= 1e-9 * fabs(L1),
          "sparse L after reload %.17g, before %.17g, learned %.17g", L2, L1, m.objective);
    gpdm_gen_pred_opts po;
    gpdm_gen_pred_opts_init(&po);
    gpdm_gen_pred_choice pc;
    rc = gpdm_gen_pred_resolve(&m2, &po, &pc, &err);
    CHECK(rc == 0 && pc.sparse && pc.o.M == 12 && pc.o.place == GPDM_SPARSE_PLACE_SPREAD,
          "the sampling predictor takes the model's placement (%s)", err.msg);
    CHECK(edit_key(p1, p2, "learn.inducing_placement", NULL) == 0, "edit");
    rc = gpdm_model_io_load(p2, &m2, &err);
    CHECK(rc == 0 && !strcmp(m2.settings.inducing_place, "even"), "no key reads as even: '%s' (%s)",
          m2.settings.inducing_place, err.msg);
    CHECK(sparse_L(&m2, &err) != L1, "an even model's L differs from the spread one's");
    CHECK(edit_key(p1, p2, "learn.inducing_placement", "learn.inducing_placement clock") == 0,
          "edit");
    gpdm_err_clear(&err);
    rc = gpdm_model_io_load(p2, &m2, &err);
    CHECK(rc != 0 && strstr(err.msg, "edit.gpdm:") &&
              strstr(err.msg, "'learn.inducing_placement' must be even or spread") &&
              !strchr(err.msg, '\n'),
          "bad value: status %d, '%s'", rc, err.msg);
    gpdm_model_free(&m);
    gpdm_model_free(&m2);
}

int main(void)
{
    test_properties();
    test_rare_poses();
    test_exact_at_full();
    test_names();
    test_model_file();
    return test_summary();
}
