/* bench_sample: whole sampling runs (sample.h: start optimisation, HMC warm-up and sampling,
 * diagnostics, reconstruction, and the BVH/latent/sample.json writing), reference backend vs
 * OpenCL backend side by side in one run.
 *
 *   bench_sample --model FILE [--chains 8] [--T 120] [--warmup 10] [--iters 10]
 *                [--leapfrog 10] [--reps 2] [--backends ref,cl] [--device SPEC]
 *                [--no-write] [--csv] [--no-dgemm] [--mode joint|markov] [--pool P]
 *                [--tau T] [--precond off|laplace]
 *
 * One untimed warm-up run per backend (1 warm-up + 1 sampling iteration: kernel builds,
 * page faults), then --reps timed runs: gpdm_sample_run + gpdm_sample_write into a fresh
 * temporary folder (removed afterwards; --no-write leaves the writing out). The rest of the
 * settings are gpdm sample's defaults (start frame 0, joint energy, per-chain adaptation,
 * ref energy threads = online CPUs; --mode, --pool, --tau and --precond change the energy,
 * the POOLED WARM-UP of sample.h, the temperature and the LAPLACE PRECONDITIONER). Stage times (optimise, HMC, diagnostics,
 * reconstruction, write) are the driver's own, from the last timed run.
 * FLOPs: energy calls x gpdm_gen_cl_flops (one evaluation of E and its gradient for all C
 * chains; gen_cl.h has the formula) - the HMC part only, which dominates; the same nominal
 * count for both backends. GFLOP/s = that count / the HMC stage time. Ceiling: cblas_dgemm
 * 1024^3 at OpenBLAS's default threads, measured in the same run. ESS/s: the bulk effective
 * sample size of the log density over all chains' kept sampling draws (mcmc_diag.h,
 * rank-normalised split) per second of the whole run; R^ lp its split R-hat. The CSV adds
 * the worst coordinate's R-hat and the smallest coordinate ESS (mixing, not just the log
 * density: docs/variety.md "The Laplace preconditioner").
 * With --csv, stdout carries CSV only (the table goes to stderr). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bench_util.h"
#include "cl/gen_cl.h"
#include "core/gpdm_io.h"
#include "model/model_io.h"
#include "gen/sample.h"

static void usage(void)
{
    fprintf(stderr,
            "usage: bench_sample --model FILE [--chains 8] [--T 120] [--warmup 10] [--iters 10]\n"
            "                    [--leapfrog 10] [--reps 2] [--backends ref,cl] [--device SPEC]\n"
            "                    [--no-write] [--csv] [--no-dgemm] [--mode joint|markov]\n"
            "                    [--pool P] [--tau T] [--precond off|laplace]\n"
            "                    [--predictor auto|exact|sparse] [--inducing M]\n"
            "  --predictor, --inducing: as gpdm sample's (default auto: gen/gen_pred.h SELECTION)\n");
}

/* Removes what gpdm_sample_write put into dir, then dir. */
static void cleanup_dir(const char *dir, const gpdm_sample_result *res)
{
    char path[8192], name[256];
    for (int o = 0; o < res->M; o++) {
        static const char *const ext[2] = {"bvh", "amc"};
        for (int e = 0; e < 2; e++) {
            gpdm_sample_file_name(res, o, ext[e], name, sizeof name);
            snprintf(path, sizeof path, "%s/%s", dir, name);
            unlink(path);
        }
    }
    snprintf(path, sizeof path, "%s/latent.csv", dir);
    unlink(path);
    snprintf(path, sizeof path, "%s/sample.json", dir);
    unlink(path);
    rmdir(dir);
}

int main(int argc, char **argv)
{
    const char *model = NULL, *device = NULL;
    int C = 8, T = 120, warmup = 10, iters = 10, L = 10, reps = 2, csv = 0, dgemm = 1, write = 1;
    int use[2] = {1, 1}, pool = 0, precond = GPDM_SAMPLE_PRECOND_OFF, inducing = 0;
    gpdm_gen_pred_form pform = GPDM_GEN_PRED_AUTO;
    gpdm_dyn_mode mode = GPDM_DYN_JOINT;
    double tau = 1;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        long lv;
        if (!strcmp(a, "--model") && v) {
            model = v, i++;
        } else if (!strcmp(a, "--device") && v) {
            device = v, i++;
        } else if (!strcmp(a, "--backends") && v) {
            use[0] = strstr(v, "ref") != NULL;
            use[1] = strstr(v, "cl") != NULL;
            i++;
        } else if ((!strcmp(a, "--chains") || !strcmp(a, "--T") || !strcmp(a, "--warmup") ||
                    !strcmp(a, "--iters") || !strcmp(a, "--leapfrog") || !strcmp(a, "--reps")) &&
                   v) {
            if (!gpdm_parse_int(v, &lv) || lv < 0 || lv > 1000000) {
                usage();
                return 2;
            }
            if (!strcmp(a, "--chains")) C = (int)lv;
            else if (!strcmp(a, "--T")) T = (int)lv;
            else if (!strcmp(a, "--warmup")) warmup = (int)lv;
            else if (!strcmp(a, "--iters")) iters = (int)lv;
            else if (!strcmp(a, "--leapfrog")) L = (int)lv;
            else reps = (int)lv;
            i++;
        } else if (!strcmp(a, "--mode") && v && (!strcmp(v, "joint") || !strcmp(v, "markov"))) {
            mode = !strcmp(v, "markov") ? GPDM_DYN_MARKOV : GPDM_DYN_JOINT, i++;
        } else if (!strcmp(a, "--pool") && v && gpdm_parse_int(v, &lv) && lv >= 0 && lv <= 1000000) {
            pool = (int)lv, i++;
        } else if (!strcmp(a, "--tau") && v && gpdm_parse_double(v, &tau) && tau > 0) {
            i++;
        } else if (!strcmp(a, "--precond") && v && (!strcmp(v, "off") || !strcmp(v, "laplace"))) {
            precond = !strcmp(v, "laplace") ? GPDM_SAMPLE_PRECOND_LAPLACE : GPDM_SAMPLE_PRECOND_OFF;
            i++;
        } else if (!strcmp(a, "--inducing") && v && gpdm_parse_int(v, &lv) && lv >= 0 &&
                   lv <= 1000000) {
            inducing = (int)lv, i++; /* 0: the model's own predictor */
        } else if (!strcmp(a, "--predictor") && v && gpdm_gen_pred_form_parse(v, &pform)) {
            i++;
        } else if (!strcmp(a, "--no-write")) {
            write = 0;
        } else if (!strcmp(a, "--csv")) {
            csv = 1;
        } else if (!strcmp(a, "--no-dgemm")) {
            dgemm = 0;
        } else {
            usage();
            return 2;
        }
    }
    if (!model || reps < 1 || C < 1 || T < 3 || iters < 1 || L < 1) {
        usage();
        return 2;
    }
    FILE *out = csv ? stderr : stdout;
    gpdm_err err = {0};
    gpdm_model m;
    gpdm_model_init(&m);
    if (gpdm_model_io_load(model, &m, &err)) {
        fprintf(stderr, "bench_sample: %s\n", err.msg);
        return 1;
    }
    gpdm_skel skel;
    memset(&skel, 0, sizeof skel);
    if (write && gpdm_sample_load_skeleton(&m, model, NULL, &skel, NULL, &err)) {
        fprintf(stderr, "bench_sample: %s (use --no-write to time without writing)\n", err.msg);
        gpdm_model_free(&m);
        return 1;
    }
    gpdm_bench_banner(out, NULL);
    const double peak = dgemm ? gpdm_bench_dgemm_gflops(1024, 3) : NAN;
    fprintf(out, "# ceiling: cblas_dgemm 1024^3 = %.2f GFLOP/s (best of 3)\n", peak);
    fprintf(out, "# model: %s (N %d, D %d, q %d); run: C %d chains x T %d frames, %d warm-up + %d "
                 "sampling HMC iterations of L %d, %s; 1 warm-up run + %d timed runs\n",
            model, m.N, m.D, m.q, C, T, warmup, iters, L, write ? "BVH written" : "no writing",
            reps);
    if (csv) {
        static const char *const cols[] = {
            "backend", "C", "T", "warmup", "iters", "leapfrog", "reps", "min_s", "median_s",
            "q1_s", "q3_s", "iqr_s", "t_opt_s", "t_hmc_s", "t_diag_s", "t_recon_s", "t_write_s",
            "energy_calls", "ms_per_energy_call", "gflop_hmc", "gflops_hmc", "dgemm_gflops",
            "frac_peak", "mean_accept", "divergences", "frames_per_s", "ess_bulk_logp",
            "ess_tail_logp", "rhat_logp", "ess_bulk_logp_per_s", "rhat_worst", "ess_bulk_min",
            "desc"};
        gpdm_bench_csv_header(stdout, cols, (int)(sizeof cols / sizeof cols[0]));
    }
    fprintf(out, "\n%-4s %10s %9s %8s %8s %8s %8s %8s %10s %8s %8s %6s %8s %6s %8s\n", "be",
            "median s", "IQR s", "opt s", "HMC s", "recon s", "write s", "E calls", "ms/E call",
            "GFLOP/s", "of peak", "accept", "ESS lp", "R^ lp", "ESS/s");
    int status = 0, Nd = m.N - 2 * m.S;
    double *samples = calloc((size_t)reps, sizeof *samples);
    double ref_med = NAN;
    for (int be = 0; be < 2 && samples; be++) {
        if (!use[be]) continue;
        gpdm_sample_settings s;
        gpdm_sample_settings_init(&s);
        s.chains = C, s.frames = T, s.warmup = warmup, s.iters = iters, s.leapfrog = L;
        s.mode = mode, s.pool = pool, s.tau = tau, s.precond = precond;
        s.predictor.form = pform;
        if (inducing > 0) s.predictor.inducing = inducing;
        s.backend = be ? GPDM_SAMPLE_CL : GPDM_SAMPLE_REF;
        if (device) snprintf(s.device, sizeof s.device, "%s", device);
        gpdm_sample_result res;
        gpdm_sample_result_init(&res);
        int rc = 0;
        for (int k = -1; k < reps && !rc; k++) {
            gpdm_sample_settings s2 = s;
            if (k < 0) s2.warmup = 1, s2.iters = 1;
            char dir[] = "/tmp/gpdm_bench_sample.XXXXXX";
            const int wr = write && k >= 0;
            if (wr && !mkdtemp(dir)) {
                rc = gpdm_err_set(&err, GPDM_ERR_IO, "mkdtemp failed");
                break;
            }
            const double t0 = gpdm_bench_now();
            rc = gpdm_sample_run(&m, &s2, &res, &err);
            if (!rc && wr) rc = gpdm_sample_write(dir, model, NULL, &m, &skel, &s2, &res, &err);
            const double dt = gpdm_bench_now() - t0;
            if (wr) cleanup_dir(dir, &res);
            if (k >= 0) samples[k] = dt;
        }
        if (rc) {
            fprintf(stderr, "bench_sample: %s: %s\n", be ? "cl" : "ref", err.msg);
            gpdm_sample_result_free(&res);
            status = 1;
            continue;
        }
        gpdm_bench_stats st;
        gpdm_bench_stats_compute(samples, reps, &st);
        const long calls = res.hmc.energy_calls;
        /* the flop model at the predictor's size (m_x pairs: N_d exact, M sparse) */
        const int npred = res.predictor.m_x > 0 ? res.predictor.m_x : Nd;
        const double fl = (double)calls * gpdm_gen_cl_flops(npred, m.q, T, C, s.mode);
        char pred[160];
        gpdm_gen_pred_describe(&res.predictor, pred, sizeof pred);
        const double g = res.t_hmc > 0 ? fl / res.t_hmc * 1e-9 : NAN;
        const double mspc = calls > 0 ? 1e3 * res.t_hmc / calls : NAN;
        /* ESS of the log density (bulk, over all chains' kept draws) per second of the whole
         * run: the sampler's useful output rate (NaN without >= 2 chains and draws) */
        const double essps = res.ess_bulk_logp / st.median;
        if (!be) ref_med = st.median;
        fprintf(out,
                "%-4s %10.3f %9.3f %8.3f %8.3f %8.3f %8.3f %8ld %10.2f %8.2f %7.1f%% %6.3f %8.1f "
                "%6.3f %8.2f%s",
                be ? "cl" : "ref", st.median, st.iqr, res.t_opt, res.t_hmc, res.t_recon,
                res.t_write, calls, mspc, g, 100 * g / peak, res.hmc.mean_accept,
                res.ess_bulk_logp, res.rhat_logp, essps, be && isfinite(ref_med) ? "" : "\n");
        if (be && isfinite(ref_med)) fprintf(out, "  ref/cl %.2fx\n", ref_med / st.median);
        fprintf(out, "#   %s: %s; predictor %s\n", be ? "cl" : "ref", res.backend_desc, pred);
        if (csv) {
            char desc[sizeof res.backend_desc + sizeof pred + 16];
            snprintf(desc, sizeof desc, "%s; predictor %s", res.backend_desc, pred);
            for (char *p = desc; *p; p++)
                if (*p == ',' || *p == '"') *p = ';';
            gpdm_bench_csv_row(stdout,
                               "%s,%d,%d,%d,%d,%d,%d,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,"
                               "%.5f,%ld,%.4f,%.4f,%.4f,%.3f,%.5f,%.4f,%ld,%.1f,%.2f,%.2f,%.4f,"
                               "%.4f,%.4f,%.2f,%s",
                               be ? "cl" : "ref", C, T, warmup, iters, L, reps, st.min, st.median,
                               st.q1, st.q3, st.iqr, res.t_opt, res.t_hmc, res.t_diag,
                               res.t_recon, res.t_write, calls, mspc, fl * 1e-9, g, peak,
                               g / peak, res.hmc.mean_accept, res.hmc.total_divergences,
                               (double)C * T / st.median, res.ess_bulk_logp, res.ess_tail_logp,
                               res.rhat_logp, essps, res.rhat_worst, res.ess_bulk_min, desc);
        }
        fflush(stdout);
        gpdm_sample_result_free(&res);
    }
    free(samples);
    gpdm_skel_free(&skel);
    gpdm_model_free(&m);
    return status;
}
