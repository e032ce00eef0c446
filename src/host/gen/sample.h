/* sample: the sampling driver of `gpdm sample` (spec section 3). From a learned model it
 * makes C new motions ("chains", one per crowd member) of T frames each and writes them.
 * Owner: sample.
 *
 * PIPELINE (gpdm_sample_run, then gpdm_sample_write):
 *   1. gpdm_dyn from the model's X, starts and a (gen_dyn.h) - the exact predictor, or the
 *      sparse one over inducing points (settings.predictor, gen_pred.h SELECTION: by default
 *      a model learned with --inducing M samples with its sparse predictor, same M and
 *      kind); step 7's reconstruction uses the pose predictor of the same form.
 *   2. Start frames x1, x2 per chain: training frames K, K+1 (start_frame = K, default 0;
 *      K and K+1 must lie in one training sequence), or GPDM_SAMPLE_START_RANDOM: chain c
 *      draws K uniformly among the N - S valid frames from u32 0 of (seed, c, iteration 0,
 *      INIT_FRAME): K = the floor(u * (N - S) / 2^32)-th valid frame in frame order, or
 *      GPDM_SAMPLE_START_SEQUENCES: chain c starts at the first frame of a sequence, the
 *      chains spread over the sequences in proportion to their lengths
 *      (gpdm_sample_sequence_starts; one sequence: frame 0 for all), or per chain as given
 *      in start_frames (which overrides start_frame).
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
 * PRESETS (gpdm_sample_preset_apply; `gpdm sample --preset`, and for crowds crowd.h
 *   gpdm_crowd_preset_apply): named warm-up, iteration and pool counts, chosen by measurement
 *   (docs/variety.md "Presets"): BALANCED is the defaults exactly; FAST fewer iterations,
 *   BEST more, with a warm-up of at least GPDM_SAMPLE_MASS_MIN_WARMUP so the mass matrix is
 *   adapted. settings.preset only records which was applied (sample.json); the counts are
 *   the settings' own fields, so explicit values set after the preset override it.
 *
 * TIME BUDGET (settings.time_budget = B > 0 seconds; 0 = off, the default). The run counts
 *   from the start of gpdm_sample_run to the end of the HMC stage (set-up, trajectory
 *   optimisation, warm-up and sampling; the reconstruction after it is not counted). After
 *   the HMC starts are made, a PROBE evaluates the energy and gradient at the starts of
 *   every batch the HMC will run (the pilot's P chains when pooled, and all C): one
 *   evaluation untimed (first use), then timed ones until they add up to
 *   GPDM_SAMPLE_PROBE_MIN_S or GPDM_SAMPLE_PROBE_MAX_EVALS of them, their mean the
 *   per-evaluation cost (at least 2 and at most 9 evaluations per batch) - the warm-up
 *   length has to be fixed before the warm-up begins (dual averaging's final step and the
 *   mass-matrix windows depend on it), so the pooled warm-up's own first iterations come
 *   too late to choose it. gpdm_sample_budget_pick then predicts the HMC's cost from the
 *   evaluations it will make (gpdm_sample_budget_predict: per iteration the longest
 *   jittered trajectory, round(L (1 + 0.2)) evaluations, as the batch steps until its
 *   longest chain is done; one evaluation at each run's start; GPDM_SAMPLE_BUDGET_SEARCH
 *   per step-size search) and keeps settings.warmup and settings.iters (the most it runs)
 *   when they fit, else lowers the sampling iterations first, then the warm-up, to the
 *   largest counts that fit; never below the floor of GPDM_SAMPLE_BUDGET_MIN_WARMUP
 *   warm-up and GPDM_SAMPLE_BUDGET_MIN_ITERS (or draws_out) sampling iterations (each
 *   capped by the settings' own). When even the floor does not fit it runs the floor and
 *   says so (result.budget.fits = 0; the CLI warns on stderr). With settings.tau_of the
 *   temperature is then tau_of(tau_inst, warmup, iters) (the crowd's THE TEMPERATURE holds
 *   tau K fixed). The chosen counts, the probe's costs and the predicted and actual seconds
 *   are in result.budget and sample.json / crowd.json. Everything but the chosen counts is
 *   as without a budget (the probe draws no random numbers); the counts depend on the
 *   machine's speed and load, so a budget run is not reproducible across machines:
 *   --seed with fixed --warmup / --iters (no budget) is the reproducible route.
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

#include <stddef.h>
#include <stdint.h>

#include "gen/gen_dyn.h"
#include "gen/gen_pred.h"
#include "model/gpdm_model.h"
#include "core/gpdm_status.h"
#include "gen/hmc.h"
#include "mocap/mocap_skel.h"

#define GPDM_SAMPLE_START_RANDOM (-1)
#define GPDM_SAMPLE_START_SEQUENCES (-2) /* PIPELINE 2: the sequences' first frames, spread */
#define GPDM_SAMPLE_BLOCK        8 /* chains per energy block (ref backend) */
#define GPDM_SAMPLE_POOL_SALT    0x706f6f6c5f776d75ull /* the pilot's seed: seed ^ this */
#define GPDM_SAMPLE_POOL_THIN    2 /* pilot sampling iterations between the draws handed on */
#define GPDM_SAMPLE_MASS_MIN_WARMUP 40 /* fewer warm-up iterations: no mass-matrix adaptation */
#define GPDM_SAMPLE_PROBE_MIN_S  0.01 /* TIME BUDGET's probe: timed evaluations until they */
#define GPDM_SAMPLE_PROBE_MAX_EVALS 8 /* add up to this many seconds, or this many of them */
#define GPDM_SAMPLE_BUDGET_SEARCH 4 /* TIME BUDGET: evaluations allowed per step-size search */
#define GPDM_SAMPLE_BUDGET_MIN_WARMUP 10 /* TIME BUDGET floors (capped by the settings') */
#define GPDM_SAMPLE_BUDGET_MIN_ITERS  1
#define GPDM_SAMPLE_BUDGET_MAX_S 1e6     /* largest budget, seconds */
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
/* PRESETS of `gpdm sample` (BALANCED: the defaults above; docs/variety.md "Presets") */
#define GPDM_SAMPLE_FAST_WARMUP 40
#define GPDM_SAMPLE_FAST_ITERS  20
#define GPDM_SAMPLE_BEST_WARMUP 200
#define GPDM_SAMPLE_BEST_ITERS  200
/* gpdm_sample_run refuses (GPDM_ERR_INVALID, naming the sizes) a run whose estimated memory
 * (host arrays, kept draws, energy workspaces; device buffers for cl) exceeds this. */
#define GPDM_SAMPLE_MAX_BYTES (16.0 * 1073741824.0)

/* PRESETS; BALANCED is 0, so a zeroed or default settings struct records it. */
typedef enum gpdm_sample_preset {
    GPDM_SAMPLE_PRESET_BALANCED = 0,
    GPDM_SAMPLE_PRESET_FAST,
    GPDM_SAMPLE_PRESET_BEST
} gpdm_sample_preset;
/* "fast", "balanced", "best": returns 1 if known. */
int gpdm_sample_preset_parse(const char *s, gpdm_sample_preset *out /* OUT */);
/* The HMC's coordinates: OFF = the paper's (x, diagonal mass), LAPLACE = gen/precond.h's
 * banded Laplace preconditioner (HMC on z, x = x*_c + L_c^-T z per distinct start). */
typedef enum gpdm_sample_precond {
    GPDM_SAMPLE_PRECOND_OFF = 0,
    GPDM_SAMPLE_PRECOND_LAPLACE
} gpdm_sample_precond;

/* "off" / "laplace" (the LAPLACE PRECONDITIONER): 1 and *out set (out may be NULL), else 0. */
int gpdm_sample_precond_parse(const char *s, gpdm_sample_precond *out /* OUT */);
const char *gpdm_sample_precond_name(gpdm_sample_precond p);
const char *gpdm_sample_preset_name(gpdm_sample_preset p);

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
 * done, total = distinct starts), "budget" (TIME BUDGET: once, the counts chosen),
 * "warmup" / "sample" (after every HMC iteration), "pool" (POOLED WARM-UP: after every
 * iteration of the pilot, warm-up and sampling). */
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
    /* stage "budget" (TIME BUDGET, once, before the HMC): the choice (borrowed; else NULL) */
    const struct gpdm_sample_budget *budget;
} gpdm_sample_report;
typedef int (*gpdm_sample_progress)(void *inst, const gpdm_sample_report *r);

typedef struct gpdm_sample_settings {
    int chains;           /* C >= 1 (default GPDM_SAMPLE_CHAINS) */
    int frames;           /* T >= 3 (default GPDM_SAMPLE_FRAMES) */
    double tau;           /* temperature > 0 (default 1) */
    uint64_t seed;        /* default 1 */
    int start_frame;      /* K >= 0, GPDM_SAMPLE_START_RANDOM or _SEQUENCES (default 0) */
    const int *start_frames; /* NULL, or C start frames K (K, K + 1 in one sequence), chain
                                c's at [c]; overrides start_frame (borrowed) */
    int warmup;           /* warm-up iterations >= 0 (default GPDM_SAMPLE_WARMUP) */
    int iters;            /* sampling iterations >= 1 (default GPDM_SAMPLE_ITERS) */
    int leapfrog;         /* L >= 1 (default GPDM_SAMPLE_LEAPFROG) */
    gpdm_dyn_mode mode;   /* default GPDM_DYN_JOINT */
    gpdm_gen_pred_opts predictor; /* exact or sparse predictors (gen_pred.h; default AUTO:
                                     the model's own) */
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
    gpdm_sample_precond precond; /* LAPLACE PRECONDITIONER (precond.h). The library's default
                                    is OFF (the paper's HMC on x); `gpdm sample` sets
                                    LAPLACE, `gpdm crowd` keeps OFF */
    gpdm_sample_preset preset; /* PRESETS: the one applied (recorded only; default BALANCED) */
    double time_budget;   /* TIME BUDGET in seconds, 0 (default: off) or
                             0 < B <= GPDM_SAMPLE_BUDGET_MAX_S */
    /* TIME BUDGET: the temperature for the counts it chose (NULL: tau as set); called once,
     * from gpdm_sample_run, with tau_inst (borrowed) */
    double (*tau_of)(void *tau_inst, int warmup, int iters);
    void *tau_inst;
    gpdm_sample_progress progress; /* NULL: none */
    void *progress_inst;
} gpdm_sample_settings;

/* PIPELINE 6's low-pass: X (IN/OUT, T x q frame-major, q <= 64) <- Xs + G (X - Xs), G the
 * Gaussian of sd frames (>= 0; 0: X unchanged) truncated at 3 sd and renormalised at the
 * ends. GPDM_ERR_INVALID on bad arguments, GPDM_ERR_NOMEM. */
int gpdm_sample_smooth_deviation(double *X, const double *Xs, int T, int q, double sd,
                                 gpdm_err *err);

void gpdm_sample_settings_init(gpdm_sample_settings *s /* OUT */);
/* PRESETS: sets s's warmup, iters and pool to preset p's for `gpdm sample`, and s->preset. */
void gpdm_sample_preset_apply(gpdm_sample_settings *s, gpdm_sample_preset p);
/* Checks the settings that do not need the model (one-line GPDM_ERR_INVALID). */
int gpdm_sample_settings_check(const gpdm_sample_settings *s, gpdm_err *err);
/* GPDM_SAMPLE_START_SEQUENCES: the start frame of each of C chains into K (OUT, C entries):
 * the first frame of its sequence. The U = (0 < slots < C ? slots : C) slots are shared out
 * over the sequences of >= 2 frames in proportion to their frame counts (largest
 * remainders, ties to the lower index), every such sequence getting at least one slot when
 * U allows, and interleaved (smooth weighted round robin: each prefix of the slots stays
 * close to the proportions); chain c takes slot c mod U. The sampler passes slots = the
 * POOLED WARM-UP's P when it pools (so chain j P + p shares pilot p's sequence), else C.
 * GPDM_ERR_INVALID when no sequence has 2 frames, GPDM_ERR_NOMEM. */
int gpdm_sample_sequence_starts(const gpdm_model *m, int C, int slots, int *K /* OUT */,
                                gpdm_err *err);

/* ---- TIME BUDGET: the cost model and the choice (pure functions) ------------------------ */
typedef struct gpdm_sample_budget_job {
    double budget_s;      /* B > 0: seconds for the run up to the end of HMC */
    double spent_s;       /* >= 0: already spent (set-up, optimisation, the probe) */
    double eval_warm_s;   /* >= 0: one evaluation of the chains that warm up (the pilot's P
                             when pooled, else all C) */
    double eval_all_s;    /* >= 0: one evaluation of all C chains */
    int evals_per_iter;   /* >= 1: evaluations per HMC iteration (the longest trajectory) */
    int pooled;           /* 1: POOLED WARM-UP (then min_warmup >= 1: the pilot warms up) */
    int pilot_iters;      /* >= 0: the pilot's sampling iterations (THIN ceil(C / P)) */
    int adapt_mass;       /* 1: with warm-up >= GPDM_SAMPLE_MASS_MIN_WARMUP the mass-matrix
                             windows each add a step-size search */
    int warmup, iters;    /* the most to run (the settings'): warmup >= 0, iters >= 1 */
    int min_warmup, min_iters; /* the floors: 0 <= min_warmup <= warmup,
                                  1 <= min_iters <= iters */
} gpdm_sample_budget_job;

typedef struct gpdm_sample_budget {
    double budget_s;          /* 0: no budget (the rest unset) */
    int want_warmup, want_iters; /* the settings' counts */
    int warmup, iters;        /* chosen */
    int fits;                 /* 1: predicted within the budget; 0: the floor, over it */
    int trimmed;              /* 1: fewer than wanted */
    double eval_warm_s, eval_all_s; /* the probe's costs */
    int evals_per_iter;
    double spent_s;           /* before the HMC's first iteration (set-up, optimisation, probe) */
    double predicted_s;       /* spent + the predicted HMC, for the chosen counts */
    double actual_s;          /* measured: run start to the end of HMC */
} gpdm_sample_budget;

/* Seconds the job takes with warmup w and sampling iterations i (spent_s included):
 *   warm-up chains: (1 + S(w) + e (w + pilot_iters)) eval_warm_s when pooled and w > 0,
 *                   then all: (1 + e i) eval_all_s;
 *   not pooled:     (1 + S(w) + e (w + i)) eval_all_s,
 * e = evals_per_iter, S(w) = GPDM_SAMPLE_BUDGET_SEARCH (1 + the mass-matrix updates of a
 * w-iteration warm-up when adapt_mass and w >= GPDM_SAMPLE_MASS_MIN_WARMUP). */
double gpdm_sample_budget_predict(const gpdm_sample_budget_job *j, int w, int i);
/* The TIME BUDGET's choice into out (OUT: warmup, iters, fits, trimmed, predicted_s,
 * budget_s, want_*, the costs): iters the largest in [min_iters, iters] that fits with the
 * full warm-up; if even min_iters does not, warmup the largest in [min_warmup, warmup] that
 * fits with min_iters; if none, the floors with fits = 0. GPDM_ERR_INVALID (one line naming
 * the field) for a job outside the ranges above. */
int gpdm_sample_budget_pick(const gpdm_sample_budget_job *j, gpdm_sample_budget *out /* OUT */,
                            gpdm_err *err);

/* One line (no newline) into buf (n bytes) saying what the budget chose and why: "budget 10
 * s: warm-up 20, 3 sampling iteration(s) (...; predicted 8.12 s)". */
void gpdm_sample_budget_describe(const gpdm_sample_budget *b, char *buf, size_t n);

/* The record as the JSON member "time_budget" of an open object (sample.json, crowd.json;
 * counts: what the seconds cover, a sentence). */
struct gpdm_json;
void gpdm_sample_budget_json(struct gpdm_json *j, const gpdm_sample_budget *b, const char *counts);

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
    gpdm_gen_pred_choice predictor; /* the predictors' form and sizes (gen_pred.h) */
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
    int warmup, iters;           /* the counts run: the settings', or the TIME BUDGET's */
    double tau;                  /* the temperature used (settings.tau, or tau_of's) */
    gpdm_sample_budget budget;   /* TIME BUDGET (budget.budget_s 0: none) */
    double pool_eps;             /* POOLED WARM-UP: the pilot's step size (0: no pool) */
    long pool_calls;             /* its energy calls (each for the P pilot chains) */
    int pool_chains;             /* P (0: no pool) */
    /* timings, seconds (t_pool: the pilot's warm-up, part of t_hmc) */
    double t_dyn, t_opt, t_hmc, t_pool, t_diag, t_recon, t_write, t_total;
    double t_precond;            /* the LAPLACE PRECONDITIONER's build (part of t_hmc) */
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
