/* cli_crowd: `gpdm crowd` - a placed crowd scene from a learned model (crowd.h). */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cli/cli.h"
#include "mocap/mocap.h"
#include "crowd/crowd.h"
#include "core/gpdm_io.h"
#include "model/model_io.h"
#include "viz/viz.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: gpdm crowd MODEL -n AGENTS -o DIR [options]\n"
            "\n"
            "Builds a crowd scene: samples one new motion per agent from the learned model\n"
            "(as 'gpdm sample': trajectory optimisation, then HMC), places every agent on the\n"
            "floor (layout, heading, start-time offset) so that no two agents' roots come\n"
            "closer than --min-distance at any frame, and writes, in metres with y up and the\n"
            "crowd walking towards +z:\n"
            "  DIR/agents/agent_NNN.bvh   one BVH per agent, already placed in world space\n"
            "  DIR/scene.gltf + scene.bin one glTF 2.0 scene of all agents (per agent a skinned\n"
            "                             armature and body, one animation; opens in Blender:\n"
            "                             File > Import > glTF 2.0, or the add-on, docs/blender.md)\n"
            "  DIR/crowd.json             manifest: per agent its file, position, heading,\n"
            "                             start-time offset, seed, chain diagnostics and\n"
            "                             variety (most similar agent, latent drift); the\n"
            "                             crowd's spread (phase-aligned joint-angle distance)\n"
            "  DIR/previews/              latent-space figures (PNG+SVG), motion filmstrip and\n"
            "                             MP4, crowd from above and three-quarter (PNG+MP4),\n"
            "                             HMC warm-up and sigma_Y^2 plots, learning curve\n"
            "  DIR/index.html             the report page of all of it ('gpdm report DIR')\n"
            "Every file is written to a temporary file and renamed.\n"
            "\n"
            "  -o, --output DIR        output folder (required; created if missing)\n"
            "  -n, --agents N          number of agents (default %d)\n"
            "  -T, --frames T          frames of the scene, >= 3 (default: 2 s of a cyclic clip -\n"
            "                          a walk - or the whole clip when it is not cyclic - a\n"
            "                          kick, a jump: `gpdm info MODEL` says which; a longer\n"
            "                          request for a clip that is not cyclic is refused)\n"
            "      --extrapolate       allow -T beyond the end of a clip that is not cyclic (the\n"
            "                          learned dynamics then run past what they were shown)\n"
            "      --layout L          grid (marching block, default), line (one rank),\n"
            "                          random (scattered), circle (a ring walking round)\n"
            "      --spacing M         distance between neighbours in metres (default %g)\n"
            "      --min-distance M    smallest allowed distance between two agents' roots at\n"
            "                          any frame, metres (default %g; 0: no check)\n"
            "      --heading-jitter D  random heading change per agent, +-D degrees (default %g)\n"
            "      --phase-jitter      start-time offsets: agent i shows its motion from frame\n"
            "                          o_i on, o_i random in 0..--phase-max, so the crowd is not\n"
            "                          in lock-step (the motions are sampled that much longer)\n"
            "      --phase-max F       largest offset in frames (default: 1 s of motion)\n"
            "      --unit-m M          metres per skeleton file unit (default: from the ASF\n"
            "                          units; for a BVH skeleton the unit guessed from its\n"
            "                          figure's size, as gpdm info shows it)\n"
            "      --variety R         how differently the agents move (default %g): sample at\n"
            "                          tau = max(1, a4 (R s)^2 50 / K) (times 0.13 with the\n"
            "                          markov energy), s the median step between consecutive\n"
            "                          training latents, K = --warmup + --iters: at\n"
            "                          K 50 a one-step dynamics noise of R s (the agents spread\n"
            "                          like a diffusion, ~ tau K: this holds tau K); 0: tau 1,\n"
            "                          the model's own posterior. On the demo's model (07_01 at\n"
            "                          60 fps, 24 agents; docs/variety.md, scripts/variety-study):\n"
            "                            R 0 (tau 1):  agents 0.04 deg apart (joint angles, phase-\n"
            "                                          aligned), nearest training pose 1.05 deg\n"
            "                            R 0.2, K 50:  1.90 deg apart, nearest pose 1.40 deg\n"
            "                            R 0.2, K 200: 1.55 deg apart, nearest pose 1.30 deg\n"
            "                          (the walker's own successive steps differ by 2.8 deg);\n"
            "                          tau K of 2e5 and more puts frames at the mean pose\n"
            "      --tau T             sampling temperature, instead of --variety\n"
            "      --max-drift G       drift guard: an agent whose latents come farther than G\n"
            "                          length scales of the dynamics kernel (1/sqrt(a2)) from\n"
            "                          every training latent is redrawn with a new seed (default\n"
            "                          %g; 0: off); agents still beyond it are named in a warning\n"
            "      --redraw K          redraw rounds of the drift guard (default %d; 0: warn only)\n"
            "      --seed S            random seed of sampling and placement (default 1)\n"
            "      --start-frame K     start from training frames K, K+1 (one sequence), 'random'\n"
            "                          (adds no variety on 07_01, its agents drift away) or\n"
            "                          'sequences' (default: the agents spread over the training\n"
            "                          sequences in proportion to their lengths, each from its\n"
            "                          first frame - a longer clip that is not cyclic from its\n"
            "                          most active stretch -, so a model of several clips shows\n"
            "                          them all; crowd.json names each agent's sequence)\n"
            "      --preset P          fast, balanced (default) or best: the sampler's warm-up,\n"
            "                          iterations and pool together (docs/variety.md \"Presets\"):\n"
            "                            fast      --warmup %d --iters %d, a pilot per %d agents\n"
            "                            balanced  --warmup %d --iters %d, a pilot per %d agents\n"
            "                            best      --warmup %d --iters %d, a pilot per %d agents\n"
            "                          (at least %d pilots; best adapts the mass matrix);\n"
            "                          --warmup, --iters and --pool given as well override it\n"
            "      --time-budget S     seconds for the sampler up to the end of HMC (start paths,\n"
            "                          warm-up, sampling): a probe times the energy of the pilot's\n"
            "                          and the agents' chain batches, then the agents' iterations\n"
            "                          and, if needed, the warm-up are lowered until the predicted\n"
            "                          time fits, the temperature following (tau K held, so the\n"
            "                          variety stays); never below warm-up %d and %d iteration: if\n"
            "                          even that does not fit it says so and runs those. Placement,\n"
            "                          files and previews come on top. The choice and the predicted\n"
            "                          and actual seconds go to stderr and crowd.json. The counts\n"
            "                          then depend on the machine's speed and load: for a crowd\n"
            "                          that repeats, use --seed with fixed --warmup/--iters\n"
            "      --warmup W          HMC warm-up iterations (default %d, of the pool's pilot)\n"
            "      --precond P         off (default) or laplace: HMC in coordinates whitened by\n"
            "                          the banded Hessian of E at each agent's start path\n"
            "                          (docs/variety.md \"The Laplace preconditioner\")\n"
            "      --pool P            pooled warm-up: P pilot chains warm up (one step size and\n"
            "                          mass matrix from all of them) and hand their draws on as\n"
            "                          the agents' starts; every agent then samples with those,\n"
            "                          no warm-up of its own (default: max(%d, agents / %d); 0:\n"
            "                          each agent warms up alone; sample.h POOLED WARM-UP)\n"
            "      --iters I           HMC sampling iterations (default %d)\n"
            "      --leapfrog L        leapfrog steps per iteration (default %d)\n"
            "      --mode M            energy: markov (default: the paper's step-by-step form,\n"
            "                          cheaper per step; tau x 0.13, crowd.h THE TEMPERATURE)\n"
            "                          or joint (the GPDM's joint density)\n"
            GPDM_CLI_PREDICTOR_HELP("  ")
            "      --backend B         ref (default) or cl\n"
            "      --device SPEC       OpenCL device for --backend cl\n"
            "      --threads N         threads of the ref energy (default 0 = all cores)\n"
            "      --smooth S          low-pass each agent's deviation from its optimised\n"
            "                          trajectory over time, Gaussian sd S seconds, before\n"
            "                          reconstruction: keeps the slow variety, removes the\n"
            "                          sampler's frame-to-frame tremble (default %g; 0: none;\n"
            "                          docs/variety.md)\n"
            "      --tempo A           each agent on its own clock, 0 .. 0.5: a walk's agents each\n"
            "                          at their own pace (1 +- A) with a little modulation; a\n"
            "                          kick's faster in some phases and slower in others (local\n"
            "                          tempo 1 +- 1.5 A), on time at the end (default %g; 0: off;\n"
            "                          crowd.h THE TEMPO)\n"
            "      --init I            start of the trajectory optimisation: training (the\n"
            "                          training path from the start frame, around its loop when\n"
            "                          the clip is cyclic; default) or mean (the mean prediction,\n"
            "                          the paper's form: it leaves the path of a kick or a jump)\n"
            "      --no-foot-lock      leave the root as sampled (default: feet in ground contact\n"
            "                          are kept in place by moving the root, then each foot\n"
            "                          through its leg's hip, knee and ankle; crowd/footlock.h)\n"
            "      --no-leg-lock       the root stage of the foot lock only (no leg joints changed)\n"
            "      --foot-contact M    contact band above a foot's lowest height, metres\n"
            "                          (default %g)\n"
            "      --foot-lock-smooth F  low-pass of the root correction, sd in frames\n"
            "                          (default %g)\n"
            "      --skeleton FILE     skeleton to decode on (default: the one the model names)\n"
            "      --no-previews       write no previews and no report page\n"
            "      --no-videos         previews without the MP4 animations\n"
            "  -q, --quiet             print nothing on success (default: progress per HMC\n"
            "                          iteration - acceptance, step size, divergences - and\n"
            "                          the stages on stderr)\n"
            "  -v, --verbose           also print, with --backend cl, the OpenCL kernels' build\n"
            "                          logs (default: kernels build silently; progress is on\n"
            "                          by default)\n"
            "  -h, --help              this help\n"
            "\n"
            "Exit status: 0 ok, 1 failure (one line 'gpdm: ...'; also when the agents cannot be\n"
            "placed apart), 2 usage error.\n",
            GPDM_CROWD_AGENTS, GPDM_CROWD_SPACING_M, GPDM_CROWD_MIN_DIST_M,
            GPDM_CROWD_HEADING_DEG, GPDM_CROWD_VARIETY, GPDM_CROWD_MAX_DRIFT, GPDM_CROWD_REDRAW,
            GPDM_CROWD_FAST_WARMUP, GPDM_CROWD_FAST_ITERS, GPDM_CROWD_FAST_POOL_PER,
            GPDM_CROWD_WARMUP, GPDM_CROWD_ITERS, GPDM_CROWD_POOL_PER, GPDM_CROWD_BEST_WARMUP,
            GPDM_CROWD_BEST_ITERS, GPDM_CROWD_BEST_POOL_PER, GPDM_CROWD_POOL,
            GPDM_SAMPLE_BUDGET_MIN_WARMUP, GPDM_SAMPLE_BUDGET_MIN_ITERS, GPDM_CROWD_WARMUP,
            GPDM_CROWD_POOL, GPDM_CROWD_POOL_PER, GPDM_CROWD_ITERS, GPDM_SAMPLE_LEAPFROG,
            GPDM_CROWD_SMOOTH_S, GPDM_CROWD_TEMPO,
            GPDM_FOOTLOCK_CONTACT_M, GPDM_FOOTLOCK_SMOOTH);
}

static int on_progress(void *inst, const gpdm_sample_report *r)
{
    int verbosity = *(const int *)inst;
    if (!strcmp(r->stage, "budget")) {
        gpdm_cli_budget_report("crowd", r->budget, verbosity);
        return 0;
    }
    if (verbosity < 1) return 0;
    if (!strcmp(r->stage, "optimise"))
        fprintf(stderr, "optimise %d/%d\n", r->iteration, r->total);
    else
        fprintf(stderr, "%-6s %5d/%d  accept %.3f  eps %.4g  div %ld\n", r->stage, r->iteration,
                r->total, r->mean_accept, r->eps, r->divergences);
    return 0;
}

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* What the option parsers return besides an exit status: GO_ON (the option was taken, or
 * parsing is done and the command runs), NOT_MINE (c is not one of this parser's options). */
enum { GO_ON = -1, NOT_MINE = -2 };

enum {
    O_LAYOUT = 256,
    O_SPACING,
    O_MIND,
    O_HJIT,
    O_PHASE,
    O_PHMAX,
    O_UNIT,
    O_TAU,
    O_SEED,
    O_START,
    O_WARMUP,
    O_POOL,
    O_PRECOND,
    O_ITERS,
    O_LEAP,
    O_MODE,
    O_BACKEND,
    O_DEVICE,
    O_THREADS,
    O_SKEL,
    O_NOPREV,
    O_NOVID,
    O_MAXDRIFT,
    O_REDRAW,
    O_VARIETY,
    O_SMOOTH,
    O_INIT,
    O_NOLOCK,
    O_NOLEGS,
    O_EXTRAP,
    O_TEMPO,
    O_CONTACT,
    O_LOCKSMOOTH,
    O_PRESET,
    O_BUDGET
};

/* The command line of `gpdm crowd`, parsed. */
typedef struct crowd_cli {
    const char *out, *skel_override, *model_path;
    int verbosity, previews, videos;
    gpdm_crowd_settings set;
    gpdm_sample_preset preset;
    int have_warmup, have_iters, have_pool; /* given explicitly: they override the preset */
} crowd_cli;

/* The scene's options (agents, frames, placement, variety, drift guard) into s. */
static int parse_scene_option(int c, const char *arg, gpdm_crowd_settings *s)
{
    double v;
    switch (c) {
    case O_SMOOTH: {
        double v;
        if (!gpdm_parse_double(arg, &v) || !(v >= 0 && v <= 100))
            return gpdm_cli_usage_error("crowd", "--smooth needs seconds 0 .. 100, got '%s'", arg);
        s->smooth_s = v;
        return GO_ON;
    }
    case O_NOLOCK: s->foot_lock = 0; return GO_ON;
    case O_NOLEGS: s->lock.legs = 0; return GO_ON;
    case O_EXTRAP: s->extrapolate = 1; return GO_ON;
    case O_TEMPO: {
        double v;
        if (!gpdm_parse_double(arg, &v) || !(v >= 0 && v <= 0.5))
            return gpdm_cli_usage_error("crowd", "--tempo needs a number 0 .. 0.5, got '%s'", arg);
        s->tempo = v;
        return GO_ON;
    }
    case O_CONTACT: {
        double v;
        if (!gpdm_parse_double(arg, &v) || !(v > 0 && v <= 1))
            return gpdm_cli_usage_error("crowd", "--foot-contact needs metres in (0, 1], got '%s'",
                                        arg);
        s->lock.contact_m = v;
        return GO_ON;
    }
    case O_LOCKSMOOTH: {
        double v;
        if (!gpdm_parse_double(arg, &v) || !(v >= 0 && v <= 1000))
            return gpdm_cli_usage_error("crowd", "--foot-lock-smooth needs frames 0 .. 1000, got '%s'",
                                        arg);
        s->lock.smooth = v;
        return GO_ON;
    }
    case 'n':
        if (!gpdm_cli_parse_int(arg, 1, 100000, &s->agents))
            return gpdm_cli_usage_error("crowd", "-n needs an integer 1 .. 100000, got '%s'", arg);
        return GO_ON;
    case 'T':
        if (!gpdm_cli_parse_int(arg, 3, 1000000, &s->frames))
            return gpdm_cli_usage_error("crowd", "-T needs an integer 3 .. 1000000, got '%s'", arg);
        return GO_ON;
    case O_LAYOUT:
        if (!gpdm_crowd_layout_parse(arg, &s->place.layout))
            return gpdm_cli_usage_error(
                "crowd", "--layout must be grid, random, line or circle, got '%s'", arg);
        return GO_ON;
    case O_SPACING:
        if (!gpdm_parse_double(arg, &v) || !(v > 0) || v > 1e6)
            return gpdm_cli_usage_error("crowd", "--spacing needs metres > 0, got '%s'", arg);
        s->place.spacing = v;
        return GO_ON;
    case O_MIND:
        if (!gpdm_parse_double(arg, &v) || v < 0 || v > 1e6)
            return gpdm_cli_usage_error("crowd", "--min-distance needs metres >= 0, got '%s'", arg);
        s->place.min_dist = v;
        return GO_ON;
    case O_HJIT:
        if (!gpdm_parse_double(arg, &v) || v < 0 || v > 180)
            return gpdm_cli_usage_error("crowd",
                                        "--heading-jitter needs degrees 0 .. 180, got '%s'", arg);
        s->place.heading_jitter = v;
        return GO_ON;
    case O_PHASE: s->phase_jitter = 1; return GO_ON;
    case O_PHMAX:
        if (!gpdm_cli_parse_int(arg, 1, 1000000, &s->phase_max))
            return gpdm_cli_usage_error("crowd", "--phase-max needs frames >= 1, got '%s'", arg);
        s->phase_jitter = 1;
        return GO_ON;
    case O_UNIT:
        if (!gpdm_parse_double(arg, &v) || !(v > 0) || v > 1e6)
            return gpdm_cli_usage_error("crowd", "--unit-m needs metres > 0, got '%s'", arg);
        s->unit_m = v;
        return GO_ON;
    case O_TAU:
        if (!gpdm_parse_double(arg, &v) || !(v > 0))
            return gpdm_cli_usage_error("crowd", "--tau needs a number > 0, got '%s'", arg);
        s->sample.tau = v;
        s->tau_auto = 0;
        return GO_ON;
    case O_VARIETY:
        if (!gpdm_parse_double(arg, &v) || v < 0 || v > 100)
            return gpdm_cli_usage_error("crowd", "--variety needs a number 0 .. 100, got '%s'",
                                        arg);
        s->variety = v;
        s->tau_auto = 1;
        return GO_ON;
    case O_MAXDRIFT:
        if (!gpdm_parse_double(arg, &v) || v < 0 || v > 1e6)
            return gpdm_cli_usage_error(
                "crowd", "--max-drift needs length scales >= 0 (0: off), got '%s'", arg);
        s->max_drift = v;
        return GO_ON;
    case O_REDRAW:
        if (!gpdm_cli_parse_int(arg, 0, 1000, &s->redraw))
            return gpdm_cli_usage_error("crowd", "--redraw needs an integer 0 .. 1000, got '%s'",
                                        arg);
        return GO_ON;
    default: return NOT_MINE;
    }
}

/* The sampler's options (as `gpdm sample`'s) into s. */
static int parse_sample_option(int c, const char *arg, gpdm_sample_settings *s)
{
    switch (c) {
    case O_SEED:
        if (!gpdm_cli_parse_seed(arg, &s->seed))
            return gpdm_cli_usage_error("crowd", "--seed needs an unsigned integer, got '%s'", arg);
        return GO_ON;
    case O_START:
        if (!strcmp(arg, "random"))
            s->start_frame = GPDM_SAMPLE_START_RANDOM;
        else if (!strcmp(arg, "sequences"))
            s->start_frame = GPDM_SAMPLE_START_SEQUENCES;
        else if (!gpdm_cli_parse_int(arg, 0, 100000000, &s->start_frame))
            return gpdm_cli_usage_error("crowd",
                                        "--start-frame needs a frame number >= 0, 'random' or "
                                        "'sequences', got '%s'",
                                        arg);
        return GO_ON;
    case O_WARMUP:
        if (!gpdm_cli_parse_int(arg, 0, 100000000, &s->warmup))
            return gpdm_cli_usage_error("crowd", "--warmup needs an integer >= 0, got '%s'", arg);
        return GO_ON;
    case O_POOL:
        if (!gpdm_cli_parse_int(arg, 0, 1000000, &s->pool))
            return gpdm_cli_usage_error("crowd", "--pool needs chains 0 .. 1000000, got '%s'", arg);
        return GO_ON;
    case O_PRECOND:
        if (!gpdm_sample_precond_parse(arg, &s->precond))
            return gpdm_cli_usage_error("crowd", "--precond must be off or laplace, got '%s'", arg);
        return GO_ON;
    case O_ITERS:
        if (!gpdm_cli_parse_int(arg, 1, 100000000, &s->iters))
            return gpdm_cli_usage_error("crowd", "--iters needs an integer >= 1, got '%s'", arg);
        return GO_ON;
    case O_BUDGET: {
        double v;
        if (!gpdm_parse_double(arg, &v) || !(v > 0 && v <= GPDM_SAMPLE_BUDGET_MAX_S))
            return gpdm_cli_usage_error("crowd", "--time-budget needs seconds in (0, %g], got '%s'",
                                        GPDM_SAMPLE_BUDGET_MAX_S, arg);
        s->time_budget = v;
        return GO_ON;
    }
    case O_LEAP:
        if (!gpdm_cli_parse_int(arg, 1, 1000000, &s->leapfrog))
            return gpdm_cli_usage_error("crowd", "--leapfrog needs an integer >= 1, got '%s'", arg);
        return GO_ON;
    case O_MODE:
        if (!strcmp(arg, "joint"))
            s->mode = GPDM_DYN_JOINT;
        else if (!strcmp(arg, "markov"))
            s->mode = GPDM_DYN_MARKOV;
        else
            return gpdm_cli_usage_error("crowd", "--mode must be joint or markov, got '%s'", arg);
        return GO_ON;
    case O_BACKEND:
        if (!strcmp(arg, "ref"))
            s->backend = GPDM_SAMPLE_REF;
        else if (!strcmp(arg, "cl"))
            s->backend = GPDM_SAMPLE_CL;
        else
            return gpdm_cli_usage_error("crowd", "--backend must be ref or cl, got '%s'", arg);
        return GO_ON;
    case O_DEVICE:
        if (strlen(arg) >= sizeof s->device)
            return gpdm_cli_usage_error("crowd", "--device spec too long");
        snprintf(s->device, sizeof s->device, "%s", arg);
        return GO_ON;
    case O_THREADS:
        if (!gpdm_cli_parse_int(arg, 0, 16, &s->threads))
            return gpdm_cli_usage_error("crowd", "--threads needs an integer 0 .. 16, got '%s'",
                                        arg);
        return GO_ON;
    case O_INIT:
        if (!strcmp(arg, "mean"))
            s->init = GPDM_SAMPLE_INIT_MEAN;
        else if (!strcmp(arg, "training"))
            s->init = GPDM_SAMPLE_INIT_TRAINING;
        else
            return gpdm_cli_usage_error("crowd", "--init must be mean or training, got '%s'", arg);
        return GO_ON;
    default: {
        const int st = gpdm_cli_parse_predictor("crowd", c, arg, &s->predictor);
        return st < 0 ? NOT_MINE : st ? st : GO_ON;
    }
    }
}

/* argv into o (defaults first). GO_ON: run the command; else the exit status (0 after
 * --help, 2 after a usage error). */
static int parse_args(int argc, char **argv, crowd_cli *o)
{
    static const struct option opts[] = {{"output", required_argument, 0, 'o'},
                                         {"agents", required_argument, 0, 'n'},
                                         {"frames", required_argument, 0, 'T'},
                                         {"layout", required_argument, 0, O_LAYOUT},
                                         {"spacing", required_argument, 0, O_SPACING},
                                         {"min-distance", required_argument, 0, O_MIND},
                                         {"heading-jitter", required_argument, 0, O_HJIT},
                                         {"phase-jitter", no_argument, 0, O_PHASE},
                                         {"phase-max", required_argument, 0, O_PHMAX},
                                         {"unit-m", required_argument, 0, O_UNIT},
                                         {"tau", required_argument, 0, O_TAU},
                                         {"seed", required_argument, 0, O_SEED},
                                         {"start-frame", required_argument, 0, O_START},
                                         {"warmup", required_argument, 0, O_WARMUP},
                                         {"pool", required_argument, 0, O_POOL},
                                         {"precond", required_argument, 0, O_PRECOND},
                                         {"iters", required_argument, 0, O_ITERS},
                                         {"leapfrog", required_argument, 0, O_LEAP},
                                         {"mode", required_argument, 0, O_MODE},
                                         {"backend", required_argument, 0, O_BACKEND},
                                         {"device", required_argument, 0, O_DEVICE},
                                         {"threads", required_argument, 0, O_THREADS},
                                         {"smooth", required_argument, 0, O_SMOOTH},
                                         {"init", required_argument, 0, O_INIT},
                                         {"no-foot-lock", no_argument, 0, O_NOLOCK},
                                         {"no-leg-lock", no_argument, 0, O_NOLEGS},
                                         {"extrapolate", no_argument, 0, O_EXTRAP},
                                         {"tempo", required_argument, 0, O_TEMPO},
                                         {"foot-contact", required_argument, 0, O_CONTACT},
                                         {"foot-lock-smooth", required_argument, 0, O_LOCKSMOOTH},
                                         {"skeleton", required_argument, 0, O_SKEL},
                                         {"no-previews", no_argument, 0, O_NOPREV},
                                         {"no-videos", no_argument, 0, O_NOVID},
                                         {"max-drift", required_argument, 0, O_MAXDRIFT},
                                         {"redraw", required_argument, 0, O_REDRAW},
                                         {"variety", required_argument, 0, O_VARIETY},
                                         {"preset", required_argument, 0, O_PRESET},
                                         {"time-budget", required_argument, 0, O_BUDGET},
                                         GPDM_CLI_PREDICTOR_LONGOPTS,
                                         {"quiet", no_argument, 0, 'q'},
                                         {"verbose", no_argument, 0, 'v'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    memset(o, 0, sizeof *o);
    o->verbosity = gpdm_cli_verbosity;
    o->previews = 1;
    o->videos = 1;
    gpdm_crowd_settings_init(&o->set);
    optind = 1;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "o:n:T:qvh", opts, NULL)) != -1) {
        int st = parse_scene_option(c, optarg, &o->set);
        if (st == NOT_MINE) st = parse_sample_option(c, optarg, &o->set.sample);
        if (st != NOT_MINE) {
            if (st != GO_ON) return st;
            o->have_warmup |= c == O_WARMUP;
            o->have_iters |= c == O_ITERS;
            o->have_pool |= c == O_POOL;
            continue;
        }
        switch (c) {
        case O_PRESET:
            if (!gpdm_sample_preset_parse(optarg, &o->preset))
                return gpdm_cli_usage_error("crowd",
                                            "--preset must be fast, balanced or best, got '%s'",
                                            optarg);
            break;
        case 'o': o->out = optarg; break;
        case O_SKEL: o->skel_override = optarg; break;
        case O_NOPREV: o->previews = 0; break;
        case O_NOVID: o->videos = 0; break;
        case 'q': o->verbosity = 0; break;
        case 'v': o->verbosity = 2; break;
        case 'h': usage(stdout); return 0;
        default:
            return gpdm_cli_usage_error("crowd", "unknown or incomplete option '%s'",
                                        argv[optind - 1]);
        }
    }
    if (optind >= argc) return gpdm_cli_usage_error("crowd", "no model file");
    o->model_path = argv[optind++];
    if (optind != argc)
        return gpdm_cli_usage_error("crowd", "unexpected argument '%s'", argv[optind]);
    if (!o->out) return gpdm_cli_usage_error("crowd", "no output folder (-o DIR)");
    /* the preset, then what was given explicitly over it (in any order on the line) */
    const gpdm_sample_settings given = o->set.sample;
    gpdm_crowd_preset_apply(&o->set, o->preset);
    if (o->have_warmup) o->set.sample.warmup = given.warmup;
    if (o->have_iters) o->set.sample.iters = given.iters;
    if (o->have_pool) o->set.sample.pool = given.pool;
    gpdm_cli_kernel_logs(o->verbosity);
    return GO_ON;
}

/* The sampler's chains and frames from the scene's; checks the sampler settings. GO_ON, or
 * 2 after a usage error (the library's message without its "sample: "). */
static int check_settings(gpdm_crowd_settings *set, gpdm_err *err)
{
    set->sample.chains = set->agents;
    set->sample.frames = set->frames > 0 ? set->frames : 3; /* 0: the crowd's own rule; the
                                                               check here is of the rest */
    gpdm_sample_settings chk = set->sample;
    chk.pool = gpdm_crowd_pool_rule(chk.pool, set->agents, set->pool_per); /* auto: by agents */
    if (gpdm_sample_settings_check(&chk, err))
        return gpdm_cli_usage_error("crowd", "%s",
                                    err->msg + (strncmp(err->msg, "sample: ", 8) ? 0 : 8));
    return GO_ON;
}

/* One line on stderr, also with -q (these agents may look wrong): the agents of cr that
 * are still beyond max_drift after the redraw rounds. */
static void warn_drifted(const gpdm_crowd *cr, double max_drift)
{
    char list[512];
    size_t k = 0;
    int shown = 0;
    list[0] = '\0';
    for (int i = 0; i < cr->n && k + 16 < sizeof list; i++)
        if (cr->diag[i].drift_ls > max_drift) {
            k += (size_t)snprintf(list + k, sizeof list - k, "%s%d", shown ? ", " : "", i);
            shown++;
        }
    if (shown < cr->drifted) snprintf(list + k, sizeof list - k, ", ...");
    fprintf(stderr,
            "gpdm: warning: %d agent(s) drift out of the training region (latents up to "
            "%.3g length scales from the nearest training latent, limit %g, after %d "
            "redraw round(s)): %s\n",
            cr->drifted, cr->variety.drift_ls_max, max_drift, cr->rounds, list);
}

/* Samples and places the crowd cr of model m on skel (progress on stderr per o->verbosity),
 * then warns of drifted agents. */
static int build_crowd(crowd_cli *o, const gpdm_model *m, const gpdm_skel *skel,
                       gpdm_crowd *cr /* OUT */, gpdm_err *err)
{
    const gpdm_sample_settings *ss = &o->set.sample;
    gpdm_gen_pred_choice pc;
    char pred[128];
    int rc = gpdm_gen_pred_resolve(m, &ss->predictor, &pc, err);
    if (rc) return rc;
    gpdm_gen_pred_describe(&pc, pred, sizeof pred);
    if (o->verbosity > 0)
        fprintf(stderr,
                "gpdm: crowd of %d agents from %s (N %d, q %d): sampling (preset %s: warm-up %d, "
                "%d iterations x %d leapfrog steps%s, pool %d, %s energy, predictor %s, %s "
                "backend) ...\n",
                o->set.agents, o->model_path, m->N, m->q, gpdm_sample_preset_name(o->preset),
                ss->warmup, ss->iters, ss->leapfrog,
                ss->time_budget > 0 ? " at most, the time budget picks" : "",
                gpdm_crowd_pool_rule(ss->pool, o->set.agents, o->set.pool_per),
                ss->mode == GPDM_DYN_MARKOV ? "markov" : "joint", pred,
                ss->backend == GPDM_SAMPLE_CL ? "cl" : "ref");
    o->set.sample.progress = on_progress;
    o->set.sample.progress_inst = &o->verbosity;
    rc = gpdm_crowd_build(m, skel, &o->set, cr, err);
    if (rc) return rc;
    if (cr->drifted > 0) warn_drifted(cr, o->set.max_drift);
    return GPDM_OK;
}

/* DIR/previews/ and DIR/index.html; *t_prev: the seconds it took. */
static int write_previews(const crowd_cli *o, const gpdm_model *m, const gpdm_skel *skel,
                          const gpdm_crowd *cr, double *t_prev /* OUT */, gpdm_err *err)
{
    int skipped = 0;
    const double tp = now_s();
    if (o->verbosity > 0) fprintf(stderr, "gpdm: drawing previews ...\n");
    int rc = gpdm_crowd_previews(o->out, m, skel, cr, o->videos, &skipped, err);
    if (rc) return rc;
    char title[256];
    snprintf(title, sizeof title, "gpdm crowd: %d agents from %s", cr->n, o->model_path);
    rc = gpdm_viz_report_write(o->out, NULL, title, err);
    if (rc) return rc;
    *t_prev = now_s() - tp;
    if (skipped && o->verbosity > 0)
        fprintf(stderr, "gpdm: warning: no ffmpeg: %d animations not written\n", skipped);
    return GPDM_OK;
}

/* The summary on stdout: placement, files, timings (t0: the run's start), variety. */
static void print_summary(const crowd_cli *o, const gpdm_crowd *cr, double t_prev, double t0)
{
    const gpdm_crowd_settings *set = &o->set;
    const char *out = o->out;
    printf("crowd: %d agents x %d frames (%.1f s at %.0f fps), %s layout, spacing %.3g m"
           "%s, closest pair %.3f m (minimum %.3g m), %d re-placement(s)\n",
           cr->n, cr->T, cr->T * cr->frame_time, 1.0 / cr->frame_time,
           gpdm_crowd_layout_name(set->place.layout), cr->place.spacing,
           cr->place.grows ? " (grown)" : "", cr->closest, set->place.min_dist, cr->place.replaced);
    printf("  scene (glTF 2.0):  %s/scene.gltf (+ scene.bin)\n", out);
    printf("  agents (BVH, m):   %s/agents/agent_000.bvh .. agent_%03d.bvh\n", out, cr->n - 1);
    printf("  manifest:          %s/crowd.json\n", out);
    if (o->previews) {
        printf("  previews:          %s/previews/\n", out);
        printf("  report:            %s/index.html\n", out);
    }
    printf("  sampling %.1f s (accept %.3f, %ld divergences), placement %.2f s, files %.2f s, "
           "previews %.1f s, total %.1f s\n",
           cr->t_sample, cr->res.hmc.mean_accept, cr->res.hmc.total_divergences, cr->t_place,
           cr->t_build, t_prev, now_s() - t0);
    printf("  variety: agents differ by %.2f deg on average (joint angles, phase-aligned; the "
           "most similar pair %d, %d: %.2f deg); nearest training pose %.2f deg mean, %.2f "
           "max; drift up to %.2f length scales%s\n",
           cr->variety.spread_mean_deg, cr->variety.min_a, cr->variety.min_b,
           cr->variety.spread_min_deg, cr->res.nearest_stat.mean, cr->res.nearest_stat.max,
           cr->variety.drift_ls_max, cr->redrawn ? " (after redrawing)" : "");
    if (cr->redrawn)
        printf("  redrawn: %d agent(s) had drifted beyond %g length scales\n", cr->redrawn,
               set->max_drift);
    if (cr->res.budget.budget_s > 0)
        printf("  time budget %g s: warm-up %d, %d iteration(s) (tau %.4g); sampler to the end "
               "of HMC predicted %.2f s, took %.2f s\n",
               cr->res.budget.budget_s, cr->res.warmup, cr->res.iters, cr->tau,
               cr->res.budget.predicted_s, cr->res.budget.actual_s);
    if (cr->has_quality) {
        const gpdm_quality_result *q = &cr->quality;
        printf("  quality (vs the clip at %.0f fps; crowd/quality.h): jitter x%.2f, foot skate "
               "x%.2f of the clip's, nearest training pose %.2f cm, agents %.2f cm apart (closest "
               "pair %.2f), coverage %.0f %%\n",
               q->fps, q->jitter_ratio, q->skate_ratio, q->nearest_mean_cm, q->pair_mean_cm,
               q->pair_min_cm, 100 * q->coverage);
    }
}

/* Loads the model and its skeleton, builds the crowd, writes it (and the previews) and
 * prints the summary. Returns the exit status. */
/* The agents against the model's (first) training clip (crowd/quality.h), into cr's
 * manifest; a clip that cannot be read or measured gets one warning line and no figures. */
/* The training clip as the model learned it: without a leading rest pose the learning left
 * out (mocap.h LEAD REST; learn.keep_first 0), so the crowd is measured against those frames. */
static void lead_out(const gpdm_model *m, const gpdm_skel *s, gpdm_motion *tm)
{
    int k = m->settings.keep_first ? 0 : gpdm_motion_lead_rest(s, tm, NULL);
    if (k <= 0) return;
    memmove(tm->data, tm->data + (size_t)k * (size_t)tm->nchan,
            (size_t)(tm->nframes - k) * (size_t)tm->nchan * sizeof *tm->data);
    tm->nframes -= k;
}

static void measure_crowd(const crowd_cli *o, const gpdm_model *m, gpdm_crowd *cr)
{
    if (m->nmotion < 1) return;
    gpdm_skel ts;
    gpdm_motion tm;
    gpdm_err e;
    memset(&ts, 0, sizeof ts);
    memset(&tm, 0, sizeof tm);
    const char *asf = m->skel_path[0] ? m->skel_path : NULL;
    if (gpdm_mocap_load(asf, m->motion_path[0], &ts, &tm, &e) &&
        (!m->skel_abspath[0] || gpdm_mocap_load(m->skel_abspath, m->motion_path[0], &ts, &tm, &e)))
        fprintf(stderr, "gpdm: warning: no quality figures: %s\n", e.msg);
    else {
        lead_out(m, &ts, &tm);
        if (gpdm_crowd_measure(cr, m, &ts, &tm, m->motion_path[0], &e))
            fprintf(stderr, "gpdm: warning: no quality figures: %s\n", e.msg);
    }
    (void)o;
    gpdm_skel_free(&ts);
    gpdm_motion_free(&tm);
}

static int run_crowd(crowd_cli *o, gpdm_err *err)
{
    const double t0 = now_s();
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_skel skel;
    memset(&skel, 0, sizeof skel);
    gpdm_crowd cr;
    gpdm_crowd_init(&cr);
    char skel_used[GPDM_MODEL_PATH_MAX];
    skel_used[0] = '\0';
    int rc = gpdm_model_io_load(o->model_path, &m, err);
    if (!rc)
        rc = gpdm_sample_load_skeleton(&m, o->model_path, o->skel_override, &skel, skel_used, err);
    if (!rc) rc = build_crowd(o, &m, &skel, &cr, err);
    if (!rc) measure_crowd(o, &m, &cr);
    if (!rc) rc = gpdm_crowd_write(o->out, o->model_path, skel_used, &m, &o->set, &cr, err);
    double t_prev = 0;
    if (!rc && o->previews) rc = write_previews(o, &m, &skel, &cr, &t_prev, err);
    if (!rc && o->verbosity > 0) print_summary(o, &cr, t_prev, t0);
    gpdm_crowd_free(&cr);
    gpdm_skel_free(&skel);
    gpdm_model_free(&m);
    return rc ? gpdm_cli_fail(err) : 0;
}

int gpdm_cli_crowd(int argc, char **argv)
{
    crowd_cli o;
    int st = parse_args(argc, argv, &o);
    if (st != GO_ON) return st;
    gpdm_err err;
    gpdm_err_clear(&err);
    st = check_settings(&o.set, &err);
    if (st != GO_ON) return st;
    return run_crowd(&o, &err);
}
