/* viz_crowd: a crowd of motions already placed in world space, from above or from a
 * three-quarter view, with a ground grid, root trails and floor shadows. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "viz/viz.h"
#include "viz/viz_impl.h"

void gpdm_viz_crowd_opts_init(gpdm_viz_crowd_opts *o)
{
    memset(o, 0, sizeof *o);
    o->width = 960;
    o->height = 640;
    o->view = GPDM_VIEW_THREE_QUARTER;
    o->perspective = 1;
    o->frame = -1;
    o->trails = 1;
}

static int clampf(const gpdm_viz_track *t, int f)
{
    if (f < 0 || f >= t->nframes) return t->nframes - 1;
    return f;
}

/* floor box of every root path */
static void floor_box(const gpdm_viz_track *tr, int n, double b[4])
{
    b[0] = b[2] = INFINITY;
    b[1] = b[3] = -INFINITY;
    for (int i = 0; i < n; i++)
        for (int f = 0; f < tr[i].nframes; f++)
        {
            const double *p = gpdm_viz_track_joint(&tr[i], f, 0);
            if (!isfinite(p[0]) || !isfinite(p[2])) continue;
            if (p[0] < b[0]) b[0] = p[0];
            if (p[0] > b[1]) b[1] = p[0];
            if (p[2] < b[2]) b[2] = p[2];
            if (p[2] > b[3]) b[3] = p[2];
        }
}

static double crowd_unit_m(const gpdm_viz_track *tr, int n)
{
    for (int i = 0; i < n; i++)
        if (tr[i].unit_m > 0) return tr[i].unit_m;
    return 0;
}

int gpdm_viz_crowd_camera(gpdm_viz_camera *cam, const gpdm_viz_track *tr, int n,
                          const gpdm_viz_crowd_opts *o, gpdm_err *err)
{
    if (!tr || n < 1) return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: no motion");
    size_t npts = 0;
    for (int i = 0; i < n; i++) {
        if (!tr[i].pos || tr[i].nframes < 1)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: motion %d is empty", i + 1);
        npts += (size_t)((tr[i].nframes + 3) / 4) * (size_t)tr[i].njoints;
    }
    double *pts = malloc(sizeof(double) * 3 * (npts + 4));
    if (!pts) return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    size_t k = 0;
    for (int i = 0; i < n; i++)
        for (int f = 0; f < tr[i].nframes; f += 4)
            for (int j = 0; j < tr[i].njoints; j++, k++)
                memcpy(pts + 3 * k, gpdm_viz_track_joint(&tr[i], f, j), 3 * sizeof(double));
    double b[4];
    floor_box(tr, n, b);
    double um = crowd_unit_m(tr, n), pad = um > 0 ? 0.5 / um : 0.1 * fmax(b[1] - b[0], b[3] - b[2]);
    if (isfinite(b[0]))
        for (int m = 0; m < 4; m++, k++) {
            pts[3 * k] = (m & 1) ? b[1] + pad : b[0] - pad;
            pts[3 * k + 1] = 0;
            pts[3 * k + 2] = (m & 2) ? b[3] + pad : b[2] - pad;
        }
    gpdm_viz_camera_init(cam, o->view, 0, o->perspective, o->width, o->height);
    double top = o->title ? 40 : 10;
    int rc = gpdm_viz_camera_fit(cam, pts, k, 10, top, o->width - 20, o->height - top - 10, 10);
    free(pts);
    if (rc) return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: no finite joint position to draw");
    return GPDM_OK;
}

typedef struct depth_ord {
    int i;
    double d;
} depth_ord;

static int far_first(const void *a, const void *b)
{
    double x = ((const depth_ord *)a)->d, y = ((const depth_ord *)b)->d;
    return x > y ? -1 : x < y ? 1 : 0;
}

void gpdm_viz_crowd_draw(cairo_t *cr, const gpdm_viz_camera *cam, const gpdm_viz_track *tr,
                         int n, int frame, const gpdm_viz_crowd_opts *o)
{
    double b[4];
    floor_box(tr, n, b);
    double um = crowd_unit_m(tr, n);
    double ext = fmax(b[1] - b[0], b[3] - b[2]);
    double spacing = o->grid > 0 ? o->grid : gpdm_viz_grid_spacing(um, ext);
    double pad = spacing;
    gpdm_viz_ground_draw(cr, cam, b[0] - pad, b[1] + pad, b[2] - pad, b[3] + pad, spacing);
    depth_ord *ord = malloc(sizeof *ord * (size_t)n);
    if (!ord) return;
    /* shadows and trails first, then figures far to near */
    for (int i = 0; i < n; i++) {
        const gpdm_viz_track *t = &tr[i];
        int f = clampf(t, frame);
        gpdm_viz_rgb col = gpdm_viz_palette(gpdm_viz_color_index(t->color, i));
        const double *r = gpdm_viz_track_joint(t, f, 0);
        double d = 0, x, y;
        double rp[3] = {r[0], 0, r[2]};
        gpdm_viz_camera_project(cam, rp, &x, &y, &d);
        ord[i].i = i;
        ord[i].d = d;
        /* soft shadow: a floor circle of 0.25 m (or 1/7 of the spacing) under the root */
        double rad = um > 0 ? 0.25 / um : spacing * 0.15;
        cairo_new_path(cr);
        int pen = 0;
        for (int a = 0; a <= 24; a++) {
            double th = 2 * M_PI_VIZ * a / 24, q[3] = {r[0] + rad * cos(th), 0, r[2] + rad * sin(th)};
            if (!gpdm_viz_camera_project(cam, q, &x, &y, NULL)) continue;
            if (pen) cairo_line_to(cr, x, y);
            else cairo_move_to(cr, x, y);
            pen = 1;
        }
        cairo_close_path(cr);
        cairo_set_source_rgba(cr, 0, 0, 0, 0.12);
        cairo_fill(cr);
        if (o->trails && f > 0) {
            cairo_set_source_rgba(cr, col.r, col.g, col.b, 0.55);
            cairo_set_line_width(cr, 2);
            cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
            pen = 0;
            for (int g = 0; g <= f; g++) {
                const double *p = gpdm_viz_track_joint(t, g, 0);
                double q[3] = {p[0], 0, p[2]};
                if (!isfinite(q[0]) || !isfinite(q[2]) ||
                    !gpdm_viz_camera_project(cam, q, &x, &y, NULL)) {
                    pen = 0;
                    continue;
                }
                if (pen) cairo_line_to(cr, x, y);
                else cairo_move_to(cr, x, y);
                pen = 1;
            }
            cairo_stroke(cr);
            const double *p0 = gpdm_viz_track_joint(t, 0, 0);
            double q0[3] = {p0[0], 0, p0[2]};
            if (gpdm_viz_camera_project(cam, q0, &x, &y, NULL)) {
                cairo_arc(cr, x, y, 3, 0, 2 * M_PI_VIZ);
                cairo_fill(cr);
            }
        }
    }
    qsort(ord, (size_t)n, sizeof *ord, far_first);
    gpdm_viz_stick_style st;
    gpdm_viz_stick_style_init(&st);
    double figure_px = cam->scale * (um > 0 ? 1.7 / um : spacing);
    if (figure_px < 80) st.line_w = 1.6, st.joint_r = 1.4;
    if (figure_px < 40) st.line_w = 1.2, st.joint_r = 0;
    for (int k = 0; k < n; k++) {
        const gpdm_viz_track *t = &tr[ord[k].i];
        gpdm_viz_rgb col = gpdm_viz_palette(gpdm_viz_color_index(t->color, ord[k].i));
        gpdm_viz_stick_draw(cr, cam, t, clampf(t, frame), NULL, col, &st);
    }
    free(ord);
    if (o->title) {
        gpdm_viz_rgb ink = {0.15, 0.15, 0.17}, grey = {0.42, 0.42, 0.45};
        gpdm_viz_text(cr, 14, 26, 16, 1, 0, ink, o->title);
        char info[128];
        double fps = tr[0].fps;
        if (frame >= 0 && fps > 0)
            snprintf(info, sizeof info, "%d motions, t = %.2f s, grid %s", n, frame / fps,
                     um > 0 ? "1 m" : "lines");
        else snprintf(info, sizeof info, "%d motions, grid %s", n, um > 0 ? "1 m" : "lines");
        gpdm_viz_text(cr, cam->width - 14, 26, 11, 0, 1, grey, info);
    }
}

int gpdm_viz_crowd_write(const char *path, const gpdm_viz_track *tracks, int n,
                         const gpdm_viz_crowd_opts *oin, gpdm_err *err)
{
    gpdm_viz_crowd_opts o;
    if (oin) o = *oin;
    else gpdm_viz_crowd_opts_init(&o);
    if (o.width < 64) o.width = 64;
    if (o.height < 64) o.height = 64;
    gpdm_viz_camera cam;
    int rc = gpdm_viz_crowd_camera(&cam, tracks, n, &o, err);
    if (rc) return rc;
    gpdm_viz_canvas cv;
    rc = gpdm_viz_canvas_open(&cv, path, o.width, o.height, err);
    if (rc) return rc;
    gpdm_viz_crowd_draw(cv.cr, &cam, tracks, n, o.frame, &o);
    return gpdm_viz_canvas_commit(&cv, err);
}
