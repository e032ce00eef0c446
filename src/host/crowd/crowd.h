/* crowd: a crowd scene from one learned model (`gpdm crowd`). Samples one motion per agent
 * (sample.h: the generation HMC), places every agent on the floor (layout, heading,
 * start-time offset) so that no two agents' roots come closer than a minimum distance at
 * any frame, and writes the scene: one BVH per agent already placed in world space, one
 * glTF 2.0 scene of all agents (scene_gltf.h), a JSON manifest, and the previews an
 * animator looks at (crowd_viz.c). Owner: crowd (files crowd.h, crowd.c, crowd_viz.c).
 *
 * UNITS AND AXES. The scene is in METRES, y up, the floor is the x-z plane, and the crowd
 * walks towards +z (glTF's "front" of an asset): the model's file units are converted with
 * unit_m (gpdm_skel_unit_m: 0.0254 / 0.45 m for CMU ASF; a BVH skeleton carries no units,
 * then unit_m is the UNIT GUESS of mocap.h - m, CMU's, in, cm or mm, whichever makes the
 * figure closest to 1.7 m: a figure keeps its own size - unless given). Headings are degrees about +y,
 * right-handed (gpdm_rot_axis(1, h)): a direction of yaw a (angle from +z towards +x)
 * becomes yaw a + h.
 *
 * PLACEMENT (gpdm_crowd_place), on root paths given relative to their own first frame at
 * heading 0 (paths->xz, metres). Agent i gets a layout point P_i (its root position at scene
 * frame 0), a facing yaw F_i, heading h_i = F_i - travel_yaw + jitter_i and a start-time
 * offset o_i; its root at scene frame t (0 <= t < T) is
 *     W_i(t) = P_i + R(h_i) (rel_i(o_i + t) - rel_i(o_i)).
 * Layouts (spacing s between neighbours, the crowd centred on the origin):
 *   grid    ceil(sqrt(n)) columns side by side along x, rows one behind the other along z
 *           (row 0 in front), all facing +z - a marching block;
 *   line    one rank side by side along x, facing +z;
 *   random  points in a square of side 1.6 s sqrt(n), drawn one by one (200 darts each, the
 *           first at >= s from all earlier points, else the farthest dart), facing +z;
 *   circle  on a circle whose chord between neighbours is s, each facing along the circle
 *           (counter-clockwise seen from above): a procession that opens outwards.
 * Heading jitter: uniform in [-J, J] degrees. START-TIME OFFSET (phase): the motions are
 * sampled max_offset frames longer than shown, and agent i shows frames o_i .. o_i + T - 1
 * of its own motion, o_i uniform in 0..max_offset - as if it had started walking o_i frames
 * before the scene began. Chosen over "hold the first pose for o_i frames" (agents frozen
 * in mid-stride, then all starting together) and over a cyclic shift (a jump of the root
 * where the clip wraps): every agent walks through every frame and no two are in lock-step.
 *
 * THE MINIMUM-DISTANCE GUARANTEE. After placing, every pair (i, j) is checked at every scene
 * frame: |W_i(t) - W_j(t)| on the floor >= min_dist (pairs whose path boxes are further
 * apart are skipped exactly). Violations are resolved deterministically, in rounds: of each
 * violating pair (in index order, pairs with an agent already chosen this round skipped)
 * the agent re-placed fewer times so far (a tie: the higher index) is re-placed (attempt
 * a = its count of re-placements): a new heading jitter J 0.7^a (2u - 1) (the headings
 * converge to parallel), its layout point pushed away from the partner (direction at the
 * pair's closest frame) by the distance missing + 0.02 s, accumulated over its attempts up
 * to 0.5 s, and nudged by 0.15 s min(1, a / 3) u' in a random direction. After max_rounds rounds
 * without success the spacing grows by grow and the whole layout starts again; after max_grow
 * growths it fails with GPDM_ERR_NUMERIC naming the closest pair, its distance and the frame. Every
 * draw is a Philox uniform keyed by (seed, agent), iteration = attempt, purpose
 * GPDM_RNG_PLACEMENT (sub-stream 0: k = 0 heading, 1 offset, 2-3 nudge; sub-stream 1: the
 * random layout's darts, iteration = dart): the same inputs give the same placement.
 *
 * THE LENGTH. A crowd of a cyclic clip (a walk: its training sequence closes into a loop,
 * gen/cycle.h) is 2 s long by default and may be any length: the sampler starts from the
 * training path wrapped around its loop (sample.h GPDM_SAMPLE_INIT_TRAINING). A clip that is
 * not cyclic (a kick, a jump) is as long as the clip by default - its frames from the start
 * frame on, less the largest phase offset - and a longer request is refused (one line that
 * names the limit) unless settings.extrapolate, when the dynamics run past the clip's end.
 * SEVERAL CLIPS: the crowd's default start (sample.h GPDM_SAMPLE_START_SEQUENCES) puts the
 * agents on every sequence of a multi-clip model, in proportion to their lengths, each from
 * its clip's first frame (the drift guard's redraws keep each agent's start); the crowd is
 * cyclic when all of them are, else as long as the shortest non-cyclic one allows (cyclic
 * ones loop), and a longer non-cyclic clip - at the default length - shows its most active
 * stretch of that many frames (the window of the longest training latent path) rather than
 * its first frames (10_01 stands 4 of its 6.7 s). crowd.json: each agent's "sequence" and
 * "sequence_motion", clip.sequences (each one's motion, frames, start frame, agents).
 *
 * THE TEMPO (settings.tempo = A > 0, an extension: docs/variety.md). People doing the same
 * thing do not keep the same time: every agent's sampled motion is replayed on its own clock
 *     tau(t) = r t + c (sin(2 pi k t / L + phi) - sin phi),   c = a L / (2 pi k),
 * L = len - 1, k in {1, 2}, phi uniform in [0, 2 pi), drawn from the agent's own stream
 * (GPDM_RNG_TEMPO of its seed and chain). A cyclic clip: its own pace r uniform in
 * [1 - A, 1 + A] (the sampler makes (1 + A) len frames so the fastest has enough) and a
 * modulation a uniform in [-A/2, A/2]; a clip that is not cyclic: r = 1 (it ends on time,
 * tau(L) = L) and a uniform in [-1.5 A, 1.5 A]. The local tempo tau'(t) = r + a cos(...)
 * stays positive (A <= 0.5). The pose vectors (and latents) are interpolated linearly at tau(t) - the angles
 * are unwrapped along time, the frames 1/60 s apart - and the root velocity columns scaled
 * by tau'(t), so the path keeps its shape and the feet their contacts. Poses stay training
 * poses: unlike temperature, the tempo adds variety without taking the agents off the
 * clip. 0: off.
 *
 * VARIETY AND DRIFT (crowd_variety.c). Two agents "move alike but never identically" when
 * their joint angles differ by a visible amount after the better of their phases is found:
 * the distance between agents a and b is min over shifts s in [-S, S] (S = max_shift) of
 * the RMS over the frames t that both have (t and t + s in 0..len-1; S is capped at len/2)
 * and over the JOINT-ANGLE columns (role GPDM_POSE_ANGLE: not the root orientation, not the
 * root velocity) of P_a(t) - P_b(t + s), in degrees, on the sampled poses (the whole len
 * frames, before placement). The crowd's spread is the mean of it over the pairs (all pairs
 * while n (n - 1) / 2 <= GPDM_CROWD_VARIETY_PAIRS, else each agent against the next
 * GPDM_CROWD_VARIETY_PAIRS / n indices, cyclically); each agent records its most similar
 * other agent. Drift of an agent: the largest, over its frames, distance from its latent
 * point to the nearest training latent, also in units of the dynamics kernel's RBF length
 * scale l = 1 / sqrt(a2) (k_X = a1 exp(-|x - x'|^2 / (2 l^2)) + ...): beyond a few l the
 * dynamics only extrapolate linearly and the poses fall back towards the mean pose.
 * THE TEMPERATURE. At tau = 1 the agents are the model's own posterior samples, and a GPDM
 * learns very small dynamics noise (1/a4; 07_01 reaches the clamp a4 = 1e6), so they come
 * out nearly identical (0.04 deg apart, docs/variety.md). Sampling exp(-E/tau) scales the
 * dynamics noise variance by tau, so the crowd picks tau by the noise it wants: with
 * settings.tau_auto, tau = max(1, a4 (R s)^2 K0 / K), s = the median distance between
 * consecutive training latents, K = warm-up + sampling iterations, K0 =
 * GPDM_CROWD_VARIETY_ITERS (gpdm_crowd_auto_tau): at K = K0 a one-step noise sd of R s, a
 * fraction R of a typical step along the training trajectory, whatever the model's a4 and
 * latent scale. The K0 / K: the agents are a short HMC run from one optimised trajectory,
 * far from mixed, and they spread like a diffusion, spread^2 ~ tau K (measured on 07_01:
 * spread^2 / (tau K) = 2-5e-5 deg^2 from tau 1 to 16384 and K 50 to 200), so holding tau K
 * fixed keeps the variety, and the closeness to the clip, when the run is made longer.
 * With the markov energy (sample.h; the crowd's default, THE SAMPLER) tau is multiplied by
 * GPDM_CROWD_MARKOV_TAU: its per-step terms leave out the joint form's coupling of the
 * frames, and at the same tau its agents sit further from the clip (07_01, 24 agents,
 * pooled: R 0.25 joint and R 0.10 markov - a factor 0.16 on tau - gave the same nearest
 * pose, 1.80 / 1.81 cm, and pairwise distance, 7.71 / 7.72 cm). The factor is 0.13, a
 * little cooler, because at 100 agents with 0.16 the kick 10_03's agents skated (x1.39,
 * nearest 3.4 cm; with 0.10: x0.62, 1.5 cm, pairwise 10.1 cm against 11.1 cm for the
 * joint energy's per-agent warm-up), and not 0.10 because the slow walk 07_05's 8 agents
 * then came 4.38 cm apart, below its own cycle-to-cycle 4.89 cm (0.13: 4.95 cm; every
 * other measure of scripts/quality-bench the same at both).
 * With the Laplace preconditioner (settings.sample.precond, sample.h; off by default) the
 * agents are posterior draws along the directions the dynamics leave free, not a diffusion
 * from one path, so tau does not follow K: tau = (R / GPDM_CROWD_VARIETY)^2 (1 at the default
 * R and at R 0). Measured on 07_01, 24 agents: tau 1 gave nearest 1.31 cm, pairwise 7.46 cm,
 * jitter x1.03, skate x0.52 (the defaults without it: 1.28 cm, 7.40 cm, x0.99, x0.48); tau 2
 * nearest 3.00 cm and tau 4 4.94 cm, coverage 43 %: warmer than the posterior drifts.
 * THE SAMPLER (the defaults of gpdm_crowd_settings_init; bench/report/THROUGHPUT.md):
 * the markov energy, the pooled warm-up (sample.h) of P = max(GPDM_CROWD_POOL,
 * ceil(n / GPDM_CROWD_POOL_PER)) pilot chains for GPDM_CROWD_WARMUP iterations (a shared
 * step size; no mass matrix below sample.h's GPDM_SAMPLE_MASS_MIN_WARMUP), then
 * GPDM_CROWD_ITERS sampling iterations per agent. One pilot per 8 agents, because the
 * agents are not at equilibrium (THE TEMPERATURE: they spread like a diffusion): agent
 * j P + p starts from its pilot's draw 2 (j + 1) iterations after the warm-up, so with 8
 * pilots for 1000 agents the last ones were 250 iterations older than the first and sat
 * further from the clip (1000 agents of 07_01: nearest 4.1 cm, jitter x1.34, skate x1.25,
 * against 2.3 cm, x1.08, x0.85 for 100). 20 + 3 iterations gave the same measures as
 * 30 + 5 (07_01, 100 agents). Against the joint energy with every agent's own warm-up of
 * 40 + 10 iterations it is as close to the clip and as varied (issue 12's measures,
 * bench/report/THROUGHPUT.md) at a sixth of the chain evaluations; the joint form and
 * per-agent warm-up stay selectable (--mode joint --pool 0).
 * THE PRESETS AND THE TIME BUDGET (settings.sample.preset, .time_budget; sample.h PRESETS
 * and TIME BUDGET): fast, balanced (the defaults above) and best set the pilot's warm-up,
 * the agents' sampling iterations and the agents per pilot chain (GPDM_CROWD_FAST_* /
 * _BEST_*). A time budget lowers the sampling iterations, then the warm-up, until the
 * sampler's predicted time to the end of HMC fits; with tau_auto the temperature follows
 * the counts chosen (tau K held, THE TEMPERATURE: sample.tau_of), so the variety asked for
 * stays. The drift guard's redraws run at the counts and temperature of the first run,
 * without a budget of their own (they come on top of it; at the defaults there are none).
 * THE DRIFT GUARD (settings.max_drift = G > 0): after sampling, every agent with drift > G l
 * is redrawn: round r = 1 .. settings.redraw samples the k agents still beyond G as chains
 * 0..k-1 of one run with seed s + r * 0x9E3779B97F4A7C15 (mod 2^64; s = the crowd's seed,
 * the same settings otherwise); agent i takes the new motion when its drift is smaller than
 * the one it has. A round that brings no agent within G ends the redrawing (the drift is
 * then the model's - its mean dynamics leave the training region - not the draw's; 07_02
 * at 60 fps drifts so at every seed, docs/variety.md). Agents still beyond G after the last round
 * are counted in gpdm_crowd.drifted (the CLI names them in a warning). The warm-up traces stay
 * those of the first run; the manifest records each agent's seed, chain and redraws.
 *
 * OWNERSHIP. gpdm_crowd_placement and gpdm_crowd own their arrays (their _free functions are
 * idempotent and accept zeroed structs). The model and skeleton are borrowed. */
#ifndef GPDM_CROWD_H
#define GPDM_CROWD_H

#include <stdint.h>

#include "model/gpdm_model.h"
#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"
#include "crowd/footlock.h"
#include "crowd/quality.h"
#include "gen/cycle.h"
#include "gen/sample.h"

typedef enum gpdm_crowd_layout {
    GPDM_CROWD_GRID = 0,
    GPDM_CROWD_RANDOM,
    GPDM_CROWD_LINE,
    GPDM_CROWD_CIRCLE
} gpdm_crowd_layout;

/* Defaults. */
#define GPDM_CROWD_AGENTS      16
#define GPDM_CROWD_SPACING_M   1.5
#define GPDM_CROWD_MIN_DIST_M  0.75
#define GPDM_CROWD_HEADING_DEG 8.0
#define GPDM_CROWD_ROUNDS      64
#define GPDM_CROWD_GROWS       12
#define GPDM_CROWD_GROW        1.15

/* "grid", "random", "line", "circle": returns 1 if known. */
int gpdm_crowd_layout_parse(const char *s, gpdm_crowd_layout *out);
const char *gpdm_crowd_layout_name(gpdm_crowd_layout l);

/* ---- placement ------------------------------------------------------------------------- */
typedef struct gpdm_crowd_paths {
    int n;            /* agents >= 1 */
    int T;            /* scene frames >= 1 */
    int len;          /* frames per path, >= T + max_offset */
    const double *xz; /* n x len x 2: xz[(i*len + f)*2 + {0 x, 1 z}], metres, heading 0
                       * (borrowed) */
} gpdm_crowd_paths;

typedef struct gpdm_crowd_place_opts {
    gpdm_crowd_layout layout; /* default grid */
    double spacing;           /* > 0 (default GPDM_CROWD_SPACING_M) */
    double min_dist;          /* >= 0 (default GPDM_CROWD_MIN_DIST_M; 0: no check) */
    double heading_jitter;    /* degrees in [0, 180] (default GPDM_CROWD_HEADING_DEG) */
    double travel_yaw;        /* yaw of the motions' travel at heading 0 (default 0) */
    int max_offset;           /* start-time offsets 0..max_offset frames (default 0) */
    uint64_t seed;            /* default 1 */
    int max_rounds, max_grow; /* defaults GPDM_CROWD_ROUNDS, GPDM_CROWD_GROWS */
    double grow;              /* > 1 (default GPDM_CROWD_GROW) */
} gpdm_crowd_place_opts;
void gpdm_crowd_place_opts_init(gpdm_crowd_place_opts *o /* OUT */);

typedef struct gpdm_crowd_agent {
    double x, z;        /* root at scene frame 0, metres */
    double heading_deg; /* h_i */
    int offset;         /* o_i, frames */
    int replaced;       /* re-placements this agent needed (in the final layout) */
} gpdm_crowd_agent;

typedef struct gpdm_crowd_placement {
    int n;
    gpdm_crowd_agent *agent; /* n (owned) */
    double spacing;          /* spacing of the final layout (>= the requested one) */
    int rounds, grows;       /* rounds in the final layout, spacing growths */
    int replaced;            /* re-placements in the final layout, all agents */
    double closest;          /* smallest root distance over all pairs and frames (INF: n 1) */
    int closest_a, closest_b, closest_frame; /* -1 when n == 1 */
} gpdm_crowd_placement;
void gpdm_crowd_placement_free(gpdm_crowd_placement *p);

/* Places n agents (see PLACEMENT); out is freed first (zeroed or valid). GPDM_ERR_INVALID
 * for bad options or paths (non-finite), GPDM_ERR_NUMERIC when impossible. */
int gpdm_crowd_place(const gpdm_crowd_paths *p, const gpdm_crowd_place_opts *o,
                     gpdm_crowd_placement *out /* OUT */, gpdm_err *err);
/* W_i(t) of agent i (formula above). */
void gpdm_crowd_world(const gpdm_crowd_paths *p, const gpdm_crowd_agent *a, int i, int t,
                      double *x /* OUT */, double *z /* OUT */);
/* Smallest floor distance over all pairs of n paths at every frame: xz is n x T x 2 (world
 * positions, frame-major per agent). *a, *b, *frame (may be NULL) get the pair (a < b) and
 * frame; INFINITY (and -1) when n < 2. */
double gpdm_crowd_min_distance(const double *xz, int n, int T, int *a, int *b, int *frame);

/* ---- variety and drift (crowd_variety.c; see VARIETY AND DRIFT) ------------------------ */
#define GPDM_CROWD_VARIETY_PAIRS 20000 /* pairs evaluated at most */
#define GPDM_CROWD_ALIGN_S       0.5   /* max_shift of the crowd's measure: half a second */
#define GPDM_CROWD_MAX_DRIFT     0.5   /* default drift guard, in l (docs/variety.md) */
#define GPDM_CROWD_VARIETY       0.25  /* default R of THE TEMPERATURE (docs/variety.md) */
#define GPDM_CROWD_NN_SKIP       3     /* THE TEMPERATURE's s: time neighbours left out, frames */
#define GPDM_CROWD_TEMPO         0.2   /* default THE TEMPO A (docs/variety.md) */
#define GPDM_CROWD_CYCLIC_S      2.0   /* default length of a cyclic clip's crowd, seconds */
#define GPDM_CROWD_SMOOTH_S      0.15  /* default low-pass of the agents' latent deviations,
                                          Gaussian sd in seconds (sample.h PIPELINE 6) */
#define GPDM_CROWD_VARIETY_ITERS 50    /* K0 of THE TEMPERATURE */
#define GPDM_CROWD_MARKOV_TAU    0.13  /* THE TEMPERATURE's factor for the markov energy */
/* THE SAMPLER's defaults (crowd.h THE SAMPLER, docs/variety.md, bench/README.md) */
#define GPDM_CROWD_MODE          GPDM_DYN_MARKOV
#define GPDM_CROWD_POOL          8     /* pilot chains of the pooled warm-up, at least */
#define GPDM_CROWD_POOL_PER      8     /* ... and one per this many agents */
#define GPDM_CROWD_POOL_AUTO     (-1)  /* settings.sample.pool: max(POOL, ceil(n / POOL_PER)) */
#define GPDM_CROWD_WARMUP        20    /* the pilot's warm-up iterations */
#define GPDM_CROWD_ITERS         3     /* every agent's sampling iterations */
#define GPDM_CROWD_REDRAW        3     /* default redraw rounds */
/* THE PRESETS (gpdm_crowd_preset_apply, `gpdm crowd --preset`; BALANCED is the defaults
 * above; measured in docs/variety.md "Presets"): warm-up of the pilot, every agent's
 * sampling iterations, agents per pilot chain of the pool (at least GPDM_CROWD_POOL) */
#define GPDM_CROWD_FAST_WARMUP   10
#define GPDM_CROWD_FAST_ITERS    1
#define GPDM_CROWD_FAST_POOL_PER 16    /* fewer pilots: 8 for 100 agents, 63 for 1000 */
#define GPDM_CROWD_BEST_WARMUP   40    /* >= sample.h GPDM_SAMPLE_MASS_MIN_WARMUP: mass matrix */
#define GPDM_CROWD_BEST_ITERS    10
#define GPDM_CROWD_BEST_POOL_PER 8     /* one per 4 put 07_01's agents further from the clip
                                          (100 agents: nearest 2.36 against 1.63 cm) */

typedef struct gpdm_crowd_diag {
    int similar;        /* the most similar other agent (-1 when there is none) */
    double similar_deg; /* the aligned RMS joint-angle distance to it, degrees (NaN: none) */
    int similar_shift;  /* the alignment: frame t of this agent ~ frame t + shift of it */
    double drift;       /* largest distance to the nearest training latent (latent units) */
    double drift_ls;    /* drift / l (dynamics length scale) */
    double sigma2_max;  /* largest sigma_Y^2 over its frames */
    double nearest_mean, nearest_max; /* distance to the nearest training pose, degrees */
} gpdm_crowd_diag;

typedef struct gpdm_crowd_variety {
    double spread_mean_deg; /* mean aligned distance over the evaluated pairs (NaN: none) */
    double spread_min_deg;  /* the most similar pair's (NaN: none) */
    int min_a, min_b;       /* that pair (-1: none) */
    int pairs;              /* pairs evaluated */
    int max_shift;          /* S, frames */
    int columns;            /* joint-angle columns compared */
    double ls_dyn;          /* l = 1 / sqrt(a2) */
    double drift_ls_max;    /* largest drift over the agents, in l */
} gpdm_crowd_variety;

/* Aligned distance of two motions a, b (T frames of na values each, frame-major:
 * a[t * na + k]) as in VARIETY AND DRIFT; *shift (may be NULL) gets the best s. */
double gpdm_crowd_pose_distance(const double *a, const double *b, int T, int na, int max_shift,
                                int *shift /* OUT */);
/* Drift of a latent trajectory x (T x q frame-major) from the model's training latents. */
double gpdm_crowd_latent_drift(const gpdm_model *m, const double *x, int T);
/* l = 1 / sqrt(a2) of the model's dynamics kernel. */
double gpdm_crowd_dyn_length_scale(const gpdm_model *m);
/* The pilot chains of the pooled warm-up for n agents: pool itself, or for
 * GPDM_CROWD_POOL_AUTO max(GPDM_CROWD_POOL, ceil(n / GPDM_CROWD_POOL_PER)) (THE SAMPLER). */
int gpdm_crowd_pool_of(int pool, int n);
/* The same with per agents per pilot (>= 1) for GPDM_CROWD_POOL_AUTO (settings.pool_per). */
int gpdm_crowd_pool_rule(int pool, int n, int per);
/* THE TEMPERATURE: tau for variety R (>= 0) and K = iterations (warm-up + sampling; <= 0:
 * K = GPDM_CROWD_VARIETY_ITERS); *step (OUT, may be NULL): s. */
double gpdm_crowd_auto_tau(const gpdm_model *m, double R, int iterations, double *step /* OUT */);
/* Variety and drift of the res->M sampled motions (draws_out = 1: motion i = agent i):
 * v (OUT) and d (OUT, res->M records). pairs 0: the drift and pose figures only (the
 * pairwise distances, most similar agents and spread left NaN / -1: the drift guard needs
 * none of them, and THE TEMPO recomputes them on the motions written). */
int gpdm_crowd_variety_compute(const gpdm_model *m, const gpdm_sample_result *res, int max_shift,
                               int pairs, gpdm_crowd_variety *v /* OUT */,
                               gpdm_crowd_diag *d /* OUT */, gpdm_err *err);

/* ---- the whole scene ------------------------------------------------------------------- */
typedef struct gpdm_crowd_settings {
    int agents;                  /* >= 1 (default GPDM_CROWD_AGENTS) */
    int frames;                  /* scene frames T >= 3, or 0 (default): THE LENGTH */
    int extrapolate;             /* 1: a non-cyclic clip may be asked for more frames than it
                                  * has (the dynamics run past its end); 0 (default): refused */
    gpdm_crowd_place_opts place; /* seed: sample.seed is used */
    int phase_jitter;            /* 1: start-time offsets (default 0) */
    int phase_max;               /* max offset in frames; 0 (default): 1 s of motion */
    double max_drift;            /* drift guard, in dynamics length scales l (VARIETY AND
                                  * DRIFT): agents whose latents come farther than this from
                                  * every training latent are redrawn; 0: off (default
                                  * GPDM_CROWD_MAX_DRIFT) */
    int redraw;                  /* redraw rounds (default GPDM_CROWD_REDRAW); 0: only
                                  * flag them (gpdm_crowd.drifted) */
    int tau_auto;                /* 1 (default): the sampling temperature from variety (THE
                                  * TEMPERATURE); 0: sample.tau as given */
    double variety;              /* R >= 0 of THE TEMPERATURE (default GPDM_CROWD_VARIETY) */
    double unit_m;               /* metres per file unit; 0 (default): see UNITS */
    double tempo;                /* THE TEMPO's A in [0, 0.5] (default GPDM_CROWD_TEMPO; 0: off) */
    double smooth_s;             /* temporal low-pass of the agents' latent deviations, sd in
                                  * seconds (sample.h PIPELINE 6; default GPDM_CROWD_SMOOTH_S;
                                  * 0: none); sample.smooth is set from it */
    int foot_lock;               /* 1 (default): feet in ground contact kept in place by
                                  * moving the root (footlock.h), before placement; 0: off */
    gpdm_footlock_opts lock;     /* its contact band and smoothing */
    int pool_per;                /* agents per pilot chain when sample.pool is
                                  * GPDM_CROWD_POOL_AUTO, >= 1 (default GPDM_CROWD_POOL_PER) */
    gpdm_sample_settings sample; /* seed, tau, warm-up, iterations, leapfrog, backend, preset,
                                  * time budget, ...; chains, frames, placement and (with
                                  * tau_auto) tau_of are set by the crowd */
} gpdm_crowd_settings;
void gpdm_crowd_settings_init(gpdm_crowd_settings *s /* OUT */);
/* THE PRESETS: s->sample.warmup, .iters, .pool (GPDM_CROWD_POOL_AUTO), .preset and
 * s->pool_per to preset p's (BALANCED: the defaults). */
void gpdm_crowd_preset_apply(gpdm_crowd_settings *s, gpdm_sample_preset p);

typedef struct gpdm_crowd {
    int n, T, len;     /* agents, scene frames, sampled frames (T + max offset) */
    gpdm_cycle cycle;  /* the start frame's training sequence: cyclic or not (gen/cycle.h) */
    int avail;         /* training frames from the start frame to its sequence's end */
    const char *length_rule; /* how T was chosen (THE LENGTH): "given", "2 s (cyclic clip)",
                              * "the clip's length" */
    double tau;        /* the sampling temperature used (THE TEMPERATURE) */
    double step;       /* s of THE TEMPERATURE (0 when tau was given) */
    double unit_m;     /* metres per model file unit */
    double frame_time; /* seconds per scene frame */
    double travel_yaw; /* of the sampled motions at heading 0 */
    int max_offset;
    gpdm_crowd_layout layout; /* as asked */
    double min_dist;          /* as asked, metres */
    gpdm_sample_result res;   /* the sampling run (chain c = agent c) */
    gpdm_crowd_placement place;
    double *rel;         /* n x len x 2: root paths at heading 0, metres (owned); with
                          * foot_lock the locked paths */
    double *lock;        /* n x len x 2: foot-lock root offsets at heading 0, metres (owned;
                          * NULL when off) */
    gpdm_footlock_stat *lock_stat; /* n (owned; NULL when off) */
    gpdm_footlock_legs_stat *legs_stat; /* n: the LEGS stage (owned; NULL when off) */
    gpdm_skel skel;      /* the scene skeleton: BVH kind, metres (owned) */
    gpdm_motion *motion; /* n placed motions on skel, T frames, metres (owned) */
    double closest;      /* re-measured on the final motions (FK roots) */
    int closest_a, closest_b, closest_frame;
    /* warm-up traces of the HMC, per chain: chain i's acceptance statistic and step size at
     * warm-up iteration k at [i * nwarm + k], i < warm_chains: the agents, or with the
     * pooled warm-up its pilot chains (NULL when there was no warm-up) */
    int nwarm, warm_chains;
    double *warm_accept, *warm_eps;
    gpdm_crowd_variety variety; /* how alike the agents move, how far they drift */
    gpdm_crowd_diag *diag;      /* n (owned) */
    /* where agent i's motion comes from (n each, owned): the run seed and chain i, or, after
     * a redraw (settings.max_drift), the redraw run's seed and chain */
    uint64_t *src_seed;
    int *src_chain, *src_redraws;
    int redrawn; /* agents redrawn at least once */
    int rounds;  /* redraw rounds run (<= settings.redraw) */
    int drifted; /* agents still beyond max_drift after the last round (0 when off) */
    int has_quality;              /* 1 after gpdm_crowd_measure */
    gpdm_quality_result quality;  /* the agents against the training clip (owned) */
    char quality_train[GPDM_NAME_MAX * 4]; /* the training clip measured against */
    double t_sample, t_place, t_build; /* seconds */
} gpdm_crowd;
void gpdm_crowd_init(gpdm_crowd *c);
void gpdm_crowd_free(gpdm_crowd *c);

/* Samples, places and builds the n agent motions (c OUT: freed first). skel: the model's
 * skeleton (gpdm_sample_load_skeleton). s->sample.progress is called as by the sampler. */
int gpdm_crowd_build(const gpdm_model *m, const gpdm_skel *skel, const gpdm_crowd_settings *s,
                     gpdm_crowd *c /* OUT */, gpdm_err *err);

/* Writes into dir (created if missing): agents/agent_NNN.bvh (metres), scene.gltf +
 * scene.bin (glTF 2.0), crowd.json (the manifest). Every file atomically. model_path and
 * skel_path are recorded (may be NULL). */
/* THE TEMPO's clock of one agent (seed, chain; A; the clip cyclic or not) over len frames:
 * tau[t] (source frame shown at frame t) and rate[t] = tau'(t). */
void gpdm_crowd_tempo_clock(double A, int cyclic, uint64_t seed, int chain, int len,
                            double *tau /* OUT len */, double *rate /* OUT len */);

/* The crowd's agents (c->motion on c->skel, metres) measured against the training clip
 * (skeleton ts, motion train; train_name for the manifest) at the model's frame rate
 * (quality.h: the clip subsampled by the model's step) into c->quality; the manifest then
 * carries it ("quality", and each agent's own figures). A model of several clips is measured
 * against the clip given here. */
int gpdm_crowd_measure(gpdm_crowd *c, const gpdm_model *m, const gpdm_skel *ts,
                       const gpdm_motion *train, const char *train_name, gpdm_err *err);

int gpdm_crowd_write(const char *dir, const char *model_path, const char *skel_path,
                     const gpdm_model *m, const gpdm_crowd_settings *s, const gpdm_crowd *c,
                     gpdm_err *err);
/* Palette colour index of agent i in every picture and in the glTF materials:
 * (i + 3 (i / 10)) mod 10, so that neighbours in a row (i, i+1) and in a file of a 10-wide
 * grid (i, i+10) never share a colour. */
int gpdm_crowd_color(int i);
/* File name of agent i relative to dir ("agents/agent_007.bvh"). */
void gpdm_crowd_agent_file(int i, char *buf, size_t n);

/* Previews into dir/previews (crowd_viz.c): latent_init_learned.{png,svg} (figure 2: PCA
 * start and learned trajectory), latent_samples.{png,svg} (figure 3: up to 10 sampled
 * trajectories over the training one), motions.png (filmstrip: training clip and 3 sampled
 * motions, one row each), motions.mp4, crowd_top.png, crowd_three_quarter.png (the last
 * frame, with trails and ground grid), crowd_top.mp4, crowd_three_quarter.mp4,
 * hmc_warmup.png (acceptance and step size through warm-up across the chains: median,
 * 10-90 % band, three agents' own traces), sigma2.png (sigma_Y^2 per
 * frame, 6 agents), learning_curve.{png,svg} (the model's learning curve: L, L - min L
 * and the reconstruction RMS per iteration; only when the model file holds a curve, see
 * gpdm_model.h). videos = 0 skips the MP4s; without ffmpeg they are skipped with a note
 * in *skipped (may be NULL, set to the number skipped). */
int gpdm_crowd_previews(const char *dir, const gpdm_model *m, const gpdm_skel *model_skel,
                        const gpdm_crowd *c, int videos, int *skipped /* OUT */, gpdm_err *err);

#endif
