/* gpdm: the command line. Thin dispatch over the cli_* subcommand files. */
#include <cblas.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"

static void usage(FILE *f)
{
    fprintf(f, "usage: gpdm <command> [options]\n\ncommands:\n");
    for (const gpdm_cli_cmd *c = gpdm_cli_commands; c->name; c++)
        fprintf(f, "  %-10s %s\n", c->name, c->summary);
    fprintf(f, "\nRun 'gpdm <command> --help' for the options of a command.\n"
               "Environment: GPDM_DEVICE picks the OpenCL device, GPDM_CL_DIR loads kernels\n"
               "from a folder instead of the embedded copies, GPDM_CL_DUMP=1 saves the source\n"
               "of a failing kernel build, OPENBLAS_NUM_THREADS sets BLAS threads (default 1).\n");
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        usage(stderr);
        return 2;
    }
    /* The GPDM's matrices (a few hundred rows) are too small for OpenBLAS's threads to pay:
     * on 2 cores they make learning about 3x slower. One BLAS thread unless the user says
     * otherwise through OPENBLAS_NUM_THREADS. */
    if (!getenv("OPENBLAS_NUM_THREADS")) openblas_set_num_threads(1);
    const char *cmd = argv[1];
    if (!strcmp(cmd, "-h") || !strcmp(cmd, "--help") || !strcmp(cmd, "help")) {
        usage(stdout);
        return 0;
    }
    if (!strcmp(cmd, "--version")) {
        printf("gpdm %s\n", GPDM_VERSION_STRING);
        return 0;
    }
    for (const gpdm_cli_cmd *c = gpdm_cli_commands; c->name; c++)
        if (!strcmp(cmd, c->name)) return c->run(argc - 1, argv + 1);
    fprintf(stderr, "gpdm: unknown command '%s' (try 'gpdm --help')\n", cmd);
    return 2;
}
