/* test_objective: the reference GPDM objective L and its gradient.
 *  (1) against fixtures/gpdm-objective-small.txt (Wang's reference code, lambda = 1 and 2):
 *      L and every gradient component to relative 1e-9 (|got-ref| <= 1e-9 (|ref| + 1));
 *  (2) against central finite differences on every parameter block, per component
 *      |ga-gn| / max(1,|ga|,|gn|) <= 1e-5 with h = 1e-6 max(1,|theta|), over many modes;
 *  (3) properties: lambda = 0 is the GP-LVM (checked against an independent naive value),
 *      the b1 c^2, b3/c^2, w c direction, the closed-form W update, clamping, error paths;
 *  and an informal timing of one eval+grad at N = 316, D = 50, q = 3. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/gpdm_io.h"
#include "model/gpdm_objective.h"
#include "test_util.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

/* ---- fixture ----------------------------------------------------------------------- */

#define FX_MAXC 4
typedef struct fx_case {
    double lambda, L;
    double *dX;            /* N x q column-major */
    double dlnb[3], dlna[4];
    int have_b[3], have_a[4];
} fx_case;

typedef struct fixture {
    int N, D, q, S;
    int starts[16];
    double b[3], a[4];
    double *w, *X, *Y;     /* X, Y column-major */
    int ncase;
    fx_case c[FX_MAXC];
} fixture;

static void fixture_free(fixture *f)
{
    free(f->w);
    free(f->X);
    free(f->Y);
    for (int i = 0; i < f->ncase; i++) free(f->c[i].dX);
    memset(f, 0, sizeof *f);
}

/* Reads "NAME rows cols" and then rows lines of cols numbers (row-major) into a new
 * column-major array. */
static double *read_matrix(gpdm_text *t, char *rest, int wr, int wc, const char *name)
{
    char *tok;
    long r, c;
    if (!(tok = gpdm_tok(&rest)) || !gpdm_parse_int(tok, &r) || !(tok = gpdm_tok(&rest)) ||
        !gpdm_parse_int(tok, &c) || r != wr || c != wc) {
        fprintf(stderr, "%s:%d: %s: bad shape\n", t->path, t->line, name);
        return NULL;
    }
    double *m = malloc((size_t)r * c * sizeof *m);
    for (long i = 0; i < r; i++) {
        char *ln = gpdm_text_next(t);
        for (long j = 0; j < c; j++) {
            if (!ln || !(tok = gpdm_tok(&ln)) || !gpdm_parse_double(tok, &m[IDX(i, j, r)])) {
                fprintf(stderr, "%s:%d: %s: bad row\n", t->path, t->line, name);
                free(m);
                return NULL;
            }
        }
    }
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
    static const char *bn[3] = {"b1", "b2", "b3"}, *an[4] = {"a1", "a2", "a3", "a4"};
    char *ln;
    int ok = 1;
    fx_case *cc = NULL;
    while (ok && (ln = gpdm_text_next(&t))) {
        char *p = ln, *key = gpdm_tok(&p), *tok;
        if (!key || key[0] == '#') continue;
        double v;
        long iv;
        if (!strcmp(key, "N") || !strcmp(key, "D") || !strcmp(key, "q")) {
            ok = (tok = gpdm_tok(&p)) && gpdm_parse_int(tok, &iv);
            *(key[0] == 'N' ? &f->N : key[0] == 'D' ? &f->D : &f->q) = (int)iv;
        } else if (!strcmp(key, "starts")) {
            while ((tok = gpdm_tok(&p)) && f->S < 16) {
                ok = ok && gpdm_parse_int(tok, &iv);
                f->starts[f->S++] = (int)iv;
            }
        } else if (!strcmp(key, "w")) {
            f->w = malloc((size_t)f->D * sizeof *f->w);
            for (int k = 0; k < f->D && ok; k++)
                ok = (tok = gpdm_tok(&p)) && gpdm_parse_double(tok, &f->w[k]);
        } else if (!strcmp(key, "X")) {
            ok = (f->X = read_matrix(&t, p, f->N, f->q, "X")) != NULL;
        } else if (!strcmp(key, "Y")) {
            ok = (f->Y = read_matrix(&t, p, f->N, f->D, "Y")) != NULL;
        } else if (!strcmp(key, "lambda")) {
            ok = f->ncase < FX_MAXC && (tok = gpdm_tok(&p)) && gpdm_parse_double(tok, &v);
            if (ok) {
                cc = &f->c[f->ncase++];
                cc->lambda = v;
            }
        } else if (!strcmp(key, "L") && cc) {
            ok = (tok = gpdm_tok(&p)) && gpdm_parse_double(tok, &cc->L);
        } else if (!strcmp(key, "dL_dX") && cc) {
            ok = (cc->dX = read_matrix(&t, p, f->N, f->q, "dL_dX")) != NULL;
        } else if (!strncmp(key, "dL_dln_", 7) && cc) {
            const char *h = key + 7;
            ok = (tok = gpdm_tok(&p)) && gpdm_parse_double(tok, &v);
            int found = 0;
            for (int j = 0; j < 3; j++)
                if (!strcmp(h, bn[j])) cc->dlnb[j] = v, cc->have_b[j] = 1, found = 1;
            for (int j = 0; j < 4; j++)
                if (!strcmp(h, an[j])) cc->dlna[j] = v, cc->have_a[j] = 1, found = 1;
            ok = ok && found;
        } else {
            int found = 0;
            ok = (tok = gpdm_tok(&p)) && gpdm_parse_double(tok, &v);
            for (int j = 0; j < 3; j++)
                if (!strcmp(key, bn[j])) f->b[j] = v, found = 1;
            for (int j = 0; j < 4; j++)
                if (!strcmp(key, an[j])) f->a[j] = v, found = 1;
            ok = ok && found;
        }
        if (!ok) fprintf(stderr, "%s:%d: cannot read '%s'\n", path, t.line, key);
    }
    gpdm_text_close(&t);
    if (ok && (!f->X || !f->Y || !f->w || f->S < 1 || f->ncase < 1)) ok = 0;
    for (int i = 0; ok && i < f->ncase; i++) ok = f->c[i].dX != NULL;
    if (!ok) fixture_free(f);
    return ok ? 0 : -1;
}

static void fixture_problem(const fixture *f, gpdm_obj_problem *p, double lambda,
                            gpdm_obj_wmode wm)
{
    gpdm_obj_problem_defaults(p);
    p->Y = f->Y;
    p->ldy = f->N;
    p->N = f->N;
    p->D = f->D;
    p->q = f->q;
    p->S = f->S;
    p->starts = f->starts;
    p->lambda = lambda;
    p->w_mode = wm;
    p->w = f->w;
    p->fix_b = 1u; /* the reference code holds b1 (implied anyway with W learned) */
    memcpy(p->a, f->a, sizeof f->a);
    memcpy(p->b, f->b, sizeof f->b);
    p->kappa2 = 1e6;
}

static void test_fixture(void)
{
    fixture f;
    const char *path = test_data("fixtures/gpdm-objective-small.txt");
    FILE *probe = fopen(path, "r"), *probe2 = fopen(test_data("cmu/07.asf"), "r");
    if (probe) fclose(probe);
    if (probe2) fclose(probe2);
    if (!probe && !probe2) { /* no data folder at all (GPDM_DATA_DIR unset): skip this part */
        printf("SKIP fixture part: no data folder at %s\n", test_data(""));
        return;
    }
    if (!CHECK(fixture_load(&f, path) == 0, "cannot load %s", path)) return;
    CHECK(f.ncase == 2 && f.c[0].lambda == 1.0 && f.c[1].lambda == 2.0,
          "fixture: expected lambda 1 and 2 cases, got %d", f.ncase);
    const double rtol = 1e-9;
    for (int ci = 0; ci < f.ncase; ci++) {
        const fx_case *c = &f.c[ci];
        /* W_FIXED: theta = [X; ln a1..a4; ln b2 ln b3], the fixture's gradient layout.
         * W_LEARN: the same, plus ln w (not in the fixture; checked by FD below). */
        for (int mode = 0; mode < 2; mode++) {
            gpdm_obj_problem p;
            fixture_problem(&f, &p, c->lambda, mode ? GPDM_OBJ_W_LEARN : GPDM_OBJ_W_FIXED);
            gpdm_obj_layout lay;
            gpdm_obj_layout_get(&p, &lay);
            CHECK(lay.n == (size_t)f.N * f.q + 6 + (mode ? (size_t)f.D : 0), "layout n %zu",
                  lay.n);
            double *theta = malloc(lay.n * sizeof *theta), *g = malloc(lay.n * sizeof *g);
            gpdm_err err = {0};
            CHECK(gpdm_obj_pack(&p, f.X, f.N, f.a, f.b, f.w, theta, &err) == 0, "pack");
            gpdm_obj_work w;
            CHECK(gpdm_obj_work_init(&w, &p, &err) == 0, "work init: %s", err.msg);
            double L = NAN;
            int st = gpdm_obj_eval(&p, theta, &L, g, &w, &err);
            CHECK(st == 0, "fixture eval: %s", err.msg);
            char what[96];
            snprintf(what, sizeof what, "fixture lambda=%g %s: L", c->lambda,
                     mode ? "W learned" : "W fixed");
            CHECK_CLOSE(L, c->L, rtol, rtol, what);
            double worst = 0.0;
            for (size_t i = 0; i < lay.nx; i++) {
                double e = fabs(g[i] - c->dX[i]) / (fabs(c->dX[i]) + 1.0);
                worst = fmax(worst, e);
                snprintf(what, sizeof what, "fixture lambda=%g dL/dX[%zu,%zu]", c->lambda,
                         i % (size_t)f.N, i / (size_t)f.N);
                CHECK_CLOSE(g[i], c->dX[i], rtol, rtol, what);
            }
            for (int j = 0; j < 4; j++) {
                if (!c->have_a[j]) continue;
                double e = fabs(g[lay.ia[j]] - c->dlna[j]) / (fabs(c->dlna[j]) + 1.0);
                worst = fmax(worst, e);
                snprintf(what, sizeof what, "fixture lambda=%g dL/dln a%d", c->lambda, j + 1);
                CHECK_CLOSE(g[lay.ia[j]], c->dlna[j], rtol, rtol, what);
            }
            int nb = 0;
            for (int j = 0; j < 3; j++) {
                if (!c->have_b[j]) continue;
                nb++;
                double e = fabs(g[lay.ib[j]] - c->dlnb[j]) / (fabs(c->dlnb[j]) + 1.0);
                worst = fmax(worst, e);
                snprintf(what, sizeof what, "fixture lambda=%g dL/dln b%d", c->lambda, j + 1);
                CHECK_CLOSE(g[lay.ib[j]], c->dlnb[j], rtol, rtol, what);
            }
            CHECK(nb == 2 && lay.ib[0] == -1, "fixture: b2, b3 expected, b1 held");
            printf("fixture lambda=%g (%s): L %.17g vs %.17g (rel %.2g); worst gradient "
                   "|got-ref|/(|ref|+1) %.2g over %zu components\n",
                   c->lambda, mode ? "W learned" : "W fixed", L, c->L,
                   fabs(L - c->L) / fabs(c->L), worst, lay.nx + 6);
            gpdm_obj_work_free(&w);
            gpdm_obj_work_free(&w); /* idempotent */
            free(theta);
            free(g);
        }
    }
    fixture_free(&f);
}

/* ---- random problems ---------------------------------------------------------------- */

typedef struct rcase {
    const char *name;
    int N, D, q, S;
    int starts[8];
    double lambda;         /* < 0: D/q */
    gpdm_obj_wmode wm;
    unsigned fix_a, fix_b;
    double clamp_ln_a3;    /* != 0: put ln a3 there (clamped region test) */
} rcase;

typedef struct rprob {
    gpdm_obj_problem p;
    double *Y, *X, *w, *theta;
    gpdm_obj_layout lay;
} rprob;

static void rprob_make(rprob *r, const rcase *c, uint64_t seed)
{
    uint64_t rng = seed;
    memset(r, 0, sizeof *r);
    gpdm_obj_problem *p = &r->p;
    gpdm_obj_problem_defaults(p);
    p->N = c->N;
    p->D = c->D;
    p->q = c->q;
    p->S = c->S;
    p->starts = c->starts;
    p->lambda = c->lambda < 0 ? (double)c->D / c->q : c->lambda;
    p->w_mode = c->wm;
    p->fix_a = c->fix_a;
    p->fix_b = c->fix_b;
    p->ldy = c->N + 2;
    r->Y = calloc((size_t)p->ldy * c->D, sizeof *r->Y);
    r->X = malloc((size_t)c->N * c->q * sizeof *r->X);
    r->w = malloc((size_t)c->D * sizeof *r->w);
    /* smooth-ish latent paths plus noise; Y a random smooth map of X plus noise */
    for (int d = 0; d < c->q; d++) {
        double ph = 3.0 * test_urand(&rng);
        for (int i = 0; i < c->N; i++)
            r->X[IDX(i, d, c->N)] = sin(0.35 * i * (d + 1) + ph) + 0.2 * test_urand(&rng);
    }
    for (int k = 0; k < c->D; k++) {
        double mean = 0.0;
        for (int i = 0; i < c->N; i++) {
            double s = 0.0;
            for (int d = 0; d < c->q; d++) s += test_urand(&rng) * r->X[IDX(i, d, c->N)];
            r->Y[IDX(i, k, p->ldy)] = sin(s + k) + 0.1 * test_urand(&rng);
            mean += r->Y[IDX(i, k, p->ldy)] / c->N;
        }
        for (int i = 0; i < c->N; i++) r->Y[IDX(i, k, p->ldy)] -= mean;
        r->w[k] = exp(0.5 * test_urand(&rng));
    }
    p->Y = r->Y;
    p->w = r->w;
    double a[4], b[3];
    for (int j = 0; j < 4; j++) a[j] = p->a[j] * exp(0.4 * test_urand(&rng));
    for (int j = 0; j < 3; j++) b[j] = p->b[j] * exp(0.4 * test_urand(&rng));
    /* held values differ from the defaults too */
    for (int j = 0; j < 4; j++)
        if (p->fix_a >> j & 1u) p->a[j] = a[j];
    for (int j = 1; j < 3; j++)
        if (p->fix_b >> j & 1u) p->b[j] = b[j];
    if (p->w_mode != GPDM_OBJ_W_LEARN && (p->fix_b & 1u)) p->b[0] = b[0];
    gpdm_obj_layout_get(p, &r->lay);
    r->theta = malloc(r->lay.n * sizeof *r->theta);
    int st = gpdm_obj_pack(p, r->X, c->N, a, b, r->w, r->theta, NULL);
    if (st) abort();
    if (c->clamp_ln_a3 != 0.0 && r->lay.ia[2] >= 0) r->theta[r->lay.ia[2]] = c->clamp_ln_a3;
}

static void rprob_free(rprob *r)
{
    free(r->Y);
    free(r->X);
    free(r->w);
    free(r->theta);
}

static const char *block_name(const gpdm_obj_layout *lay, size_t i, char *buf, size_t n)
{
    if (i < lay->nx) return "X";
    for (int j = 0; j < 4; j++)
        if (lay->ia[j] == (int)i) return snprintf(buf, n, "ln a%d", j + 1), buf;
    for (int j = 0; j < 3; j++)
        if (lay->ib[j] == (int)i) return snprintf(buf, n, "ln b%d", j + 1), buf;
    return "ln w";
}

static void test_fd(void)
{
    static const rcase cases[] = {
        {"q=2 S=1 lambda=1 W learned", 24, 6, 2, 1, {0}, 1.0, GPDM_OBJ_W_LEARN, 0, 0, 0},
        {"q=3 S=3 lambda=D/q W learned", 36, 7, 3, 3, {0, 10, 22}, -1, GPDM_OBJ_W_LEARN, 0, 0,
         0},
        {"q=1 S=1 lambda=1 W off", 20, 5, 1, 1, {0}, 1.0, GPDM_OBJ_W_OFF, 0, 0, 0},
        {"q=2 S=3 lambda=D/q W off, a held", 30, 8, 2, 3, {0, 12, 19}, -1, GPDM_OBJ_W_OFF,
         0xF, 0, 0},
        {"q=3 S=3 lambda=1 W fixed, b held", 33, 6, 3, 3, {0, 11, 20}, 1.0, GPDM_OBJ_W_FIXED,
         0, 0x7, 0},
        {"q=2 S=3 (one of 2 frames) lambda=1 W learned, a1 a3 b3 held", 28, 5, 2, 3,
         {0, 13, 15}, 1.0, GPDM_OBJ_W_LEARN, 0x5, 0x4, 0},
        {"q=1 S=3 lambda=D/q W off, a and b held", 25, 6, 1, 3, {0, 8, 17}, -1,
         GPDM_OBJ_W_OFF, 0xF, 0x7, 0},
        {"q=3 S=1 lambda=0 (GP-LVM) W learned", 22, 6, 3, 1, {0}, 0.0, GPDM_OBJ_W_LEARN, 0, 0,
         0},
        {"q=2 S=1 lambda=1 W fixed, ln a3 clamped", 26, 5, 2, 1, {0}, 1.0, GPDM_OBJ_W_FIXED,
         0, 0, -16.0},
        {"q=2 S=2 lambda=1 W learned, all pairs empty (2+2 frames)", 4, 5, 2, 2, {0, 2}, 1.0,
         GPDM_OBJ_W_LEARN, 0, 0, 0},
    };
    for (size_t ci = 0; ci < sizeof cases / sizeof *cases; ci++) {
        const rcase *c = &cases[ci];
        rprob r;
        rprob_make(&r, c, 1000 + ci);
        gpdm_obj_work w;
        gpdm_err err = {0};
        if (!CHECK(gpdm_obj_work_init(&w, &r.p, &err) == 0, "%s: %s", c->name, err.msg)) {
            rprob_free(&r);
            continue;
        }
        size_t n = r.lay.n;
        double *g = malloc(n * sizeof *g), *th = malloc(n * sizeof *th);
        double f0;
        int st = gpdm_obj_eval(&r.p, r.theta, &f0, g, &w, &err);
        CHECK(st == 0, "%s: eval %s", c->name, err.msg);
        /* value without gradient is the same */
        double f1 = NAN;
        CHECK(gpdm_obj_eval(&r.p, r.theta, &f1, NULL, &w, &err) == 0 && f1 == f0,
              "%s: f with and without gradient differ", c->name);
        memcpy(th, r.theta, n * sizeof *th);
        double worst = 0.0, wb[5] = {0, 0, 0, 0, 0}; /* X, a, b, w blocks */
        size_t iworst = 0;
        int nbad = 0;
        for (size_t i = 0; i < n; i++) {
            double hstep = 1e-6 * fmax(1.0, fabs(th[i]));
            double fp, fm, x0 = th[i];
            th[i] = x0 + hstep;
            int s1 = gpdm_obj_eval(&r.p, th, &fp, NULL, &w, NULL);
            th[i] = x0 - hstep;
            int s2 = gpdm_obj_eval(&r.p, th, &fm, NULL, &w, NULL);
            th[i] = x0;
            double gn = (fp - fm) / (2.0 * hstep);
            double e = (s1 || s2) ? INFINITY
                                  : fabs(g[i] - gn) / fmax(1.0, fmax(fabs(g[i]), fabs(gn)));
            int blk = i < r.lay.nx ? 0 : ((long)i >= r.lay.iw && r.lay.iw >= 0) ? 3 : 1;
            for (int j = 0; j < 3; j++)
                if (r.lay.ib[j] == (int)i) blk = 2;
            wb[blk] = fmax(wb[blk], e);
            if (e > worst) worst = e, iworst = i;
            if (!(e <= 1e-5) && nbad++ < 5) {
                char b[16];
                CHECK(0, "%s: FD component %zu (%s): analytic %.10g numeric %.10g err %.3g",
                      c->name, i, block_name(&r.lay, i, b, sizeof b), g[i], gn, e);
            }
        }
        CHECK(nbad == 0, "%s: %d gradient components off", c->name, nbad);
        char b[16];
        printf("FD %-58s n=%3zu worst %.2g (at %s) [X %.1e a %.1e b %.1e w %.1e]\n", c->name,
               n, worst, block_name(&r.lay, iworst, b, sizeof b), wb[0], wb[1], wb[2], wb[3]);
        if (c->clamp_ln_a3 != 0.0)
            CHECK(g[r.lay.ia[2]] == 0.0, "%s: clamped ln a3 has gradient %g", c->name,
                  g[r.lay.ia[2]]);
        free(g);
        free(th);
        gpdm_obj_work_free(&w);
        rprob_free(&r);
    }
}

/* ---- properties -------------------------------------------------------------------- */

/* GP-LVM value of the problem at theta, computed naively (own Cholesky, no LAPACK). */
static double naive_gplvm(const gpdm_obj_problem *p, const double *theta)
{
    int N = p->N, D = p->D, q = p->q;
    double a[4], b[3], *w = malloc((size_t)D * sizeof *w);
    gpdm_obj_unpack(p, theta, NULL, a, b, w);
    double *K = malloc((size_t)N * N * sizeof *K), *z = malloc((size_t)N * sizeof *z);
    for (int i = 0; i < N; i++)
        for (int j = 0; j < N; j++) {
            double r2 = 0.0;
            for (int d = 0; d < q; d++) {
                double df = theta[IDX(i, d, N)] - theta[IDX(j, d, N)];
                r2 += df * df;
            }
            K[IDX(i, j, N)] = b[0] * exp(-0.5 * b[1] * r2) + (i == j ? 1.0 / b[2] : 0.0);
        }
    for (int j = 0; j < N; j++) { /* in-place lower Cholesky */
        for (int k = 0; k < j; k++) K[IDX(j, j, N)] -= K[IDX(j, k, N)] * K[IDX(j, k, N)];
        K[IDX(j, j, N)] = sqrt(K[IDX(j, j, N)]);
        for (int i = j + 1; i < N; i++) {
            for (int k = 0; k < j; k++) K[IDX(i, j, N)] -= K[IDX(i, k, N)] * K[IDX(j, k, N)];
            K[IDX(i, j, N)] /= K[IDX(j, j, N)];
        }
    }
    double ld = 0.0, tr = 0.0;
    for (int i = 0; i < N; i++) ld += 2.0 * log(K[IDX(i, i, N)]);
    for (int k = 0; k < D; k++) { /* |L^-1 y_k|^2 w_k^2 */
        for (int i = 0; i < N; i++) {
            double s = p->Y[IDX(i, k, p->ldy)];
            for (int j = 0; j < i; j++) s -= K[IDX(i, j, N)] * z[j];
            z[i] = s / K[IDX(i, i, N)];
        }
        for (int i = 0; i < N; i++) tr += w[k] * w[k] * z[i] * z[i];
    }
    double kap = p->kappa2 > 0 ? p->kappa2 : 1e6, L = 0.5 * D * ld + 0.5 * tr;
    L += 0.5 * N * D * log(2.0 * 3.14159265358979323846);
    if (p->w_mode != GPDM_OBJ_W_OFF)
        for (int k = 0; k < D; k++)
            L += -N * log(w[k]) + w[k] * w[k] / (2.0 * kap) - log(2.0) +
                 0.5 * log(2.0 * 3.14159265358979323846 * kap);
    for (int j = 0; j < 4; j++) L += log(a[j]);
    for (int j = 0; j < 3; j++) L += log(b[j]);
    free(K);
    free(z);
    free(w);
    return L;
}

static void test_properties(void)
{
    static const rcase base = {"props", 30, 6, 2, 3, {0, 9, 20}, 1.0, GPDM_OBJ_W_FIXED, 0, 0,
                               0};
    rprob r;
    rprob_make(&r, &base, 77);
    gpdm_obj_work w;
    gpdm_err err = {0};
    if (!CHECK(gpdm_obj_work_init(&w, &r.p, &err) == 0, "props init: %s", err.msg)) return;
    gpdm_obj_terms t1, t0;
    double f1;
    CHECK(gpdm_obj_terms_eval(&r.p, r.theta, &t1, &w, &err) == 0, "terms: %s", err.msg);
    CHECK(gpdm_obj_eval(&r.p, r.theta, &f1, NULL, &w, &err) == 0, "eval");
    CHECK_CLOSE(t1.total, f1, 0, 0, "terms total == eval f");
    double sum = t1.y_logdet + t1.y_trace + t1.w_logdet + t1.w_prior + t1.x_logdet +
                 t1.x_trace + t1.x_start + t1.hyp_a + t1.hyp_b + t1.constant;
    CHECK_CLOSE(sum, f1, 1e-14, 0, "sum of terms");
    CHECK(t1.Nd == 30 - 6 && t1.x_logdet != 0 && t1.x_start > 0, "dynamics terms present");
    printf("terms (N=30 D=6 q=2 S=3 lambda=1): D/2ln|K_Y| %.6g  tr/2 %.6g  -Nln|W| %.6g  "
           "Wprior %.3g  q/2ln|K_X| %.6g  trX/2 %.6g  start %.6g  ln a %.4g  ln b %.4g  "
           "const %.6g  total %.10g\n",
           t1.y_logdet, t1.y_trace, t1.w_logdet, t1.w_prior, t1.x_logdet, t1.x_trace,
           t1.x_start, t1.hyp_a, t1.hyp_b, t1.constant, t1.total);

    /* lambda = 0: dynamics terms vanish; L = the GP-LVM value (naive, independent) */
    r.p.lambda = 0.0;
    CHECK(gpdm_obj_terms_eval(&r.p, r.theta, &t0, &w, &err) == 0, "lambda 0 terms");
    CHECK(t0.x_logdet == 0 && t0.x_trace == 0 && t0.x_start == 0, "lambda 0: dynamics terms");
    CHECK_CLOSE(t0.y_logdet + t0.y_trace, t1.y_logdet + t1.y_trace, 1e-15, 0,
                "lambda does not touch K_Y terms");
    double gl = naive_gplvm(&r.p, r.theta);
    CHECK_CLOSE(t0.total, gl, 1e-12, 0, "lambda 0 == naive GP-LVM value");
    printf("lambda=0: L %.15g, naive GP-LVM %.15g\n", t0.total, gl);
    /* and L(lambda) is affine in lambda with slope = the dynamics terms at lambda 1 */
    r.p.lambda = 2.5;
    double f25;
    CHECK(gpdm_obj_eval(&r.p, r.theta, &f25, NULL, &w, &err) == 0, "lambda 2.5");
    double dyn1 = t1.x_logdet + t1.x_trace + t1.x_start +
                  (24 * 2 * 0.5 + 3 * 2) * log(2.0 * 3.14159265358979323846);
    CHECK_CLOSE(f25, t0.total + 2.5 * dyn1, 1e-12, 0, "L affine in lambda");
    r.p.lambda = 1.0;
    /* W_OFF drops the W terms */
    r.p.w_mode = GPDM_OBJ_W_OFF;
    gpdm_obj_terms toff;
    CHECK(gpdm_obj_terms_eval(&r.p, r.theta, &toff, &w, &err) == 0, "W off");
    CHECK(toff.w_logdet == 0 && toff.w_prior == 0, "W off: no W terms");
    r.p.w_mode = GPDM_OBJ_W_FIXED;

    /* scaling direction: b1 c^2, b3 / c^2, w c leaves L unchanged apart from the W prior,
     * which changes by (c^2 - 1) sum w^2 / (2 kappa^2) */
    {
        double a[4], b[3], *ws = malloc((size_t)r.p.D * sizeof *ws), *th2 =
                                     malloc(r.lay.n * sizeof *th2);
        gpdm_obj_unpack(&r.p, r.theta, NULL, a, b, NULL);
        double worst = 0.0;
        for (int trial = 0; trial < 3; trial++) {
            double c = trial == 0 ? 1.7 : trial == 1 ? 0.45 : 3.0, s2 = 0.0;
            for (int k = 0; k < r.p.D; k++) ws[k] = r.w[k] * c, s2 += r.w[k] * r.w[k];
            double b2[3] = {b[0] * c * c, b[1], b[2] / (c * c)};
            gpdm_obj_problem p2 = r.p;
            p2.w = ws;
            CHECK(gpdm_obj_pack(&p2, r.X, r.p.N, a, b2, NULL, th2, NULL) == 0, "pack");
            double fc;
            CHECK(gpdm_obj_eval(&p2, th2, &fc, NULL, &w, &err) == 0, "scaled eval");
            double expect = f1 + (c * c - 1.0) * s2 / (2.0 * 1e6);
            worst = fmax(worst, fabs(fc - expect) / fabs(f1));
            CHECK_CLOSE(fc, expect, 1e-11, 0, "scaling invariance (W fixed)");
            /* same through W_LEARN (b1 held at c^2 b1; ln w in theta) */
            gpdm_obj_problem p3 = r.p;
            p3.w_mode = GPDM_OBJ_W_LEARN;
            p3.b[0] = b2[0];
            gpdm_obj_work w3;
            CHECK(gpdm_obj_work_init(&w3, &p3, &err) == 0, "w3");
            size_t n3 = gpdm_obj_nparams(&p3);
            double *th3 = malloc(n3 * sizeof *th3);
            CHECK(gpdm_obj_pack(&p3, r.X, r.p.N, a, b2, ws, th3, NULL) == 0, "pack3");
            double fl;
            CHECK(gpdm_obj_eval(&p3, th3, &fl, NULL, &w3, &err) == 0, "learn eval");
            CHECK_CLOSE(fl, expect, 1e-11, 0, "scaling invariance (W learned)");
            free(th3);
            gpdm_obj_work_free(&w3);
        }
        printf("scaling direction b1 c^2, b3/c^2, w c (c = 1.7, 0.45, 3): worst relative "
               "deviation %.2g\n", worst);
        free(ws);
        free(th2);
    }

    /* closed-form W: at w = gpdm_obj_w_update, dL/dln w = 0 and L is not larger */
    {
        double *wn = malloc((size_t)r.p.D * sizeof *wn);
        CHECK(gpdm_obj_w_update(&r.p, r.theta, wn, &w, &err) == 0, "w update: %s", err.msg);
        gpdm_obj_problem p3 = r.p;
        p3.w_mode = GPDM_OBJ_W_LEARN;
        double a[4], b[3];
        gpdm_obj_unpack(&r.p, r.theta, NULL, a, b, NULL);
        p3.b[0] = b[0];
        gpdm_obj_work w3;
        CHECK(gpdm_obj_work_init(&w3, &p3, &err) == 0, "w3");
        size_t n3 = gpdm_obj_nparams(&p3);
        gpdm_obj_layout l3;
        gpdm_obj_layout_get(&p3, &l3);
        double *th3 = malloc(n3 * sizeof *th3), *g3 = malloc(n3 * sizeof *g3);
        CHECK(gpdm_obj_pack(&p3, r.X, r.p.N, a, b, wn, th3, NULL) == 0, "pack w");
        double fw, gmax = 0.0;
        CHECK(gpdm_obj_eval(&p3, th3, &fw, g3, &w3, &err) == 0, "eval at w update");
        for (int k = 0; k < r.p.D; k++) gmax = fmax(gmax, fabs(g3[l3.iw + k]));
        CHECK(gmax <= 1e-9 * r.p.N, "dL/dln w at closed-form W: %.3g", gmax);
        CHECK(fw <= f1, "L after W update %.10g > before %.10g", fw, f1);
        printf("closed-form W update: L %.10g -> %.10g, max |dL/dln w| after %.2g\n", f1, fw,
               gmax);
        free(th3);
        free(g3);
        free(wn);
        gpdm_obj_work_free(&w3);
    }

    /* error paths: never NaN, named statuses */
    {
        double *th = malloc(r.lay.n * sizeof *th), f = 123.0;
        memcpy(th, r.theta, r.lay.n * sizeof *th);
        th[5] = NAN;
        CHECK(gpdm_obj_eval(&r.p, th, &f, NULL, &w, &err) == GPDM_ERR_NUMERIC, "NaN theta");
        th[5] = r.theta[5];
        th[r.lay.ia[0]] = INFINITY;
        CHECK(gpdm_obj_eval(&r.p, th, &f, NULL, &w, NULL) == GPDM_ERR_NUMERIC, "Inf theta");
        th[r.lay.ia[0]] = 800.0; /* exp overflows: clamped to 1e6, finite result */
        CHECK(gpdm_obj_eval(&r.p, th, &f, NULL, &w, NULL) == 0 && isfinite(f),
              "huge ln a1 not clamped");
        free(th);
        gpdm_obj_problem bad = r.p;
        static const int st1[] = {0, 9, 10};
        bad.starts = st1; /* a 1-frame sequence */
        gpdm_err_clear(&err);
        CHECK(gpdm_obj_eval(&bad, r.theta, &f, NULL, &w, &err) == GPDM_ERR_INVALID,
              "1-frame sequence accepted");
        printf("1-frame sequence: %s\n", err.msg);
        bad = r.p;
        bad.lambda = -1.0;
        CHECK(gpdm_obj_eval(&bad, r.theta, &f, NULL, &w, NULL) == GPDM_ERR_INVALID, "lambda<0");
        bad = r.p;
        bad.D = 5;
        CHECK(gpdm_obj_eval(&bad, r.theta, &f, NULL, &w, NULL) == GPDM_ERR_INVALID,
              "work of another size accepted");
        bad = r.p;
        bad.fix_a = 0xF;
        bad.a[2] = 0.0;
        CHECK(gpdm_obj_problem_check(&bad, NULL) == GPDM_ERR_INVALID, "held a3 = 0 accepted");
        /* identical latent points with maximal b1, minimal noise: either a jittered value
         * or NUMERIC, never NaN */
        double *th2 = malloc(r.lay.n * sizeof *th2);
        memcpy(th2, r.theta, r.lay.n * sizeof *th2);
        for (size_t i = 0; i < r.lay.nx; i++) th2[i] = 0.25;
        th2[r.lay.ib[0]] = log(1e6);
        th2[r.lay.ib[2]] = log(1e6);
        f = NAN;
        int st = gpdm_obj_eval(&r.p, th2, &f, NULL, &w, &err);
        CHECK((st == 0 && isfinite(f)) || st == GPDM_ERR_NUMERIC,
              "degenerate X: status %d f %g", st, f);
        printf("degenerate X, b1 = b3 = 1e6: status %d, L %g, jitter K_Y %g K_X %g\n", st, f,
               w.jitter_y, w.jitter_x);
        /* overflowing latent values: K_X has Inf entries -> NUMERIC, not NaN */
        for (size_t i = 0; i < r.lay.nx; i++) th2[i] = 1e160 * (1.0 + (double)i / r.lay.nx);
        th2[r.lay.ib[0]] = r.theta[r.lay.ib[0]];
        th2[r.lay.ib[2]] = r.theta[r.lay.ib[2]];
        gpdm_err_clear(&err);
        st = gpdm_obj_eval(&r.p, th2, &f, NULL, &w, &err);
        CHECK(st == GPDM_ERR_NUMERIC, "overflowing X: status %d", st);
        printf("overflowing X: %s\n", err.msg);
        free(th2);
    }
    gpdm_obj_work_free(&w);
    rprob_free(&r);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void test_timing(void)
{
    static const rcase big = {"timing", 316, 50, 3, 1, {0}, 1.0, GPDM_OBJ_W_LEARN, 0, 0, 0};
    rprob r;
    rprob_make(&r, &big, 5);
    gpdm_obj_work w;
    gpdm_err err = {0};
    if (!CHECK(gpdm_obj_work_init(&w, &r.p, &err) == 0, "timing init")) return;
    double *g = malloc(r.lay.n * sizeof *g), f = 0.0, best = INFINITY, tot = 0.0;
    int reps = 10;
    for (int i = 0; i < reps; i++) {
        double t0 = now_s();
        int st = gpdm_obj_eval(&r.p, r.theta, &f, g, &w, &err);
        double dt = now_s() - t0;
        CHECK(st == 0, "timing eval: %s", err.msg);
        best = fmin(best, dt);
        tot += dt;
    }
    printf("timing N=316 D=50 q=3 (informal): eval+grad min %.2f ms, mean %.2f ms over %d; "
           "workspace %.2f MB\n",
           1e3 * best, 1e3 * tot / reps, reps, gpdm_obj_work_size(&r.p) * 8.0 / 1048576.0);
    free(g);
    gpdm_obj_work_free(&w);
    rprob_free(&r);
}

int main(void)
{
    test_fixture();
    test_fd();
    test_properties();
    test_timing();
    return test_summary();
}
