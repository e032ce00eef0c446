/* bench_energy: gradient evaluations per second of the GPDM trajectory energy E (spec
 * section 3) for C chains at once, reference (gpdm_dyn_energy_batch, CBLAS/LAPACKE on the
 * host) vs OpenCL provider (gen_cl.h), side by side in one run.
 *
 *   bench_energy [--C 64,256,1024] [--T 120] [--N 316] [--q 3] [--mode joint|markov]
 *                [--reps 5] [--warmup 1] [--gemm p8,v8x16,tiled] [--tiles 16:4,32:8]
 *                [--wg 64] [--no-ref]
 *                [--device SPEC] [--seed 1] [--model FILE [--inducing 50,100]]
 *
 * Model: synthetic, of the size of CMU 07_01 (N = 316 frames, one sequence, N_d = 314,
 * q = 3): smooth random latents (three sinusoids per coordinate, a walk cycle's shape) and
 * hyperparameters a = (1, 1, 0.1, 1000) (a4 = 1000: the small dynamics noise that learned
 * B-GPDM models have). Timings do not depend on the values. Chains: the mean prediction
 * from a training frame pair per chain plus noise of 0.02.
 *
 * Per C: --warmup untimed evaluations, then --reps timed ones; the median wall time of one
 * evaluation (E and gradient of all C chains). The reference gets fewer repeats at large C
 * (max(1, reps * 64 / C)) because it takes seconds there. Then one more profiled set of
 * evaluations of the OpenCL provider gives per-stage device times (CL profiling events,
 * mean per evaluation). Variants, measured in the same run: --gemm names the product kernel
 * (GPDM_GEN_GEMM, gen_cl.h: p8 = gpdm_gemm_p8, A packed in 8-row panels, 8 x 6 double8
 * blocks, the CPU default; p8xNB = 8 x NB; v8 = gpdm_gemm_v8, A as stored, 8 x 8 blocks;
 * v8x16 = 8 x 16 - these four with the one-work-item-per-column CPU forms of the other
 * steps -; tiled = gpdm_gemm_batched, local-memory tiles with one work-item per (row, 4
 * columns) of a tile, with the work-group forms of the other steps, as on a GPU), --tiles
 * the tiled kernel's TS:WPT.
 *
 * FLOP count: gpdm_gen_cl_flops (gen_cl.h documents the formula); the same nominal count
 * is used for both sides. The dominant product is the two triangular products with L^-1
 * (V = L^-1 K_*, P = L^-T V): nominally 2 N_d^2 C (T-2) flops together (each touches half
 * of L^-1), the same count as one dense K_X^-1 K_*. Its GFLOP/s comes from its own stage
 * time. The ceiling is cblas_dgemm (OpenBLAS, the library's thread setting) on 1024^3
 * measured in the same run, and "frac" is achieved / ceiling.
 *
 * SPARSE PREDICTOR (gen_pred.h; docs/sparse.md "Sampling from a sparse model"): --model FILE
 * takes a learned model instead of the synthetic one (its X, sequences and a; the chains from
 * its training frames), and --inducing M,... adds, after the exact predictor's rows, the same
 * rows for the model's sparse predictor (DTC, M inducing pairs; FITC with the model's kind
 * when it was learned so) with the energy's error against the exact one, at the model's
 * training path (frames 0 .. T-1 of its first sequence: a trajectory of the typical set) and
 * at the timed trajectories (max over chains of |E_sparse - E_exact| / |E_exact|; their noise
 * of 0.02 puts them far outside the typical set of a model with a small dynamics noise).
 * Every predictor's rows count its own N_d (= m for the sparse one) in the FLOP figures. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench_util.h"
#include "cl/cl_util.h"
#include "cl/gen_cl.h"
#include "gen/gen_dyn.h"
#include "gen/gen_pred.h"
#include "model/model_io.h"

static int parse_list(const char *v, int *out, int max)
{
    int n = 0;
    while (v && *v && n < max) {
        char *end;
        long x = strtol(v, &end, 10);
        if (end == v || x < 1) return -1;
        out[n++] = (int)x;
        v = *end == ',' ? end + 1 : end;
        if (*end && *end != ',') return -1;
    }
    return n;
}

static double median_of(double *s, int n)
{
    gpdm_bench_stats st;
    gpdm_bench_stats_compute(s, n, &st);
    return st.median;
}


/* What one batch evaluation needs (the trajectories, shared by every predictor). */
typedef struct batch {
    int C, T, q, n, reps, warm;
    gpdm_dyn_mode mode;
    double *Xh, *st, *x, *g, *E; /* C x T x q, C x 2 x q, C x n, C x T x q, C */
    double peak;                 /* the dgemm ceiling, GFLOP/s */
} batch;

/* The reference rows of predictor dyn (label): median time, evals/s, GFLOP/s; E into b->E. */
static int run_ref(const gpdm_dyn *dyn, const char *label, batch *b)
{
    gpdm_err err = {0};
    gpdm_dyn_work w;
    if (gpdm_dyn_work_init(&w, dyn, b->T, b->C, &err)) {
        fprintf(stderr, "bench_energy: %s\n", err.msg);
        return 1;
    }
    const double fl = gpdm_gen_cl_flops(dyn->Nd, b->q, b->T, b->C, b->mode);
    double samples[64];
    int rr = b->reps * 64 / b->C;
    if (rr < 1) rr = 1;
    if (rr > 64) rr = 64;
    for (int i = 0; i < (b->warm > 0 ? 1 : 0); i++)
        gpdm_dyn_energy_batch(dyn, b->mode, b->Xh, b->C, b->T, b->E, b->g, &w, NULL);
    for (int i = 0; i < rr; i++) {
        double t0 = gpdm_bench_now();
        gpdm_dyn_energy_batch(dyn, b->mode, b->Xh, b->C, b->T, b->E, b->g, &w, NULL);
        samples[i] = gpdm_bench_now() - t0;
    }
    double md = median_of(samples, rr);
    printf("%-22s median %9.4f s  %8.2f evals/s  %7.2f GFLOP/s  frac %.3f  (%d reps)\n", label, md,
           1.0 / md, 1e-9 * fl / md, 1e-9 * fl / md / b->peak, rr);
    gpdm_dyn_work_free(&w);
    return 0;
}

/* The OpenCL rows of predictor dyn, one per product-kernel variant (vl, nv), each with its
 * per-stage device times; label prefixes the rows' names. */
static void run_cl(gpdm_cl_ctx *ctx, const gpdm_dyn *dyn, const char *label, char (*vl)[24], int nv,
                   batch *b)
{
    gpdm_err err = {0};
    const int C = b->C, T = b->T, reps = b->reps, warm = b->warm;
    const double fl = gpdm_gen_cl_flops(dyn->Nd, b->q, T, C, b->mode);
    const double fl_prod = 2.0 * dyn->Nd * (double)dyn->Nd * C * (T - 2), peak = b->peak;
    double samples[64];
    double *x = b->x, *E = b->E, *g = b->g;
    for (int vi = 0; vi < nv; vi++) {
        char *tok = vl[vi], kk[16];
        char *sl = strchr(tok, '/');
        snprintf(kk, sizeof kk, "%.*s", (int)(sl - tok), tok);
        setenv("GPDM_GEN_GEMM", kk, 1);
        setenv("GPDM_CL_GEMM", sl + 1, 1);
        gpdm_cl_energy p;
        double t0 = gpdm_bench_now();
        if (gpdm_gen_cl_energy_create(ctx, dyn, T, C, b->mode, b->st, &p, &err)) {
            fprintf(stderr, "bench_energy: create (tile %s): %s\n", tok, err.msg);
            continue;
        }
        double tc = gpdm_bench_now() - t0;
        int rr = reps > 64 ? 64 : reps;
        for (int i = 0; i < warm; i++) gpdm_gen_cl_energy_eval(&p, x, E, g, NULL);
        for (int i = 0; i < rr; i++) {
            t0 = gpdm_bench_now();
            gpdm_gen_cl_energy_eval(&p, x, E, g, NULL);
            samples[i] = gpdm_bench_now() - t0;
        }
        double md = median_of(samples, rr);
        char name[96];
        snprintf(name, sizeof name, "%s%.30s", label, tok);
        printf("%-22s median %9.4f s  %8.2f evals/s  %7.2f GFLOP/s  frac %.3f  (%d reps, "
               "create %.2f s; %s)\n",
               name, md, 1.0 / md, 1e-9 * fl / md, 1e-9 * fl / md / peak, rr, tc,
               gpdm_gen_cl_energy_config(&p));
        /* profiled evaluations: per-stage device times */
        gpdm_gen_cl_energy_profile(&p, 1);
        int pr = rr < 3 ? rr : 3;
        for (int i = 0; i < pr; i++) gpdm_gen_cl_energy_eval(&p, x, E, g, NULL);
        gpdm_gen_cl_stage sg[GPDM_GEN_CL_STAGES];
        long ne = gpdm_gen_cl_energy_stages(&p, sg);
        double tot = 0.0;
        for (int s = 0; s < GPDM_GEN_CL_STAGES; s++) tot += sg[s].ms;
        for (int s = 0; s < GPDM_GEN_CL_STAGES; s++) {
            if (!sg[s].count) continue;
            double ms = sg[s].ms / (double)ne;
            printf("    %-24s %10.2f ms  %5.1f %%", sg[s].name, ms, 100.0 * sg[s].ms / tot);
            if (!strncmp(sg[s].name, "gemm", 4))
                printf("   %.2f GFLOP/s = %.3f of dgemm", 1e-6 * fl_prod / ms,
                       1e-6 * fl_prod / ms / peak);
            printf("\n");
        }
        gpdm_cl_energy_free(&p);
    }
}

/* E of the training path of model m (frames 0 .. T-1, frame-major) under dyn; NAN when it
 * does not fit in the first sequence or fails. */
static double path_energy(const gpdm_dyn *dyn, const gpdm_model *m, int T, gpdm_dyn_mode mode)
{
    if (m->starts[1] < T) return NAN;
    const int q = m->q;
    double *X = malloc((size_t)T * q * sizeof *X), E = NAN;
    for (int t = 0; t < T; t++)
        for (int k = 0; k < q; k++) X[(size_t)t * q + k] = m->X[t + (size_t)k * m->N];
    gpdm_dyn_work w;
    if (!gpdm_dyn_work_init(&w, dyn, T, 1, NULL) &&
        gpdm_dyn_energy(dyn, mode, X, T, &E, NULL, &w, NULL))
        E = NAN;
    gpdm_dyn_work_free(&w);
    free(X);
    return E;
}

/* The product-kernel variants of --gemm x --tiles (the tile only matters for "tiled") into
 * vl; returns their number. */
static int cl_variants(const char *kerns, const char *tiles, char (*vl)[24])
{
    int nv = 0;
    char kl[256], tl[256], *sk, *st2;
    snprintf(kl, sizeof kl, "%s", kerns);
    for (char *kk = strtok_r(kl, ",", &sk); kk; kk = strtok_r(NULL, ",", &sk)) {
        snprintf(tl, sizeof tl, "%s", tiles);
        for (char *tt = strtok_r(tl, ",", &st2); tt && nv < 64; tt = strtok_r(NULL, ",", &st2)) {
            snprintf(vl[nv++], sizeof vl[0], "%.6s/%.8s", kk, tt);
            if (strcmp(kk, "tiled")) break;
        }
    }
    return nv;
}

/* The latents the chains start from: the model file's (model loaded into *m), else the
 * synthetic walk (a set). Returns X (borrowed from *m, or allocated into *own). */
static const double *bench_latents(const char *path, gpdm_model *m, int *N, int q, double a[4],
                                   unsigned long long *seed, double **own, gpdm_err *err)
{
    if (path) {
        if (gpdm_model_io_load(path, m, err)) return NULL;
        *N = m->N;
        memcpy(a, m->a, 4 * sizeof *a);
        return m->X;
    }
    *own = malloc((size_t)*N * q * sizeof **own);
    gpdm_bench_walk_latents(*own, *N, q, seed);
    const double syn[4] = {1.0, 1.0, 0.1, 1000.0};
    memcpy(a, syn, 4 * sizeof *a);
    return *own;
}

int main(int argc, char **argv)
{
    int Cs[8] = {64, 256, 1024}, nC = 3, T = 120, N = 316, q = 3, reps = 5, warm = 1, ref = 1;
    int Ms[8], nM = 0;
    unsigned long long seed = 1;
    const char *device = NULL, *tiles = "16:4", *wg = NULL, *kerns = "p8,v8x16,tiled";
    const char *model_path = NULL;
    gpdm_dyn_mode mode = GPDM_DYN_JOINT;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        int used = 1;
        if (!strcmp(a, "--C") && v) {
            if ((nC = parse_list(v, Cs, 8)) < 1) goto usage;
        } else if (!strcmp(a, "--T") && v) {
            T = atoi(v);
        } else if (!strcmp(a, "--N") && v) {
            N = atoi(v);
        } else if (!strcmp(a, "--q") && v) {
            q = atoi(v);
        } else if (!strcmp(a, "--reps") && v) {
            reps = atoi(v);
        } else if (!strcmp(a, "--warmup") && v) {
            warm = atoi(v);
        } else if (!strcmp(a, "--tiles") && v) {
            tiles = v;
        } else if (!strcmp(a, "--gemm") && v) {
            kerns = v;
        } else if (!strcmp(a, "--wg") && v) {
            wg = v;
        } else if (!strcmp(a, "--device") && v) {
            device = v;
        } else if (!strcmp(a, "--seed") && v) {
            seed = strtoull(v, NULL, 10);
        } else if (!strcmp(a, "--model") && v) {
            model_path = v;
        } else if (!strcmp(a, "--inducing") && v) {
            if ((nM = parse_list(v, Ms, 8)) < 1) goto usage;
        } else if (!strcmp(a, "--mode") && v) {
            if (!strcmp(v, "joint"))
                mode = GPDM_DYN_JOINT;
            else if (!strcmp(v, "markov"))
                mode = GPDM_DYN_MARKOV;
            else
                goto usage;
        } else if (!strcmp(a, "--no-ref")) {
            ref = 0;
            used = 0;
        } else {
            goto usage;
        }
        i += used;
    }
    if (T < 3 || N < 10 || q < 1 || q > 8 || reps < 1 || warm < 0 || (nM && !model_path))
        goto usage;
    if (wg) setenv("GPDM_GEN_WG", wg, 1);

    /* model: the exact predictor, and the sparse ones of --inducing */
    gpdm_model model;
    gpdm_model_init(&model);
    gpdm_err err = {0};
    double *own = NULL, a[4];
    const double *X = bench_latents(model_path, &model, &N, q, a, &seed, &own, &err);
    if (X && model_path) q = model.q;
    gpdm_dyn dyn, sp[8];
    memset(sp, 0, sizeof sp);
    gpdm_sparse_kind kinds[8];
    const int starts0 = 0;
    if (!X || gpdm_dyn_init(&dyn, X, N, q, N, model_path ? model.starts : &starts0,
                            model_path ? model.S : 1, a, &err)) {
        fprintf(stderr, "bench_energy: %s\n", err.msg);
        return 1;
    }
    for (int k = 0; k < nM; k++) {
        gpdm_gen_pred_opts po;
        gpdm_gen_pred_opts_init(&po);
        po.form = GPDM_GEN_PRED_SPARSE;
        po.inducing = Ms[k];
        gpdm_gen_pred_choice pc;
        if (gpdm_gen_pred_resolve(&model, &po, &pc, &err) ||
            gpdm_gen_pred_build(&model, &pc, &sp[k], NULL, &err)) {
            fprintf(stderr, "bench_energy: --inducing %d: %s\n", Ms[k], err.msg);
            return 1;
        }
        kinds[k] = pc.o.kind;
    }
    gpdm_cl_ctx ctx = {0};
    if (gpdm_cl_ctx_init(&ctx, device, &err)) {
        fprintf(stderr, "bench_energy: %s\n", err.msg);
        return 1;
    }
    gpdm_bench_banner(stdout, ctx.info.name);
    const double peak = gpdm_bench_dgemm_gflops(1024, 3);
    if (model_path)
        printf("# model: %s N=%d (N_d=%d) q=%d S=%d, a = (%.4g, %.4g, %.4g, %.4g), jitter %.3g; "
               "T=%d, mode %s\n",
               model_path, N, dyn.Nd, q, model.S, a[0], a[1], a[2], a[3], dyn.jitter, T,
               mode == GPDM_DYN_JOINT ? "joint" : "markov");
    else
        printf("# model: synthetic smooth latents N=%d (N_d=%d) q=%d, a = (1, 1, 0.1, 1000), "
               "jitter %.3g; T=%d, mode %s\n",
               N, dyn.Nd, q, dyn.jitter, T, mode == GPDM_DYN_JOINT ? "joint" : "markov");
    const double Ep = nM ? path_energy(&dyn, &model, T, mode) : NAN;
    for (int k = 0; k < nM; k++)
        printf("# sparse predictor %d: %s, M %d inducing pairs of %d; at the training path "
               "(frames 0..%d) |E_sparse - E_exact| / |E_exact| = %.3g\n",
               k + 1, gpdm_sparse_kind_name(kinds[k]), sp[k].Nd, dyn.Nd, T - 1,
               fabs(path_energy(&sp[k], &model, T, mode) - Ep) / fabs(Ep));
    printf("# ceiling: cblas_dgemm 1024^3 = %.1f GFLOP/s\n", peak);

    char vl[64][24];
    const int nv = cl_variants(kerns, tiles, vl);
    const int n = (T - 2) * q;
    const size_t tq = (size_t)T * q;
    for (int ci = 0; ci < nC; ci++) {
        const int C = Cs[ci];
        batch b = {C, T, q, n, reps, warm, mode, NULL, NULL, NULL, NULL, NULL, peak};
        b.Xh = malloc(C * tq * sizeof *b.Xh), b.st = malloc((size_t)C * 2 * q * sizeof *b.st);
        b.x = malloc((size_t)C * n * sizeof *b.x), b.g = malloc(C * tq * sizeof *b.g);
        b.E = malloc(C * sizeof *b.E);
        double *E0 = malloc(C * sizeof *E0);
        for (int c = 0; c < C; c++) {
            int f0 = (7 * c) % (N - 2);
            if (model_path) /* K, K + 1 in one sequence */
                for (int s = 1; s <= model.S; s++)
                    if (f0 + 1 == model.starts[s]) f0--;
            double *Xc = b.Xh + c * tq;
            double x1[8], x2[8];
            for (int k = 0; k < q; k++) x1[k] = X[f0 + (size_t)k * N], x2[k] = X[f0 + 1 + (size_t)k * N];
            gpdm_dyn_mean(&dyn, x1, x2, T, Xc, NULL, NULL, NULL);
            for (size_t i = 2 * (size_t)q; i < tq; i++) Xc[i] += 0.02 * gpdm_bench_urand(&seed);
            memcpy(b.st + (size_t)c * 2 * q, Xc, 2 * (size_t)q * sizeof *Xc);
            memcpy(b.x + (size_t)c * n, Xc + 2 * q, (size_t)n * sizeof *b.x);
        }
        printf("\n== C = %d chains x T = %d (C(T-2) = %d columns): %.3g GFLOP per evaluation, "
               "dominant product %.3g GFLOP\n",
               C, T, C * (T - 2), 1e-9 * gpdm_gen_cl_flops(dyn.Nd, q, T, C, mode),
               1e-9 * 2.0 * dyn.Nd * (double)dyn.Nd * C * (T - 2));
        if ((ref || nM) && run_ref(&dyn, "reference", &b)) return 1;
        if (nM) memcpy(E0, b.E, C * sizeof *E0);
        run_cl(&ctx, &dyn, "opencl ", vl, nv, &b);
        for (int k = 0; k < nM; k++) {
            char lab[32];
            snprintf(lab, sizeof lab, "sparse %d ref", sp[k].Nd);
            if (run_ref(&sp[k], lab, &b)) return 1;
            double worst = 0;
            for (int c = 0; c < C; c++) {
                const double e = fabs(b.E[c] - E0[c]) / fabs(E0[c]);
                if (!(e <= worst)) worst = e; /* NaN / Inf count as the worst */
            }
            printf("    energy error vs exact: max over chains |E_sparse - E_exact| / |E_exact| = "
                   "%.3g\n",
                   worst);
            snprintf(lab, sizeof lab, "sparse %d ", sp[k].Nd);
            run_cl(&ctx, &sp[k], lab, vl, nv, &b);
        }
        free(b.Xh), free(b.st), free(b.x), free(b.g), free(b.E), free(E0);
    }
    gpdm_cl_ctx_free(&ctx);
    gpdm_dyn_free(&dyn);
    for (int k = 0; k < nM; k++) gpdm_dyn_free(&sp[k]);
    gpdm_model_free(&model);
    free(own);
    return 0;
usage:
    fprintf(stderr, "usage: bench_energy [--C 64,256,1024] [--T 120] [--N 316] [--q 3] [--mode "
                    "joint|markov] [--reps 5] [--warmup 1] [--gemm p8,v8x16,tiled] [--tiles 16:4,32:8] [--wg 64] "
                    "[--no-ref] [--device SPEC] [--seed 1] [--model FILE [--inducing 50,100]]\n");
    return 2;
}
