/* bench_plot: the PNG line plots of the benchmark report, drawn with the project's own cairo
 * plot code (viz.h gpdm_viz_plot_write), so the report needs nothing beyond the build (no
 * Python plotting stack: scripts/bench-report also runs where PyPI cannot be reached).
 *
 *   bench_plot OUT.png [--title T] [--xlabel X] [--ylabel Y] [--logy] [--size WxH]
 *              --series 'LABEL;STYLE;x1,x2,...;y1,y2,...' [--series ...]
 *
 * STYLE: "line", "points" (line with dots) or "dashed", optionally "@K" for palette colour
 * K (0..9; default: the series' position), so a fit can share its data's colour. LABEL "-" keeps the series out of
 * the legend. viz.h has a log y axis but no log x axis, so a log-log plot passes log10 of
 * x and labels the axis so (scripts/bench-report does). At most 16 series of 256 points. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/gpdm_io.h"
#include "viz/viz.h"

#define MAXS 16
#define MAXP 256

typedef struct ser {
    char label[128];
    int style; /* 0 line, 1 points, 2 dashed */
    int color; /* palette index, or GPDM_VIZ_COLOR_AUTO */
    double x[MAXP], y[MAXP];
    int n;
} ser;

static int parse_nums(char *s, double *v, int max)
{
    int n = 0;
    char *save = NULL;
    for (char *t = strtok_r(s, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
        if (n >= max) return -1;
        if (!strcmp(t, "nan")) {
            v[n++] = NAN;
            continue;
        }
        if (!gpdm_parse_double(t, &v[n])) return -1;
        n++;
    }
    return n;
}

static int parse_series(const char *spec, ser *s)
{
    char buf[16384];
    if (strlen(spec) >= sizeof buf) return -1;
    strcpy(buf, spec);
    char *f[4];
    char *p = buf;
    for (int i = 0; i < 4; i++) {
        f[i] = p;
        char *semi = i < 3 ? strchr(p, ';') : NULL;
        if (i < 3 && !semi) return -1;
        if (semi) *semi = '\0', p = semi + 1;
    }
    snprintf(s->label, sizeof s->label, "%s", f[0]);
    s->color = GPDM_VIZ_COLOR_AUTO;
    char *at = strchr(f[1], '@');
    if (at) {
        long c;
        *at = '\0';
        if (!gpdm_parse_int(at + 1, &c) || c < 0 || c > 9) return -1;
        s->color = (int)c;
    }
    s->style = !strcmp(f[1], "points") ? 1 : !strcmp(f[1], "dashed") ? 2 : 0;
    const int nx = parse_nums(f[2], s->x, MAXP), ny = parse_nums(f[3], s->y, MAXP);
    if (nx < 1 || nx != ny) return -1;
    s->n = nx;
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: bench_plot OUT.png [--title T] [--xlabel X] [--ylabel Y] "
                        "[--logy] [--size WxH] --series 'LABEL;STYLE;x,..;y,..' ...\n");
        return 2;
    }
    gpdm_viz_plot_opts o;
    gpdm_viz_plot_opts_init(&o);
    o.width = 720, o.height = 440;
    static ser ss[MAXS];
    int ns = 0;
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--logy")) {
            o.logy = 1;
            continue;
        }
        if (!v) {
            fprintf(stderr, "bench_plot: %s needs a value\n", a);
            return 2;
        }
        i++;
        if (!strcmp(a, "--title")) {
            o.title = v;
        } else if (!strcmp(a, "--xlabel")) {
            o.xlabel = v;
        } else if (!strcmp(a, "--ylabel")) {
            o.ylabel = v;
        } else if (!strcmp(a, "--size")) {
            if (sscanf(v, "%dx%d", &o.width, &o.height) != 2 || o.width < 100 || o.height < 100) {
                fprintf(stderr, "bench_plot: bad --size '%s'\n", v);
                return 2;
            }
        } else if (!strcmp(a, "--series")) {
            if (ns >= MAXS || parse_series(v, &ss[ns])) {
                fprintf(stderr, "bench_plot: bad --series '%.80s'\n", v);
                return 2;
            }
            ns++;
        } else {
            fprintf(stderr, "bench_plot: unknown option %s\n", a);
            return 2;
        }
    }
    if (ns == 0) {
        fprintf(stderr, "bench_plot: no series\n");
        return 2;
    }
    gpdm_viz_series vs[MAXS];
    memset(vs, 0, sizeof vs);
    for (int i = 0; i < ns; i++) {
        vs[i].x = ss[i].x;
        vs[i].y = ss[i].y;
        vs[i].n = ss[i].n;
        vs[i].label = strcmp(ss[i].label, "-") ? ss[i].label : NULL;
        vs[i].color = ss[i].color;
        vs[i].dashed = ss[i].style == 2;
        vs[i].points = ss[i].style == 1;
        vs[i].width = ss[i].style == 2 ? 1.5 : 2.0;
    }
    gpdm_err err = {0};
    if (gpdm_viz_plot_write(argv[1], &o, vs, ns, &err)) {
        fprintf(stderr, "bench_plot: %s\n", err.msg);
        return 1;
    }
    return 0;
}
