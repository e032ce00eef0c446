/* cli_preview: `gpdm preview` - a filmstrip (PNG/SVG) or an animation (MP4) of one motion or
 * several side by side, for looking at training clips and sampled motions. */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"
#include "core/gpdm_io.h"
#include "mocap/mocap.h"
#include "model/model_io.h"
#include "viz/viz.h"

#define PREVIEW_MAX 16

static void usage(FILE *f)
{
    fprintf(f,
            "usage: gpdm preview -m MOTION [-m MOTION ...] [-a SKEL.asf ...] -o OUT.png|.svg|.mp4\n"
            "                    [--every K] [--view side|front|top|three-quarter] [--size WxH]\n"
            "                    [--fps F] [--centred|--advancing] [--overlay] [--title T]\n"
            "                    [--bvh-unit auto|m|cm|mm|in|cmu|M]\n"
            "       gpdm preview --learning-curve MODEL -o OUT.png|.svg [--title T]\n"
            "\n"
            "Draws stick figures of motions (AMC with its ASF, or BVH): a filmstrip of every\n"
            "K-th frame (.png, .svg) or an animation (.mp4, needs ffmpeg). Several -m are drawn\n"
            "side by side (one row or panel each) at one scale, in metres: an AMC in its\n"
            "ASF's unit (CMU: 1/0.45 inch), a BVH, which states no unit, in the one of m,\n"
            "cmu (1/0.45 inch: `gpdm sample`, `gpdm convert`'s default), in, cm, mm that makes\n"
            "its figure (the longest side of its rest pose's box) closest to 1.7 m: right for\n"
            "any human of 1.15-2.5 m; `gpdm crowd` writes metres. Each guess is reported\n"
            "(without -q); --bvh-unit overrides it.\n"
            "With --learning-curve: the learning curve a model file holds (L, L - min L and the\n"
            "reconstruction RMS per iteration, %dx%d; docs/model-format.md); a model written\n"
            "before curves were recorded has none (an error).\n"
            "\n"
            "  -m, --motion FILE     motion (.amc or .bvh); repeat for side by side (max %d)\n"
            "  -a, --skeleton FILE   ASF of the AMC files: one for all, or one per -m in order\n"
            "                        (default: SUBJECT.asf beside SUBJECT_TRIAL.amc)\n"
            "  -o, --output FILE     .png or .svg (filmstrip) or .mp4 (animation)\n"
            "  -k, --every K         filmstrip: every K-th frame (default 10); mp4: every K-th\n"
            "                        frame, one per video frame (default: real time)\n"
            "      --view V          side (default), front, top, three-quarter\n"
            "      --perspective     perspective three-quarter view\n"
            "      --size WxH        filmstrip: width (0 = by frame count) x height of one row\n"
            "                        (default 0x300); mp4: the whole video (default 640x360 a panel)\n"
            "      --fps F           mp4 frame rate (default 30)\n"
            "      --centred         filmstrip: each frame in its own cell (default for motions\n"
            "                        that stay in place)\n"
            "      --advancing       filmstrip: the figure moves along its path (default for\n"
            "                        motions that travel)\n"
            "      --overlay         several motions overlaid in one row, one colour each\n"
            "      --title T         title (default: the motion file name)\n"
            "      --bvh-unit U      length unit of every BVH -m: auto (default: guessed, as\n"
            "                        above), m, cm, mm, in, cmu (1/0.45 inch), or metres per\n"
            "                        unit as a number (0.01 = cm)\n"
            "      --learning-curve MODEL  draw MODEL's learning curve instead (no -m)\n"
            "  -q, --quiet           no 'wrote' line, no 'BVH unit taken as' lines\n"
            "  -h, --help            this help\n",
            GPDM_VIZ_LEARNING_W, GPDM_VIZ_LEARNING_H, PREVIEW_MAX);
}

static const char *base_name(const char *p)
{
    const char *s = strrchr(p, '/');
    return s ? s + 1 : p;
}

static int parse_size(const char *s, int *w, int *h)
{
    char *end;
    long a = strtol(s, &end, 10);
    if (end == s || (*end != 'x' && *end != 'X')) return 0;
    const char *b = end + 1;
    long c = strtol(b, &end, 10);
    if (end == b || *end || a < 0 || c < 16 || a > 16384 || c > 16384) return 0;
    *w = (int)a;
    *h = (int)c;
    return 1;
}

enum {
    O_VIEW = 1000, O_SIZE, O_FPS, O_CENTRED, O_ADVANCING, O_OVERLAY, O_TITLE, O_PERSP, O_CURVE,
    O_BVH_UNIT
};

/* --learning-curve MODEL -o OUT */
static int learning_curve(const char *model, const char *out, const char *title, int quiet)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_model m;
    gpdm_model_init(&m);
    int rc = gpdm_model_io_load(model, &m, &err);
    if (!rc && m.curve_n < 1)
        rc = gpdm_err_set(&err, GPDM_ERR_INVALID,
                          "%s: the model holds no learning curve (written before curves were "
                          "recorded)",
                          model);
    if (!rc) {
        gpdm_viz_format fmt = gpdm_viz_format_of(out);
        if (fmt != GPDM_VIZ_FMT_PNG && fmt != GPDM_VIZ_FMT_SVG)
            rc = gpdm_err_set(&err, GPDM_ERR_INVALID, "%s: a learning curve is .png or .svg", out);
    }
    if (!rc) {
        char ttl[512];
        if (!title) {
            snprintf(ttl, sizeof ttl, "Learning curve of %.300s (%d iterations, %s, %s)",
                     base_name(model), m.iterations, m.settings.optimizer, m.stop_reason);
            title = ttl;
        }
        gpdm_viz_learning lc = {m.curve, m.curve + 1, m.curve + 3, m.curve_n,
                                GPDM_MODEL_CURVE_COLS};
        rc = gpdm_viz_plot_learning(out, &lc, title, &err);
    }
    int n = m.curve_n;
    gpdm_model_free(&m);
    if (rc) return gpdm_cli_fail(&err);
    if (!quiet && gpdm_cli_verbosity > 0)
        fprintf(stderr, "gpdm: wrote %s (learning curve, %d rows)\n", out, n);
    return 0;
}

/* parse_args's result when parsing is done and the command runs (else an exit status). */
enum { GO_ON = -1 };

/* The command line of `gpdm preview`, parsed. w, h: -1 unless --size; centred: -1 unless
 * --centred or --advancing; bvh_unit_m: metres per BVH unit, 0 (auto) unless --bvh-unit. */
typedef struct preview_cli {
    const char *motions[PREVIEW_MAX], *skels[PREVIEW_MAX], *out, *title, *curve;
    int nm, ns, every, w, h, centred, overlay, persp, quiet;
    double fps, bvh_unit_m;
    gpdm_viz_view view;
} preview_cli;

/* argv into o (defaults first). GO_ON: run the command; else the exit status (0 after
 * --help, 2 after a usage error). */
static int parse_args(int argc, char **argv, preview_cli *o)
{
    static const struct option opts[] = {{"motion", required_argument, 0, 'm'},
                                         {"skeleton", required_argument, 0, 'a'},
                                         {"output", required_argument, 0, 'o'},
                                         {"every", required_argument, 0, 'k'},
                                         {"view", required_argument, 0, O_VIEW},
                                         {"size", required_argument, 0, O_SIZE},
                                         {"fps", required_argument, 0, O_FPS},
                                         {"centred", no_argument, 0, O_CENTRED},
                                         {"centered", no_argument, 0, O_CENTRED},
                                         {"advancing", no_argument, 0, O_ADVANCING},
                                         {"overlay", no_argument, 0, O_OVERLAY},
                                         {"title", required_argument, 0, O_TITLE},
                                         {"perspective", no_argument, 0, O_PERSP},
                                         {"learning-curve", required_argument, 0, O_CURVE},
                                         {"bvh-unit", required_argument, 0, O_BVH_UNIT},
                                         {"quiet", no_argument, 0, 'q'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    memset(o, 0, sizeof *o);
    o->w = o->h = o->centred = -1;
    o->fps = 30;
    o->view = GPDM_VIEW_SIDE;
    optind = 1;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "m:a:o:k:qh", opts, NULL)) != -1) {
        long v;
        switch (c) {
        case 'm':
            if (o->nm == PREVIEW_MAX)
                return gpdm_cli_usage_error("preview", "at most %d -m", PREVIEW_MAX);
            o->motions[o->nm++] = optarg;
            break;
        case 'a':
            if (o->ns == PREVIEW_MAX)
                return gpdm_cli_usage_error("preview", "at most %d -a", PREVIEW_MAX);
            o->skels[o->ns++] = optarg;
            break;
        case 'o': o->out = optarg; break;
        case 'k':
            if (!gpdm_parse_int(optarg, &v) || v < 1 || v > 100000)
                return gpdm_cli_usage_error("preview",
                                            "--every wants a whole number >= 1, got '%s'", optarg);
            o->every = (int)v;
            break;
        case O_VIEW:
            if (!gpdm_viz_view_parse(optarg, &o->view))
                return gpdm_cli_usage_error(
                    "preview", "unknown view '%s' (side, front, top, three-quarter)", optarg);
            break;
        case O_SIZE:
            if (!parse_size(optarg, &o->w, &o->h))
                return gpdm_cli_usage_error(
                    "preview", "--size wants WxH (W >= 0, 16 <= H <= 16384), got '%s'", optarg);
            break;
        case O_FPS:
            if (!gpdm_parse_double(optarg, &o->fps) || o->fps < 1 || o->fps > 240)
                return gpdm_cli_usage_error("preview", "--fps wants a number in 1..240, got '%s'",
                                            optarg);
            break;
        case O_CENTRED: o->centred = 1; break;
        case O_ADVANCING: o->centred = 0; break;
        case O_OVERLAY: o->overlay = 1; break;
        case O_TITLE: o->title = optarg; break;
        case O_PERSP: o->persp = 1; break;
        case O_CURVE: o->curve = optarg; break;
        case O_BVH_UNIT:
            if (!strcmp(optarg, "auto")) o->bvh_unit_m = 0;
            else if (!(o->bvh_unit_m = gpdm_unit_parse(optarg)))
                return gpdm_cli_usage_error(
                    "preview",
                    "--bvh-unit wants auto, m, cm, mm, in, cmu or metres per unit > 0, got '%s'",
                    optarg);
            break;
        case 'q': o->quiet = 1; break;
        case 'h': usage(stdout); return 0;
        default:
            return gpdm_cli_usage_error("preview", "unknown or incomplete option '%s'",
                                        argv[optind - 1]);
        }
    }
    if (optind != argc)
        return gpdm_cli_usage_error("preview", "unexpected argument '%s'", argv[optind]);
    return GO_ON;
}

/* How a motion's length unit was found, for the report line after drawing. */
typedef struct track_unit {
    double unit_m, size; /* metres per file unit; the skeleton's size (file units) */
    const char *guess;   /* BVH, guessed: the unit's name; else NULL */
} track_unit;

/* Metres per file unit of a motion on s: the ASF's unit, else --bvh-unit, else guessed from
 * the skeleton's size (UNIT GUESS, mocap.h). */
static track_unit unit_of(const preview_cli *o, const gpdm_skel *s)
{
    track_unit u = {gpdm_skel_unit_m(s), gpdm_skel_size(s), NULL};
    if (u.unit_m > 0) return u;
    u.unit_m = o->bvh_unit_m;
    if (!(u.unit_m > 0)) u.unit_m = gpdm_skel_guess_unit_m(s, &u.guess);
    return u;
}

/* Loads the motions of o and their stick-figure tracks in metres (*nt: how many loaded, all
 * of them unless it fails; units[i]: how track i's unit was found). */
static int load_tracks(const preview_cli *o, gpdm_viz_track tracks[PREVIEW_MAX], int *nt /* OUT */,
                       track_unit units[PREVIEW_MAX] /* OUT */, gpdm_err *err)
{
    int rc = GPDM_OK;
    *nt = 0;
    for (int i = 0; i < o->nm && !rc; i++) {
        gpdm_skel s = {0};
        gpdm_motion m = {0};
        rc = gpdm_mocap_load(o->ns ? o->skels[o->ns == 1 ? 0 : i] : NULL, o->motions[i], &s, &m,
                             err);
        if (!rc) rc = gpdm_viz_track_fk(&tracks[i], &s, &m, err);
        if (!rc) {
            /* one unit for all, before the pictures choose their common scale */
            units[i] = unit_of(o, &s);
            size_t n = (size_t)tracks[i].nframes * (size_t)tracks[i].njoints * 3;
            for (size_t k = 0; k < n; k++) tracks[i].pos[k] *= units[i].unit_m;
            tracks[i].unit_m = 1;
            snprintf(tracks[i].label, sizeof tracks[i].label, "%s", base_name(o->motions[i]));
            tracks[i].color = o->nm == 1 ? 0 : i;
            (*nt)++;
        }
        gpdm_motion_free(&m);
        gpdm_skel_free(&s);
    }
    return rc;
}

/* The nt tracks as an MP4 animation (fmt MP4) or a filmstrip, titled title. */
static int draw_tracks(const preview_cli *o, gpdm_viz_format fmt, const gpdm_viz_track *tracks,
                       int nt, const char *title, gpdm_err *err)
{
    if (fmt == GPDM_VIZ_FMT_MP4) {
        gpdm_viz_anim_opts a;
        gpdm_viz_anim_opts_init(&a);
        a.fps = o->fps;
        a.every = o->every;
        a.view = o->view;
        a.perspective = o->persp;
        a.title = title;
        if (o->w > 0) a.width = o->w;
        if (o->h > 0) a.height = o->h;
        return gpdm_viz_anim_motions(o->out, tracks, nt, &a, err);
    }
    gpdm_viz_strip_opts f;
    gpdm_viz_strip_opts_init(&f);
    if (o->every) f.every = o->every;
    f.view = o->view;
    f.perspective = o->persp;
    f.centred = o->centred;
    f.overlay = o->overlay;
    f.title = title;
    int rows = o->overlay ? 1 : nt;
    if (o->w >= 0) f.width = o->w;
    if (o->h > 0) f.height = (int)((o->h - 34) / rows);
    return gpdm_viz_filmstrip_write(o->out, tracks, nt, &f, err);
}

/* -m MOTION ... -o OUT: loads, draws, says what it wrote. Returns the exit status. */
static int preview_motions(const preview_cli *o)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_viz_format fmt = gpdm_viz_format_of(o->out);
    if (fmt == GPDM_VIZ_FMT_UNKNOWN) {
        gpdm_err_set(&err, GPDM_ERR_INVALID,
                     "%s: unknown output type (expected .png, .svg or .mp4)", o->out);
        return gpdm_cli_fail(&err);
    }
    gpdm_viz_track tracks[PREVIEW_MAX];
    memset(tracks, 0, sizeof tracks);
    int nt;
    track_unit units[PREVIEW_MAX];
    int rc = load_tracks(o, tracks, &nt, units, &err);
    char deftitle[256];
    const char *title = o->title;
    if (!title) {
        if (o->nm == 1)
            snprintf(deftitle, sizeof deftitle, "%s", base_name(o->motions[0]));
        else
            snprintf(deftitle, sizeof deftitle, "%d motions", o->nm);
        title = deftitle;
    }
    if (!rc) rc = draw_tracks(o, fmt, tracks, nt, title, &err);
    for (int i = 0; i < nt; i++)
        gpdm_viz_track_free(&tracks[i]);
    if (rc) return gpdm_cli_fail(&err);
    if (!o->quiet && gpdm_cli_verbosity > 0) {
        for (int i = 0; i < nt; i++)
            if (units[i].guess)
                fprintf(stderr,
                        "gpdm: %s: BVH unit taken as %s (1 unit = %g m: its figure is %.4g units, "
                        "%.2f m; --bvh-unit to change)\n",
                        o->motions[i], units[i].guess, units[i].unit_m, units[i].size,
                        units[i].size * units[i].unit_m);
        fprintf(stderr, "gpdm: wrote %s (%d motion%s)\n", o->out, o->nm, o->nm == 1 ? "" : "s");
    }
    return 0;
}

int gpdm_cli_preview(int argc, char **argv)
{
    preview_cli o;
    int st = parse_args(argc, argv, &o);
    if (st != GO_ON) return st;
    if (o.curve) {
        if (o.nm) return gpdm_cli_usage_error("preview", "--learning-curve takes no -m");
        if (!o.out) return gpdm_cli_usage_error("preview", "no output (-o)");
        return learning_curve(o.curve, o.out, o.title, o.quiet);
    }
    if (!o.nm) return gpdm_cli_usage_error("preview", "no motion (-m)");
    if (!o.out) return gpdm_cli_usage_error("preview", "no output (-o)");
    if (o.ns > 1 && o.ns != o.nm)
        return gpdm_cli_usage_error("preview", "%d -a for %d -m: give one, or one per motion", o.ns,
                                    o.nm);
    return preview_motions(&o);
}
