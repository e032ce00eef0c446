/* cli_quality: `gpdm quality` - jitter, foot skate, nearest pose, variety and coverage of a
 * folder of generated motions against their training clip (crowd/quality.h), as a short
 * table on stdout and, with --json, every figure in a JSON file written atomically. */
#include <dirent.h>
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"
#include "core/gpdm_io.h"
#include "core/gpdm_json.h"
#include "crowd/quality.h"
#include "mocap/mocap.h"
#include "mocap/mocap_asf.h"

static void usage(FILE *f)
{
    fprintf(f, "usage: gpdm quality [DIR] [--agent FILE ...] -m TRAIN [-a SKEL.asf]\n"
               "                    [--subsample K | --fps F] [--unit-m M] [--json FILE] [-q]\n"
               "\n"
               "Measures generated motions (the *.bvh and *.amc files in DIR, and/or each\n"
               "--agent FILE) against the training clip TRAIN: jitter (RMS joint acceleration),\n"
               "foot skate (horizontal foot speed in contact), nearest training pose, pairwise\n"
               "distance between agents (variety, best time shift within 0.6 s) and coverage of\n"
               "the clip's 1/3 s windows (within 5 cm), on FK joint positions in metres, poses\n"
               "root-relative (root position and heading removed). Definitions: crowd/quality.h.\n"
               "Prints one line per measure and a summary line on stdout.\n"
               "\n"
               "  DIR                  folder of agent motions (*.bvh; *.amc with the -a ASF)\n"
               "      --agent FILE     one agent motion (repeatable; with or instead of DIR)\n"
               "  -m, --motion TRAIN   the training clip (.amc with its ASF, or .bvh); required\n"
               "  -a, --skeleton SKEL  ASF skeleton of AMC files (default: SUBJECT.asf beside\n"
               "                       SUBJECT_TRIAL.amc); with a BVH TRAIN, its units come from\n"
               "                       this ASF (the BVH taken as an export of it)\n"
               "      --subsample K    measure at the training clip's rate / K\n"
               "      --fps F          measure at F frames per second\n"
               "                       (default for both: the lowest frame rate among the\n"
               "                       training clip and the agents, so nothing is upsampled)\n"
               "      --unit-m M       metres per file unit of TRAIN (default: from the ASF,\n"
               "                       0.056444 for CMU; a BVH TRAIN without -a: m, CMU's, in,\n"
               "                       cm or mm, whichever makes its figure closest to 1.7 m,\n"
               "                       as gpdm info shows it). Agents' units follow from their\n"
               "                       skeletons' size\n"
               "      --keep-first-frame  measure against TRAIN's first frames even when they are a\n"
               "                       rest pose and the blend out of it (default: left out, as\n"
               "                       gpdm learn leaves them out; mocap.h LEAD REST)\n"
               "      --json FILE      write every figure, the per-agent list, the rate, counts\n"
               "                       and the definitions' parameters to FILE (default: none)\n"
               "  -q, --quiet          no progress lines on stderr\n"
               "  -h, --help           this help\n");
}

static int has_motion_ext(const char *name)
{
    gpdm_mocap_format f = gpdm_mocap_format_of(name);
    return f == GPDM_FMT_BVH || f == GPDM_FMT_AMC;
}

static int cmp_str(const void *a, const void *b)
{
    return strcmp(*(const char *const *)a, *(const char *const *)b);
}

typedef struct strlist {
    char **v;
    int n, cap;
} strlist;

static int strlist_add(strlist *l, const char *s)
{
    if (l->n == l->cap) {
        int cap = l->cap ? 2 * l->cap : 16;
        char **v = realloc(l->v, (size_t)cap * sizeof(char *));
        if (!v) return -1;
        l->v = v;
        l->cap = cap;
    }
    if (!(l->v[l->n] = strdup(s))) return -1;
    l->n++;
    return 0;
}

static void strlist_free(strlist *l)
{
    for (int i = 0; i < l->n; i++)
        free(l->v[i]);
    free(l->v);
}

/* the motion files of dir, sorted by name; 1 after printing the error */
static int list_dir(const char *dir, strlist *out)
{
    DIR *d = opendir(dir);
    if (!d) {
        fprintf(stderr, "gpdm quality: cannot read folder '%s': %s\n", dir, strerror(errno));
        return 1;
    }
    strlist names = {0};
    struct dirent *e;
    int rc = 0;
    while ((e = readdir(d)))
        if (e->d_name[0] != '.' && has_motion_ext(e->d_name) && strlist_add(&names, e->d_name)) {
            rc = 1;
            break;
        }
    closedir(d);
    if (names.n) qsort(names.v, (size_t)names.n, sizeof(char *), cmp_str);
    const size_t dl = strlen(dir);
    for (int i = 0; i < names.n && !rc; i++) {
        char *p = malloc(dl + strlen(names.v[i]) + 2);
        if (!p) {
            rc = 1;
            break;
        }
        sprintf(p, "%s%s%s", dir, dl && dir[dl - 1] == '/' ? "" : "/", names.v[i]);
        rc = strlist_add(out, p) ? 1 : 0;
        free(p);
    }
    strlist_free(&names);
    if (rc) fprintf(stderr, "gpdm quality: out of memory listing '%s'\n", dir);
    return rc;
}

static const char *base_name(const char *p)
{
    const char *s = strrchr(p, '/');
    return s ? s + 1 : p;
}

static const char *num(char *buf, double v)
{
    if (isnan(v))
        snprintf(buf, 32, "n/a");
    else
        snprintf(buf, 32, "%.4g", v);
    return buf;
}

static void print_table(const gpdm_quality_result *r, const char *train)
{
    char how[64], a[32], b[32], c[32];
    if (r->subsample == 1)
        snprintf(how, sizeof how, "every frame");
    else if (r->subsample > 1)
        snprintf(how, sizeof how, "1 frame in %d", r->subsample);
    else
        snprintf(how, sizeof how, "resampled");
    printf("gpdm quality: %d agent%s against %s at %g fps (training %d -> %d frames, %s), %d "
           "joints, %d feet\n",
           r->nagents, r->nagents == 1 ? "" : "s", base_name(train), r->fps, r->train_frames,
           r->train_frames_measured, how, r->njoints, r->nfeet);
    printf("  %-13s agents %9s  training %9s  ratio %7s  (RMS joint acceleration, m/s^2)\n",
           "jitter", num(a, r->jitter_mean), num(b, r->train_jitter), num(c, r->jitter_ratio));
    printf("  %-13s agents %9s  training %9s  ratio %7s  (foot speed in contact, m/s)\n",
           "foot skate", num(a, r->skate_mean), num(b, r->train_skate), num(c, r->skate_ratio));
    printf("  %-13s mean   %9s  max      %9s  %13s  (cm, root-relative, to any training frame)\n",
           "nearest pose", num(a, r->nearest_mean_cm), num(b, r->nearest_max_cm), "");
    printf("  %-13s mean   %9s  min      %9s  %13s  (cm, %ld pair%s, best shift within %g s)\n",
           "pairwise", num(a, r->pair_mean_cm), num(b, r->pair_min_cm), "", r->npairs,
           r->npairs == 1 ? "" : "s", r->opts.shift_s);
    snprintf(c, sizeof c, "%.1f %%", 100 * r->coverage);
    printf("  %-13s %-51s  (%d of %d training windows of %d frames within %g cm)\n", "coverage",
           isnan(r->coverage) ? "n/a" : c, r->windows_covered, r->windows, r->window_frames,
           100 * r->opts.cover_m);
    char d[32], e[32], g[32];
    printf("quality: jitter x%s, skate x%s, nearest %s cm (max %s), variety %s cm (min %s), "
           "coverage %s\n",
           num(a, r->jitter_ratio), num(b, r->skate_ratio), num(d, r->nearest_mean_cm),
           num(e, r->nearest_max_cm), num(g, r->pair_mean_cm), num(how, r->pair_min_cm),
           isnan(r->coverage) ? "n/a" : c);
}

static int write_json(const char *path, const gpdm_quality_result *r, const gpdm_skel *ts,
                      const char *train, const strlist *files, gpdm_err *err)
{
    gpdm_afile f;
    int rc = gpdm_afile_open(&f, path, err);
    if (rc) return rc;
    gpdm_json j;
    gpdm_json_init(&j, f.fp);
    gpdm_json_obj_begin(&j, NULL);
    gpdm_json_str(&j, "command", "quality");
    gpdm_quality_json(&j, r, ts, train, (const char *const *)files->v);
    gpdm_json_obj_end(&j);
    fputc('\n', f.fp);
    return gpdm_afile_commit(&f, err);
}

enum { O_AGENT = 256, O_SUBSAMPLE, O_FPS, O_UNIT, O_JSON, O_KEEPFIRST };

int gpdm_cli_quality(int argc, char **argv)
{
    static const struct option opts[] = {{"motion", required_argument, 0, 'm'},
                                         {"skeleton", required_argument, 0, 'a'},
                                         {"agent", required_argument, 0, O_AGENT},
                                         {"subsample", required_argument, 0, O_SUBSAMPLE},
                                         {"fps", required_argument, 0, O_FPS},
                                         {"unit-m", required_argument, 0, O_UNIT},
                                         {"keep-first-frame", no_argument, 0, O_KEEPFIRST},
                                         {"json", required_argument, 0, O_JSON},
                                         {"quiet", no_argument, 0, 'q'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *train = NULL, *skel_path = NULL, *json = NULL;
    strlist files = {0};
    gpdm_quality_opts qo;
    gpdm_quality_opts_default(&qo);
    double unit_m = 0;
    int quiet = 0, keep_first = 0, lead = 0, c, rc = 0;
    const char *guess = NULL; /* a BVH TRAIN's unit, guessed (mocap.h UNIT GUESS) */
    optind = 1;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "m:a:qh", opts, NULL)) != -1) {
        char *end = NULL;
        switch (c) {
        case 'm': train = optarg; break;
        case 'a': skel_path = optarg; break;
        case O_AGENT:
            if (strlist_add(&files, optarg)) {
                fprintf(stderr, "gpdm quality: out of memory\n");
                rc = 1;
                goto done;
            }
            break;
        case O_SUBSAMPLE: {
            long k = strtol(optarg, &end, 10);
            if (!*optarg || *end || k < 1 || k > 1000000) {
                rc = gpdm_cli_usage_error("quality", "--subsample needs an integer >= 1, got '%s'",
                                          optarg);
                goto done;
            }
            qo.subsample = (int)k;
            break;
        }
        case O_FPS:
            qo.fps = strtod(optarg, &end);
            if (!*optarg || *end || !(qo.fps > 0) || qo.fps > 1e6) {
                rc = gpdm_cli_usage_error("quality", "--fps needs a positive number, got '%s'",
                                          optarg);
                goto done;
            }
            break;
        case O_KEEPFIRST:
            keep_first = 1;
            break;
        case O_UNIT:
            unit_m = strtod(optarg, &end);
            if (!*optarg || *end || !(unit_m > 0) || unit_m > 1e6) {
                rc = gpdm_cli_usage_error("quality", "--unit-m needs a positive number, got '%s'",
                                          optarg);
                goto done;
            }
            break;
        case O_JSON: json = optarg; break;
        case 'q': quiet = 1; break;
        case 'h': usage(stdout); goto done;
        default:
            rc = gpdm_cli_usage_error("quality", "unknown or incomplete option '%s'",
                                      argv[optind - 1]);
            goto done;
        }
    }
    const char *dir = NULL;
    if (optind < argc) dir = argv[optind++];
    if (optind < argc) {
        rc = gpdm_cli_usage_error(
            "quality", "unexpected argument '%s' (one DIR; more files with --agent)", argv[optind]);
        goto done;
    }
    if (!train) {
        rc = gpdm_cli_usage_error("quality", "no training clip (-m TRAIN)");
        goto done;
    }
    if (!dir && files.n == 0) {
        rc = gpdm_cli_usage_error("quality", "no agents (a DIR of motions or --agent FILE)");
        goto done;
    }
    if (qo.subsample && qo.fps > 0) {
        rc = gpdm_cli_usage_error("quality", "give --subsample or --fps, not both");
        goto done;
    }
    if (dir) {
        const int before = files.n;
        if ((rc = list_dir(dir, &files))) goto done;
        if (files.n == before) {
            fprintf(stderr, "gpdm quality: no *.bvh or *.amc files in '%s'\n", dir);
            rc = 1;
            goto done;
        }
    }

    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_skel ts = {0}, asf = {0};
    gpdm_motion tm = {0};
    const int n = files.n;
    gpdm_skel *as = calloc((size_t)n, sizeof(gpdm_skel));
    gpdm_motion *am = calloc((size_t)n, sizeof(gpdm_motion));
    gpdm_quality_input *in = calloc((size_t)n, sizeof(gpdm_quality_input));
    gpdm_quality_result res = {0};
    if (!as || !am || !in) {
        gpdm_err_set(&err, GPDM_ERR_NOMEM, "quality: out of memory");
        goto fail;
    }
    if (gpdm_mocap_load(skel_path, train, &ts, &tm, &err)) goto fail;
    /* the clip as gpdm learn learns it: without a leading rest pose (mocap.h LEAD REST) */
    if (!keep_first && (lead = gpdm_motion_lead_rest(&ts, &tm, NULL)) > 0) {
        memmove(tm.data, tm.data + (size_t)lead * (size_t)tm.nchan,
                (size_t)(tm.nframes - lead) * (size_t)tm.nchan * sizeof *tm.data);
        tm.nframes -= lead;
    }
    if (!(unit_m > 0) && !(gpdm_skel_unit_m(&ts) > 0)) {
        if (skel_path && gpdm_mocap_format_of(skel_path) == GPDM_FMT_ASF) {
            /* a BVH training clip with an ASF: its units are the ASF's, times the size ratio */
            double scale = 1;
            if (gpdm_asf_read(skel_path, &asf, &err)) goto fail;
            if (gpdm_quality_match(&asf, skel_path, gpdm_skel_unit_m(&asf), &ts, train, &scale,
                                   NULL, &err))
                goto fail;
            unit_m = gpdm_skel_unit_m(&asf) / scale;
        } else {
            unit_m = gpdm_skel_guess_unit_m(&ts, &guess);
        }
    }
    for (int i = 0; i < n; i++) {
        if (gpdm_mocap_load(skel_path, files.v[i], &as[i], &am[i], &err)) goto fail;
        in[i].skel = &as[i];
        in[i].motion = &am[i];
        in[i].name = files.v[i];
    }
    gpdm_quality_input ti = {&ts, &tm, unit_m, train};
    if (gpdm_quality_measure(&ti, in, n, &qo, &res, &err)) goto fail;
    print_table(&res, train);
    if (json && write_json(json, &res, &ts, train, &files, &err)) goto fail;
    if (!quiet) {
        if (lead > 0)
            fprintf(stderr,
                    "gpdm: %s begins with a rest pose: its first %d frame(s) are left out, as "
                    "gpdm learn leaves them out (--keep-first-frame keeps them)\n",
                    train, lead);
        if (guess)
            fprintf(stderr,
                    "gpdm: %s carries no length unit: took %s, %.6g m per unit (guessed from "
                    "its figure's size; -a SKEL.asf or --unit-m sets it)\n",
                    train, guess, unit_m);
        fprintf(stderr, "gpdm: measured %d agent%s in %.2f s\n", n, n == 1 ? "" : "s", res.seconds);
        if (json) fprintf(stderr, "gpdm: wrote %s\n", json);
    }
    goto cleanup;
fail:
    rc = gpdm_cli_fail(&err);
cleanup:
    gpdm_quality_result_free(&res);
    for (int i = 0; as && am && i < n; i++) {
        gpdm_skel_free(&as[i]);
        gpdm_motion_free(&am[i]);
    }
    free(as);
    free(am);
    free(in);
    gpdm_skel_free(&ts);
    gpdm_skel_free(&asf);
    gpdm_motion_free(&tm);
done:
    strlist_free(&files);
    return rc;
}
