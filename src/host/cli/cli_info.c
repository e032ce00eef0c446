/* cli_info: `gpdm info FILE` - what a skeleton or motion file holds, as text or JSON. */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cli/cli.h"
#include "core/gpdm_json.h"
#include "mocap/mocap.h"
#include "mocap/mocap_asf.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: gpdm info FILE [-a SKEL.asf] [--json]\n"
            "\n"
            "Describes FILE: an ASF skeleton (bones, DOFs, height), an AMC motion (with its\n"
            "ASF), a BVH motion (joints, channels, frames, fps, duration, height, root\n"
            "travel) or a .gpdm model (sizes, settings, hyperparameters and every term of\n"
            "the objective L). Lengths also in metres: an ASF's own unit, and for a BVH,\n"
            "which states none, the unit guessed from the figure's size as `gpdm preview`\n"
            "guesses it (JSON: unit_guessed).\n"
            "\n"
            "  -a, --skeleton SKEL  ASF skeleton of an AMC file (default: SUBJECT.asf beside\n"
            "                       SUBJECT_TRIAL.amc)\n"
            "      --json           print JSON instead of text\n"
            "  -h, --help           this help\n");
}

/* A model or a learning checkpoint: named *.gpdm, or starting with the model magic. */
static int is_model_file(const char *path)
{
    size_t plen = strlen(path);
    if (plen > 5 && !strcmp(path + plen - 5, ".gpdm")) return 1;
    FILE *f = fopen(path, "rb");
    if (!f) return 0;
    char head[11] = {0};
    size_t n = fread(head, 1, 10, f);
    fclose(f);
    return n == 10 && !memcmp(head, "gpdm-model", 10);
}

static int count_bones(const gpdm_skel *s)
{
    int n = 0;
    for (int j = 0; j < s->njoints; j++) n += !s->joints[j].is_end;
    return n;
}

/* Metres per file unit: the ASF's own, or for a BVH (which states none) the UNIT GUESS of
 * mocap.h from the figure's size, its name in *guess (NULL when not guessed). */
static double unit_of(const gpdm_skel *s, const char **guess)
{
    *guess = NULL;
    double um = gpdm_skel_unit_m(s);
    return um > 0 ? um : gpdm_skel_guess_unit_m(s, guess);
}

static void print_text(const char *path, const gpdm_skel *s, const gpdm_motion *m,
                       const gpdm_motion_summary *sum)
{
    const char *guess;
    double um = unit_of(s, &guess);
    printf("file        %s\n", path);
    printf("skeleton    %s (%s)%s%s\n", s->name[0] ? s->name : "-",
           s->kind == GPDM_SKEL_ASF ? "ASF" : "BVH", m ? ", from " : "", m ? s->source : "");
    printf("joints      %d (%d bones or joints, %d end sites)\n", s->njoints, count_bones(s),
           s->njoints - count_bones(s));
    printf("channels    %d\n", s->nchan);
    double h = gpdm_skel_height(s);
    if (guess)
        printf("height      %.4g units = %.3f m (1 unit = %.6g m: a BVH states no unit, %s "
               "guessed from the figure's size, as gpdm preview does)\n",
               h, h * um, um, guess);
    else if (um > 0)
        printf("height      %.4g units = %.3f m (1 unit = %.6g m)\n", h, h * um, um);
    else
        printf("height      %.4g units\n", h);
    if (!m) {
        printf("bones:\n");
        for (int j = 0; j < s->njoints; j++) {
            const gpdm_joint *jt = &s->joints[j];
            if (jt->is_end) continue;
            printf("  %-12s parent %-12s dof", jt->name,
                   jt->parent >= 0 ? s->joints[jt->parent].name : "-");
            if (jt->nchan == 0) printf(" -");
            for (int k = 0; k < jt->nchan; k++) printf(" %s", gpdm_chan_asf_name(jt->chan[k]));
            printf("\n");
        }
        return;
    }
    printf("frames      %d\n", sum->nframes);
    int lead = gpdm_motion_lead_rest(s, m, NULL);
    if (lead > 0)
        printf("lead rest   frames 1-%d: a rest pose and the blend out of it (gpdm learn and\n"
               "            gpdm quality leave them out; --keep-first-frame keeps them)\n",
               lead);
    printf("fps         %.6g\n", sum->fps);
    printf("duration    %.3f s\n", sum->duration_s);
    printf("root start  %.4g %.4g %.4g\n", sum->root_start[0], sum->root_start[1], sum->root_start[2]);
    printf("root end    %.4g %.4g %.4g\n", sum->root_end[0], sum->root_end[1], sum->root_end[2]);
    if (um > 0) {
        printf("root travel %.4g units = %.3f m (path %.3f m, mean speed %.3f m/s)\n",
               sum->root_travel, sum->root_travel * um, sum->root_path_len * um,
               sum->duration_s > 0 ? sum->root_path_len * um / sum->duration_s : 0.0);
        printf("lowest joint %.4g units = %.3f m above y = 0\n", sum->lowest_y, sum->lowest_y * um);
    } else {
        printf("root travel %.4g units (path %.4g units)\n", sum->root_travel, sum->root_path_len);
        printf("lowest joint %.4g units\n", sum->lowest_y);
    }
}

static void print_json(const char *path, const gpdm_skel *s, const gpdm_motion *m,
                       const gpdm_motion_summary *sum)
{
    const char *guess;
    double um = unit_of(s, &guess);
    gpdm_json j;
    gpdm_json_init(&j, stdout);
    gpdm_json_obj_begin(&j, NULL);
    gpdm_json_str(&j, "file", path);
    gpdm_json_str(&j, "type", m ? "motion" : "skeleton");
    gpdm_json_str(&j, "format", m ? (s->kind == GPDM_SKEL_ASF ? "amc" : "bvh") : "asf");
    gpdm_json_str(&j, "skeleton", s->source);
    gpdm_json_int(&j, "joints", s->njoints);
    gpdm_json_int(&j, "bones", count_bones(s));
    gpdm_json_int(&j, "channels", s->nchan);
    gpdm_json_num(&j, "height", gpdm_skel_height(s));
    if (um > 0) {
        gpdm_json_num(&j, "unit_m", um);
        if (guess) gpdm_json_str(&j, "unit_guessed", guess); /* a BVH: from its size */
        gpdm_json_num(&j, "height_m", gpdm_skel_height(s) * um);
    }
    gpdm_json_arr_begin(&j, "dofs");
    for (int k = 0; k < s->njoints; k++) {
        const gpdm_joint *jt = &s->joints[k];
        if (jt->is_end) continue;
        gpdm_json_obj_begin(&j, NULL);
        gpdm_json_str(&j, "name", jt->name);
        gpdm_json_str(&j, "parent", jt->parent >= 0 ? s->joints[jt->parent].name : "");
        gpdm_json_arr_begin(&j, "channels");
        for (int c = 0; c < jt->nchan; c++)
            gpdm_json_str(&j, NULL, s->kind == GPDM_SKEL_ASF ? gpdm_chan_asf_name(jt->chan[c])
                                                             : gpdm_chan_bvh_name(jt->chan[c]));
        gpdm_json_arr_end(&j);
        gpdm_json_obj_end(&j);
    }
    gpdm_json_arr_end(&j);
    if (m) {
        gpdm_json_int(&j, "frames", sum->nframes);
        gpdm_json_int(&j, "lead_rest_frames", gpdm_motion_lead_rest(s, m, NULL));
        gpdm_json_num(&j, "fps", sum->fps);
        gpdm_json_num(&j, "duration_s", sum->duration_s);
        gpdm_json_arr_begin(&j, "root_start");
        for (int i = 0; i < 3; i++) gpdm_json_num(&j, NULL, sum->root_start[i]);
        gpdm_json_arr_end(&j);
        gpdm_json_arr_begin(&j, "root_end");
        for (int i = 0; i < 3; i++) gpdm_json_num(&j, NULL, sum->root_end[i]);
        gpdm_json_arr_end(&j);
        gpdm_json_num(&j, "root_travel", sum->root_travel);
        gpdm_json_num(&j, "root_path_length", sum->root_path_len);
        gpdm_json_num(&j, "lowest_joint_y", sum->lowest_y);
        if (um > 0) {
            gpdm_json_num(&j, "root_travel_m", sum->root_travel * um);
            gpdm_json_num(&j, "root_path_length_m", sum->root_path_len * um);
        }
    }
    gpdm_json_obj_end(&j);
    fputc('\n', stdout);
}

int gpdm_cli_info(int argc, char **argv)
{
    static const struct option opts[] = {{"skeleton", required_argument, 0, 'a'},
                                         {"json", no_argument, 0, 'j'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *skel_path = NULL;
    int json = 0, c;
    optind = 1;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "a:h", opts, NULL)) != -1) {
        switch (c) {
        case 'a': skel_path = optarg; break;
        case 'j': json = 1; break;
        case 'h': usage(stdout); return 0;
        default:
            return gpdm_cli_usage_error("info", "unknown or incomplete option '%s'", argv[optind - 1]);
        }
    }
    if (optind != argc - 1) return gpdm_cli_usage_error("info", "expected one FILE");
    const char *path = argv[optind];
    if (is_model_file(path)) return gpdm_cli_info_model(path, json);
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_skel s = {0};
    gpdm_motion m = {0};
    gpdm_motion_summary sum;
    int rc;
    gpdm_mocap_format f = gpdm_mocap_format_of(path);
    if (f == GPDM_FMT_ASF) {
        rc = gpdm_asf_read(path, &s, &err);
        if (rc) return gpdm_cli_fail(&err);
        if (json) print_json(path, &s, NULL, NULL);
        else print_text(path, &s, NULL, NULL);
        gpdm_skel_free(&s);
        return 0;
    }
    if (f == GPDM_FMT_UNKNOWN) {
        gpdm_err_set(&err, GPDM_ERR_INVALID, "%s: unknown file type (expected .asf, .amc or .bvh)", path);
        return gpdm_cli_fail(&err);
    }
    rc = gpdm_mocap_load(skel_path, path, &s, &m, &err);
    if (!rc) rc = gpdm_motion_summarise(&s, &m, &sum, &err);
    if (!rc) {
        if (json) print_json(path, &s, &m, &sum);
        else print_text(path, &s, &m, &sum);
    }
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
    return rc ? gpdm_cli_fail(&err) : 0;
}
