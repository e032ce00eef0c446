/* bench_energy: gradient evaluations per second of the GPDM trajectory energy E (spec
 * section 3) for C chains at once, reference (gpdm_dyn_energy_batch, CBLAS/LAPACKE on the
 * host) vs OpenCL provider (gen_cl.h), side by side in one run.
 *
 *   bench_energy [--C 64,256,1024] [--T 120] [--N 316] [--q 3] [--mode joint|markov]
 *                [--reps 5] [--warmup 1] [--gemm p8,v8x16,tiled] [--tiles 16:4,32:8]
 *                [--wg 64] [--no-ref]
 *                [--device SPEC] [--seed 1]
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
 * measured in the same run, and "frac" is achieved / ceiling. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench_util.h"
#include "cl/cl_util.h"
#include "cl/gen_cl.h"
#include "gen/gen_dyn.h"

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

int main(int argc, char **argv)
{
    int Cs[8] = {64, 256, 1024}, nC = 3, T = 120, N = 316, q = 3, reps = 5, warm = 1, ref = 1;
    unsigned long long seed = 1;
    const char *device = NULL, *tiles = "16:4", *wg = NULL, *kerns = "p8,v8x16,tiled";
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
    if (T < 3 || N < 10 || q < 1 || q > 8 || reps < 1 || warm < 0) goto usage;
    if (wg) setenv("GPDM_GEN_WG", wg, 1);

    /* model */
    double *X = malloc((size_t)N * q * sizeof *X);
    gpdm_bench_walk_latents(X, N, q, &seed);
    const int starts0 = 0;
    const double a[4] = {1.0, 1.0, 0.1, 1000.0};
    gpdm_dyn dyn;
    gpdm_err err = {0};
    if (gpdm_dyn_init(&dyn, X, N, q, N, &starts0, 1, a, &err)) {
        fprintf(stderr, "bench_energy: %s\n", err.msg);
        return 1;
    }
    gpdm_cl_ctx ctx = {0};
    if (gpdm_cl_ctx_init(&ctx, device, &err)) {
        fprintf(stderr, "bench_energy: %s\n", err.msg);
        return 1;
    }
    gpdm_bench_banner(stdout, ctx.info.name);
    const double peak = gpdm_bench_dgemm_gflops(1024, 3);
    printf("# model: synthetic smooth latents N=%d (N_d=%d) q=%d, a = (1, 1, 0.1, 1000), "
           "jitter %.3g; T=%d, mode %s\n",
           N, dyn.Nd, q, dyn.jitter, T, mode == GPDM_DYN_JOINT ? "joint" : "markov");
    printf("# ceiling: cblas_dgemm 1024^3 = %.1f GFLOP/s\n", peak);

    const int q_ = q, n = (T - 2) * q_;
    const size_t tq = (size_t)T * q_;
    for (int ci = 0; ci < nC; ci++) {
        const int C = Cs[ci];
        const double fl = gpdm_gen_cl_flops(dyn.Nd, q, T, C, mode);
        const double fl_prod = 2.0 * dyn.Nd * (double)dyn.Nd * C * (T - 2);
        double *Xh = malloc(C * tq * sizeof *Xh), *st = malloc((size_t)C * 2 * q * sizeof *st);
        double *x = malloc((size_t)C * n * sizeof *x), *g = malloc(C * tq * sizeof *g);
        double *E = malloc(C * sizeof *E);
        for (int c = 0; c < C; c++) {
            int f0 = (7 * c) % (N - 2);
            double *Xc = Xh + c * tq;
            double x1[8], x2[8];
            for (int k = 0; k < q; k++) x1[k] = X[f0 + (size_t)k * N], x2[k] = X[f0 + 1 + (size_t)k * N];
            gpdm_dyn_mean(&dyn, x1, x2, T, Xc, NULL, NULL, NULL);
            for (size_t i = 2 * (size_t)q; i < tq; i++) Xc[i] += 0.02 * gpdm_bench_urand(&seed);
            memcpy(st + (size_t)c * 2 * q, Xc, 2 * (size_t)q * sizeof *Xc);
            memcpy(x + (size_t)c * n, Xc + 2 * q, (size_t)n * sizeof *x);
        }
        printf("\n== C = %d chains x T = %d (C(T-2) = %d columns): %.3g GFLOP per evaluation, "
               "dominant product %.3g GFLOP\n",
               C, T, C * (T - 2), 1e-9 * fl, 1e-9 * fl_prod);
        double samples[64];
        if (ref) {
            gpdm_dyn_work w;
            if (gpdm_dyn_work_init(&w, &dyn, T, C, &err)) {
                fprintf(stderr, "bench_energy: %s\n", err.msg);
                return 1;
            }
            int rr = reps * 64 / C;
            if (rr < 1) rr = 1;
            if (rr > 64) rr = 64;
            for (int i = 0; i < (warm > 0 ? 1 : 0); i++)
                gpdm_dyn_energy_batch(&dyn, mode, Xh, C, T, E, g, &w, NULL);
            for (int i = 0; i < rr; i++) {
                double t0 = gpdm_bench_now();
                gpdm_dyn_energy_batch(&dyn, mode, Xh, C, T, E, g, &w, NULL);
                samples[i] = gpdm_bench_now() - t0;
            }
            double md = median_of(samples, rr);
            printf("%-22s median %9.4f s  %8.2f evals/s  %7.2f GFLOP/s  frac %.3f  (%d reps)\n",
                   "reference", md, 1.0 / md, 1e-9 * fl / md, 1e-9 * fl / md / peak, rr);
            gpdm_dyn_work_free(&w);
        }
        /* OpenCL, one variant per product kernel x tile */
        char vl[64][24];
        int nv = 0;
        {
            char kl[256], tl[256], *sk, *st2;
            snprintf(kl, sizeof kl, "%s", kerns);
            for (char *kk = strtok_r(kl, ",", &sk); kk; kk = strtok_r(NULL, ",", &sk)) {
                snprintf(tl, sizeof tl, "%s", tiles);
                for (char *tt = strtok_r(tl, ",", &st2); tt && nv < 64; tt = strtok_r(NULL, ",", &st2)) {
                    snprintf(vl[nv++], sizeof vl[0], "%.6s/%.8s", kk, tt);
                    if (strcmp(kk, "tiled")) break; /* the tile only matters for "tiled" */
                }
            }
        }
        for (int vi = 0; vi < nv; vi++) {
            char *tok = vl[vi], kk[16];
            char *sl = strchr(tok, '/');
            snprintf(kk, sizeof kk, "%.*s", (int)(sl - tok), tok);
            setenv("GPDM_GEN_GEMM", kk, 1);
            setenv("GPDM_CL_GEMM", sl + 1, 1);
            gpdm_cl_energy p;
            double t0 = gpdm_bench_now();
            if (gpdm_gen_cl_energy_create(&ctx, &dyn, T, C, mode, st, &p, &err)) {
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
            snprintf(name, sizeof name, "opencl %.30s", tok);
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
        free(Xh), free(st), free(x), free(g), free(E);
    }
    gpdm_cl_ctx_free(&ctx);
    gpdm_dyn_free(&dyn);
    free(X);
    return 0;
usage:
    fprintf(stderr, "usage: bench_energy [--C 64,256,1024] [--T 120] [--N 316] [--q 3] [--mode "
                    "joint|markov] [--reps 5] [--warmup 1] [--gemm p8,v8x16,tiled] [--tiles 16:4,32:8] [--wg 64] "
                    "[--no-ref] [--device SPEC] [--seed 1]\n");
    return 2;
}
