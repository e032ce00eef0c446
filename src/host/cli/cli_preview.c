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
            "       gpdm preview --learning-curve MODEL -o OUT.png|.svg [--title T]\n"
            "\n"
            "Draws stick figures of motions (AMC with its ASF, or BVH): a filmstrip of every\n"
            "K-th frame (.png, .svg) or an animation (.mp4, needs ffmpeg). Several -m are drawn\n"
            "side by side (one row or panel each) at one scale.\n"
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
            "      --learning-curve MODEL  draw MODEL's learning curve instead (no -m)\n"
            "  -q, --quiet           no 'wrote' line\n"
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

enum { O_VIEW = 1000, O_SIZE, O_FPS, O_CENTRED, O_ADVANCING, O_OVERLAY, O_TITLE, O_PERSP, O_CURVE };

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

int gpdm_cli_preview(int argc, char **argv)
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
                                         {"quiet", no_argument, 0, 'q'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *motions[PREVIEW_MAX], *skels[PREVIEW_MAX], *out = NULL, *title = NULL;
    const char *curve = NULL;
    int nm = 0, ns = 0, every = 0, w = -1, h = -1, centred = -1, overlay = 0, persp = 0;
    int quiet = 0, c;
    double fps = 30;
    gpdm_viz_view view = GPDM_VIEW_SIDE;
    optind = 1;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "m:a:o:k:qh", opts, NULL)) != -1) {
        long v;
        switch (c) {
        case 'm':
            if (nm == PREVIEW_MAX) return gpdm_cli_usage_error("preview", "at most %d -m", PREVIEW_MAX);
            motions[nm++] = optarg;
            break;
        case 'a':
            if (ns == PREVIEW_MAX) return gpdm_cli_usage_error("preview", "at most %d -a", PREVIEW_MAX);
            skels[ns++] = optarg;
            break;
        case 'o': out = optarg; break;
        case 'k':
            if (!gpdm_parse_int(optarg, &v) || v < 1 || v > 100000)
                return gpdm_cli_usage_error("preview", "--every wants a whole number >= 1, got '%s'", optarg);
            every = (int)v;
            break;
        case O_VIEW:
            if (!gpdm_viz_view_parse(optarg, &view))
                return gpdm_cli_usage_error("preview", "unknown view '%s' (side, front, top, three-quarter)", optarg);
            break;
        case O_SIZE:
            if (!parse_size(optarg, &w, &h))
                return gpdm_cli_usage_error("preview", "--size wants WxH (W >= 0, 16 <= H <= 16384), got '%s'", optarg);
            break;
        case O_FPS:
            if (!gpdm_parse_double(optarg, &fps) || fps < 1 || fps > 240)
                return gpdm_cli_usage_error("preview", "--fps wants a number in 1..240, got '%s'", optarg);
            break;
        case O_CENTRED: centred = 1; break;
        case O_ADVANCING: centred = 0; break;
        case O_OVERLAY: overlay = 1; break;
        case O_TITLE: title = optarg; break;
        case O_PERSP: persp = 1; break;
        case O_CURVE: curve = optarg; break;
        case 'q': quiet = 1; break;
        case 'h': usage(stdout); return 0;
        default:
            return gpdm_cli_usage_error("preview", "unknown or incomplete option '%s'", argv[optind - 1]);
        }
    }
    if (optind != argc) return gpdm_cli_usage_error("preview", "unexpected argument '%s'", argv[optind]);
    if (curve) {
        if (nm) return gpdm_cli_usage_error("preview", "--learning-curve takes no -m");
        if (!out) return gpdm_cli_usage_error("preview", "no output (-o)");
        return learning_curve(curve, out, title, quiet);
    }
    if (!nm) return gpdm_cli_usage_error("preview", "no motion (-m)");
    if (!out) return gpdm_cli_usage_error("preview", "no output (-o)");
    if (ns > 1 && ns != nm)
        return gpdm_cli_usage_error("preview", "%d -a for %d -m: give one, or one per motion", ns, nm);
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_viz_format fmt = gpdm_viz_format_of(out);
    if (fmt == GPDM_VIZ_FMT_UNKNOWN) {
        gpdm_err_set(&err, GPDM_ERR_INVALID, "%s: unknown output type (expected .png, .svg or .mp4)", out);
        return gpdm_cli_fail(&err);
    }
    gpdm_viz_track tracks[PREVIEW_MAX];
    memset(tracks, 0, sizeof tracks);
    int rc = GPDM_OK, nt = 0;
    for (int i = 0; i < nm && !rc; i++) {
        gpdm_skel s = {0};
        gpdm_motion m = {0};
        rc = gpdm_mocap_load(ns ? skels[ns == 1 ? 0 : i] : NULL, motions[i], &s, &m, &err);
        if (!rc) rc = gpdm_viz_track_fk(&tracks[i], &s, &m, &err);
        if (!rc) {
            snprintf(tracks[i].label, sizeof tracks[i].label, "%s", base_name(motions[i]));
            tracks[i].color = nm == 1 ? 0 : i;
            nt++;
        }
        gpdm_motion_free(&m);
        gpdm_skel_free(&s);
    }
    char deftitle[256];
    if (!title) {
        if (nm == 1) snprintf(deftitle, sizeof deftitle, "%s", base_name(motions[0]));
        else snprintf(deftitle, sizeof deftitle, "%d motions", nm);
        title = deftitle;
    }
    if (!rc && fmt == GPDM_VIZ_FMT_MP4) {
        gpdm_viz_anim_opts o;
        gpdm_viz_anim_opts_init(&o);
        o.fps = fps;
        o.every = every;
        o.view = view;
        o.perspective = persp;
        o.title = title;
        if (w > 0) o.width = w;
        if (h > 0) o.height = h;
        rc = gpdm_viz_anim_motions(out, tracks, nt, &o, &err);
    } else if (!rc) {
        gpdm_viz_strip_opts o;
        gpdm_viz_strip_opts_init(&o);
        if (every) o.every = every;
        o.view = view;
        o.perspective = persp;
        o.centred = centred;
        o.overlay = overlay;
        o.title = title;
        int rows = overlay ? 1 : nt;
        if (w >= 0) o.width = w;
        if (h > 0) o.height = (int)((h - 34) / rows);
        rc = gpdm_viz_filmstrip_write(out, tracks, nt, &o, &err);
    }
    for (int i = 0; i < nt; i++) gpdm_viz_track_free(&tracks[i]);
    if (rc) return gpdm_cli_fail(&err);
    if (!quiet && gpdm_cli_verbosity > 0)
        fprintf(stderr, "gpdm: wrote %s (%d motion%s)\n", out, nm, nm == 1 ? "" : "s");
    return 0;
}
