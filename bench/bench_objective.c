/* bench_objective: one evaluation of the GPDM objective with its full gradient (L and
 * dL/dtheta), reference backend vs OpenCL backend, side by side in one run.
 *
 *   bench_objective [--sizes N1,N2,...] [--D 50] [--q 3] [--seqs 1] [--reps 20] [--warmup 3]
 *                   [--device SPEC] [--profile] [--csv] [--no-dgemm] [--seed 1]
 *                   [--inducing M1,M2,...] [--exact-max N] [--no-cl]
 *
 * Data: synthetic, of the size of CMU 07_01 by default (N = 316 frames, D = 50 pose
 * channels, q = 3): X is a noisy closed loop in R^q (a walk cycle's shape), Y a random
 * linear map of [X, sin/cos features] plus noise, centred. Timings do not depend on the
 * values as long as no jitter retry happens (the jitter used is printed).
 * Problem: lambda = 1, W learned (b1 held), all of a and b2, b3 free (the defaults).
 *
 * Per backend and size: create (timed once), --warmup evaluations, then --reps timed
 * evaluations; min, median, IQR of the wall time per evaluation (CLOCK_MONOTONIC).
 *
 * FLOP count of one evaluation (the cl algorithm; the same nominal count is used for both
 * backends, so GFLOP/s compare times: the reference does the same factorisations but a
 * dsyrk instead of the G_Y product and half-triangle contractions, i.e. fewer flops),
 * with Nd = N - 2S, Q = 2q, exp counted as one flop:
 *   K_Y build        N^2 (3q + 3)          K_X build        Nd^2 (5Q + 6)
 *   Cholesky         (N^3 + Nd^3) / 3      inverse (potri)  2 (N^3 + Nd^3) / 3
 *   K_Y^-1 Y         2 N^2 D               diag(Y^T B_Y)    2 N D
 *   G_Y              2 N^2 D + N D + 3 N^2 K_X^-1 X_out     2 Nd^2 q,  trace 2 Nd q
 *   G_X              2 Nd^2 q + 3 Nd^2
 *   contract G_Y     N^2 (5 + 7q)          contract G_X     Nd^2 (6 + 11 Q)
 *   reductions, dL/dX assembly, scalars: 3N + 4Nd + 10 N q (negligible)
 * The ceiling is cblas_dgemm (OpenBLAS) on 1024^3 measured in the same run; "of peak" is
 * achieved GFLOP/s over that rate. With --profile the cl backend's per-stage times (CL
 * profiling events for device commands, host timers for the LAPACKE part) are printed.
 * With --csv, stdout carries CSV only (the table goes to stderr).
 * --inducing M1,M2,...: after the exact rows, one row per M of the sparse DTC objective
 * (backend "sparse", model/gpdm_sparse.h; rows "dtcM"), its nominal FLOP count
 * flops_sparse below, its speed-up over ref and |L_sparse - L_ref| / |L_ref| when ref ran;
 * unless --no-cl, beside it its OpenCL form (backend "sparse-cl", cl/backend_sparse_cl.c;
 * rows "dtcM-cl") with the ratio of the two and |L_cl - L_dtc| / |L_dtc|.
 * --exact-max N: no ref / cl rows for sizes above N (their N x N matrices: 10 000 frames
 * need 6 N^2 doubles = 4.8 GB and minutes per evaluation). --no-cl: no cl rows. */
#include <math.h>
#include <cblas.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model/backend.h"
#include "cl/backend_cl.h"
#include "bench_util.h"
#include "model/gpdm_objective.h"

#define BENCH_PI 3.14159265358979323846

static double flops_eval(double N, double D, double q, double S)
{
    const double Nd = N - 2 * S, Q = 2 * q;
    double f = 0;
    f += N * N * (3 * q + 3) + Nd * Nd * (5 * Q + 6);
    f += (N * N * N + Nd * Nd * Nd) / 3.0 + 2.0 * (N * N * N + Nd * Nd * Nd) / 3.0;
    f += 2 * N * N * D + 2 * N * D;
    f += 2 * N * N * D + N * D + 3 * N * N;
    f += 2 * Nd * Nd * q + 2 * Nd * q + 2 * Nd * Nd * q + 3 * Nd * Nd;
    f += N * N * (5 + 7 * q) + Nd * Nd * (6 + 11 * Q);
    f += 3 * N + 4 * Nd + 10 * N * q;
    return f;
}

/* Nominal FLOPs of one sparse (DTC) evaluation with gradient, m = min(M, N) and
 * mx = min(M, Nd) inducing points (gpdm_sparse.c's header): per GP 5 n m^2 + 6 n m d and
 * about 3.3 m^3, the kernel builds as the exact count's per entry, the contraction 4 n m q
 * (the dynamics GP's 8 n m Q: RBF and linear part) plus 6 n m. */
static double flops_sparse(double N, double D, double q, double S, double M)
{
    const double Nd = N - 2 * S, Q = 2 * q, m = M < N ? M : N, mx = M < Nd ? M : Nd;
    double f = 5 * N * m * m + 6 * N * m * D + 3.3 * m * m * m;
    f += N * m * (3 * q + 3) + N * m * (6 + 4 * q);
    f += 5 * Nd * mx * mx + 6 * Nd * mx * q + 3.3 * mx * mx * mx;
    f += Nd * mx * (5 * Q + 6) + Nd * mx * (6 + 8 * Q);
    return f;
}

/* opts.inducing of the next backend created (the sparse rows) */
static int bench_inducing = 0;

static double urand(unsigned long long *s)
{
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(*s >> 11) * (1.0 / 9007199254740992.0) * 2.0 - 1.0;
}

typedef struct bdata {
    int N, D, q, S;
    double *Y, *X, *theta;
    int *starts;
    gpdm_obj_problem p;
} bdata;

static void bdata_free(bdata *d)
{
    free(d->Y);
    free(d->X);
    free(d->theta);
    free(d->starts);
    memset(d, 0, sizeof *d);
}

static int bdata_make(bdata *d, int N, int D, int q, int S, unsigned long long seed)
{
    memset(d, 0, sizeof *d);
    d->N = N, d->D = D, d->q = q, d->S = S;
    d->Y = malloc(sizeof(double) * (size_t)N * D);
    d->X = malloc(sizeof(double) * (size_t)N * q);
    d->starts = malloc(sizeof(int) * (size_t)S);
    if (!d->Y || !d->X || !d->starts) return -1;
    unsigned long long s = seed;
    for (int k = 0; k < S; k++) d->starts[k] = (int)((long)N * k / S);
    for (int i = 0; i < N; i++) {
        const double ph = 2 * BENCH_PI * 3.0 * i / N; /* three cycles */
        for (int c = 0; c < q; c++)
            d->X[i + (size_t)c * N] = cos(ph + c * 2.1) * (1.0 - 0.3 * c) + 0.05 * urand(&s);
    }
    for (int k = 0; k < D; k++) {
        double wc[3], mean = 0;
        for (int c = 0; c < 3; c++) wc[c] = urand(&s);
        const double fs = 1 + (k % 4), amp = 10.0 * (1 + (k % 7));
        for (int i = 0; i < N; i++) {
            double v = 0;
            for (int c = 0; c < q && c < 3; c++) v += wc[c] * d->X[i + (size_t)c * N];
            v += 0.3 * sin(fs * 2 * BENCH_PI * 3.0 * i / N) + 0.02 * urand(&s);
            d->Y[i + (size_t)k * N] = amp * v;
            mean += amp * v;
        }
        mean /= N;
        for (int i = 0; i < N; i++) d->Y[i + (size_t)k * N] -= mean;
    }
    gpdm_obj_problem_defaults(&d->p);
    d->p.Y = d->Y;
    d->p.ldy = N;
    d->p.N = N, d->p.D = D, d->p.q = q, d->p.S = S;
    d->p.starts = d->starts;
    d->theta = malloc(sizeof(double) * gpdm_obj_nparams(&d->p));
    if (!d->theta) return -1;
    const double a[4] = {0.1, 1.0, 0.9, exp(1.0)}, b[3] = {1.0, 1.0, exp(1.0)};
    gpdm_err err = {0};
    if (gpdm_obj_pack(&d->p, d->X, N, a, b, NULL, d->theta, &err)) {
        fprintf(stderr, "bench: %s\n", err.msg);
        return -1;
    }
    return 0;
}

typedef struct result {
    const char *backend;
    double create_ms;
    gpdm_bench_stats st; /* seconds */
    double f, jy, jx;
    int ok;
} result;

static int run_backend(const char *name, bdata *d, const char *device, int warm, int reps,
                       int profile, double *grad, result *r, FILE *out)
{
    memset(r, 0, sizeof *r);
    r->backend = name;
    gpdm_backend_opts o = {device, 0, bench_inducing, 0};
    gpdm_obj_backend *b = NULL;
    gpdm_err err = {0};
    double t0 = gpdm_bench_now();
    /* "cl-wg": the cl backend in its work-group form (backend_cl.c FORMS) */
    /* "ref-2t": the reference with its dynamics side on a second thread (gpdm_objective.h) */
    const int wg = !strcmp(name, "cl-wg"), r2 = !strcmp(name, "ref-2t");
    if (wg) setenv("GPDM_CL_OBJ_FORM", "wg", 1);
    int st = gpdm_obj_backend_create(wg ? "cl" : r2 ? "ref" : name, &d->p, &o, &b, &err);
    if (wg) unsetenv("GPDM_CL_OBJ_FORM");
    if (!st && r2 && gpdm_obj_backend_set_threads(b, 2) != 2) {
        fprintf(stderr, "bench: ref-2t: the reference did not take 2 threads\n");
        gpdm_obj_backend_free(&b);
        return GPDM_ERR_INVALID;
    }
    r->create_ms = 1e3 * (gpdm_bench_now() - t0);
    if (st) {
        fprintf(stderr, "bench: %s backend: %s (%s)\n", name, gpdm_strerror(st), err.msg);
        return st;
    }
    double *samples = malloc(sizeof(double) * (size_t)(reps > 0 ? reps : 1));
    if (!samples) {
        gpdm_obj_backend_free(&b);
        return GPDM_ERR_NOMEM;
    }
    for (int i = 0; i < warm && !st; i++) st = gpdm_obj_backend_eval(b, d->theta, &r->f, grad, &err);
    for (int i = 0; i < reps && !st; i++) {
        t0 = gpdm_bench_now();
        st = gpdm_obj_backend_eval(b, d->theta, &r->f, grad, &err);
        samples[i] = gpdm_bench_now() - t0;
    }
    if (st) {
        fprintf(stderr, "bench: %s eval: %s (%s)\n", name, gpdm_strerror(st), err.msg);
    } else {
        gpdm_bench_stats_compute(samples, reps, &r->st);
        gpdm_obj_backend_jitter(b, &r->jy, &r->jx);
        r->ok = 1;
    }
    if (!st && profile && !strcmp(name, "cl")) {
        gpdm_obj_backend_cl_profile(b, 1, NULL);
        for (int i = 0; i < reps && !st; i++)
            st = gpdm_obj_backend_eval(b, d->theta, &r->f, grad, &err);
        gpdm_cl_obj_profile pr;
        if (!st && gpdm_obj_backend_cl_profile_get(b, &pr, NULL) == GPDM_OK && pr.evals > 0) {
            const double wall = pr.ms[pr.nstages - 1] / pr.evals;
            fprintf(out, "  cl stages, N=%d (mean over %ld profiled evaluations; events on):\n",
                    d->N, pr.evals);
            for (int i = 0; i < pr.nstages; i++)
                fprintf(out, "    %-26s %-8s %9.3f ms  %5.1f%%  (%ld per eval)\n", pr.stage[i],
                        pr.on_device[i] ? "device" : "host", pr.ms[i] / pr.evals,
                        100.0 * pr.ms[i] / pr.evals / wall, pr.count[i] / pr.evals);
        }
    }
    free(samples);
    gpdm_obj_backend_free(&b);
    return st;
}

static void usage(void)
{
    fprintf(stderr,
            "usage: bench_objective [--sizes N1,N2,...] [--D 50] [--q 3] [--seqs 1] [--reps 20]\n"
            "                       [--warmup 3] [--device SPEC] [--profile] [--csv]\n"
            "                       [--no-dgemm] [--seed 1] [--inducing M1,M2,...]\n"
            "                       [--exact-max N] [--no-cl]\n"
            "  defaults: --sizes 316 (CMU 07_01: N 316, D 50, q 3), 1 sequence, 20 repeats\n"
            "  --inducing: sparse DTC rows for each M (and their OpenCL form unless --no-cl);\n"
            "  --exact-max: no ref/cl rows above N\n");
}

int main(int argc, char **argv)
{
    /* one BLAS thread, as `gpdm` runs (src/host/cli/main.c), so the ref rows and the dgemm
     * ceiling describe the configuration users get; OPENBLAS_NUM_THREADS overrides */
    if (!getenv("OPENBLAS_NUM_THREADS")) openblas_set_num_threads(1);
    int sizes[32], nsizes = 0, D = 50, q = 3, S = 1, reps = 20, warm = 3, csv = 0, prof = 0;
    int dgemm = 1, ind[16], nind = 0, exact_max = 1 << 30, no_cl = 0;
    unsigned long long seed = 1;
    const char *device = NULL;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--sizes") && v) {
            char *dup = strdup(v), *save = NULL;
            for (char *t = strtok_r(dup, ",", &save); t && nsizes < 32;
                 t = strtok_r(NULL, ",", &save))
                sizes[nsizes++] = atoi(t);
            free(dup);
            i++;
        } else if (!strcmp(a, "--D") && v) {
            D = atoi(v), i++;
        } else if (!strcmp(a, "--q") && v) {
            q = atoi(v), i++;
        } else if (!strcmp(a, "--seqs") && v) {
            S = atoi(v), i++;
        } else if (!strcmp(a, "--reps") && v) {
            reps = atoi(v), i++;
        } else if (!strcmp(a, "--warmup") && v) {
            warm = atoi(v), i++;
        } else if (!strcmp(a, "--device") && v) {
            device = v, i++;
        } else if (!strcmp(a, "--seed") && v) {
            seed = strtoull(v, NULL, 10), i++;
        } else if (!strcmp(a, "--inducing") && v) {
            char *dup = strdup(v), *save = NULL;
            for (char *t = strtok_r(dup, ",", &save); t && nind < 16;
                 t = strtok_r(NULL, ",", &save))
                ind[nind++] = atoi(t);
            free(dup);
            i++;
        } else if (!strcmp(a, "--no-cl")) {
            no_cl = 1;
        } else if (!strcmp(a, "--exact-max") && v) {
            exact_max = atoi(v), i++;
        } else if (!strcmp(a, "--csv")) {
            csv = 1;
        } else if (!strcmp(a, "--profile")) {
            prof = 1;
        } else if (!strcmp(a, "--no-dgemm")) {
            dgemm = 0;
        } else {
            usage();
            return 2;
        }
    }
    if (nsizes == 0) sizes[nsizes++] = 316;
    for (int k = 0; k < nind; k++)
        if (ind[k] < 1) {
            usage();
            return 2;
        }
    if (reps < 1 || warm < 0 || D < 1 || q < 1 || S < 1) {
        usage();
        return 2;
    }
    for (int k = 0; k < nsizes; k++)
        if (sizes[k] < 2 * S) {
            fprintf(stderr, "bench: size %d too small for %d sequences\n", sizes[k], S);
            return 2;
        }
    FILE *out = csv ? stderr : stdout;
    gpdm_bench_banner(out, NULL);
    const double peak = dgemm ? gpdm_bench_dgemm_gflops(1024, 3) : NAN;
    fprintf(out, "# ceiling: cblas_dgemm 1024^3 = %.2f GFLOP/s (best of 3)\n", peak);
    fprintf(out, "# data: synthetic 07_01-sized (loop latent + linear map + noise), D %d, q %d, "
                 "%d sequence(s), lambda 1, W learned; %d warm-up + %d timed evaluations\n",
            D, q, S, warm, reps);
    if (csv) {
        static const char *const cols[] = {"N", "D", "q", "S", "backend", "create_ms",
                                           "min_ms", "median_ms", "q1_ms", "q3_ms", "iqr_ms",
                                           "mflop", "gflops_median", "dgemm_gflops",
                                           "frac_peak", "f"};
        gpdm_bench_csv_header(stdout, cols, 16);
    }
    int rc = 0, banner_dev = 0, cl_cpu_form = 0;
    for (int k = 0; k < nsizes; k++) {
        const int N = sizes[k];
        bdata d;
        if (bdata_make(&d, N, D, q, S, seed)) {
            fprintf(stderr, "bench: out of memory for N=%d\n", N);
            return 1;
        }
        double *grad = malloc(sizeof(double) * gpdm_obj_nparams(&d.p));
        double *gref = malloc(sizeof(double) * gpdm_obj_nparams(&d.p));
        if (!grad || !gref) return 1;
        if (!banner_dev && no_cl) {
            banner_dev = 1;
            fprintf(out, "\n%5s %3s %2s %-8s %10s %10s %10s %9s %9s %9s %8s %s\n", "N", "D", "q",
                    "be", "create ms", "median ms", "min ms", "IQR ms", "MFLOP", "GFLOP/s",
                    "of peak", "note");
        }
        if (!banner_dev) {
            gpdm_obj_backend *b = NULL;
            gpdm_backend_opts o = {device, 0, 0, 0};
            if (gpdm_obj_backend_create("cl", &d.p, &o, &b, NULL) == GPDM_OK) {
                fprintf(out, "# device: %s\n", gpdm_obj_backend_describe(b));
                cl_cpu_form = strstr(gpdm_obj_backend_describe(b), "cpu form") != NULL;
            }
            gpdm_obj_backend_free(&b);
            banner_dev = 1;
            fprintf(out, "\n%5s %3s %2s %-8s %10s %10s %10s %9s %9s %9s %8s %s\n", "N", "D", "q",
                    "be", "create ms", "median ms", "min ms", "IQR ms", "MFLOP", "GFLOP/s",
                    "of peak", "note");
        }
        const double F = flops_eval(N, D, q, S);
        /* ref, cl (the device's form), when that is the CPU form cl-wg beside it, and the
         * reference on two threads */
        result r[4];
        const char *names[4] = {"ref", "cl", "cl-wg", "ref-2t"};
        double gmax = 0, werr = 0;
        const size_t n = gpdm_obj_nparams(&d.p);
        for (int bi = 0; bi < 4; bi++) {
            memset(&r[bi], 0, sizeof r[bi]);
            if (N > exact_max || ((bi == 1 || bi == 2) && no_cl) || (bi == 2 && !cl_cpu_form))
                continue;
            if (run_backend(names[bi], &d, device, warm, reps, 0, bi ? grad : gref, &r[bi],
                            out))
                rc = 1;
            if (bi == 1 && r[0].ok && r[1].ok) { /* sanity: cl agrees with ref at this theta */
                for (size_t i = 0; i < n; i++) gmax = fmax(gmax, fabs(gref[i]));
                for (size_t i = 0; i < n; i++)
                    werr = fmax(werr, fabs(grad[i] - gref[i]) / (fabs(gref[i]) + 1e-3 * gmax));
            }
        }
        for (int bi = 0; bi < 4; bi++) {
            if (!r[bi].ok) continue;
            const double g = F / r[bi].st.median * 1e-9;
            char note[128] = "";
            if (bi == 1 && r[0].ok)
                snprintf(note, sizeof note, "ref/cl %.2fx; |df|/|f| %.1e, grad err %.1e",
                         r[0].st.median / r[1].st.median, fabs(r[1].f - r[0].f) / fabs(r[0].f),
                         werr);
            if (r[bi].jy > 0 || r[bi].jx > 0)
                snprintf(note + strlen(note), sizeof note - strlen(note), " jitter %g/%g",
                         r[bi].jy, r[bi].jx);
            fprintf(out, "%5d %3d %2d %-8s %10.1f %10.3f %10.3f %9.3f %9.2f %9.2f %7.1f%% %s\n",
                    N, D, q, names[bi], r[bi].create_ms, 1e3 * r[bi].st.median,
                    1e3 * r[bi].st.min, 1e3 * r[bi].st.iqr, F * 1e-6, g, 100.0 * g / peak, note);
            if (csv)
                gpdm_bench_csv_row(stdout, "%d,%d,%d,%d,%s,%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,%.3f,"
                                           "%.3f,%.3f,%.4f,%.17g",
                                   N, D, q, S, names[bi], r[bi].create_ms, 1e3 * r[bi].st.min,
                                   1e3 * r[bi].st.median, 1e3 * r[bi].st.q1,
                                   1e3 * r[bi].st.q3, 1e3 * r[bi].st.iqr, F * 1e-6, g, peak,
                                   g / peak, r[bi].f);
        }
        result rs0; /* the reference row of this M, for the cl row's note */
        memset(&rs0, 0, sizeof rs0);
        for (int k = 0; k < 2 * nind; k++) { /* the sparse rows: per M the reference, cl */
            const int on_cl = k % 2, M = ind[k / 2];
            result rs;
            char nm[16];
            if (on_cl && (no_cl || !rs0.ok)) continue;
            snprintf(nm, sizeof nm, on_cl ? "dtc%d-cl" : "dtc%d", M);
            bench_inducing = M;
            int src = run_backend(on_cl ? "sparse-cl" : "sparse", &d, device, warm, reps, 0, grad,
                                  &rs, out);
            bench_inducing = 0;
            if (!on_cl) rs0 = rs;
            if (src) {
                rc = 1;
                continue;
            }
            const double Fs = flops_sparse(N, D, q, S, M);
            const double g = Fs / rs.st.median * 1e-9;
            char note[128] = "";
            if (on_cl)
                snprintf(note, sizeof note, "dtc/cl %.2fx; |L-L_dtc|/|L_dtc| %.1e",
                         rs0.st.median / rs.st.median, fabs(rs.f - rs0.f) / fabs(rs0.f));
            else if (r[0].ok)
                snprintf(note, sizeof note, "ref/dtc %.1fx; |L-L_ref|/|L_ref| %.1e",
                         r[0].st.median / rs.st.median, fabs(rs.f - r[0].f) / fabs(r[0].f));
            fprintf(out, "%5d %3d %2d %-8s %10.1f %10.3f %10.3f %9.3f %9.2f %9.2f %7.1f%% %s\n", N,
                    D, q, nm, rs.create_ms, 1e3 * rs.st.median, 1e3 * rs.st.min,
                    1e3 * rs.st.iqr, Fs * 1e-6, g, 100.0 * g / peak, note);
            if (csv)
                gpdm_bench_csv_row(stdout, "%d,%d,%d,%d,%s,%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,%.3f,"
                                           "%.3f,%.3f,%.4f,%.17g",
                                   N, D, q, S, nm, rs.create_ms, 1e3 * rs.st.min,
                                   1e3 * rs.st.median, 1e3 * rs.st.q1, 1e3 * rs.st.q3,
                                   1e3 * rs.st.iqr, Fs * 1e-6, g, peak, g / peak, rs.f);
        }
        if (prof && r[1].ok) {
            result tmp;
            run_backend("cl", &d, device, 1, reps, 1, grad, &tmp, out);
        }
        free(grad);
        free(gref);
        bdata_free(&d);
    }
    return rc;
}
