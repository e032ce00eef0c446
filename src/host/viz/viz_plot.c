/* viz_plot: line plots with axes, ticks, grid, labels and legend (learning curve, HMC
 * warm-up, per-frame sigma^2) and latent-space figures (2-D planes and 3-D projections of
 * trajectories, PCA vs learned, samples over training). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "viz/viz.h"
#include "viz/viz_impl.h"

static const gpdm_viz_rgb INK = {0.15, 0.15, 0.17}, GREY = {0.42, 0.42, 0.45},
                          GRID = {0.86, 0.85, 0.82}, FRAME = {0.55, 0.55, 0.55};

double gpdm_viz_nice_step(double x)
{
    if (!(x > 0) || !isfinite(x)) return 1;
    double p = pow(10, floor(log10(x))), m = x / p;
    double s = m <= 1 ? 1 : m <= 2 ? 2 : m <= 5 ? 5 : 10;
    return s * p;
}

void gpdm_viz_plot_opts_init(gpdm_viz_plot_opts *o)
{
    memset(o, 0, sizeof *o);
    o->width = 640;
    o->height = 400;
    o->xmin = o->xmax = o->ymin = o->ymax = NAN;
    o->hline = NAN;
    o->legend = 1;
}

typedef struct axis {
    double lo, hi;
    int log;
} axis;

/* tick step near x (1-2-5 rounding to the nearest, not up, so an axis gets >= 2 ticks) */
static double tick_step(double x)
{
    if (!(x > 0) || !isfinite(x)) return 1;
    double p = pow(10, floor(log10(x))), m = x / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

static double ax_t(const axis *a, double v) /* 0..1 along the axis */
{
    if (a->log) return (log10(v) - a->lo) / (a->hi - a->lo);
    return (v - a->lo) / (a->hi - a->lo);
}

static void fmt_tick(char *buf, size_t n, double v, double step, int log)
{
    if (log) {
        double e = log10(v);
        if (fabs(e - round(e)) < 1e-9 && (fabs(e) >= 4)) snprintf(buf, n, "1e%d", (int)round(e));
        else snprintf(buf, n, "%g", v);
        return;
    }
    if (fabs(v) < step * 1e-9) v = 0;
    double av = fabs(v);
    if ((av >= 1e5 || (av < 1e-3 && av > 0)) || step >= 1e5) {
        snprintf(buf, n, "%.3g", v);
        return;
    }
    int dec = step >= 1 ? 0 : (int)ceil(-log10(step) - 1e-9);
    if (dec > 6) dec = 6;
    snprintf(buf, n, "%.*f", dec, v);
}

static double text_w(cairo_t *cr, double size, const char *s)
{
    cairo_save(cr);
    cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
    cairo_set_font_size(cr, size);
    cairo_text_extents_t e;
    cairo_text_extents(cr, s, &e);
    cairo_restore(cr);
    return e.x_advance;
}

static void series_x(const gpdm_viz_series *s, int i, double *x)
{
    *x = s->x ? s->x[i] : s->x0 + i * (s->dx != 0 ? s->dx : 1);
}

/* 1 when the band of series s can be drawn at sample i */
static int band_ok(const gpdm_viz_plot_opts *o, const gpdm_viz_series *s, int i)
{
    double x;
    series_x(s, i, &x);
    double lo = s->lo[i], hi = s->hi[i];
    return isfinite(x) && isfinite(lo) && isfinite(hi) && (!o->logy || (lo > 0 && hi > 0));
}

/* data range over all series (bands included); returns 0 when nothing is finite */
static int data_range(const gpdm_viz_series *s, int ns, int logy, double *x0, double *x1,
                      double *y0, double *y1)
{
    *x0 = *y0 = INFINITY;
    *x1 = *y1 = -INFINITY;
    int any = 0;
    for (int k = 0; k < ns; k++)
        for (int i = 0; i < s[k].n; i++) {
            double x, y = s[k].y[i];
            series_x(&s[k], i, &x);
            if (!isfinite(x) || !isfinite(y) || (logy && !(y > 0))) continue;
            any = 1;
            if (x < *x0) *x0 = x;
            if (x > *x1) *x1 = x;
            if (y < *y0) *y0 = y;
            if (y > *y1) *y1 = y;
        }
    for (int k = 0; k < ns; k++)
        if (s[k].lo && s[k].hi)
            for (int i = 0; i < s[k].n; i++) {
                double x, v[2] = {s[k].lo[i], s[k].hi[i]};
                series_x(&s[k], i, &x);
                if (!isfinite(x)) continue;
                for (int e = 0; e < 2; e++) {
                    if (!isfinite(v[e]) || (logy && !(v[e] > 0))) continue;
                    any = 1;
                    if (x < *x0) *x0 = x;
                    if (x > *x1) *x1 = x;
                    if (v[e] < *y0) *y0 = v[e];
                    if (v[e] > *y1) *y1 = v[e];
                }
            }
    return any;
}

static void draw_legend(cairo_t *cr, gpdm_viz_rect a, const gpdm_viz_series *s, int ns,
                        const char *hl_label)
{
    int nl = 0;
    double tw = 0;
    for (int k = 0; k < ns; k++)
        if (s[k].label && s[k].label[0]) {
            nl++;
            double w = text_w(cr, 11, s[k].label);
            if (w > tw) tw = w;
        }
    if (hl_label) {
        nl++;
        double w = text_w(cr, 11, hl_label);
        if (w > tw) tw = w;
    }
    if (!nl) return;
    int shown = nl > 10 ? 10 : nl;
    double lh = 16, bw = tw + 40, bh = shown * lh + 8;
    double bx = a.x + a.w - bw - 6, by = a.y + 6;
    cairo_save(cr);
    cairo_rectangle(cr, bx, by, bw, bh);
    cairo_set_source_rgba(cr, 1, 1, 1, 0.85);
    cairo_fill_preserve(cr);
    cairo_set_source_rgb(cr, GRID.r, GRID.g, GRID.b);
    cairo_set_line_width(cr, 1);
    cairo_stroke(cr);
    int row = 0;
    for (int k = 0; k <= ns && row < shown; k++) {
        const char *lab;
        gpdm_viz_rgb c;
        int dashed;
        if (k < ns) {
            if (!s[k].label || !s[k].label[0]) continue;
            lab = s[k].label;
            c = gpdm_viz_palette(gpdm_viz_color_index(s[k].color, k));
            dashed = s[k].dashed;
        } else {
            if (!hl_label) continue;
            lab = hl_label;
            c = GREY;
            dashed = 1;
        }
        if (row == shown - 1 && nl > shown) lab = "...";
        double y = by + 4 + row * lh + lh * 0.5;
        cairo_set_source_rgb(cr, c.r, c.g, c.b);
        cairo_set_line_width(cr, 2.5);
        double dash[2] = {5, 3};
        cairo_set_dash(cr, dash, dashed ? 2 : 0, 0);
        cairo_move_to(cr, bx + 6, y);
        cairo_line_to(cr, bx + 26, y);
        cairo_stroke(cr);
        cairo_set_dash(cr, NULL, 0, 0);
        gpdm_viz_text(cr, bx + 32, y + 4, 11, 0, 0, INK, lab);
        row++;
    }
    cairo_restore(cr);
}

/* the plot area inside r: room for the title, the tick labels and the axis labels */
static gpdm_viz_rect plot_area(gpdm_viz_rect r, const gpdm_viz_plot_opts *o)
{
    double top = r.y + (o->title ? 34 : 12);
    double left = r.x + (o->ylabel ? 74 : 58), right = r.x + r.w - 16;
    double bottom = r.y + r.h - (o->xlabel ? 44 : 28);
    if (right - left < 20) right = left + 20;
    if (bottom - top < 20) bottom = top + 20;
    return (gpdm_viz_rect){left, top, right - left, bottom - top};
}

/* widens one axis so that a unit is as long on x as on y in area a (x padded first) */
static void equal_aspect(gpdm_viz_rect a, axis *ax, axis *ay)
{
    double py = a.h / (ay->hi - ay->lo);
    double xpad = 0.06 * (ax->hi - ax->lo);
    ax->lo -= xpad, ax->hi += xpad;
    double px = a.w / (ax->hi - ax->lo);
    if (px > py) { /* widen x */
        double need = a.w / py, c = 0.5 * (ax->lo + ax->hi);
        ax->lo = c - need * 0.5, ax->hi = c + need * 0.5;
    } else {
        double need = a.h / px, c = 0.5 * (ay->lo + ay->hi);
        ay->lo = c - need * 0.5, ay->hi = c + need * 0.5;
    }
}

/* the axes: the data range (bands and reference line included), the options' limits, y
 * padded (x stays tight: iterations, time); equal: same scale on both (linear y only) */
static void plot_axes(const gpdm_viz_plot_opts *o, const gpdm_viz_series *s, int ns,
                      gpdm_viz_rect a, int equal, axis *axp, axis *ayp)
{
    double x0, x1, y0, y1;
    if (!data_range(s, ns, o->logy, &x0, &x1, &y0, &y1)) {
        x0 = 0, x1 = 1, y0 = o->logy ? 1 : 0, y1 = o->logy ? 10 : 1;
    }
    if (isfinite(o->hline) && (!o->logy || o->hline > 0)) {
        if (o->hline < y0) y0 = o->hline;
        if (o->hline > y1) y1 = o->hline;
    }
    if (isfinite(o->xmin)) x0 = o->xmin;
    if (isfinite(o->xmax)) x1 = o->xmax;
    if (isfinite(o->ymin) && (!o->logy || o->ymin > 0)) y0 = o->ymin;
    if (isfinite(o->ymax) && (!o->logy || o->ymax > 0)) y1 = o->ymax;
    if (!(x1 > x0)) x0 -= 0.5, x1 += 0.5;
    axis ax = {x0, x1, 0}, ay;
    if (o->logy) {
        double l0 = log10(y0), l1 = log10(y1);
        if (!(l1 > l0)) l0 -= 0.5, l1 += 0.5;
        double pad = 0.05 * (l1 - l0);
        ay = (axis){l0 - (isfinite(o->ymin) ? 0 : pad), l1 + (isfinite(o->ymax) ? 0 : pad), 1};
    } else {
        if (!(y1 > y0)) {
            double d = fabs(y0) > 0 ? fabs(y0) * 0.1 : 1;
            y0 -= d, y1 += d;
        }
        double pad = 0.06 * (y1 - y0);
        ay = (axis){y0 - (isfinite(o->ymin) ? 0 : pad), y1 + (isfinite(o->ymax) ? 0 : pad), 0};
        if (equal) equal_aspect(a, &ax, &ay);
    }
    *axp = ax;
    *ayp = ay;
}

/* data -> device coordinates: the plot area and its axes */
typedef struct plot_map {
    gpdm_viz_rect a;
    axis ax, ay;
} plot_map;

static double map_x(const plot_map *pm, double x)
{
    return pm->a.x + ax_t(&pm->ax, x) * pm->a.w;
}

static double map_y(const plot_map *pm, double y)
{
    return pm->a.y + pm->a.h - ax_t(&pm->ay, y) * pm->a.h;
}

/* a horizontal grid line at device y py with its tick label */
static void y_tick(cairo_t *cr, gpdm_viz_rect a, double py, const char *label)
{
    cairo_set_source_rgb(cr, GRID.r, GRID.g, GRID.b);
    cairo_move_to(cr, a.x, floor(py) + 0.5);
    cairo_line_to(cr, a.x + a.w, floor(py) + 0.5);
    cairo_stroke(cr);
    gpdm_viz_text(cr, a.x - 6, py + 4, 10, 0, 1, GREY, label);
}

/* log y: ticks at the powers of ten (1, 2, 5 times them on a short axis, every few on a
 * long one) */
static void y_ticks_log(cairo_t *cr, const plot_map *pm)
{
    const axis *ay = &pm->ay;
    char buf[64];
    double span = ay->hi - ay->lo;
    int e0 = (int)floor(ay->lo), e1 = (int)ceil(ay->hi);
    int every = span > 12 ? (int)ceil(span / 8) : 1;
    for (int e = e0; e <= e1; e++) {
        static const double mult[3] = {1, 2, 5};
        for (int m = 0; m < (span < 2.5 ? 3 : 1); m++) {
            if (every > 1 && (e % every)) continue;
            double v = mult[m] * pow(10, e), t = ax_t(ay, v);
            if (t < -1e-9 || t > 1 + 1e-9) continue;
            double py = pm->a.y + pm->a.h - t * pm->a.h;
            fmt_tick(buf, sizeof buf, v, 0, 1);
            y_tick(cr, pm->a, py, buf);
        }
    }
}

/* grid lines and tick labels of both axes */
static void draw_grid(cairo_t *cr, const plot_map *pm)
{
    const gpdm_viz_rect a = pm->a;
    const axis *ax = &pm->ax, *ay = &pm->ay;
    cairo_set_line_width(cr, 1);
    char buf[64];
    double xstep = tick_step((ax->hi - ax->lo) / fmax(2, a.w / 80));
    for (double v = ceil(ax->lo / xstep) * xstep; v <= ax->hi + 1e-9 * xstep; v += xstep) {
        double px = map_x(pm, v);
        cairo_set_source_rgb(cr, GRID.r, GRID.g, GRID.b);
        cairo_move_to(cr, floor(px) + 0.5, a.y);
        cairo_line_to(cr, floor(px) + 0.5, a.y + a.h);
        cairo_stroke(cr);
        fmt_tick(buf, sizeof buf, v, xstep, 0);
        gpdm_viz_text(cr, px, a.y + a.h + 15, 10, 0, 0.5, GREY, buf);
    }
    if (ay->log) {
        y_ticks_log(cr, pm);
        return;
    }
    double ystep = tick_step((ay->hi - ay->lo) / fmax(2, a.h / 55));
    for (double v = ceil(ay->lo / ystep) * ystep; v <= ay->hi + 1e-9 * ystep; v += ystep) {
        fmt_tick(buf, sizeof buf, v, ystep, 0);
        y_tick(cr, a, map_y(pm, v), buf);
    }
}

/* the dashed reference line at y = v */
static void draw_hline(cairo_t *cr, const plot_map *pm, double v)
{
    double py = map_y(pm, v);
    double dash[2] = {6, 4};
    cairo_set_dash(cr, dash, 2, 0);
    cairo_set_source_rgb(cr, GREY.r, GREY.g, GREY.b);
    cairo_set_line_width(cr, 1.5);
    cairo_move_to(cr, pm->a.x, py);
    cairo_line_to(cr, pm->a.x + pm->a.w, py);
    cairo_stroke(cr);
    cairo_set_dash(cr, NULL, 0, 0);
}

/* the band lo..hi of series s (number k), one polygon per run of drawable samples */
static void draw_band(cairo_t *cr, const plot_map *pm, const gpdm_viz_plot_opts *o,
                      const gpdm_viz_series *s, int k)
{
    gpdm_viz_rgb c = gpdm_viz_palette(gpdm_viz_color_index(s->color, k));
    cairo_set_source_rgba(cr, c.r, c.g, c.b, 0.22);
    for (int i = 0; i < s->n;) {
        int j = i;
        while (j < s->n && band_ok(o, s, j)) j++;
        if (j - i >= 2) {
            double bx;
            for (int t = i; t < j; t++) {
                series_x(s, t, &bx);
                double px = map_x(pm, bx), py = map_y(pm, s->hi[t]);
                if (t == i) cairo_move_to(cr, px, py);
                else cairo_line_to(cr, px, py);
            }
            for (int t = j - 1; t >= i; t--) {
                series_x(s, t, &bx);
                cairo_line_to(cr, map_x(pm, bx), map_y(pm, s->lo[t]));
            }
            cairo_close_path(cr);
            cairo_fill(cr);
        }
        i = j > i ? j : i + 1;
    }
}

/* sample i of s at (*x, *y); 1 when it can be drawn (finite, positive on a log axis) */
static int sample_ok(const gpdm_viz_plot_opts *o, const gpdm_viz_series *s, int i, double *x,
                     double *y)
{
    *y = s->y[i];
    series_x(s, i, x);
    return !(!isfinite(*x) || !isfinite(*y) || (o->logy && !(*y > 0)));
}

/* series s (number k): its line, broken where a sample cannot be drawn, and its points */
static void draw_series(cairo_t *cr, const plot_map *pm, const gpdm_viz_plot_opts *o,
                        const gpdm_viz_series *s, int k)
{
    gpdm_viz_rgb c = gpdm_viz_palette(gpdm_viz_color_index(s->color, k));
    cairo_set_source_rgb(cr, c.r, c.g, c.b);
    cairo_set_line_width(cr, s->width > 0 ? s->width : 2);
    double dash[2] = {6, 4};
    cairo_set_dash(cr, dash, s->dashed ? 2 : 0, 0);
    int pen = 0;
    for (int i = 0; i < s->n; i++) {
        double x, y;
        if (!sample_ok(o, s, i, &x, &y)) {
            pen = 0;
            continue;
        }
        double px = map_x(pm, x), py = map_y(pm, y);
        if (pen) cairo_line_to(cr, px, py);
        else cairo_move_to(cr, px, py);
        pen = 1;
    }
    cairo_stroke(cr);
    cairo_set_dash(cr, NULL, 0, 0);
    if (!s->points) return;
    for (int i = 0; i < s->n; i++) {
        double x, y;
        if (!sample_ok(o, s, i, &x, &y)) continue;
        cairo_new_sub_path(cr);
        cairo_arc(cr, map_x(pm, x), map_y(pm, y), 2.2, 0, 2 * M_PI_VIZ);
    }
    cairo_fill(cr);
}

/* the frame round area a and the axis labels in r */
static void draw_frame(cairo_t *cr, gpdm_viz_rect r, gpdm_viz_rect a, const gpdm_viz_plot_opts *o)
{
    cairo_set_source_rgb(cr, FRAME.r, FRAME.g, FRAME.b);
    cairo_set_line_width(cr, 1);
    cairo_rectangle(cr, floor(a.x) + 0.5, floor(a.y) + 0.5, floor(a.w), floor(a.h));
    cairo_stroke(cr);
    if (o->xlabel) gpdm_viz_text(cr, a.x + a.w * 0.5, r.y + r.h - 10, 12, 0, 0.5, INK, o->xlabel);
    if (o->ylabel) {
        cairo_save(cr);
        cairo_translate(cr, r.x + 18, a.y + a.h * 0.5);
        cairo_rotate(cr, -M_PI_VIZ / 2);
        gpdm_viz_text(cr, 0, 0, 12, 0, 0.5, INK, o->ylabel);
        cairo_restore(cr);
    }
}

/* the plot, with an equal-aspect option for latent planes */
static void plot_draw_ex(cairo_t *cr, gpdm_viz_rect r, const gpdm_viz_plot_opts *o,
                         const gpdm_viz_series *s, int ns, gpdm_viz_rect *area, int equal)
{
    gpdm_viz_rect a = plot_area(r, o);
    if (area) *area = a;
    if (o->title) gpdm_viz_text(cr, r.x + r.w * 0.5, r.y + 22, 14, 1, 0.5, INK, o->title);
    plot_map pm = {.a = a};
    plot_axes(o, s, ns, a, equal, &pm.ax, &pm.ay);
    cairo_save(cr);
    cairo_set_source_rgb(cr, 1, 1, 1);
    cairo_rectangle(cr, a.x, a.y, a.w, a.h);
    cairo_fill(cr);
    draw_grid(cr, &pm);
    cairo_rectangle(cr, a.x, a.y, a.w, a.h);
    cairo_clip(cr);
    if (isfinite(o->hline) && (!o->logy || o->hline > 0)) draw_hline(cr, &pm, o->hline);
    for (int k = 0; k < ns; k++) /* bands under every line */
        if (s[k].lo && s[k].hi) draw_band(cr, &pm, o, &s[k], k);
    cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
    cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
    for (int k = 0; k < ns; k++)
        draw_series(cr, &pm, o, &s[k], k);
    cairo_reset_clip(cr);
    if (o->legend) draw_legend(cr, a, s, ns, isfinite(o->hline) ? o->hline_label : NULL);
    draw_frame(cr, r, a, o);
    cairo_restore(cr);
}

void gpdm_viz_plot_draw(cairo_t *cr, gpdm_viz_rect r, const gpdm_viz_plot_opts *o,
                        const gpdm_viz_series *s, int ns, gpdm_viz_rect *area)
{
    plot_draw_ex(cr, r, o, s, ns, area, 0);
}

int gpdm_viz_plot_write(const char *path, const gpdm_viz_plot_opts *o,
                        const gpdm_viz_series *s, int ns, gpdm_err *err)
{
    gpdm_viz_plot_opts def;
    if (!o) {
        gpdm_viz_plot_opts_init(&def);
        o = &def;
    }
    for (int k = 0; k < ns; k++)
        if (s[k].n < 0 || (s[k].n > 0 && !s[k].y))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: series %d has no data", path, k + 1);
    gpdm_viz_canvas cv;
    int rc = gpdm_viz_canvas_open(&cv, path, o->width > 0 ? o->width : 640,
                                  o->height > 0 ? o->height : 400, err);
    if (rc) return rc;
    gpdm_viz_rect r = {0, 0, cv.width, cv.height};
    gpdm_viz_plot_draw(cv.cr, r, o, s, ns, NULL);
    return gpdm_viz_canvas_commit(&cv, err);
}

int gpdm_viz_plot_learning_curve(const char *path, const double *f, int n, const char *title,
                                 gpdm_err *err)
{
    if (!f || n < 1) return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: empty learning curve", path);
    gpdm_viz_plot_opts o;
    gpdm_viz_plot_opts_init(&o);
    o.title = title ? title : "Learning curve";
    o.xlabel = "iteration";
    o.ylabel = "objective (negative log posterior)";
    o.legend = 0;
    gpdm_viz_series s = {.y = f, .n = n, .color = 0, .points = n <= 60, .width = 2};
    return gpdm_viz_plot_write(path, &o, &s, 1, err);
}

int gpdm_viz_plot_learning(const char *path, const gpdm_viz_learning *lc, const char *title,
                           gpdm_err *err)
{
    if (!lc || !lc->f || lc->n < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: empty learning curve", path);
    const int n = lc->n, st = lc->stride > 0 ? lc->stride : 1;
    double *buf = malloc(sizeof(double) * 4 * (size_t)n);
    if (!buf) return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
    double *x = buf, *f = buf + n, *df = buf + 2 * (size_t)n, *rms = buf + 3 * (size_t)n;
    double fmin = INFINITY;
    int have_rms = 0;
    for (int i = 0; i < n; i++) {
        x[i] = lc->iter ? lc->iter[(size_t)i * st] : i;
        f[i] = lc->f[(size_t)i * st];
        if (isfinite(f[i]) && f[i] < fmin) fmin = f[i];
        rms[i] = lc->rms ? lc->rms[(size_t)i * st] : NAN;
        if (!(rms[i] >= 0)) rms[i] = NAN;
        else have_rms = 1;
    }
    for (int i = 0; i < n; i++)
        df[i] = f[i] - fmin > 0 ? f[i] - fmin : NAN;
    const int W = GPDM_VIZ_LEARNING_W, P = GPDM_VIZ_LEARNING_H / 3, H = have_rms ? 3 * P : 2 * P;
    gpdm_viz_canvas cv;
    int rc = gpdm_viz_canvas_open(&cv, path, W, H, err);
    if (rc) {
        free(buf);
        return rc;
    }
    char ttl[200];
    snprintf(ttl, sizeof ttl, "%s", title ? title : "Learning curve");
    gpdm_viz_plot_opts o;
    gpdm_viz_plot_opts_init(&o);
    o.title = ttl;
    o.xlabel = "iteration";
    o.ylabel = "objective L";
    o.legend = 0;
    gpdm_viz_series s = {.x = x, .y = f, .n = n, .color = 0, .points = n <= 60, .width = 2};
    gpdm_viz_plot_draw(cv.cr, (gpdm_viz_rect){0, 0, W, P}, &o, &s, 1, NULL);
    gpdm_viz_plot_opts_init(&o);
    char t2[96];
    snprintf(t2, sizeof t2, "L - min L (min L = %.6g)", fmin);
    o.title = t2;
    o.xlabel = "iteration";
    o.ylabel = "L - min L";
    o.logy = 1;
    o.legend = 0;
    s.y = df;
    s.color = 1;
    gpdm_viz_plot_draw(cv.cr, (gpdm_viz_rect){0, P, W, P}, &o, &s, 1, NULL);
    if (have_rms) {
        gpdm_viz_plot_opts_init(&o);
        o.title = "reconstruction RMS of the training poses (angle columns)";
        o.xlabel = "iteration";
        o.ylabel = "RMS (degrees)";
        o.legend = 0;
        o.ymin = 0;
        s.y = rms;
        s.color = 2;
        gpdm_viz_plot_draw(cv.cr, (gpdm_viz_rect){0, 2 * P, W, P}, &o, &s, 1, NULL);
    }
    free(buf);
    return gpdm_viz_canvas_commit(&cv, err);
}

#define MAX_CHAIN_SERIES 64

int gpdm_viz_plot_warmup(const char *path, const double *accept, const double *step, int n,
                         int nchains, double target, gpdm_err *err)
{
    if (!accept || !step || n < 1 || nchains < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: empty warm-up statistics", path);
    int nc = nchains > MAX_CHAIN_SERIES ? MAX_CHAIN_SERIES : nchains;
    gpdm_viz_series sa[MAX_CHAIN_SERIES], ss[MAX_CHAIN_SERIES];
    char labels[MAX_CHAIN_SERIES][24];
    for (int c = 0; c < nc; c++) {
        snprintf(labels[c], sizeof labels[c], "chain %d", c);
        int lab = nc <= 8;
        sa[c] = (gpdm_viz_series){.y = accept + (size_t)c * n, .n = n, .color = c,
                                  .label = lab ? labels[c] : NULL, .width = 1.8};
        ss[c] = sa[c];
        ss[c].y = step + (size_t)c * n;
        ss[c].label = NULL;
    }
    gpdm_viz_canvas cv;
    int rc = gpdm_viz_canvas_open(&cv, path, 720, 620, err);
    if (rc) return rc;
    gpdm_viz_plot_opts o;
    gpdm_viz_plot_opts_init(&o);
    o.title = "HMC warm-up: acceptance rate";
    o.ylabel = "acceptance";
    o.ymin = 0;
    o.ymax = 1;
    o.hline = target;
    o.hline_label = "target";
    gpdm_viz_rect r1 = {0, 0, 720, 310}, r2 = {0, 310, 720, 310};
    gpdm_viz_plot_draw(cv.cr, r1, &o, sa, nc, NULL);
    gpdm_viz_plot_opts_init(&o);
    o.title = "step size";
    o.xlabel = "warm-up iteration";
    o.ylabel = "leapfrog step size";
    o.logy = 1;
    o.legend = 0;
    gpdm_viz_plot_draw(cv.cr, r2, &o, ss, nc, NULL);
    return gpdm_viz_canvas_commit(&cv, err);
}

int gpdm_viz_plot_sigma2(const char *path, const double *s2, int nframes, int nchains,
                         double fps, gpdm_err *err)
{
    if (!s2 || nframes < 1 || nchains < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: empty sigma^2 series", path);
    int nc = nchains > MAX_CHAIN_SERIES ? MAX_CHAIN_SERIES : nchains;
    gpdm_viz_series s[MAX_CHAIN_SERIES];
    char labels[MAX_CHAIN_SERIES][24];
    double lo = INFINITY, hi = -INFINITY;
    for (int c = 0; c < nc; c++) {
        snprintf(labels[c], sizeof labels[c], "chain %d", c);
        s[c] = (gpdm_viz_series){.y = s2 + (size_t)c * nframes, .n = nframes, .color = c,
                                 .label = nc <= 8 ? labels[c] : NULL, .width = 1.8,
                                 .x0 = 0, .dx = fps > 0 ? 1.0 / fps : 1};
        for (int i = 0; i < nframes; i++) {
            double v = s[c].y[i];
            if (!(v > 0) || !isfinite(v)) continue;
            if (v < lo) lo = v;
            if (v > hi) hi = v;
        }
    }
    gpdm_viz_plot_opts o;
    gpdm_viz_plot_opts_init(&o);
    o.title = "Per-frame confidence: predictive variance";
    o.xlabel = fps > 0 ? "time (s)" : "frame";
    o.ylabel = "sigma^2";
    o.logy = hi > 100 * lo;
    o.width = 720;
    o.height = 380;
    return gpdm_viz_plot_write(path, &o, s, nc, err);
}

/* ---- latent space --------------------------------------------------------------------- */
static int traj_ok(const gpdm_viz_traj *t, int need_q)
{
    int ld = t->ld > 0 ? t->ld : t->n;
    return t->X && t->n >= 1 && t->q >= need_q && ld >= t->n;
}

static int traj_seq(const gpdm_viz_traj *t, int s, int *a, int *b)
{
    if (!t->starts || t->nseq < 1) {
        *a = 0, *b = t->n;
        return s == 0;
    }
    if (s >= t->nseq) return 0;
    *a = t->starts[s], *b = t->starts[s + 1];
    if (*a < 0) *a = 0;
    if (*b > t->n) *b = t->n;
    return 1;
}

static double tx(const gpdm_viz_traj *t, int i, int d)
{
    int ld = t->ld > 0 ? t->ld : t->n;
    return t->X[i + (size_t)d * ld];
}

static void latent_2d(cairo_t *cr, gpdm_viz_rect r, const gpdm_viz_latent_panel *p,
                      gpdm_viz_rect *area)
{
    int ns = 0;
    for (int k = 0; k < p->ntr; k++) {
        int a, b;
        for (int s = 0; traj_seq(&p->tr[k], s, &a, &b); s++) ns++;
    }
    gpdm_viz_series *ser = calloc((size_t)(ns ? ns : 1), sizeof *ser);
    if (!ser) return;
    int i = 0;
    for (int k = 0; k < p->ntr; k++) {
        const gpdm_viz_traj *t = &p->tr[k];
        if (!traj_ok(t, 2)) continue;
        int a, b, ld = t->ld > 0 ? t->ld : t->n;
        for (int s = 0; traj_seq(t, s, &a, &b); s++) {
            if (b <= a) continue;
            ser[i] = (gpdm_viz_series){.x = t->X + a, .y = t->X + ld + a, .n = b - a,
                                       .label = s == 0 ? t->label : NULL,
                                       .color = gpdm_viz_color_index(t->color, k),
                                       .points = t->points, .dashed = t->dashed,
                                       .width = t->color == GPDM_VIZ_COLOR_TRAIN ? 2.2 : 1.6};
            i++;
        }
    }
    gpdm_viz_plot_opts o;
    gpdm_viz_plot_opts_init(&o);
    o.title = p->title;
    o.xlabel = "x1";
    o.ylabel = "x2";
    plot_draw_ex(cr, r, &o, ser, i, area, 1);
    free(ser);
}

/* the common scale of a 3-D panel: the centre c of the trajectories' box and the half
 * width of its longest side (with a margin) */
static double latent_cube(const gpdm_viz_latent_panel *p, double c[3])
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int k = 0; k < p->ntr; k++) {
        const gpdm_viz_traj *t = &p->tr[k];
        if (!traj_ok(t, 3)) continue;
        for (int i = 0; i < t->n; i++)
            for (int d = 0; d < 3; d++) {
                double v = tx(t, i, d);
                if (!isfinite(v)) continue;
                if (v < lo[d]) lo[d] = v;
                if (v > hi[d]) hi[d] = v;
            }
    }
    double half = 0;
    for (int d = 0; d < 3; d++) {
        if (!(hi[d] >= lo[d])) lo[d] = -1, hi[d] = 1;
        c[d] = 0.5 * (lo[d] + hi[d]);
        if (0.5 * (hi[d] - lo[d]) > half) half = 0.5 * (hi[d] - lo[d]);
    }
    if (!(half > 0)) half = 1;
    return half * 1.08;
}

/* the cube's back face across world axis axis_n (the side facing away from the viewer),
 * with grid lines every step latent units (c, half: the cube's scale) */
static void draw_back_face(cairo_t *cr, const gpdm_viz_camera *cam, int axis_n, const double c[3],
                           double half, double step)
{
    double sgn = cam->w[axis_n] > 0 ? -1 : 1;
    int e1 = (axis_n + 1) % 3, e2 = (axis_n + 2) % 3;
    double q[4][3];
    for (int m = 0; m < 4; m++) {
        q[m][axis_n] = sgn;
        q[m][e1] = (m == 1 || m == 2) ? 1 : -1;
        q[m][e2] = (m >= 2) ? 1 : -1;
    }
    cairo_new_path(cr);
    for (int m = 0; m < 4; m++) {
        double x, y;
        gpdm_viz_camera_project(cam, q[m], &x, &y, NULL);
        if (m) cairo_line_to(cr, x, y);
        else cairo_move_to(cr, x, y);
    }
    cairo_close_path(cr);
    cairo_set_source_rgb(cr, 1, 1, 1);
    cairo_fill_preserve(cr);
    cairo_set_source_rgb(cr, FRAME.r, FRAME.g, FRAME.b);
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, GRID.r, GRID.g, GRID.b);
    for (int e = 0; e < 2; e++) {
        int ea = e ? e2 : e1, eb = e ? e1 : e2;
        /* world axis ea <-> latent dim: world x = d2, y = d3, z = d1 */
        int dim = ea == 0 ? 1 : ea == 1 ? 2 : 0;
        for (double v = ceil((c[dim] - half) / step) * step; v <= c[dim] + half; v += step) {
            double u = (v - c[dim]) / half, p0[3], p1[3], x0, y0, x1, y1;
            p0[axis_n] = p1[axis_n] = sgn;
            p0[ea] = p1[ea] = u;
            p0[eb] = -1;
            p1[eb] = 1;
            gpdm_viz_camera_project(cam, p0, &x0, &y0, NULL);
            gpdm_viz_camera_project(cam, p1, &x1, &y1, NULL);
            cairo_move_to(cr, x0, y0);
            cairo_line_to(cr, x1, y1);
        }
        cairo_stroke(cr);
    }
}

/* axis names at the middle of three outer edges on the floor / back */
static void draw_axis_names(cairo_t *cr, const gpdm_viz_camera *cam)
{
    static const char *names[3] = {"x1", "x2", "x3"};
    for (int d = 0; d < 3; d++) {
        int wa = d == 0 ? 2 : d == 1 ? 0 : 1;
        double p[3] = {cam->w[0] > 0 ? 1.15 : -1.15, -1.15, cam->w[2] > 0 ? 1.15 : -1.15};
        p[wa] = 0;
        if (wa == 1) { /* vertical axis: at the back-left corner */
            p[0] = cam->w[0] > 0 ? -1.12 : 1.12;
            p[2] = cam->w[2] > 0 ? 1.12 : -1.12;
        }
        double x, y;
        gpdm_viz_camera_project(cam, p, &x, &y, NULL);
        gpdm_viz_text(cr, x, y + 4, 12, 0, 0.5, INK, names[d]);
    }
}

/* frame i of t in the cube's world coordinates w (latent (d1, d2, d3) -> world (z, x, y));
 * 1 when all three are finite */
static int cube_point(const gpdm_viz_traj *t, int i, const double c[3], double half, double w[3])
{
    w[0] = (tx(t, i, 1) - c[1]) / half;
    w[1] = (tx(t, i, 2) - c[2]) / half;
    w[2] = (tx(t, i, 0) - c[0]) / half;
    return isfinite(w[0]) && isfinite(w[1]) && isfinite(w[2]);
}

/* trajectory t (number k) in the cube: a line per sequence, broken at non-finite frames,
 * and its points */
static void draw_traj_3d(cairo_t *cr, const gpdm_viz_camera *cam, const gpdm_viz_traj *t, int k,
                         const double c[3], double half)
{
    gpdm_viz_rgb col = gpdm_viz_palette(gpdm_viz_color_index(t->color, k));
    cairo_set_source_rgb(cr, col.r, col.g, col.b);
    cairo_set_line_width(cr, t->color == GPDM_VIZ_COLOR_TRAIN ? 2.2 : 1.6);
    double dash[2] = {6, 4};
    cairo_set_dash(cr, dash, t->dashed ? 2 : 0, 0);
    int sa, sb;
    for (int s = 0; traj_seq(t, s, &sa, &sb); s++) {
        int pen = 0;
        for (int i = sa; i < sb; i++) {
            double w[3], x, y;
            if (!cube_point(t, i, c, half, w)) {
                pen = 0;
                continue;
            }
            gpdm_viz_camera_project(cam, w, &x, &y, NULL);
            if (pen) cairo_line_to(cr, x, y);
            else cairo_move_to(cr, x, y);
            pen = 1;
        }
        cairo_stroke(cr);
        if (t->points) {
            for (int i = sa; i < sb; i++) {
                double w[3], x, y;
                if (!cube_point(t, i, c, half, w)) continue;
                gpdm_viz_camera_project(cam, w, &x, &y, NULL);
                cairo_new_sub_path(cr);
                cairo_arc(cr, x, y, 2.0, 0, 2 * M_PI_VIZ);
            }
            cairo_fill(cr);
        }
    }
    cairo_set_dash(cr, NULL, 0, 0);
}

static void latent_3d(cairo_t *cr, gpdm_viz_rect r, const gpdm_viz_latent_panel *p,
                      gpdm_viz_rect *area)
{
    double top = r.y + (p->title ? 34 : 10);
    gpdm_viz_rect a = {r.x + 10, top, r.w - 20, r.y + r.h - top - 10};
    if (area) *area = a;
    if (p->title) gpdm_viz_text(cr, r.x + r.w * 0.5, r.y + 22, 14, 1, 0.5, INK, p->title);
    double c[3], half = latent_cube(p, c);
    double box[8 * 3];
    for (int m = 0; m < 8; m++) {
        box[3 * m] = (m & 1) ? 1 : -1;
        box[3 * m + 1] = (m & 2) ? 1 : -1;
        box[3 * m + 2] = (m & 4) ? 1 : -1;
    }
    gpdm_viz_camera cam;
    gpdm_viz_camera_init(&cam, GPDM_VIEW_THREE_QUARTER, -20, 0, (int)a.w, (int)a.h);
    gpdm_viz_camera_fit(&cam, box, 8, a.x, a.y, a.w, a.h, 22);
    cairo_save(cr);
    cairo_rectangle(cr, a.x, a.y, a.w, a.h);
    cairo_clip(cr);
    double step = gpdm_viz_nice_step(half / 2.5);
    cairo_set_line_width(cr, 1);
    for (int axis_n = 0; axis_n < 3; axis_n++)
        draw_back_face(cr, &cam, axis_n, c, half, step);
    draw_axis_names(cr, &cam);
    /* trajectories, in list order (training first, samples over it) */
    cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
    cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
    for (int k = 0; k < p->ntr; k++)
        if (traj_ok(&p->tr[k], 3)) draw_traj_3d(cr, &cam, &p->tr[k], k, c, half);
    cairo_restore(cr);
}

int gpdm_viz_latent_write(const char *path, const char *title,
                          const gpdm_viz_latent_panel *panels, int npanels, int cols,
                          int panel_w, int panel_h, gpdm_viz_rect *area, gpdm_err *err)
{
    if (!panels || npanels < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: no latent panel to draw", path);
    for (int k = 0; k < npanels; k++)
        for (int i = 0; i < panels[k].ntr; i++)
            if (!traj_ok(&panels[k].tr[i], panels[k].dims3 ? 3 : 2))
                return gpdm_err_set(err, GPDM_ERR_INVALID,
                                    "%s: panel %d trajectory %d: need n >= 1, q >= %d, ld >= n",
                                    path, k + 1, i + 1, panels[k].dims3 ? 3 : 2);
    if (cols <= 0 || cols > npanels) cols = npanels;
    if (panel_w <= 0) panel_w = 420;
    if (panel_h <= 0) panel_h = 380;
    int rows = (npanels + cols - 1) / cols;
    double title_h = title ? 36 : 0;
    gpdm_viz_canvas cv;
    int rc = gpdm_viz_canvas_open(&cv, path, cols * panel_w, (int)(title_h + rows * panel_h), err);
    if (rc) return rc;
    if (title) gpdm_viz_text(cv.cr, 14, 25, 16, 1, 0, INK, title);
    for (int k = 0; k < npanels; k++) {
        gpdm_viz_rect r = {(k % cols) * panel_w, title_h + (k / cols) * panel_h, panel_w, panel_h};
        if (panels[k].dims3) latent_3d(cv.cr, r, &panels[k], area ? &area[k] : NULL);
        else latent_2d(cv.cr, r, &panels[k], area ? &area[k] : NULL);
    }
    return gpdm_viz_canvas_commit(&cv, err);
}

int gpdm_viz_plot_latent_compare(const char *path, const char *title,
                                 const gpdm_viz_traj *init, const gpdm_viz_traj *learned,
                                 gpdm_err *err)
{
    if (!init || !learned) return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: missing trajectory", path);
    gpdm_viz_traj a = *init, b = *learned;
    if (a.color == GPDM_VIZ_COLOR_AUTO) a.color = 0;
    if (b.color == GPDM_VIZ_COLOR_AUTO) b.color = 0;
    int three = init->q >= 3 && learned->q >= 3;
    gpdm_viz_latent_panel p[4] = {
        {"PCA initialisation (x1, x2)", &a, 1, 0},
        {"PCA initialisation (3-D)", &a, 1, 1},
        {"learned GPDM (x1, x2)", &b, 1, 0},
        {"learned GPDM (3-D)", &b, 1, 1},
    };
    if (three) return gpdm_viz_latent_write(path, title, p, 4, 2, 0, 0, NULL, err);
    gpdm_viz_latent_panel q[2] = {p[0], p[2]};
    return gpdm_viz_latent_write(path, title, q, 2, 2, 0, 0, NULL, err);
}

int gpdm_viz_plot_latent_samples(const char *path, const char *title,
                                 const gpdm_viz_traj *train, const gpdm_viz_traj *samples,
                                 int nsamples, gpdm_err *err)
{
    if (!train || nsamples < 0 || (nsamples > 0 && !samples))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: missing trajectory", path);
    gpdm_viz_traj *all = calloc((size_t)nsamples + 1, sizeof *all);
    if (!all) return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
    all[0] = *train;
    if (all[0].color == GPDM_VIZ_COLOR_AUTO) all[0].color = GPDM_VIZ_COLOR_TRAIN;
    int three = train->q >= 3;
    for (int k = 0; k < nsamples; k++) {
        all[k + 1] = samples[k];
        if (all[k + 1].color == GPDM_VIZ_COLOR_AUTO) all[k + 1].color = k;
        three = three && samples[k].q >= 3;
    }
    gpdm_viz_latent_panel p[2] = {{"latent plane (x1, x2)", all, nsamples + 1, 0},
                                  {"3-D projection", all, nsamples + 1, 1}};
    int rc = gpdm_viz_latent_write(path, title, p, three ? 2 : 1, 2, 0, 0, NULL, err);
    free(all);
    return rc;
}
