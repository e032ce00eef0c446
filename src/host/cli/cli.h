/* cli: the subcommand table and helpers shared by the cli_*.c files.
 * Each subcommand is `int gpdm_cli_NAME(int argc, char **argv)` with argv[0] = NAME; it
 * returns the process exit status: 0 ok, 1 failure (one line "gpdm: ..." on stderr),
 * 2 usage error. */
#ifndef GPDM_CLI_H
#define GPDM_CLI_H

#include <stdint.h>

#include <stdio.h>

#include "core/gpdm_status.h"
#include "gen/sample.h"

typedef struct gpdm_cli_cmd {
    const char *name;
    int (*run)(int argc, char **argv);
    const char *summary;
} gpdm_cli_cmd;

extern const gpdm_cli_cmd gpdm_cli_commands[]; /* NULL-name terminated */

int gpdm_cli_devices(int argc, char **argv);
int gpdm_cli_info(int argc, char **argv);
int gpdm_cli_convert(int argc, char **argv);
int gpdm_cli_preview(int argc, char **argv);
int gpdm_cli_report(int argc, char **argv);
int gpdm_cli_learn(int argc, char **argv);
int gpdm_cli_sample(int argc, char **argv);
int gpdm_cli_crowd(int argc, char **argv);
int gpdm_cli_quality(int argc, char **argv);
/* Option values: an integer in lo..hi into *out; a seed (an unsigned integer, decimal or
 * 0x hex, no sign, no leading blank). 1 when s is one, else 0 (*out unchanged). */
int gpdm_cli_parse_int(const char *s, long lo, long hi, int *out);
int gpdm_cli_parse_seed(const char *s, uint64_t *out);
/* `gpdm info MODEL` for .gpdm model files (cli_info_model.c): summary + every term of L,
 * text or JSON on stdout. Returns the exit status (0, or 1 after printing 'gpdm: ...'). */
int gpdm_cli_info_model(const char *path, int json);

/* Prints "gpdm: <err->msg>" (or the status name) to stderr and returns 1. */
int gpdm_cli_fail(const gpdm_err *err);
/* Prints "gpdm: <cmd>: <message>" plus a hint to stderr and returns 2. */
int gpdm_cli_usage_error(const char *cmd, const char *fmt, ...) GPDM_PRINTF(2, 3);

/* Global verbosity: 0 quiet (-q), 1 normal, 2 verbose (-v). Progress goes to stderr. */
extern int gpdm_cli_verbosity;

/* The OpenCL kernel builds of a command that builds kernels, by its verbosity once its
 * options are parsed: verbose (-v, > 1) writes every build's log, warnings included, to
 * stderr; otherwise kernels build silently (gpdm_cl_program_set_log, cl/cl_program.h). A
 * failed build's log comes with its error either way. */
void gpdm_cli_kernel_logs(int verbosity);

/* The predictor flags of `gpdm sample` and `gpdm crowd` (gen_pred.h SELECTION): their getopt
 * codes (above both commands' own), long-option entries and parser. c one of the codes:
 * arg into p, returning 0, or 2 after a usage error (cmd names the command); any other c:
 * -1 (not a predictor flag). GPDM_CLI_PREDICTOR_HELP: their --help lines, the same in both
 * commands (PAD: "" for sample, "  " for crowd). */
enum { GPDM_CLI_O_PREDICTOR = 0x1000, GPDM_CLI_O_INDUCING, GPDM_CLI_O_SPARSE };
#define GPDM_CLI_PREDICTOR_LONGOPTS                                                              \
    {"predictor", required_argument, 0, GPDM_CLI_O_PREDICTOR},                                   \
        {"inducing", required_argument, 0, GPDM_CLI_O_INDUCING},                                 \
        {"sparse", required_argument, 0, GPDM_CLI_O_SPARSE}
int gpdm_cli_parse_predictor(const char *cmd, int c, const char *arg, gpdm_gen_pred_opts *p);
#define GPDM_CLI_PREDICTOR_HELP(PAD) /* PAD: spaces that align it with the command's help */ \
    "      --predictor P     " PAD "predictors of the dynamics and the poses: auto (default: the\n" \
    "                        " PAD "model's own - a model learned with --inducing M samples with its\n" \
    "                        " PAD "sparse predictor, same M and kind; an exact model with fewer\n" \
    "                        " PAD "than 200 dynamics pairs exactly, from 200 on with the sparse\n" \
    "                        " PAD "dtc predictor over half its pairs, placed by the poses: the\n" \
    "                        " PAD "same crowds, ~2-3x faster, docs/sparse.md section 13), exact\n" \
    "                        " PAD "(over every training frame, the paper's form: N x N matrices)\n" \
    "                        " PAD "or sparse (over inducing points: docs/sparse.md, \"Sampling\n" \
    "                        " PAD "from a sparse model\")\n" \
    "      --inducing M      " PAD "inducing points of the sparse predictor, >= 2q + 1 (default:\n" \
    "                        " PAD "the model's learn.inducing); selects the sparse predictor, also\n" \
    "                        " PAD "for an exact model (its M points then placed by the poses, as\n" \
    "                        " PAD "the auto rule's): each energy evaluation costs O(M) per frame\n" \
    "                        " PAD "instead of O(N)\n" \
    "      --sparse K        " PAD "the sparse predictor's kind, dtc or fitc (default: the\n" \
    "                        " PAD "model's; dtc for an exact model); selects the sparse predictor\n"

/* sample.h TIME BUDGET, for `gpdm crowd` and `gpdm sample` (cmd names it): the choice on
 * stderr (unless -q, verbosity 0), and a warning when even the floor does not fit (also with
 * -q: what was asked cannot be met). b may be NULL (nothing). */
void gpdm_cli_budget_report(const char *cmd, const gpdm_sample_budget *b, int verbosity);

#endif
