/* cli_report: `gpdm report RUN_DIR` - one HTML page with a run folder's pictures,
 * animations and the key numbers of its JSON files. */
#include <getopt.h>
#include <stdio.h>

#include "cli/cli.h"
#include "viz/viz.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: gpdm report RUN_DIR [-o index.html] [--title T]\n"
            "\n"
            "Writes an HTML page gathering the pictures (PNG, SVG), animations (MP4) and JSON\n"
            "figures of RUN_DIR and its subfolders. Links are relative; the page opens from\n"
            "file:// with no network.\n"
            "\n"
            "  -o, --output FILE  the page (default RUN_DIR/index.html)\n"
            "      --title T      page title (default: the folder's name)\n"
            "  -q, --quiet        no 'wrote' line\n"
            "  -h, --help         this help\n");
}

int gpdm_cli_report(int argc, char **argv)
{
    static const struct option opts[] = {{"output", required_argument, 0, 'o'},
                                         {"title", required_argument, 0, 't'},
                                         {"quiet", no_argument, 0, 'q'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *out = NULL, *title = NULL;
    int quiet = 0, c;
    optind = 1;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "o:qh", opts, NULL)) != -1) {
        switch (c) {
        case 'o': out = optarg; break;
        case 't': title = optarg; break;
        case 'q': quiet = 1; break;
        case 'h': usage(stdout); return 0;
        default:
            return gpdm_cli_usage_error("report", "unknown or incomplete option '%s'", argv[optind - 1]);
        }
    }
    if (optind != argc - 1) return gpdm_cli_usage_error("report", "expected one RUN_DIR");
    gpdm_err err;
    gpdm_err_clear(&err);
    if (gpdm_viz_report_write(argv[optind], out, title, &err)) return gpdm_cli_fail(&err);
    if (!quiet && gpdm_cli_verbosity > 0)
        fprintf(stderr, "gpdm: wrote %s%s\n", out ? out : argv[optind], out ? "" : "/index.html");
    return 0;
}
