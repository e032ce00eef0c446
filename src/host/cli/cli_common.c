/* cli_common: the subcommand table and error printing shared by all subcommands. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "cl/cl_program.h"
#include "cli/cli.h"
#include "core/gpdm_io.h"
#include "model/gpdm_sparse.h"

int gpdm_cli_verbosity = 1;

const gpdm_cli_cmd gpdm_cli_commands[] = {
    {"devices", gpdm_cli_devices, "list OpenCL platforms and devices"},
    {"info", gpdm_cli_info, "describe an ASF, AMC, BVH or model file"},
    {"convert", gpdm_cli_convert, "convert an ASF/AMC motion (or a BVH) to BVH or AMC"},
    {"learn", gpdm_cli_learn, "learn a GPDM from motions and save the model"},
    {"sample", gpdm_cli_sample, "generate new motions from a learned model (HMC)"},
    {"crowd", gpdm_cli_crowd, "a placed crowd scene (BVH per agent, glTF scene, previews)"},
    {"preview", gpdm_cli_preview, "draw motions as a filmstrip (PNG/SVG) or an animation (MP4)"},
    {"report", gpdm_cli_report, "write an HTML page of a run folder's pictures and numbers"},
    {"quality", gpdm_cli_quality, "measure generated motions against their training clip"},
    {NULL, NULL, NULL},
};

void gpdm_cli_kernel_logs(int verbosity) { gpdm_cl_program_set_log(verbosity > 1 ? stderr : NULL); }

int gpdm_cli_fail(const gpdm_err *err)
{
    if (err && err->msg[0])
        fprintf(stderr, "gpdm: %s\n", err->msg);
    else
        fprintf(stderr, "gpdm: %s\n", gpdm_strerror(err ? err->code : GPDM_ERR_INVALID));
    return 1;
}

int gpdm_cli_usage_error(const char *cmd, const char *fmt, ...)
{
    fprintf(stderr, "gpdm: %s: ", cmd);
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, " (try 'gpdm %s --help')\n", cmd);
    return 2;
}

int gpdm_cli_parse_int(const char *s, long lo, long hi, int *out)
{
    long v;
    if (!gpdm_parse_int(s, &v) || v < lo || v > hi) return 0;
    *out = (int)v;
    return 1;
}

int gpdm_cli_parse_seed(const char *s, uint64_t *out)
{
    char *end;
    if (!*s || *s == '-' || *s == '+' || *s == ' ') return 0;
    unsigned long long v = strtoull(s, &end, 0);
    if (*end) return 0;
    *out = v;
    return 1;
}

void gpdm_cli_budget_report(const char *cmd, const gpdm_sample_budget *b, int verbosity)
{
    if (!b) return;
    char line[512];
    gpdm_sample_budget_describe(b, line, sizeof line);
    if (verbosity > 0) fprintf(stderr, "%s\n", line);
    if (!b->fits)
        fprintf(stderr,
                "gpdm: %s: warning: --time-budget %g s is too short: even the floor (warm-up "
                "%d, %d iteration(s)) is predicted to take %.2f s; running the floor\n",
                cmd, b->budget_s, b->warmup, b->iters, b->predicted_s);
}

int gpdm_cli_parse_predictor(const char *cmd, int c, const char *arg, gpdm_gen_pred_opts *p)
{
    gpdm_sparse_kind k;
    switch (c) {
    case GPDM_CLI_O_PREDICTOR:
        if (!gpdm_gen_pred_form_parse(arg, &p->form))
            return gpdm_cli_usage_error(cmd, "--predictor must be auto, exact or sparse, got '%s'",
                                        arg);
        return 0;
    case GPDM_CLI_O_INDUCING:
        if (!gpdm_cli_parse_int(arg, 1, 100000000, &p->inducing))
            return gpdm_cli_usage_error(cmd, "--inducing needs an integer >= 1, got '%s'", arg);
        return 0;
    case GPDM_CLI_O_SPARSE:
        if (!gpdm_sparse_kind_parse(arg, &k))
            return gpdm_cli_usage_error(cmd, "--sparse must be dtc or fitc, got '%s'", arg);
        p->kind = (int)k;
        return 0;
    default: return -1;
    }
}
