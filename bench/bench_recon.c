/* bench_recon: reconstruction throughput (poses per second) - mean pose and sigma_Y^2 of P
 * latent points through a learned model (recon.h), reference (CBLAS/LAPACKE) vs OpenCL
 * (gpdm_recon_cl), side by side in one run.
 *
 *   bench_recon --model FILE [--chains 64,256,1024] [--T 120] [--reps 5] [--warmup 1]
 *               [--device SPEC] [--csv] [--no-dgemm] [--seed 1]
 *
 * Points: P = C x T frame-major latent points (a crowd of C chains of T frames), training
 * latents of the model taken in order along each chain (chain c starts at frame 7c) plus
 * noise of 0.05 per coordinate - what gpdm sample reconstructs. Timings do not depend on
 * the values. Per P: --warmup untimed calls, then --reps timed calls of the whole
 * reconstruction (upload, cross kernel, product, mean, sigma^2, read back for cl).
 * FLOPs: bench_flops.h gpdm_bench_flops_recon (P (N (3q + 3) + 2 N D + D + N^2 + 2 N)): the
 * N^2 per point is sigma^2's forward substitution, which dominates for N > 2 D.
 * The ceiling is cblas_dgemm 1024^3 (OpenBLAS at its default threads) in the same run.
 * With --csv, stdout carries CSV only (the table goes to stderr). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench_flops.h"
#include "bench_util.h"
#include "cl/cl_util.h"
#include "core/gpdm_io.h"
#include "model/model_io.h"
#include "gen/recon.h"

static double urand(unsigned long long *s)
{
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(*s >> 11) * (1.0 / 9007199254740992.0) * 2.0 - 1.0;
}

static void usage(void)
{
    fprintf(stderr, "usage: bench_recon --model FILE [--chains 64,256,1024] [--T 120] [--reps 5]\n"
                    "                   [--warmup 1] [--device SPEC] [--csv] [--no-dgemm] "
                    "[--seed 1]\n");
}

int main(int argc, char **argv)
{
    const char *model = NULL, *device = NULL;
    int chains[16] = {64, 256, 1024}, nch = 3, T = 120, reps = 5, warm = 1, csv = 0, dgemm = 1;
    unsigned long long seed = 1;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        long lv;
        if (!strcmp(a, "--model") && v) {
            model = v, i++;
        } else if (!strcmp(a, "--device") && v) {
            device = v, i++;
        } else if (!strcmp(a, "--chains") && v) {
            nch = 0;
            char buf[256];
            snprintf(buf, sizeof buf, "%s", v);
            char *save = NULL;
            for (char *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
                if (nch >= 16 || !gpdm_parse_int(t, &lv) || lv < 1 || lv > 1000000) {
                    usage();
                    return 2;
                }
                chains[nch++] = (int)lv;
            }
            i++;
        } else if ((!strcmp(a, "--T") || !strcmp(a, "--reps") || !strcmp(a, "--warmup") ||
                    !strcmp(a, "--seed")) &&
                   v) {
            if (!gpdm_parse_int(v, &lv) || lv < 0 || lv > 1000000) {
                usage();
                return 2;
            }
            if (!strcmp(a, "--T")) T = (int)lv;
            else if (!strcmp(a, "--reps")) reps = (int)lv;
            else if (!strcmp(a, "--warmup")) warm = (int)lv;
            else seed = (unsigned long long)lv;
            i++;
        } else if (!strcmp(a, "--csv")) {
            csv = 1;
        } else if (!strcmp(a, "--no-dgemm")) {
            dgemm = 0;
        } else {
            usage();
            return 2;
        }
    }
    if (!model || reps < 1 || T < 1 || nch < 1) {
        usage();
        return 2;
    }
    FILE *out = csv ? stderr : stdout;
    gpdm_err err = {0};
    gpdm_model m;
    gpdm_model_init(&m);
    if (gpdm_model_io_load(model, &m, &err)) {
        fprintf(stderr, "bench_recon: %s\n", err.msg);
        return 1;
    }
    gpdm_recon r;
    memset(&r, 0, sizeof r);
    if (gpdm_recon_init(&r, &m, &err)) {
        fprintf(stderr, "bench_recon: %s\n", err.msg);
        gpdm_model_free(&m);
        return 1;
    }
    int Pmax = 0;
    for (int k = 0; k < nch; k++)
        if (chains[k] * T > Pmax) Pmax = chains[k] * T;
    const int N = m.N, D = m.D, q = m.q;
    double *Xp = malloc(sizeof(double) * (size_t)Pmax * q);
    double *Y = malloc(sizeof(double) * (size_t)Pmax * D);
    double *Yr = malloc(sizeof(double) * (size_t)Pmax * D);
    double *s2 = malloc(sizeof(double) * (size_t)Pmax);
    double *samples = malloc(sizeof(double) * (size_t)reps);
    if (!Xp || !Y || !Yr || !s2 || !samples) {
        fprintf(stderr, "bench_recon: out of memory (P %d)\n", Pmax);
        return 1;
    }
    gpdm_bench_banner(out, NULL);
    const double peak = dgemm ? gpdm_bench_dgemm_gflops(1024, 3) : NAN;
    fprintf(out, "# ceiling: cblas_dgemm 1024^3 = %.2f GFLOP/s (best of 3)\n", peak);
    fprintf(out, "# model: %s (N %d, D %d, q %d); points: C chains x T %d frames, training "
                 "latents + noise 0.05; %d warm-up + %d timed calls\n",
            model, N, D, q, T, warm, reps);
    gpdm_cl_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    gpdm_recon_cl *rc = NULL;
    int have_cl = 0;
    if (gpdm_cl_ctx_init(&ctx, device, &err) == GPDM_OK) {
        if (gpdm_recon_cl_create(&ctx, &r, Pmax, &rc, &err) == GPDM_OK) {
            have_cl = 1;
            fprintf(out, "# device: %s (%s)\n", ctx.info.name, ctx.platform_name);
        } else {
            fprintf(stderr, "bench_recon: cl: %s\n", err.msg);
        }
    } else {
        fprintf(stderr, "bench_recon: no OpenCL device: %s\n", err.msg);
    }
    if (csv) {
        static const char *const cols[] = {"C", "T", "P", "N", "D", "q", "backend", "reps",
                                           "min_ms", "median_ms", "q1_ms", "q3_ms", "iqr_ms",
                                           "poses_per_s", "mflop", "gflops", "dgemm_gflops",
                                           "frac_peak", "max_abs_diff"};
        gpdm_bench_csv_header(stdout, cols, (int)(sizeof cols / sizeof cols[0]));
    }
    fprintf(out, "\n%6s %8s %-4s %10s %9s %12s %9s %8s %s\n", "C", "P", "be", "median ms",
            "IQR ms", "poses/s", "GFLOP/s", "of peak", "note");
    int status = 0;
    for (int k = 0; k < nch; k++) {
        const int C = chains[k], P = C * T;
        unsigned long long s = seed;
        for (int c = 0; c < C; c++)
            for (int t = 0; t < T; t++) {
                const int f = (7 * c + t) % N;
                for (int d = 0; d < q; d++)
                    Xp[((size_t)c * T + t) * q + d] = m.X[f + (size_t)d * N] + 0.05 * urand(&s);
            }
        const double F = gpdm_bench_flops_recon(N, D, q, P);
        double ref_med = NAN;
        for (int be = 0; be < 2; be++) {
            if (be == 1 && !have_cl) break;
            int st = 0;
            double *Yo = be ? Y : Yr;
            for (int i = 0; i < warm + reps && !st; i++) {
                const double t0 = gpdm_bench_now();
                st = be ? gpdm_recon_cl_eval(rc, Xp, P, Yo, P, s2, &err)
                        : gpdm_recon_eval(&r, Xp, P, Yo, P, s2, &err);
                if (i >= warm) samples[i - warm] = gpdm_bench_now() - t0;
            }
            if (st) {
                fprintf(stderr, "bench_recon: %s P=%d: %s\n", be ? "cl" : "ref", P, err.msg);
                status = 1;
                continue;
            }
            gpdm_bench_stats sts;
            gpdm_bench_stats_compute(samples, reps, &sts);
            double diff = 0;
            char note[96] = "";
            if (be == 1) {
                for (size_t i = 0; i < (size_t)P * D; i++) diff = fmax(diff, fabs(Y[i] - Yr[i]));
                snprintf(note, sizeof note, "ref/cl %.2fx; max |dY| %.1e", ref_med / sts.median,
                         diff);
            } else {
                ref_med = sts.median;
            }
            const double g = F / sts.median * 1e-9;
            const char *name = be ? "cl" : "ref";
            fprintf(out, "%6d %8d %-4s %10.3f %9.3f %12.0f %9.2f %7.1f%% %s\n", C, P, name,
                    1e3 * sts.median, 1e3 * sts.iqr, P / sts.median, g, 100 * g / peak, note);
            if (csv)
                gpdm_bench_csv_row(stdout,
                                   "%d,%d,%d,%d,%d,%d,%s,%d,%.4f,%.4f,%.4f,%.4f,%.4f,%.1f,%.3f,"
                                   "%.4f,%.3f,%.5f,%.3g",
                                   C, T, P, N, D, q, name, reps, 1e3 * sts.min, 1e3 * sts.median,
                                   1e3 * sts.q1, 1e3 * sts.q3, 1e3 * sts.iqr, P / sts.median,
                                   F * 1e-6, g, peak, g / peak, be ? diff : 0.0);
            fflush(stdout);
        }
    }
    gpdm_recon_cl_free(&rc);
    gpdm_cl_ctx_free(&ctx);
    gpdm_recon_free(&r);
    gpdm_model_free(&m);
    free(Xp), free(Y), free(Yr), free(s2), free(samples);
    return status;
}
