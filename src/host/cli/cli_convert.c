/* cli_convert: `gpdm convert` - ASF/AMC (or BVH) to BVH or AMC, written atomically. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"
#include "mocap/mocap.h"
#include "mocap/mocap_amc.h"
#include "mocap/mocap_bvh.h"
#include "mocap/mocap_convert.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: gpdm convert -m MOTION [-a SKEL.asf] -o OUT [--format bvh|amc]\n"
            "                    [--units native|m|cm|in | --scale S] [-q]\n"
            "\n"
            "Converts a motion: ASF/AMC -> BVH (joint positions preserved exactly: the\n"
            "ASF axis pre-rotations are folded into each joint's Euler angles), ASF/AMC ->\n"
            "AMC (re-export), or BVH -> BVH (rescaled). The output is written to a\n"
            "temporary file and renamed, so OUT is never left half written.\n"
            "\n"
            "  -m, --motion MOTION  input motion (.amc or .bvh)\n"
            "  -a, --skeleton SKEL  ASF skeleton of an AMC input (default: SUBJECT.asf\n"
            "                       beside SUBJECT_TRIAL.amc)\n"
            "  -o, --output OUT     output file\n"
            "      --format F       bvh or amc (default: from OUT's extension)\n"
            "      --units U        BVH length units: native (the input's, default), m, cm\n"
            "                       or in; needs an ASF input for anything but native\n"
            "      --scale S        multiply all lengths by S (instead of --units)\n"
            "  -q, --quiet          print nothing on success\n"
            "  -h, --help           this help\n");
}

int gpdm_cli_convert(int argc, char **argv)
{
    static const struct option opts[] = {{"motion", required_argument, 0, 'm'},
                                         {"skeleton", required_argument, 0, 'a'},
                                         {"output", required_argument, 0, 'o'},
                                         {"format", required_argument, 0, 'f'},
                                         {"units", required_argument, 0, 'u'},
                                         {"scale", required_argument, 0, 's'},
                                         {"quiet", no_argument, 0, 'q'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *motion = NULL, *skel_path = NULL, *out = NULL, *format = NULL, *units = NULL;
    double scale = 1.0;
    int have_scale = 0, quiet = 0, c;
    optind = 1;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "m:a:o:qh", opts, NULL)) != -1) {
        switch (c) {
        case 'm': motion = optarg; break;
        case 'a': skel_path = optarg; break;
        case 'o': out = optarg; break;
        case 'f': format = optarg; break;
        case 'u': units = optarg; break;
        case 's': {
            char *end;
            scale = strtod(optarg, &end);
            if (*end || !(scale > 0) || scale > 1e9)
                return gpdm_cli_usage_error("convert", "--scale needs a positive number, got '%s'", optarg);
            have_scale = 1;
            break;
        }
        case 'q': quiet = 1; break;
        case 'h': usage(stdout); return 0;
        default:
            return gpdm_cli_usage_error("convert", "unknown or incomplete option '%s'", argv[optind - 1]);
        }
    }
    if (optind != argc) return gpdm_cli_usage_error("convert", "unexpected argument '%s'", argv[optind]);
    if (!motion) return gpdm_cli_usage_error("convert", "no input motion (-m MOTION)");
    if (!out) return gpdm_cli_usage_error("convert", "no output file (-o OUT)");
    if (units && have_scale) return gpdm_cli_usage_error("convert", "give --units or --scale, not both");
    gpdm_mocap_format of;
    if (format) {
        if (!strcmp(format, "bvh")) of = GPDM_FMT_BVH;
        else if (!strcmp(format, "amc")) of = GPDM_FMT_AMC;
        else return gpdm_cli_usage_error("convert", "--format must be bvh or amc, got '%s'", format);
    } else {
        of = gpdm_mocap_format_of(out);
        if (of != GPDM_FMT_BVH && of != GPDM_FMT_AMC)
            return gpdm_cli_usage_error("convert", "cannot tell the output format of '%s' (use --format)", out);
    }

    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_skel s = {0}, bs = {0};
    gpdm_motion m = {0}, bm = {0};
    int rc = gpdm_mocap_load(skel_path, motion, &s, &m, &err);
    if (rc) return gpdm_cli_fail(&err);
    if (units && strcmp(units, "native") != 0) {
        double um = gpdm_skel_unit_m(&s), per = 0;
        if (!strcmp(units, "m")) per = 1.0;
        else if (!strcmp(units, "cm")) per = 100.0;
        else if (!strcmp(units, "in")) per = 1.0 / 0.0254;
        if (per == 0) {
            rc = gpdm_cli_usage_error("convert", "--units must be native, m, cm or in, got '%s'", units);
            goto done;
        }
        if (um <= 0) {
            gpdm_err_set(&err, GPDM_ERR_INVALID, "%s: the input's length unit is unknown (BVH); use --scale", motion);
            rc = gpdm_cli_fail(&err);
            goto done;
        }
        scale = um * per;
    }
    if (of == GPDM_FMT_AMC) {
        if (s.kind != GPDM_SKEL_ASF) {
            gpdm_err_set(&err, GPDM_ERR_INVALID, "%s: AMC output needs an ASF/AMC input", motion);
            rc = gpdm_cli_fail(&err);
            goto done;
        }
        if (scale != 1.0) {
            gpdm_err_set(&err, GPDM_ERR_INVALID, "AMC output keeps the ASF's units; --units/--scale apply to BVH only");
            rc = gpdm_cli_fail(&err);
            goto done;
        }
        rc = gpdm_amc_write(out, &s, &m, &err);
    } else {
        rc = gpdm_convert_to_bvh(&s, &m, scale, &bs, &bm, &err);
        if (!rc) rc = gpdm_bvh_write(out, &bs, &bm, &err);
    }
    if (rc) {
        rc = gpdm_cli_fail(&err);
        goto done;
    }
    if (!quiet)
        fprintf(stderr, "gpdm: wrote %s (%s, %d frames, %d joints, %d channels)\n", out,
                of == GPDM_FMT_BVH ? "BVH" : "AMC", m.nframes,
                of == GPDM_FMT_BVH ? bs.njoints : s.njoints, of == GPDM_FMT_BVH ? bs.nchan : s.nchan);
done:
    gpdm_motion_free(&m);
    gpdm_motion_free(&bm);
    gpdm_skel_free(&s);
    gpdm_skel_free(&bs);
    return rc;
}
