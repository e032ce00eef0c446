/* sample: the sampling driver of `gpdm sample` (spec section 3). From a learned model it
 * makes C new motions ("chains", one per crowd member) of T frames each and writes them.
 * Owner: sample.
 *
 * PIPELINE (gpdm_sample_run, then gpdm_sample_write):
 *   1. gpdm_dyn from the model's X, starts and a (gen_dyn.h).
 *   2. Start frames x1, x2 per chain: training frames K, K+1 (start_frame = K, default 0;
 *      K and K+1 must lie in one training sequence), or GPDM_SAMPLE_START_RANDOM: chain c
 *      draws K uniformly among the N - S valid frames from u32 0 of (seed, c, iteration 0,
 *      INIT_FRAME): K = the floor(u * (N - S) / 2^32)-th valid frame in frame order.
 *   3. For every distinct start frame: mean prediction (or, init = TRAINING, the training
 *      trajectory from K on) and trajectory optimisation from it (SCG on E,
 *      gpdm_dyn_optimise_from, at most opt_iters iterations); distinct starts run in threads.
 *   4. HMC start of chain c: its optimised trajectory (free frames 3..T) plus a perturbation
 *      (gpdm_hmc_perturb with centre 0, then the centre added): coordinate k of frame t
 *      moves by perturb * sqrt(sigma^2(u^_t)) * z, the one-step predictive sd of the
 *      dynamics at the optimised trajectory (so "small" is relative to the model's own
 *      noise; the start lies near the typical set, not many sd away from it).
 *   5. HMC on p(X^) ~ exp(-E(X^) / tau) (hmc.h): warmup + iters iterations of leapfrog L
 *      steps, step size by search + dual averaging and (adapt_mass, default on, with at
 *      least GPDM_SAMPLE_MASS_MIN_WARMUP warm-up iterations) Stan's windowed diagonal mass
 *      matrix, eps0 = the smallest one-step predictive sd.
 *      Backend "ref": gpdm_hmc with a callback that evaluates gpdm_dyn_energy_batch in
 *      fixed blocks of GPDM_SAMPLE_BLOCK chains (the last block padded with copies of its
 *      first chain), spread over `threads` POSIX threads, each with its own workspace.
 *      Backend "cl": the energy on the device (gen_cl.h) for all chains in one launch set,
 *      and the HMC transitions on the device too (hmc_cl.h, the same options and draws).
 *      POOLED WARM-UP (pool = P > 0, an extension for crowds, docs/variety.md; 0 is the
 *      default): instead of every chain warming up on its own, P = min(P, C) pilot chains
 *      - chains 0 .. P-1's starts with their own seed, seed ^ GPDM_SAMPLE_POOL_SALT - run
 *      the warm-up with ONE step size (and mass matrix, as above) adapted from all of them
 *      (per_chain 0) and sample THIN ceil(C / P) iterations more; chain c = j P + p then starts from
 *      pilot p's draw at sampling iteration THIN (j + 1) - 1 (already in the typical set;
 *      its deviation from pilot p's optimised trajectory moved onto chain c's), and all C
 *      chains run their `iters` sampling iterations at the pilot's final step size and
 *      inverse mass, fixed (no search, no adaptation: each a valid HMC chain of the same
 *      target). The warm-up costs P chains instead of C. Chain c's output is independent
 *      of C once C >= P (the pilot's draws at an iteration do not depend on how many
 *      follow).
 *   6. The state to write for chain c: its final state (draws_out = 1) or draws_out states
 *      spaced evenly over the kept sampling draws, the last one always included. With
 *      smooth = s > 0 (an extension, docs/variety.md; 0 = the paper's form, the default)
 *      the deviation of each written latent trajectory x from its chain's optimised
 *      trajectory x* is low-passed over time before reconstruction:
 *      x~_t = x*_t + sum_u w(u - t) (x_u - x*_u) / sum_u w(u - t),
 *      w(d) = exp(-d^2 / (2 s^2)), |d| <= 3 s, over the frames of the trajectory (its ends
 *      averaged one-sided): the dynamics' own accelerations stay, the sampler's
 *      frame-to-frame noise goes.
 *   7. Reconstruction of every frame of every written state (recon.h; on the device for
 *      backend cl): poses and sigma_Y^2, then the distance of each frame to the nearest
 *      training pose (RMS over the angle columns - root orientation and joint angles - in
 *      degrees; the root velocity columns are left out, their units are not degrees).
 *   8. gpdm_sample_write: decode (pose.h) at the chain's placement, BVH (via
 *      gpdm_convert_to_bvh, scale 1, file units) and/or AMC on the model's ASF skeleton,
 *      chain_NNN.bvh / .amc (chain_NNN_dDD.* when draws_out > 1), latent.csv, sample.json;
 *      every file through gpdm_afile / the atomic mocap writers.
 *
 * BAD STATES. HMC never accepts a non-finite state (divergences are rejected), so a final
 * state is finite. If a state to write still fails (its reconstruction or decoding gives a
 * non-finite value), it is RESAMPLED FROM ITS LAST GOOD DRAW: the latest earlier kept draw
 * of that chain that reconstructs and decodes; with no such draw (keep_draws 0) the chain's
 * optimised start trajectory is written. Either case is counted in chain[c].fallback and
 * sample.json, with a warning on stderr from the CLI. Nothing non-finite is ever written.
 *
 * DETERMINISM. Every random draw is keyed by (seed, chain) (gpdm_rng.h), the energy of a
 * chain is computed in a block of fixed size at a fixed position (so BLAS sees the same
 * shapes whatever C is), threads only split blocks, and the step size and mass matrix are
 * adapted PER CHAIN by default (per_chain = 1): then chain c's output - motion files and its
 * latent.csv rows - is byte-identical for any number of chains and threads, and the same
 * seed gives byte-identical files (sample.json differs only in its last member, "timings").
 * With per_chain = 0 (one shared step size) chain c's path depends on the set of chains;
 * that is why per-chain adaptation is the default. Backend cl: the same holds for the cl
 * runs among themselves (the device sums in a fixed order), not between cl and ref.
 *
 * PLACEMENT of the decoded root paths (file units, heading in degrees about +y):
 *   GPDM_SAMPLE_PLACE_SAME (default): every chain at the training start (the codec's
 *     root_start x, z), heading 0 (as recorded) - the motions overlay the training clip;
 *   GPDM_SAMPLE_PLACE_LINE: chain c at root_start + (c * spacing, 0, 0), heading 0 (spacing 0:
 *     one skeleton height); chain c's place does not depend on C;
 *   settings.placement (C x 3: start x, start z, heading) overrides both (the crowd layer).
 *
 * OWNERSHIP. gpdm_sample_result owns its arrays (gpdm_sample_result_free, idempotent, on a
 * zeroed struct too). The model and skeleton are borrowed for the duration of each call.
 * settings.placement is borrowed during gpdm_sample_run and gpdm_sample_write (copied into
 * the result's chain records).
 *
 * Errors: GPDM_ERR_INVALID (bad settings: one line naming the setting), the model loader's
 * "MODEL:LINE: ..." (GPDM_ERR_PARSE/IO), GPDM_ERR_NUMERIC (the trajectory optimisation or
 * the HMC start failed), GPDM_ERR_CANCELLED (progress returned non-zero), GPDM_ERR_IO
 * (output folder or files), CL codes and GPDM_ERR_NO_OPENCL for backend cl. */
#ifndef GPDM_SAMPLE_H
#define GPDM_SAMPLE_H

#include <stdint.h>

#include "gen/gen_dyn.h"
#include "model/gpdm_model.h"
#include "core/gpdm_status.h"
#include "gen/hmc.h"
#include "mocap/mocap_skel.h"

#define GPDM_SAMPLE_START_RANDOM (-1)
#define GPDM_SAMPLE_BLOCK        8 /* chains per energy block (ref backend) */
#define GPDM_SAMPLE_POOL_SALT    0x706f6f6c5f776d75ull /* the pilot's seed: seed ^ this */
#define GPDM_SAMPLE_POOL_THIN    2 /* pilot sampling iterations between the draws handed on */
#define GPDM_SAMPLE_MASS_MIN_WARMUP 40 /* fewer warm-up iterations: no mass-matrix adaptation */
#define GPDM_SAMPLE_FMT_BVH      1u
#define GPDM_SAMPLE_FMT_AMC      2u

/* Defaults (see gpdm_sample_settings_init). */
#define GPDM_SAMPLE_CHAINS    16
#define GPDM_SAMPLE_FRAMES    120
#define GPDM_SAMPLE_WARMUP    100
#define GPDM_SAMPLE_ITERS     100
#define GPDM_SAMPLE_LEAPFROG  10
#define GPDM_SAMPLE_PERTURB   0.5
#define GPDM_SAMPLE_OPT_ITERS 200
/* gpdm_sample_run refuses (GPDM_ERR_INVALID, naming the sizes) a run whose estimated memory
 * (host arrays, kept draws, energy workspaces; device buffers for cl) exceeds this. */
#define GPDM_SAMPLE_MAX_BYTES (16.0 * 1073741824.0)

typedef enum gpdm_sample_backend { GPDM_SAMPLE_REF = 0, GPDM_SAMPLE_CL } gpdm_sample_backend;
/* Where the trajectory optimisation (PIPELINE 3) starts: the mean prediction from the two
 * start frames (the paper's form, default), or the training trajectory itself from the
 * start frame on (an extension, docs/variety.md: the learned dynamics of a one-shot,
 * non-cyclic clip - a kick, a jump - are unstable off the training path, so their mean
 * prediction leaves it within a second; the training path is a low-energy point the
 * optimiser and HMC then stay near), continued by the mean prediction past the end of the
 * start frame's sequence. */
typedef enum gpdm_sample_init { GPDM_SAMPLE_INIT_MEAN = 0, GPDM_SAMPLE_INIT_TRAINING } gpdm_sample_init;
typedef enum gpdm_sample_place {
    GPDM_SAMPLE_PLACE_SAME = 0,
    GPDM_SAMPLE_PLACE_LINE
} gpdm_sample_place;

/* Progress: stage "optimise" (once per distinct start when it finishes: iteration = starts
 * done, total = distinct starts), "warmup" / "sample" (after every HMC iteration), "pool"
 * (POOLED WARM-UP: after every iteration of the pilot, warm-up and sampling). */
typedef struct gpdm_sample_report {
    const char *stage;
    int iteration, total;   /* 1-based count in the stage, and the stage's total */
    double mean_accept;     /* HMC: this iteration's acceptance statistic, mean over chains */
    double eps;             /* HMC: mean step size used */
    long divergences;       /* HMC: this iteration, all chains */
    long total_divergences; /* HMC: since the start */
    /* HMC: per-chain values of this iteration (chains values each, borrowed for the call;
     * NULL in the "optimise" stage): acceptance statistic and the step size used */
    int chains;
    const double *chain_accept, *chain_eps;
} gpdm_sample_report;
typedef int (*gpdm_sample_progress)(void *inst, const gpdm_sample_report *r);

typedef struct gpdm_sample_settings {
    int chains;           /* C >= 1 (default GPDM_SAMPLE_CHAINS) */
    int frames;           /* T >= 3 (default GPDM_SAMPLE_FRAMES) */
    double tau;           /* temperature > 0 (default 1) */
    uint64_t seed;        /* default 1 */
    int start_frame;      /* K >= 0 or GPDM_SAMPLE_START_RANDOM (default 0) */
    int warmup;           /* warm-up iterations >= 0 (default GPDM_SAMPLE_WARMUP) */
    int iters;            /* sampling iterations >= 1 (default GPDM_SAMPLE_ITERS) */
    int leapfrog;         /* L >= 1 (default GPDM_SAMPLE_LEAPFROG) */
    gpdm_dyn_mode mode;   /* default GPDM_DYN_JOINT */
    gpdm_sample_backend backend; /* default GPDM_SAMPLE_REF */
    char device[256];     /* OpenCL device spec ("" = GPDM_DEVICE or the default rule) */
    unsigned formats;     /* GPDM_SAMPLE_FMT_* bits (default BVH) */
    int per_chain;        /* 1: step size and mass adapted per chain (default 1) */
    int adapt_mass;       /* 1: windowed diagonal mass matrix in warm-up (default 1) */
    double perturb;       /* start perturbation in one-step sd units (default 0.5) */
    int opt_iters;        /* SCG iteration cap of the trajectory optimisation (default 200) */
    gpdm_sample_init init; /* its start trajectory (default GPDM_SAMPLE_INIT_MEAN) */
    gpdm_sample_place place; /* default GPDM_SAMPLE_PLACE_SAME */
    double spacing;       /* PLACE_LINE distance between neighbours, file units (0: height) */
    const double *placement; /* NULL, or C x 3 (start x, start z, heading deg): borrowed */
    int keep_draws;       /* 1: keep all sampling draws (diagnostics, fallback; default 1) */
    int draws_out;        /* states written per chain, 1..iters (default 1: the final) */
    int threads;          /* ref energy threads, 0 = online CPUs up to 16 (default 0) */
    double smooth;        /* temporal low-pass of the written latents, Gaussian sd in
                             frames, 0 .. 1000 (default 0: none; PIPELINE 6) */
    int pool;             /* POOLED WARM-UP: 0 (default: every chain warms up on its own)
                             or P > 0 pilot chains (PIPELINE 5) */
    gpdm_sample_progress progress; /* NULL: none */
    void *progress_inst;
} gpdm_sample_settings;

/* PIPELINE 6's low-pass: X (IN/OUT, T x q frame-major, q <= 64) <- Xs + G (X - Xs), G the
 * Gaussian of sd frames (>= 0; 0: X unchanged) truncated at 3 sd and renormalised at the
 * ends. GPDM_ERR_INVALID on bad arguments, GPDM_ERR_NOMEM. */
int gpdm_sample_smooth_deviation(double *X, const double *Xs, int T, int q, double sd,
                                 gpdm_err *err);

void gpdm_sample_settings_init(gpdm_sample_settings *s /* OUT */);
/* Checks the settings that do not need the model (one-line GPDM_ERR_INVALID). */
int gpdm_sample_settings_check(const gpdm_sample_settings *s, gpdm_err *err);

/* Per written state (output motion o = c * draws_out + j). */
typedef struct gpdm_sample_motion {
    int chain, draw;           /* draw: sampling iteration (0-based) or -1 = optimised start */
    int fallback;              /* 0: the chosen state; 1: an earlier draw; 2: optimised start */
    double start_x, start_z, heading_deg;
    double E;                  /* energy of the written trajectory */
    double sigma2_mean, sigma2_max;   /* sigma_Y^2 over its T frames */
    double nearest_mean, nearest_max; /* distance to the nearest training pose, degrees */
} gpdm_sample_motion;

typedef struct gpdm_sample_chain {
    int start_frame;           /* training frame K of x1 (x2 = K + 1) */
    double accept_rate, accept_stat, eps;
    long divergences, warmup_divergences;
} gpdm_sample_chain;

/* A summary of one quantity over a set of values. */
typedef struct gpdm_sample_stat {
    double mean, sd, min, max;
} gpdm_sample_stat;

typedef struct gpdm_sample_result {
    int C, T, q, D, n, K;        /* n = (T-2) q variables per chain; K kept draws per chain */
    int M;                       /* written states: C * draws_out */
    char backend_desc[320];      /* "ref (2 threads)" or the device */
    gpdm_sample_chain *chain;    /* C */
    gpdm_sample_motion *motion;  /* M */
    double *latent;              /* M x T x q frame-major, the written trajectories */
    double *poses;               /* (M T) x D column-major, ld M T, mean added */
    double *sigma2;              /* M T */
    double *nearest;             /* M T, degrees */
    double *opt;                 /* distinct starts x T x q: optimised trajectories */
    int nopt;                    /* distinct start frames */
    int *opt_frame;              /* nopt: their K */
    double *opt_E0, *opt_E;      /* nopt: E at the mean prediction and after optimisation */
    int *opt_iters;              /* nopt */
    gpdm_hmc_result hmc;         /* moved from the driver (draws when keep_draws) */
    /* diagnostics (NaN when not computed: needs >= 2 chains and >= 2 kept draws) */
    double rhat_logp, rhat_basic_logp, ess_bulk_logp, ess_tail_logp;
    double rhat_worst, ess_bulk_min; /* over the n latent coordinates */
    int rhat_worst_frame, rhat_worst_dim, ess_min_frame, ess_min_dim; /* 1-based frame t */
    gpdm_sample_stat sigma2_stat, nearest_stat;             /* over all written frames */
    gpdm_sample_stat chain_sigma2_stat, chain_nearest_stat; /* over per-motion means */
    int fallbacks;                                          /* motions with fallback != 0 */
    double pool_eps;             /* POOLED WARM-UP: the pilot's step size (0: no pool) */
    long pool_calls;             /* its energy calls (each for the P pilot chains) */
    int pool_chains;             /* P (0: no pool) */
    /* timings, seconds (t_pool: the pilot's warm-up, part of t_hmc) */
    double t_dyn, t_opt, t_hmc, t_pool, t_diag, t_recon, t_write, t_total;
} gpdm_sample_result;

void gpdm_sample_result_init(gpdm_sample_result *r);
void gpdm_sample_result_free(gpdm_sample_result *r);

/* Steps 1-7 of the pipeline. res (OUT) is freed first (zeroed or valid). On failure it is
 * left freed, except GPDM_ERR_CANCELLED during HMC, which also frees it. */
int gpdm_sample_run(const gpdm_model *m, const gpdm_sample_settings *s,
                    gpdm_sample_result *res /* OUT */, gpdm_err *err);

/* Start position and heading of chain c (placement rules above; skel for the height). */
void gpdm_sample_place_of(const gpdm_model *m, const gpdm_skel *skel,
                          const gpdm_sample_settings *s, int c, double *x, double *z,
                          double *heading_deg);

/* Decodes written state o of res into a motion on skel (OUT; caller frees). */
int gpdm_sample_decode(const gpdm_model *m, const gpdm_skel *skel, const gpdm_sample_result *res,
                       int o, gpdm_motion *out /* OUT */, gpdm_err *err);

/* Loads the skeleton the model names: its skel_path as given, else relative to the folder of
 * model_path (may be NULL), else skel_abspath. override (may be NULL) is used instead when
 * given. ASF or BVH (by extension); checked against the model's pose codec (channel names).
 * used (OUT, may be NULL, size GPDM_MODEL_PATH_MAX): the path loaded. */
int gpdm_sample_load_skeleton(const gpdm_model *m, const char *model_path, const char *override,
                              gpdm_skel *skel /* OUT */, char *used /* OUT */, gpdm_err *err);

/* Step 8: creates dir (and missing parents), writes the motions, latent.csv and sample.json.
 * model_path and skel_path are recorded in sample.json (may be NULL). Fills
 * res->motion[].start_* and res->t_write. */
int gpdm_sample_write(const char *dir, const char *model_path, const char *skel_path,
                      const gpdm_model *m, const gpdm_skel *skel, const gpdm_sample_settings *s,
                      gpdm_sample_result *res, gpdm_err *err);

/* File name (no folder) of written state o: "chain_007.bvh" or "chain_007_d02.bvh" (ext
 * "bvh" or "amc"). */
void gpdm_sample_file_name(const gpdm_sample_result *res, int o, const char *ext, char *buf,
                           size_t n);

#endif
