/* test_gen_energy: the reference dynamics predictor and trajectory energy (gen_dyn.h).
 *  (1) against fixtures/gpdm-trajectory-energy-small.txt (Wang's reference code, joint
 *      form): E2 - E1 to |got-ref| <= 1e-9 |ref|, every gradient component to
 *      |got-ref| <= 1e-8 max(1, |ref|); the predictor's K_X factor and A bit-identical to the
 *      objective's; E against an independent naive evaluation over the full joint matrix;
 *  (2) central finite differences on both forms, q = 1, 2, 3, T = 3, 4, 7, 30, smooth random
 *      latents (N = 20..60, 1 and 2 sequences), h = 1e-6 max(1, |x|), per component
 *      |ga-gn| / max(1, |ga|, |gn|) <= 1e-5;
 *  (3) properties: diag(S) = sigma^2 of the one-step predictor; T = 3: joint = markov; R = 0
 *      and markov data term 0 at the mean prediction; batch = separate evaluations (1e-13),
 *      a failing chain does not spoil the others; trajectory optimisation lowers E and ends
 *      with a small gradient; error paths;
 *  and informal timings at N_d = 312, q = 3, T = 120 (single and C = 64). */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "gen/gen_dyn.h"
#include "core/gpdm_io.h"
#include "core/gpdm_linalg.h"
#include "model/gpdm_objective.h"
#include "test_util.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- fixture ----------------------------------------------------------------------- */

typedef struct fixture {
    int N, q, S, starts[16];
    double a[4];
    double *X;          /* N x q column-major */
    double *start;      /* 2 x q row-major = frame-major */
    int ntraj, T;       /* T = 2 + rows of each trajectory */
    double *traj[2];    /* (T-2) x q row-major */
    double *dE[2];
    double Eref[2], dEref;
    int have_E[2], have_dE;
} fixture;

static void fixture_free(fixture *f)
{
    free(f->X);
    free(f->start);
    for (int i = 0; i < 2; i++) free(f->traj[i]), free(f->dE[i]);
    memset(f, 0, sizeof *f);
}

/* key is PREFIX<digit>SUFFIX with digit 1 or 2: returns 1..2, else 0. */
static int numbered(const char *key, const char *prefix, const char *suffix)
{
    size_t n = strlen(prefix);
    if (strncmp(key, prefix, n) || (key[n] != '1' && key[n] != '2') || strcmp(key + n + 1, suffix))
        return 0;
    return key[n] - '0';
}

/* "NAME rows cols" then rows lines of cols numbers; returns them row-major (malloc). */
static double *read_rows(gpdm_text *t, char *rest, long *rows, long cols_want)
{
    char *tok;
    long r, c;
    if (!(tok = gpdm_tok(&rest)) || !gpdm_parse_int(tok, &r) || !(tok = gpdm_tok(&rest)) ||
        !gpdm_parse_int(tok, &c) || r < 1 || r > 100000 || c != cols_want)
        return NULL;
    double *m = malloc((size_t)r * (size_t)c * sizeof *m);
    for (long i = 0; i < r; i++) {
        char *ln = gpdm_text_next(t);
        for (long j = 0; j < c; j++)
            if (!ln || !(tok = gpdm_tok(&ln)) || !gpdm_parse_double(tok, &m[i * c + j])) {
                free(m);
                return NULL;
            }
        if (ln && gpdm_tok(&ln)) {
            free(m);
            return NULL;
        }
    }
    *rows = r;
    return m;
}

static int fixture_load(fixture *f, const char *path)
{
    memset(f, 0, sizeof *f);
    gpdm_text t;
    gpdm_err err = {0};
    if (gpdm_text_open(&t, path, 0, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        return -1;
    }
    char *ln;
    int ok = 1;
    while (ok && (ln = gpdm_text_next(&t))) {
        char *p = ln, *key = gpdm_tok(&p), *tok;
        if (!key || key[0] == '#') continue;
        long iv, rows = 0;
        double v;
        int k;
        if (!strcmp(key, "q")) {
            ok = (tok = gpdm_tok(&p)) && gpdm_parse_int(tok, &iv) && iv >= 1 && iv <= 10;
            f->q = (int)iv;
        } else if (!strcmp(key, "starts")) {
            while (ok && (tok = gpdm_tok(&p))) {
                ok = f->S < 16 && gpdm_parse_int(tok, &iv);
                f->starts[f->S++] = (int)iv;
            }
        } else if (key[0] == 'a' && key[1] >= '1' && key[1] <= '4' && !key[2]) {
            ok = (tok = gpdm_tok(&p)) && gpdm_parse_double(tok, &f->a[key[1] - '1']);
        } else if (!strcmp(key, "X") && f->q) {
            double *rm = read_rows(&t, p, &rows, f->q);
            ok = rm != NULL;
            if (ok) {
                f->N = (int)rows;
                f->X = malloc((size_t)rows * f->q * sizeof *f->X);
                for (long i = 0; i < rows; i++)
                    for (int d = 0; d < f->q; d++) f->X[IDX(i, d, rows)] = rm[i * f->q + d];
                free(rm);
            }
        } else if (!strcmp(key, "start") && f->q) {
            ok = (f->start = read_rows(&t, p, &rows, f->q)) && rows == 2;
        } else if ((k = numbered(key, "trajectory", "")) && f->q) {
            ok = !f->traj[k - 1] && (f->traj[k - 1] = read_rows(&t, p, &rows, f->q)) != NULL &&
                 (f->T == 0 || f->T == rows + 2);
            f->T = (int)rows + 2;
            if (k > f->ntraj) f->ntraj = k;
        } else if ((k = numbered(key, "dE_dtrajectory", "")) && f->T) {
            ok = !f->dE[k - 1] && (f->dE[k - 1] = read_rows(&t, p, &rows, f->q)) != NULL &&
                 rows == f->T - 2;
        } else if ((k = numbered(key, "E", "_reference_code"))) {
            ok = (tok = gpdm_tok(&p)) && gpdm_parse_double(tok, &f->Eref[k - 1]);
            f->have_E[k - 1] = 1;
        } else if (!strcmp(key, "E2_minus_E1")) {
            ok = (tok = gpdm_tok(&p)) && gpdm_parse_double(tok, &v);
            f->dEref = v;
            f->have_dE = 1;
        } else {
            ok = 0;
        }
        if (!ok) fprintf(stderr, "%s:%d: cannot read '%s'\n", path, t.line, key);
    }
    gpdm_text_close(&t);
    if (ok && (!f->X || !f->start || f->ntraj != 2 || !f->dE[0] || !f->dE[1] || !f->have_E[0] ||
               !f->have_E[1] || !f->have_dE || f->S < 1))
        ok = 0;
    if (!ok) fixture_free(f);
    return ok ? 0 : -1;
}

/* Frame-major trajectory from the fixture's starts and trajectory rows. */
static void fixture_traj(const fixture *f, int k, double *Xh)
{
    memcpy(Xh, f->start, 2 * (size_t)f->q * sizeof *Xh);
    memcpy(Xh + 2 * f->q, f->traj[k], (size_t)(f->T - 2) * f->q * sizeof *Xh);
}

/* Naive E: the joint dynamics energy of [training; new] minus that of the training set,
 * over the full (N_d + M) matrix, built from scratch (no code shared with gen_dyn.c). */
static double naive_energy(const double *X, int N, int q, const int *starts, int S,
                           const double a[4], const double *Xh, int T)
{
    int Nd = N - 2 * S, M = T - 2, n = Nd + M, q2 = 2 * q;
    double *U = calloc((size_t)n * q2, sizeof *U), *Z = calloc((size_t)n * q, sizeof *Z);
    double *K = malloc((size_t)n * n * sizeof *K), *B = malloc((size_t)n * q * sizeof *B);
    double *sc = malloc((size_t)n * sizeof *sc);
    int r = 0;
    for (int s = 0; s < S; s++) {
        int end = s + 1 < S ? starts[s + 1] : N;
        for (int t = starts[s] + 2; t < end; t++, r++)
            for (int d = 0; d < q; d++) {
                U[r * q2 + d] = X[IDX(t - 1, d, N)];
                U[r * q2 + q + d] = X[IDX(t - 2, d, N)];
                Z[r * q + d] = X[IDX(t, d, N)];
            }
    }
    for (int t = 2; t < T; t++, r++)
        for (int d = 0; d < q; d++) {
            U[r * q2 + d] = Xh[(t - 1) * q + d];
            U[r * q2 + q + d] = Xh[(t - 2) * q + d];
            Z[r * q + d] = Xh[t * q + d];
        }
    double val[2];
    for (int pass = 0; pass < 2; pass++) {
        int m = pass == 0 ? n : Nd;
        for (int i = 0; i < m; i++)
            for (int j = 0; j < m; j++) {
                double r2 = 0, dot = 0;
                for (int d = 0; d < q2; d++) {
                    double df = U[i * q2 + d] - U[j * q2 + d];
                    r2 += df * df;
                    dot += U[i * q2 + d] * U[j * q2 + d];
                }
                K[IDX(i, j, m)] = a[0] * exp(-0.5 * a[1] * r2) + a[2] * dot + (i == j) / a[3];
            }
        for (int i = 0; i < m; i++)
            for (int d = 0; d < q; d++) B[IDX(i, d, m)] = Z[i * q + d];
        double e = NAN;
        if (!gpdm_linalg_chol(m, K, m, 0.0, sc, NULL, NULL) &&
            !gpdm_linalg_chol_solve(m, q, K, m, B, m, NULL)) {
            double tr = 0;
            for (int i = 0; i < m; i++)
                for (int d = 0; d < q; d++) tr += Z[i * q + d] * B[IDX(i, d, m)];
            e = 0.5 * q * gpdm_linalg_chol_logdet(m, K, m) + 0.5 * tr;
        }
        val[pass] = e;
    }
    free(U), free(Z), free(K), free(B), free(sc);
    return val[0] - val[1];
}

static void test_fixture(void)
{
    fixture f;
    const char *path = test_data("fixtures/gpdm-trajectory-energy-small.txt");
    if (!CHECK(fixture_load(&f, path) == 0, "fixture %s loads", path)) return;
    gpdm_dyn d;
    gpdm_err err = {0};
    int st = gpdm_dyn_init(&d, f.X, f.N, f.q, f.N, f.starts, f.S, f.a, &err);
    if (!CHECK(st == GPDM_OK, "dyn init on fixture: %s", err.msg)) {
        fixture_free(&f);
        return;
    }
    CHECK(d.jitter == 0.0, "no jitter on the fixture's K_X");
    gpdm_dyn_work w;
    CHECK(gpdm_dyn_work_init(&w, &d, f.T, 1, &err) == GPDM_OK, "work init");
    size_t tq = (size_t)f.T * f.q;
    double *Xh = malloc(tq * sizeof *Xh), *g = malloc(tq * sizeof *g), E[2];
    double worst = 0.0, gmax = 0.0;
    for (int k = 0; k < 2; k++) {
        fixture_traj(&f, k, Xh);
        st = gpdm_dyn_energy(&d, GPDM_DYN_JOINT, Xh, f.T, &E[k], g, &w, &err);
        CHECK(st == GPDM_OK, "fixture trajectory %d: %s", k + 1, err.msg);
        CHECK(g[0] == 0.0 && g[1] == 0.0 && g[2] == 0.0 && g[3] == 0.0,
              "gradient of the fixed starts is 0");
        for (int t = 0; t < f.T - 2; t++)
            for (int c = 0; c < f.q; c++) {
                double got = g[(t + 2) * f.q + c], ref = f.dE[k][t * f.q + c];
                double e = fabs(got - ref) / fmax(1.0, fabs(ref));
                if (e > worst) worst = e;
                if (fabs(ref) > gmax) gmax = fabs(ref);
                CHECK_CLOSE(got, ref, 1e-8, 1e-8, "fixture dE/dx^");
            }
        double nv = naive_energy(f.X, f.N, f.q, f.starts, f.S, f.a, Xh, f.T);
        CHECK_CLOSE(E[k], nv, 1e-11, 1e-11, "E = naive joint-matrix energy difference");
    }
    double dE = E[1] - E[0];
    printf("fixture: E1 %.17g E2 %.17g; E2-E1 %.17g (ref %.17g, rel err %.2e); "
           "reference constant E_ref - E = %.12g, %.12g; worst gradient err %.2e (max |g| %.3g)\n",
           E[0], E[1], dE, f.dEref, fabs(dE - f.dEref) / fabs(f.dEref), f.Eref[0] - E[0],
           f.Eref[1] - E[1], worst, gmax);
    CHECK_CLOSE(dE, f.dEref, 1e-9, 0.0, "fixture E2 - E1");
    CHECK_CLOSE(f.Eref[1] - f.Eref[0], f.dEref, 1e-12, 0.0, "fixture's own E2 - E1 consistent");
    CHECK_CLOSE(f.Eref[0] - E[0], f.Eref[1] - E[1], 1e-9, 1e-9, "same constant for both");
    free(Xh), free(g);
    gpdm_dyn_work_free(&w);
    gpdm_dyn_free(&d);
    gpdm_dyn_free(&d); /* idempotent */
    fixture_free(&f);
}

/* ---- random trained-like latents ------------------------------------------------------ */

/* A smooth random curve per sequence: a sum of three sinusoids per coordinate. */
static void smooth_latents(double *X, int N, int q, const int *starts, int S, uint64_t *rs)
{
    for (int s = 0; s < S; s++) {
        int end = s + 1 < S ? starts[s + 1] : N;
        for (int d = 0; d < q; d++) {
            double amp[3], om[3], ph[3];
            for (int j = 0; j < 3; j++) {
                amp[j] = (0.3 + 0.5 * fabs(test_urand(rs))) / (j + 1);
                om[j] = (j + 1) * (0.25 + 0.1 * test_urand(rs));
                ph[j] = 3.0 * test_urand(rs);
            }
            for (int t = starts[s]; t < end; t++) {
                double v = 0.1 * test_urand(rs) * 0.05;
                for (int j = 0; j < 3; j++) v += amp[j] * sin(om[j] * (t - starts[s]) + ph[j]);
                X[IDX(t, d, N)] = v;
            }
        }
    }
}

typedef struct rcase {
    int N, q, S, starts[2];
    double a[4];
    double *X;
    gpdm_dyn d;
} rcase;

static int rcase_make(rcase *c, int N, int q, int S, const double a[4], uint64_t *rs)
{
    memset(c, 0, sizeof *c);
    c->N = N, c->q = q, c->S = S;
    c->starts[0] = 0;
    c->starts[1] = N / 2 + 1;
    memcpy(c->a, a, sizeof c->a);
    c->X = malloc((size_t)N * q * sizeof *c->X);
    smooth_latents(c->X, N, q, c->starts, S, rs);
    gpdm_err err = {0};
    int st = gpdm_dyn_init(&c->d, c->X, N, q, N, c->starts, S, a, &err);
    CHECK(st == GPDM_OK, "dyn init N=%d q=%d S=%d: %s", N, q, S, err.msg);
    return st;
}

static void rcase_free(rcase *c)
{
    gpdm_dyn_free(&c->d);
    free(c->X);
    memset(c, 0, sizeof *c);
}

/* Mean prediction from training frames f0, f0+1, perturbed by noise of scale sc. */
static int make_traj(const rcase *c, int f0, int T, double sc, uint64_t *rs, double *Xh)
{
    int q = c->q;
    double x1[8], x2[8];
    for (int d = 0; d < q; d++) x1[d] = c->X[IDX(f0, d, c->N)], x2[d] = c->X[IDX(f0 + 1, d, c->N)];
    int st = gpdm_dyn_mean(&c->d, x1, x2, T, Xh, NULL, NULL, NULL);
    for (int i = 2 * q; i < T * q; i++) Xh[i] += sc * test_urand(rs);
    return st;
}

static const char *mode_name(gpdm_dyn_mode m)
{
    return m == GPDM_DYN_JOINT ? "joint" : "markov";
}

static void test_fd(void)
{
    static const int qs[3] = {1, 2, 3}, Ts[4] = {3, 4, 7, 30};
    static const double hyp[2][4] = {{1.0, 1.0, 0.2, 100.0}, {0.7, 3.0, 0.05, 2000.0}};
    uint64_t rs = 12345;
    double worst[2] = {0, 0};
    int nchk = 0;
    for (int qi = 0; qi < 3; qi++)
        for (int S = 1; S <= 2; S++) {
            int q = qs[qi], N = 20 + 13 * qi + 9 * S;
            rcase c;
            if (rcase_make(&c, N, q, S, hyp[(qi + S) % 2], &rs)) {
                rcase_free(&c);
                continue;
            }
            for (int ti = 0; ti < 4; ti++) {
                int T = Ts[ti];
                size_t tq = (size_t)T * q;
                double *Xh = malloc(tq * sizeof *Xh), *g = malloc(tq * sizeof *g);
                gpdm_dyn_work w;
                gpdm_err err = {0};
                CHECK(gpdm_dyn_work_init(&w, &c.d, T, 1, &err) == GPDM_OK, "work");
                make_traj(&c, 3 + ti, T, 0.05, &rs, Xh);
                for (int mo = 0; mo < 2; mo++) {
                    gpdm_dyn_mode mode = mo ? GPDM_DYN_MARKOV : GPDM_DYN_JOINT;
                    double E0;
                    int st = gpdm_dyn_energy(&c.d, mode, Xh, T, &E0, g, &w, &err);
                    if (!CHECK(st == GPDM_OK, "FD %s q=%d S=%d T=%d: %s", mode_name(mode), q, S,
                               T, err.msg))
                        continue;
                    double wc = 0.0;
                    for (size_t i = 2 * (size_t)q; i < tq; i++) {
                        double x0 = Xh[i], h = 1e-6 * fmax(1.0, fabs(x0)), ep, em;
                        Xh[i] = x0 + h;
                        int s1 = gpdm_dyn_energy(&c.d, mode, Xh, T, &ep, NULL, &w, NULL);
                        Xh[i] = x0 - h;
                        int s2 = gpdm_dyn_energy(&c.d, mode, Xh, T, &em, NULL, &w, NULL);
                        Xh[i] = x0;
                        double gn = (ep - em) / (2 * h);
                        double e = fabs(g[i] - gn) / fmax(1.0, fmax(fabs(g[i]), fabs(gn)));
                        if (s1 || s2) e = INFINITY;
                        if (e > wc) wc = e;
                        nchk++;
                    }
                    CHECK(wc <= 1e-5, "FD %s q=%d S=%d N=%d T=%d: worst %.3g", mode_name(mode),
                          q, S, N, T, wc);
                    CHECK(g[0] == 0.0 && g[q] == 0.0, "start gradient 0");
                    if (wc > worst[mo]) worst[mo] = wc;
                }
                gpdm_dyn_work_free(&w);
                free(Xh), free(g);
            }
            rcase_free(&c);
        }
    printf("finite differences: %d components, worst joint %.3g, markov %.3g\n", nchk, worst[0],
           worst[1]);
}

/* ---- properties ------------------------------------------------------------------------ */

static void test_properties(void)
{
    uint64_t rs = 777;
    rcase c;
    const double a[4] = {1.0, 1.5, 0.3, 300.0};
    if (rcase_make(&c, 41, 3, 2, a, &rs)) {
        rcase_free(&c);
        return;
    }
    const int q = 3, T = 17, M = T - 2;
    const size_t tq = (size_t)T * q;
    gpdm_err err = {0};
    gpdm_dyn_work w;
    CHECK(gpdm_dyn_work_init(&w, &c.d, T, 1, &err) == GPDM_OK, "work");
    double *Xh = malloc(tq * sizeof *Xh), *g = malloc(tq * sizeof *g), E;

    /* K_X factor and A identical to the objective's (same construction) */
    {
        gpdm_obj_problem p;
        gpdm_obj_problem_defaults(&p);
        int D = 2;
        double *Y = malloc((size_t)c.N * D * sizeof *Y);
        for (int i = 0; i < c.N * D; i++) Y[i] = test_urand(&rs);
        p.Y = Y, p.ldy = c.N, p.N = c.N, p.D = D, p.q = q, p.S = c.S, p.starts = c.starts;
        p.w_mode = GPDM_OBJ_W_OFF;
        p.fix_a = 0xF;
        memcpy(p.a, a, sizeof p.a);
        gpdm_obj_work ow;
        double *theta = malloc(gpdm_obj_nparams(&p) * sizeof *theta), f;
        double *gr = malloc(gpdm_obj_nparams(&p) * sizeof *gr);
        CHECK(gpdm_obj_work_init(&ow, &p, &err) == GPDM_OK, "objective work");
        CHECK(gpdm_obj_pack(&p, c.X, c.N, a, p.b, NULL, theta, &err) == GPDM_OK, "pack");
        CHECK(gpdm_obj_eval(&p, theta, &f, gr, &ow, &err) == GPDM_OK, "objective eval");
        int Nd = c.d.Nd, same = ow.Nd == Nd;
        for (int j = 0; same && j < Nd; j++) {
            for (int i = j; i < Nd; i++) same &= c.d.L[IDX(i, j, Nd)] == ow.Kx[IDX(i, j, Nd)];
            for (int k = 0; k < q && j == 0; k++)
                for (int i = 0; i < Nd; i++) same &= c.d.A[IDX(i, k, Nd)] == ow.Bx[IDX(i, k, Nd)];
        }
        CHECK(same, "K_X factor and K_X^-1 X_out bit-identical to the objective's");
        gpdm_obj_work_free(&ow);
        free(theta), free(gr), free(Y);
    }

    /* diag(S) = sigma^2(u^_t) of the one-step predictor; E = naive joint-matrix value */
    make_traj(&c, 4, T, 0.1, &rs, Xh);
    CHECK(gpdm_dyn_energy(&c.d, GPDM_DYN_JOINT, Xh, T, &E, g, &w, &err) == GPDM_OK, "joint E");
    double wd = 0.0;
    for (int m = 0; m < M; m++) {
        double u[6], mu[3], s2;
        memcpy(u, Xh + (m + 1) * q, q * sizeof *u);
        memcpy(u + q, Xh + m * q, q * sizeof *u);
        CHECK(gpdm_dyn_predict(&c.d, u, mu, &s2, NULL, &err) == GPDM_OK, "predict");
        wd = fmax(wd, fabs(w.Sd[m] - s2) / s2);
        for (int k = 0; k < q; k++)
            CHECK_CLOSE(w.R[IDX(m, k, M)], Xh[(m + 2) * q + k] - mu[k], 1e-12, 1e-13,
                        "R row = x^_t - mu(u^_t)");
    }
    printf("diag(S) vs sigma^2(u): worst rel %.2e\n", wd);
    CHECK(wd <= 1e-11, "diag(S) = sigma^2 (worst rel %.3g)", wd);
    double nv = naive_energy(c.X, c.N, q, c.starts, c.S, a, Xh, T);
    CHECK_CLOSE(E, nv, 1e-10, 1e-10, "joint E = naive joint-matrix energy difference");

    /* T = 3: S is 1 x 1, the two forms coincide */
    {
        gpdm_dyn_work w3;
        CHECK(gpdm_dyn_work_init(&w3, &c.d, 3, 1, &err) == GPDM_OK, "work T=3");
        double X3[9], gj[9], gm[9], Ej, Em;
        make_traj(&c, 10, 3, 0.2, &rs, X3);
        CHECK(gpdm_dyn_energy(&c.d, GPDM_DYN_JOINT, X3, 3, &Ej, gj, &w3, &err) == GPDM_OK, "j");
        CHECK(gpdm_dyn_energy(&c.d, GPDM_DYN_MARKOV, X3, 3, &Em, gm, &w3, &err) == GPDM_OK, "m");
        CHECK_CLOSE(Em, Ej, 1e-13, 1e-13, "T=3: markov E = joint E");
        for (int i = 0; i < 9; i++) CHECK_CLOSE(gm[i], gj[i], 1e-12, 1e-12, "T=3 gradients");
        gpdm_dyn_work_free(&w3);
    }

    /* mean prediction: R = 0 everywhere; markov E = sum q/2 ln sigma^2 (data term 0) */
    {
        double x1[3], x2[3], s2[17], Em;
        for (int k = 0; k < q; k++) x1[k] = c.X[IDX(7, k, c.N)], x2[k] = c.X[IDX(8, k, c.N)];
        CHECK(gpdm_dyn_mean(&c.d, x1, x2, T, Xh, s2, NULL, &err) == GPDM_OK, "mean");
        CHECK(!memcmp(Xh, x1, sizeof x1) && !memcmp(Xh + q, x2, sizeof x2), "mean keeps starts");
        CHECK(gpdm_dyn_energy(&c.d, GPDM_DYN_MARKOV, Xh, T, &Em, g, &w, &err) == GPDM_OK, "m");
        double rmax = 0.0, ls = 0.0, xmax = 0.0;
        for (size_t i = 0; i < (size_t)M * q; i++) rmax = fmax(rmax, fabs(w.R[i]));
        for (size_t i = 0; i < tq; i++) xmax = fmax(xmax, fabs(Xh[i]));
        for (int t = 2; t < T; t++) ls += 0.5 * q * log(s2[t]);
        CHECK(rmax <= 1e-14 * fmax(1.0, xmax) * 10, "R = 0 at the mean prediction (max %.3g)",
              rmax);
        CHECK_CLOSE(Em, ls, 1e-13, 1e-13, "markov E at the mean = q/2 sum ln sigma^2");
        double Ej;
        CHECK(gpdm_dyn_energy(&c.d, GPDM_DYN_JOINT, Xh, T, &Ej, g, &w, &err) == GPDM_OK, "j");
        /* joint E at the mean = q/2 ln|S| <= q/2 sum ln S_tt (Hadamard's inequality) */
        CHECK(Ej <= Em + 1e-12 * fabs(Em), "joint E %.6g <= markov E %.6g at the mean", Ej, Em);
        double X1[3], s1;
        CHECK(gpdm_dyn_mean(&c.d, x1, x2, 1, X1, &s1, NULL, &err) == GPDM_OK &&
                  !memcmp(X1, x1, sizeof x1) && s1 == 0.0,
              "T = 1 mean");
        CHECK(gpdm_dyn_mean(&c.d, x1, x2, 0, X1, NULL, NULL, &err) == GPDM_ERR_INVALID,
              "T = 0 rejected");
    }

    /* batch = separate evaluations; a non-finite chain fails alone */
    {
        const int C = 5;
        gpdm_dyn_work wb;
        CHECK(gpdm_dyn_work_init(&wb, &c.d, T, C, &err) == GPDM_OK, "batch work");
        double *Xb = malloc(C * tq * sizeof *Xb), *gb = malloc(C * tq * sizeof *gb), Eb[5];
        for (int ch = 0; ch < C; ch++) make_traj(&c, 2 + 3 * ch, T, 0.05 * ch, &rs, Xb + ch * tq);
        for (int mo = 0; mo < 2; mo++) {
            gpdm_dyn_mode mode = mo ? GPDM_DYN_MARKOV : GPDM_DYN_JOINT;
            CHECK(gpdm_dyn_energy_batch(&c.d, mode, Xb, C, T, Eb, gb, &wb, &err) == GPDM_OK,
                  "batch: %s", err.msg);
            double we = 0.0;
            for (int ch = 0; ch < C; ch++) {
                double Es;
                CHECK(gpdm_dyn_energy(&c.d, mode, Xb + ch * tq, T, &Es, g, &w, &err) == GPDM_OK,
                      "single");
                we = fmax(we, fabs(Es - Eb[ch]) / fmax(1.0, fabs(Es)));
                for (size_t i = 0; i < tq; i++)
                    we = fmax(we, fabs(g[i] - gb[ch * tq + i]) / fmax(1.0, fabs(g[i])));
            }
            printf("batch C=%d %s vs separate: worst rel %.2e\n", C, mode_name(mode), we);
            /* the batch calls BLAS on other shapes than the single-chain path, so OpenBLAS's
             * blocking (chosen per CPU: DYNAMIC_ARCH) orders the sums differently: 1e-13 held
             * on one CI machine, an AMD EPYC (Zen kernels) gives 8.0e-13 joint, 2.0e-13 markov */
            CHECK(we <= 1e-11, "batch %s = separate (worst %.3g)", mode_name(mode), we);
        }
        double keep[5];
        memcpy(keep, Eb, sizeof keep);
        CHECK(gpdm_dyn_energy_batch(&c.d, GPDM_DYN_MARKOV, Xb, C, T, keep, NULL, &wb, &err) ==
                  GPDM_OK, "batch without gradient");
        Xb[2 * tq + 3 * q + 1] = NAN;
        gpdm_err e2 = {0};
        int st = gpdm_dyn_energy_batch(&c.d, GPDM_DYN_JOINT, Xb, C, T, Eb, gb, &wb, &e2);
        CHECK(st == GPDM_ERR_NUMERIC && isinf(Eb[2]) && wb.chain_status[2] == GPDM_ERR_NUMERIC,
              "NaN chain fails (%s)", e2.msg);
        int others = 1;
        for (int ch = 0; ch < C; ch++)
            if (ch != 2) {
                double Es;
                gpdm_dyn_energy(&c.d, GPDM_DYN_JOINT, Xb + ch * tq, T, &Es, NULL, &w, NULL);
                others &= fabs(Es - Eb[ch]) <= 1e-13 * fmax(1.0, fabs(Es)) &&
                          wb.chain_status[ch] == GPDM_OK;
            }
        CHECK(others, "the other chains are still valid");
        int zero = 1;
        for (size_t i = 0; i < tq; i++) zero &= gb[2 * tq + i] == 0.0;
        CHECK(zero, "failed chain's gradient is 0");
        CHECK(gpdm_dyn_energy_batch(&c.d, GPDM_DYN_JOINT, Xb, C + 1, T, Eb, gb, &wb, NULL) ==
                  GPDM_ERR_INVALID, "C > workspace rejected");
        CHECK(gpdm_dyn_energy_batch(&c.d, GPDM_DYN_JOINT, Xb, C, T - 1, Eb, gb, &wb, NULL) ==
                  GPDM_ERR_INVALID, "T != workspace rejected");
        CHECK(gpdm_dyn_energy_batch(&c.d, (gpdm_dyn_mode)7, Xb, C, T, Eb, gb, &wb, NULL) ==
                  GPDM_ERR_INVALID, "bad mode rejected");
        gpdm_dyn_work_free(&wb);
        gpdm_dyn_work_free(&wb);
        free(Xb), free(gb);
    }

    /* trajectory optimisation from the mean, joint form */
    {
        double x1[3], x2[3];
        for (int k = 0; k < q; k++) x1[k] = c.X[IDX(3, k, c.N)], x2[k] = c.X[IDX(4, k, c.N)];
        gpdm_dyn_opt_info info;
        gpdm_opt_params op;
        gpdm_opt_params_init(&op);
        op.ftol = 0.0; /* let the gradient rule (gtol 1e-6) or the step rule end the run */
        double g0max = 0.0, E0;
        CHECK(gpdm_dyn_mean(&c.d, x1, x2, T, Xh, NULL, NULL, &err) == GPDM_OK, "mean");
        CHECK(gpdm_dyn_energy(&c.d, GPDM_DYN_JOINT, Xh, T, &E0, g, &w, &err) == GPDM_OK, "E0");
        for (size_t i = 0; i < tq; i++) g0max = fmax(g0max, fabs(g[i]));
        int st = gpdm_dyn_optimise(&c.d, GPDM_DYN_JOINT, x1, x2, T, &op, Xh, &info, &err);
        CHECK(st == GPDM_OK, "optimise: %s", err.msg);
        double Ee, gmax = 0.0;
        CHECK(gpdm_dyn_energy(&c.d, GPDM_DYN_JOINT, Xh, T, &Ee, g, &w, &err) == GPDM_OK, "E");
        for (size_t i = 0; i < tq; i++) gmax = fmax(gmax, fabs(g[i]));
        printf("optimise (joint, T=%d): E %.10g -> %.10g in %d iterations (%s), |g|_inf "
               "%.2e -> %.2e\n",
               T, info.E_start, info.E_end, info.opt.iterations,
               gpdm_opt_strstatus(info.opt.status), g0max, gmax);
        CHECK(info.E_start == E0, "E_start is E at the mean prediction");
        CHECK(info.E_end < info.E_start - 1e-6, "optimisation lowers E");
        CHECK_CLOSE(Ee, info.E_end, 1e-13, 1e-13, "E_end is E of the returned trajectory");
        /* the floor is E's own resolution (eps |E| ~ 1e-14 against steps of g^2 / curvature):
         * the analytic gradient agrees with finite differences down there */
        CHECK(gmax <= 1e-5 * g0max, "gradient small at the end (%.3g, start %.3g)", gmax, g0max);
        CHECK(fabs(info.gnorm_inf - gmax) <= 1e-12, "reported |g|_inf is the returned point's");
        CHECK(!memcmp(Xh, x1, sizeof x1) && !memcmp(Xh + q, x2, sizeof x2), "starts kept");
        double X2[6];
        CHECK(gpdm_dyn_optimise(&c.d, GPDM_DYN_JOINT, x1, x2, 2, NULL, X2, &info, &err) ==
                  GPDM_OK, "T = 2: nothing to optimise");
    }

    /* T = 1, 2 energies; error paths */
    {
        gpdm_dyn_work w2;
        double X2[6] = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6}, g2[6], E2 = -1;
        CHECK(gpdm_dyn_work_init(&w2, &c.d, 2, 1, &err) == GPDM_OK, "work T=2");
        CHECK(gpdm_dyn_energy(&c.d, GPDM_DYN_JOINT, X2, 2, &E2, g2, &w2, &err) == GPDM_OK &&
                  E2 == 0.0 && g2[5] == 0.0, "T = 2: E = 0");
        gpdm_dyn_work_free(&w2);
        CHECK(gpdm_dyn_work_init(&w2, &c.d, 0, 1, NULL) == GPDM_ERR_INVALID, "T = 0 work");
        CHECK(gpdm_dyn_work_size(&c.d, 0, 1) == 0 && gpdm_dyn_work_size(&c.d, T, 2) > 0, "size");
        gpdm_dyn bad;
        double an[4] = {1, 1, -1, 1};
        CHECK(gpdm_dyn_init(&bad, c.X, c.N, q, c.N, c.starts, c.S, an, NULL) == GPDM_ERR_INVALID,
              "a3 < 0 rejected");
        int st4[2] = {0, 2};
        CHECK(gpdm_dyn_init(&bad, c.X, 4, q, c.N, st4, 2, a, NULL) == GPDM_ERR_INVALID,
              "N_d = 0 rejected");
        int st1[2] = {0, 40};
        CHECK(gpdm_dyn_init(&bad, c.X, c.N, q, c.N, st1, 2, a, NULL) == GPDM_ERR_INVALID,
              "1-frame sequence rejected");
        double big[4] = {1e9, 1.0, 0.3, 1e12};
        CHECK(gpdm_dyn_init(&bad, c.X, c.N, q, c.N, c.starts, c.S, big, &err) == GPDM_OK &&
                  bad.a[0] == 1e6 && bad.a[3] == 1e6, "hyperparameters clamped to 1e6");
        gpdm_dyn_free(&bad);
        double u[6] = {0, 0, NAN, 0, 0, 0}, mu[3];
        CHECK(gpdm_dyn_predict(&c.d, u, mu, NULL, NULL, NULL) == GPDM_ERR_NUMERIC, "NaN input");
        gpdm_dyn_free(&bad);
        CHECK(gpdm_dyn_predict(&bad, u, mu, NULL, NULL, NULL) == GPDM_ERR_INVALID, "freed dyn");
    }
    gpdm_dyn_work_free(&w);
    free(Xh), free(g);
    rcase_free(&c);
}

/* ---- timing ------------------------------------------------------------------------------ */

static void test_timing(void)
{
    uint64_t rs = 99;
    rcase c;
    const double a[4] = {1.0, 2.0, 0.1, 1000.0};
    if (rcase_make(&c, 316, 3, 2, a, &rs)) {
        rcase_free(&c);
        return;
    }
    const int T = 120, C = 64, q = 3;
    const size_t tq = (size_t)T * q;
    gpdm_dyn_work w1, wb;
    gpdm_err err = {0};
    CHECK(gpdm_dyn_work_init(&w1, &c.d, T, 1, &err) == GPDM_OK, "work");
    CHECK(gpdm_dyn_work_init(&wb, &c.d, T, C, &err) == GPDM_OK, "work C");
    double *Xb = malloc(C * tq * sizeof *Xb), *gb = malloc(C * tq * sizeof *gb), Eb[64];
    for (int ch = 0; ch < C; ch++) make_traj(&c, 2 + ch, T, 0.02, &rs, Xb + ch * tq);
    double best1 = INFINITY, bestb = INFINITY;
    int ok = 1;
    for (int r = 0; r < 5; r++) {
        double t0 = now_s();
        ok &= gpdm_dyn_energy(&c.d, GPDM_DYN_JOINT, Xb, T, Eb, gb, &w1, &err) == GPDM_OK;
        best1 = fmin(best1, now_s() - t0);
    }
    for (int r = 0; r < 2; r++) {
        double t0 = now_s();
        ok &= gpdm_dyn_energy_batch(&c.d, GPDM_DYN_JOINT, Xb, C, T, Eb, gb, &wb, &err) == GPDM_OK;
        bestb = fmin(bestb, now_s() - t0);
    }
    CHECK(ok, "timing evaluations succeed: %s", err.msg);
    printf("timing (N_d=%d, q=3, T=%d, joint E+grad, min of runs): single %.2f ms; "
           "batch C=%d %.1f ms (%.2f ms/chain)\n",
           c.d.Nd, T, 1e3 * best1, C, 1e3 * bestb, 1e3 * bestb / C);
    gpdm_dyn_work_free(&w1);
    gpdm_dyn_work_free(&wb);
    free(Xb), free(gb);
    rcase_free(&c);
}

int main(void)
{
    test_fixture();
    test_fd();
    test_properties();
    test_timing();
    return test_summary();
}
