/* viz_stick: tracks (world joint positions of a motion), stick figures (bones, joint dots,
 * head), the ground under a view, and filmstrips of one or several motions. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "viz/viz.h"
#include "viz/viz_impl.h"

/* ---- tracks --------------------------------------------------------------------------- */
int gpdm_viz_track_alloc(gpdm_viz_track *t, int njoints, int nframes, const int *parent,
                         gpdm_err *err)
{
    memset(t, 0, sizeof *t);
    t->head_a = t->head_b = -1;
    t->color = GPDM_VIZ_COLOR_AUTO;
    if (njoints < 1 || nframes < 1 || njoints > 100000 || nframes > 100000000 / njoints)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "viz track: bad size %d joints x %d frames",
                            njoints, nframes);
    for (int j = 0; j < njoints; j++)
        if (parent[j] >= j || parent[j] < -1)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "viz track: joint %d has parent %d (must be -1 or < %d)", j,
                                parent[j], j);
    t->parent = malloc(sizeof(int) * (size_t)njoints);
    t->side = calloc((size_t)njoints, 1);
    t->pos = calloc((size_t)njoints * (size_t)nframes * 3, sizeof(double));
    if (!t->parent || !t->side || !t->pos) {
        gpdm_viz_track_free(t);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "viz track: out of memory");
    }
    memcpy(t->parent, parent, sizeof(int) * (size_t)njoints);
    t->njoints = njoints;
    t->nframes = nframes;
    return GPDM_OK;
}

void gpdm_viz_track_free(gpdm_viz_track *t)
{
    if (!t) return;
    free(t->parent);
    free(t->side);
    free(t->pos);
    t->parent = NULL;
    t->side = NULL;
    t->pos = NULL;
    t->njoints = t->nframes = 0;
}

/* side of a joint by name: a left prefix whose right counterpart exists (so "lowerback"
 * stays centre), or inherited from the parent for end sites */
static int name_side(const gpdm_skel *s, int j)
{
    static const char *pre[][2] = {{"Left", "Right"}, {"left", "right"}, {"l", "r"}, {"L", "R"}};
    const char *nm = s->joints[j].name;
    for (int k = 0; k < 4; k++) {
        for (int sd = 0; sd < 2; sd++) {
            size_t pl = strlen(pre[k][sd]);
            if (strncmp(nm, pre[k][sd], pl) != 0 || !nm[pl]) continue;
            char other[GPDM_NAME_MAX + 8];
            snprintf(other, sizeof other, "%s%s", pre[k][1 - sd], nm + pl);
            if (gpdm_skel_find(s, other) >= 0) return sd ? 1 : -1;
        }
    }
    return 0;
}

int gpdm_viz_track_fk(gpdm_viz_track *t, const gpdm_skel *s, const gpdm_motion *m,
                      gpdm_err *err)
{
    memset(t, 0, sizeof *t);
    if (!s || !m || s->njoints < 1 || m->nframes < 1 || !m->data)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "viz track: empty skeleton or motion");
    if (m->nchan != s->nchan)
        return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                            "viz track: motion has %d channels, skeleton %d", m->nchan, s->nchan);
    int *parent = malloc(sizeof(int) * (size_t)s->njoints);
    if (!parent) return gpdm_err_set(err, GPDM_ERR_NOMEM, "viz track: out of memory");
    for (int j = 0; j < s->njoints; j++) parent[j] = s->joints[j].parent;
    int rc = gpdm_viz_track_alloc(t, s->njoints, m->nframes, parent, err);
    free(parent);
    if (rc) return rc;
    for (int f = 0; f < m->nframes; f++)
        gpdm_skel_fk(s, m->data + (size_t)f * (size_t)m->nchan,
                     t->pos + (size_t)f * (size_t)s->njoints * 3, NULL);
    for (int j = 0; j < s->njoints; j++) {
        int sd = name_side(s, j);
        if (!sd && s->joints[j].is_end && t->parent[j] >= 0) sd = t->side[t->parent[j]];
        t->side[j] = (signed char)sd;
        if (t->head_a < 0 && !strcasecmp(s->joints[j].name, "head")) t->head_a = j;
    }
    if (t->head_a >= 0)
        for (int j = t->head_a + 1; j < s->njoints; j++)
            if (t->parent[j] == t->head_a) {
                t->head_b = j;
                break;
            }
    if (t->head_b < 0) t->head_b = t->head_a;
    t->fps = m->frame_time > 0 ? 1.0 / m->frame_time : 0;
    t->unit_m = (s->kind == GPDM_SKEL_ASF && s->length_unit > 0) ? 0.0254 / s->length_unit : 0;
    return GPDM_OK;
}

void gpdm_viz_track_place(gpdm_viz_track *t, double yaw_deg, double dx, double dz)
{
    if (!t->pos || t->nframes < 1) return;
    double a = yaw_deg * M_PI_VIZ / 180.0, c = cos(a), s = sin(a);
    double ox = t->pos[0], oz = t->pos[2];
    size_t n = (size_t)t->nframes * (size_t)t->njoints;
    for (size_t i = 0; i < n; i++) {
        double *p = t->pos + 3 * i;
        double x = p[0] - ox, z = p[2] - oz;
        p[0] = ox + x * c + z * s + dx;
        p[2] = oz - x * s + z * c + dz;
    }
}

/* ---- stick figures -------------------------------------------------------------------- */
void gpdm_viz_stick_style_init(gpdm_viz_stick_style *st)
{
    st->line_w = 2.5;
    st->joint_r = 2.5;
    st->head_r = 0;
    st->alpha = 1;
}

typedef struct bone_ord {
    int j;
    double depth;
} bone_ord;

static int cmp_far_first(const void *a, const void *b)
{
    double da = ((const bone_ord *)a)->depth, db = ((const bone_ord *)b)->depth;
    return da > db ? -1 : da < db ? 1 : 0;
}

static void add3(double out[3], const double *p, const double *off)
{
    out[0] = p[0] + (off ? off[0] : 0);
    out[1] = p[1] + (off ? off[1] : 0);
    out[2] = p[2] + (off ? off[2] : 0);
}

/* frame f's joints (moved by offset) on screen: pxy (x, y per joint), vis (1: projected),
 * ord: the bones, farthest first */
static void project_joints(const gpdm_viz_camera *cam, const gpdm_viz_track *t, int f,
                           const double offset[3], double *pxy, unsigned char *vis, bone_ord *ord)
{
    int nj = t->njoints;
    for (int j = 0; j < nj; j++) {
        double p[3], d;
        add3(p, gpdm_viz_track_joint(t, f, j), offset);
        vis[j] = (unsigned char)(isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2]) &&
                                 gpdm_viz_camera_project(cam, p, &pxy[2 * j], &pxy[2 * j + 1], &d));
        ord[j].j = j;
        ord[j].depth = 0;
        int pa = t->parent[j];
        if (pa >= 0) {
            double q[3], d2;
            add3(q, gpdm_viz_track_joint(t, f, pa), offset);
            double mid[3] = {(p[0] + q[0]) * 0.5, (p[1] + q[1]) * 0.5, (p[2] + q[2]) * 0.5};
            double xx, yy;
            if (gpdm_viz_camera_project(cam, mid, &xx, &yy, &d2)) ord[j].depth = d2;
        }
    }
    qsort(ord, (size_t)nj, sizeof *ord, cmp_far_first);
}

/* the bones in order ord, left side lighter, alpha a each */
static void draw_bones(cairo_t *cr, const gpdm_viz_track *t, const bone_ord *ord, const double *pxy,
                       const unsigned char *vis, gpdm_viz_rgb col, double a)
{
    gpdm_viz_rgb white = {1, 1, 1};
    gpdm_viz_rgb left = gpdm_viz_mix(col, white, 0.45);
    for (int k = 0; k < t->njoints; k++) {
        int j = ord[k].j, pa = t->parent[j];
        if (pa < 0 || !vis[j] || !vis[pa]) continue;
        int sd = t->side[j] ? t->side[j] : t->side[pa];
        gpdm_viz_rgb c = sd < 0 ? left : col;
        cairo_set_source_rgba(cr, c.r, c.g, c.b, a);
        cairo_move_to(cr, pxy[2 * pa], pxy[2 * pa + 1]);
        cairo_line_to(cr, pxy[2 * j], pxy[2 * j + 1]);
        cairo_stroke(cr);
    }
}

/* dots of radius r where bones meet (joints 0..nj-1): leaves (end sites) keep their round
 * line cap only */
static void draw_joint_dots(cairo_t *cr, const gpdm_viz_track *t, int nj, const double *pxy,
                            const unsigned char *vis, gpdm_viz_rgb col, double r, double a)
{
    gpdm_viz_rgb jc = gpdm_viz_joint_color(col);
    cairo_set_source_rgba(cr, jc.r, jc.g, jc.b, a);
    unsigned char *inner = calloc((size_t)nj, 1);
    for (int j = 0; inner && j < nj; j++)
        if (t->parent[j] >= 0) inner[t->parent[j]] = 1;
    for (int j = 0; j < nj; j++) {
        if (!vis[j] || j == t->head_b || (inner && !inner[j] && t->parent[j] >= 0)) continue;
        cairo_new_sub_path(cr);
        cairo_arc(cr, pxy[2 * j], pxy[2 * j + 1], r, 0, 2 * M_PI_VIZ);
    }
    cairo_fill(cr);
    free(inner);
}

/* the head: a disc round the middle of the head bone (head_a, head_b), alpha a */
static void draw_head(cairo_t *cr, const gpdm_viz_camera *cam, const gpdm_viz_track *t, int f,
                      const double offset[3], gpdm_viz_rgb col, const gpdm_viz_stick_style *st,
                      double a_each)
{
    const double *a = gpdm_viz_track_joint(t, f, t->head_a);
    const double *b = gpdm_viz_track_joint(t, f, t->head_b);
    double c3[3] = {(a[0] + b[0]) * 0.5, (a[1] + b[1]) * 0.5, (a[2] + b[2]) * 0.5}, c[3];
    add3(c, c3, offset);
    double len = sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                      (a[2] - b[2]) * (a[2] - b[2]));
    double hx, hy, hx2, hy2;
    if (!gpdm_viz_camera_project(cam, c, &hx, &hy, NULL)) return;
    double r = st->head_r;
    if (!(r > 0)) {
        /* world radius 0.6 x head bone, in pixels at the head's depth */
        double c2[3] = {c[0] + cam->u[0] * len * 0.6, c[1] + cam->u[1] * len * 0.6,
                        c[2] + cam->u[2] * len * 0.6};
        r = gpdm_viz_camera_project(cam, c2, &hx2, &hy2, NULL) ? hypot(hx2 - hx, hy2 - hy) : 5;
        if (r < 4) r = 4;
        if (r < 2 * st->joint_r) r = 2 * st->joint_r;
    }
    cairo_new_path(cr);
    cairo_arc(cr, hx, hy, r, 0, 2 * M_PI_VIZ);
    cairo_set_source_rgba(cr, col.r, col.g, col.b, a_each);
    cairo_fill_preserve(cr);
    gpdm_viz_rgb jc = gpdm_viz_joint_color(col);
    cairo_set_source_rgba(cr, jc.r, jc.g, jc.b, a_each);
    cairo_set_line_width(cr, 1.2);
    cairo_stroke(cr);
}

void gpdm_viz_stick_draw(cairo_t *cr, const gpdm_viz_camera *cam, const gpdm_viz_track *t,
                         int f, const double offset[3], gpdm_viz_rgb col,
                         const gpdm_viz_stick_style *st)
{
    if (!t->pos || f < 0 || f >= t->nframes) return;
    gpdm_viz_stick_style def;
    if (!st) {
        gpdm_viz_stick_style_init(&def);
        st = &def;
    }
    int nj = t->njoints;
    bone_ord stackbuf[128], *ord = nj <= 128 ? stackbuf : malloc(sizeof(bone_ord) * (size_t)nj);
    if (!ord) return;
    double *px = malloc(sizeof(double) * 3 * (size_t)nj);
    if (!px) {
        if (ord != stackbuf) free(ord);
        return;
    }
    unsigned char *vis = (unsigned char *)(px + 2 * nj); /* reuse the tail as flags */
    double *pxy = px;
    project_joints(cam, t, f, offset, pxy, vis, ord);
    /* translucent figures: composited as one group on image surfaces; vector targets get
     * per-stroke alpha instead (cairo 1.16's SVG backend leaks the group's snapshots) */
    double a_each = 1;
    int group = 0;
    if (st->alpha < 1) {
        if (cairo_surface_get_type(cairo_get_group_target(cr)) == CAIRO_SURFACE_TYPE_IMAGE) {
            group = 1;
            cairo_push_group(cr);
        } else a_each = st->alpha;
    }
    cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
    cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
    cairo_set_line_width(cr, st->line_w);
    draw_bones(cr, t, ord, pxy, vis, col, a_each);
    if (st->joint_r > 0) draw_joint_dots(cr, t, nj, pxy, vis, col, st->joint_r, a_each);
    if (t->head_a >= 0 && t->head_b >= 0 && vis[t->head_a] && vis[t->head_b])
        draw_head(cr, cam, t, f, offset, col, st, a_each);
    if (group) {
        cairo_pop_group_to_source(cr);
        cairo_paint_with_alpha(cr, st->alpha);
    }
    free(px);
    if (ord != stackbuf) free(ord);
}

/* ---- ground --------------------------------------------------------------------------- */
double gpdm_viz_grid_spacing(double unit_m, double extent)
{
    if (unit_m > 0) return 1.0 / unit_m;
    return gpdm_viz_nice_step(extent > 0 ? extent / 5 : 1);
}

void gpdm_viz_ground_draw(cairo_t *cr, const gpdm_viz_camera *cam, double x0, double x1,
                          double z0, double z1, double spacing)
{
    if (!(spacing > 0) || !isfinite(x0) || !isfinite(x1) || !isfinite(z0) || !isfinite(z1)) return;
    cairo_save(cr);
    double cx0, cy0, cx1, cy1;
    cairo_clip_extents(cr, &cx0, &cy0, &cx1, &cy1);
    gpdm_viz_rgb line = {0.55, 0.55, 0.52}, band = {0.90, 0.89, 0.86}, grid = {0.80, 0.79, 0.76};
    if (cam->view == GPDM_VIEW_TOP && cam->dist == 0 && cam->scale > 0) {
        /* from above the grid covers everything visible */
        x0 = z0 = INFINITY;
        x1 = z1 = -INFINITY;
        for (int m = 0; m < 4; m++) {
            double a = (((m & 1) ? cx1 : cx0) - cam->cx) / cam->scale;
            double b = (cam->cy - ((m & 2) ? cy1 : cy0)) / cam->scale;
            double wx = cam->target[0] + a * cam->u[0] + b * cam->v[0];
            double wz = cam->target[2] + a * cam->u[2] + b * cam->v[2];
            x0 = fmin(x0, wx), x1 = fmax(x1, wx), z0 = fmin(z0, wz), z1 = fmax(z1, wz);
        }
    }
    double gx0 = floor(x0 / spacing) * spacing, gz0 = floor(z0 / spacing) * spacing;
    double gx1 = ceil(x1 / spacing) * spacing, gz1 = ceil(z1 / spacing) * spacing;
    if ((gx1 - gx0) / spacing > 400 || (gz1 - gz0) / spacing > 400) {
        cairo_restore(cr);
        return;
    }
    if (cam->view == GPDM_VIEW_SIDE || cam->view == GPDM_VIEW_FRONT) {
        double o[3] = {0, 0, 0}, px, py;
        gpdm_viz_camera_project(cam, o, &px, &py, NULL);
        cairo_rectangle(cr, cx0, py, cx1 - cx0, cy1 - py);
        cairo_set_source_rgb(cr, band.r, band.g, band.b);
        cairo_fill(cr);
        cairo_set_source_rgb(cr, line.r, line.g, line.b);
        cairo_set_line_width(cr, 1.5);
        cairo_move_to(cr, cx0, py);
        cairo_line_to(cr, cx1, py);
        cairo_stroke(cr);
        /* ticks every spacing along the screen's horizontal floor direction u */
        cairo_set_line_width(cr, 1);
        double ut = cam->u[0] * cam->target[0] + cam->u[2] * cam->target[2];
        double s0 = INFINITY, s1 = -INFINITY;
        for (int m = 0; m < 4; m++) {
            double sx = (m & 1) ? x1 : x0, sz = (m & 2) ? z1 : z0;
            double sv = cam->u[0] * sx + cam->u[2] * sz;
            if (sv < s0) s0 = sv;
            if (sv > s1) s1 = sv;
        }
        for (double sv = ceil(s0 / spacing) * spacing; sv <= s1 + 1e-9 * spacing; sv += spacing) {
            double qx = cam->cx + cam->scale * (sv - ut);
            cairo_move_to(cr, floor(qx) + 0.5, py);
            cairo_line_to(cr, floor(qx) + 0.5, py + 6);
        }
        cairo_stroke(cr);
    } else {
        cairo_set_line_width(cr, 1);
        cairo_set_source_rgb(cr, grid.r, grid.g, grid.b);
        for (int pass = 0; pass < 2; pass++) {
            double a0 = pass ? gz0 : gx0, a1 = pass ? gz1 : gx1;
            for (double a = a0; a <= a1 + 1e-9 * spacing; a += spacing) {
                double p[3] = {pass ? gx0 : a, 0, pass ? a : gz0};
                double q[3] = {pass ? gx1 : a, 0, pass ? a : gz1};
                /* subdivide so that perspective lines stay straight and clip behind the eye */
                int nseg = 16, have = 0;
                for (int k = 0; k <= nseg; k++) {
                    double tt = (double)k / nseg, r[3], rx, ry;
                    for (int i = 0; i < 3; i++) r[i] = p[i] + (q[i] - p[i]) * tt;
                    if (!gpdm_viz_camera_project(cam, r, &rx, &ry, NULL)) {
                        have = 0;
                        continue;
                    }
                    if (have) cairo_line_to(cr, rx, ry);
                    else cairo_move_to(cr, rx, ry);
                    have = 1;
                }
                cairo_stroke(cr);
            }
        }
    }
    cairo_restore(cr);
}

/* ---- filmstrips ----------------------------------------------------------------------- */
void gpdm_viz_strip_opts_init(gpdm_viz_strip_opts *o)
{
    memset(o, 0, sizeof *o);
    o->every = 10;
    o->height = 300;
    o->centred = -1;
    o->view = GPDM_VIEW_SIDE;
    o->yaw_deg = NAN;
    o->frame_labels = 1;
}

/* height of the first track's rest-ish pose: y extent of frame 0 */
static double pose_height(const gpdm_viz_track *t)
{
    double lo = INFINITY, hi = -INFINITY;
    for (int j = 0; j < t->njoints; j++) {
        double y = gpdm_viz_track_joint(t, 0, j)[1];
        if (!isfinite(y)) continue;
        if (y < lo) lo = y;
        if (y > hi) hi = y;
    }
    return hi > lo ? hi - lo : 1;
}

static double root_travel(const gpdm_viz_track *t)
{
    const double *a = gpdm_viz_track_joint(t, 0, 0), *b = gpdm_viz_track_joint(t, t->nframes - 1, 0);
    double d = hypot(b[0] - a[0], b[2] - a[2]);
    return isfinite(d) ? d : 0;
}

static const gpdm_viz_rgb STRIP_INK = {0.15, 0.15, 0.17}, STRIP_GREY = {0.45, 0.45, 0.47};

/* a filmstrip's layout, pixels unless said */
typedef struct strip_layout {
    double height;         /* the first track's pose height (track units) */
    double yaw;            /* of the view, degrees */
    int rows, show_labels; /* a row per track (one when overlaid); motion names shown */
    int ncells;            /* cells of a row (centred mode) */
    double title_h, label_h, margin, H, fig_h;
    double xmin, xmax;     /* the poses' horizontal extent at the fitted camera */
    double flo[2], fhi[2]; /* their floor extent (x, z; track units) */
    double cell_w;         /* a cell's width (centred mode) */
    char info[160];        /* the title line's right part: frames and view */
    double head_w;         /* the title line's width */
    int W, Htot;           /* the picture */
    double base_cx;        /* the camera's horizontal placement */
} strip_layout;

static int strip_check(const char *path, const gpdm_viz_track *tracks, int ntracks, gpdm_err *err)
{
    if (ntracks < 1 || !tracks)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: no motion to draw", path);
    for (int i = 0; i < ntracks; i++)
        if (!tracks[i].pos || tracks[i].nframes < 1)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: motion %d is empty", path, i + 1);
    return GPDM_OK;
}

/* settles o (every, height, centred, within limits) and L's rows, bands and cell count */
static void strip_plan(gpdm_viz_strip_opts *o, const gpdm_viz_track *tracks, int ntracks,
                       strip_layout *L)
{
    if (o->every < 1) o->every = 1;
    if (o->height < 60) o->height = 60;
    if (o->height > 4000) o->height = 4000;
    int maxf = 0;
    for (int i = 0; i < ntracks; i++)
        if (tracks[i].nframes > maxf) maxf = tracks[i].nframes;
    const gpdm_viz_track *t0 = &tracks[0];
    L->height = pose_height(t0);
    if (o->centred < 0) o->centred = root_travel(t0) < 0.6 * L->height;
    L->yaw = o->yaw_deg;
    if (!isfinite(L->yaw))
        L->yaw = gpdm_viz_travel_yaw(t0->pos, t0->nframes, t0->njoints, 0.25 * L->height);
    L->rows = o->overlay ? 1 : ntracks;
    L->show_labels = ntracks > 1 || (t0->label[0] && !o->title);
    L->title_h = o->title ? 34 : 0, L->label_h = L->show_labels ? 22 : 0;
    double foot_h = (o->centred && o->frame_labels) ? 20 : 8;
    L->margin = 14;
    L->H = o->height;
    L->fig_h = L->H - L->label_h - foot_h - 10;
    L->ncells = (maxf + o->every - 1) / o->every;
    while (o->centred && L->ncells * 0.3 * L->H > 16000) {
        o->every *= 2;
        L->ncells = (maxf + o->every - 1) / o->every;
    }
}

/* every drawn pose, centred on its root when cells are used, and a floor point: *k points
 * (3 values each), NULL when out of memory */
static double *strip_points(const gpdm_viz_track *tracks, int ntracks, const gpdm_viz_strip_opts *o,
                            size_t *k_out)
{
    size_t npts = 0;
    for (int i = 0; i < ntracks; i++)
        npts += (size_t)((tracks[i].nframes + o->every - 1) / o->every) * (size_t)tracks[i].njoints;
    double *pts = malloc(sizeof(double) * 3 * (npts + 2));
    if (!pts) return NULL;
    size_t k = 0;
    for (int i = 0; i < ntracks; i++) {
        const gpdm_viz_track *t = &tracks[i];
        for (int f = 0; f < t->nframes; f += o->every) {
            const double *r = gpdm_viz_track_joint(t, f, 0);
            for (int j = 0; j < t->njoints; j++, k++) {
                const double *p = gpdm_viz_track_joint(t, f, j);
                pts[3 * k] = p[0] - (o->centred ? r[0] : 0);
                pts[3 * k + 1] = p[1];
                pts[3 * k + 2] = p[2] - (o->centred ? r[2] : 0);
            }
        }
    }
    /* keep the floor in the picture */
    pts[3 * k] = pts[0];
    pts[3 * k + 1] = 0;
    pts[3 * k + 2] = pts[2];
    k++;
    *k_out = k;
    return pts;
}

/* cam fitted to every drawn pose (fig_h high); L's extents of the poses */
static int strip_fit(const char *path, const gpdm_viz_track *tracks, int ntracks,
                     const gpdm_viz_strip_opts *o, strip_layout *L, gpdm_viz_camera *cam,
                     gpdm_err *err)
{
    size_t k;
    double *pts = strip_points(tracks, ntracks, o, &k);
    if (!pts) return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
    gpdm_viz_camera_init(cam, o->view, L->yaw, o->perspective, 1, 1);
    if (gpdm_viz_camera_fit(cam, pts, k, 0, 0, 1e6, L->fig_h, 4)) {
        free(pts);
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: no finite joint position to draw", path);
    }
    L->xmin = INFINITY, L->xmax = -INFINITY;
    L->flo[0] = L->flo[1] = INFINITY, L->fhi[0] = L->fhi[1] = -INFINITY;
    for (size_t i = 0; i < k; i++) {
        double x, y;
        if (!gpdm_viz_camera_project(cam, pts + 3 * i, &x, &y, NULL)) continue;
        if (x < L->xmin) L->xmin = x;
        if (x > L->xmax) L->xmax = x;
        for (int a = 0; a < 2; a++) {
            double v = pts[3 * i + 2 * a];
            if (v < L->flo[a]) L->flo[a] = v;
            if (v > L->fhi[a]) L->fhi[a] = v;
        }
    }
    free(pts);
    return GPDM_OK;
}

/* L's picture size, cell width, title line and the camera's horizontal placement
 * (advancing mode centres the path in the width) */
static void strip_size(const gpdm_viz_strip_opts *o, const gpdm_viz_track *t0, double cam_cx,
                       strip_layout *L)
{
    const double margin = L->margin, H = L->H;
    double span = L->xmax - L->xmin;
    L->cell_w = o->centred ? fmax(span + 16, 0.3 * H) : 0;
    double dt = t0->fps > 0 ? o->every / t0->fps : 0;
    if (dt > 0)
        snprintf(L->info, sizeof L->info, "every %d frames (%.3g s), %s view", o->every, dt,
                 gpdm_viz_view_name(o->view));
    else
        snprintf(L->info, sizeof L->info, "every %d frames, %s view", o->every,
                 gpdm_viz_view_name(o->view));
    L->head_w = o->title ? gpdm_viz_text_width(16, 1, o->title) +
                               gpdm_viz_text_width(11, 0, L->info) + 3 * margin
                         : 0;
    int W = o->width;
    if (W <= 0) {
        W = (int)ceil(o->centred ? 2 * margin + L->ncells * L->cell_w : 2 * margin + span + 8);
        if (W < (int)(0.6 * H)) W = (int)(0.6 * H);
        if (W < (int)ceil(L->head_w)) W = (int)ceil(L->head_w);
    } else if (o->centred) {
        L->cell_w = (W - 2 * margin) / (double)L->ncells;
    }
    if (W > 16384) W = 16384;
    L->W = W;
    L->Htot = (int)ceil(L->title_h + L->rows * H);
    L->base_cx = o->centred ? cam_cx - (L->xmin + L->xmax) * 0.5 + margin + L->cell_w * 0.5
                            : cam_cx - (L->xmin + L->xmax) * 0.5 + W * 0.5;
}

/* the ground of the row at y0: a patch per cell, or one under the whole path */
static void row_ground(cairo_t *cr, const gpdm_viz_strip_opts *o, const strip_layout *L,
                       const gpdm_viz_camera *rc_cam, double spacing, double y0)
{
    const double height = L->height;
    if (o->centred) {
        for (int c = 0; c < L->ncells; c++) {
            gpdm_viz_camera cc = *rc_cam;
            cc.cx = L->base_cx + c * L->cell_w;
            cairo_save(cr);
            cairo_rectangle(cr, L->margin + c * L->cell_w, y0, L->cell_w, L->H);
            cairo_clip(cr);
            double hw = height * 0.45;
            gpdm_viz_ground_draw(cr, &cc, -hw, hw, -hw, hw, spacing * 0.5);
            cairo_restore(cr);
        }
    } else {
        gpdm_viz_ground_draw(cr, rc_cam, L->flo[0] - height * 0.3, L->fhi[0] + height * 0.3,
                             L->flo[1] - height * 0.3, L->fhi[1] + height * 0.3, spacing);
    }
}

/* track i's poses in the row at y0 (the first of the row, i == i0, labels the cells with
 * their times) */
static void row_poses(cairo_t *cr, const gpdm_viz_track *t, int i, int i0, int ntracks,
                      const gpdm_viz_strip_opts *o, const strip_layout *L,
                      const gpdm_viz_camera *rc_cam, gpdm_viz_stick_style *st, double y0)
{
    gpdm_viz_rgb col = gpdm_viz_palette(gpdm_viz_color_index(t->color, i));
    int nd = (t->nframes + o->every - 1) / o->every, d = 0;
    for (int f = 0; f < t->nframes; f += o->every, d++) {
        gpdm_viz_camera fc = *rc_cam;
        double off[3] = {0, 0, 0};
        if (o->centred) {
            const double *rt = gpdm_viz_track_joint(t, f, 0);
            off[0] = -rt[0];
            off[2] = -rt[2];
            fc.cx = L->base_cx + d * L->cell_w;
        }
        st->alpha = o->overlay && ntracks > 1 ? 0.85
                    : (!o->centred && nd > 1) ? 0.45 + 0.55 * d / (nd - 1) : 1;
        gpdm_viz_stick_draw(cr, &fc, t, f, off, col, st);
        if (o->centred && o->frame_labels && i == i0) {
            char lab[32];
            if (t->fps > 0) snprintf(lab, sizeof lab, "%.2f s", f / t->fps);
            else snprintf(lab, sizeof lab, "frame %d", f);
            gpdm_viz_text(cr, L->margin + (d + 0.5) * L->cell_w, y0 + L->H - 6, 10, 0, 0.5,
                          STRIP_GREY, lab);
        }
    }
}

/* the names of tracks i0..i1-1, side by side at the top of the row at y0 */
static void row_names(cairo_t *cr, const gpdm_viz_track *tracks, int i0, int i1, double margin,
                      double y0)
{
    double lx = margin;
    for (int i = i0; i < i1; i++) {
        const gpdm_viz_track *t = &tracks[i];
        gpdm_viz_rgb col = gpdm_viz_palette(gpdm_viz_color_index(t->color, i));
        char lab[80];
        if (t->label[0]) snprintf(lab, sizeof lab, "%s", t->label);
        else snprintf(lab, sizeof lab, "motion %d", i + 1);
        gpdm_viz_text(cr, lx, y0 + 16, 12, 1, 0, gpdm_viz_mix(col, STRIP_INK, 0.35), lab);
        cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_BOLD);
        cairo_set_font_size(cr, 12);
        cairo_text_extents_t e;
        cairo_text_extents(cr, lab, &e);
        lx += e.x_advance + 18;
    }
}

/* row r: ground, poses and names, and a separator above it when not the first */
static void strip_row(cairo_t *cr, const gpdm_viz_track *tracks, int ntracks,
                      const gpdm_viz_strip_opts *o, const strip_layout *L,
                      const gpdm_viz_camera *cam, double spacing, gpdm_viz_stick_style *st, int r)
{
    double y0 = L->title_h + r * L->H;
    cairo_save(cr);
    cairo_rectangle(cr, 0, y0, L->W, L->H);
    cairo_clip(cr);
    gpdm_viz_camera rc_cam = *cam;
    rc_cam.cy = cam->cy + y0 + L->label_h + 4;
    rc_cam.cx = L->base_cx;
    rc_cam.width = L->W;
    rc_cam.height = L->Htot;
    row_ground(cr, o, L, &rc_cam, spacing, y0);
    int i0 = o->overlay ? 0 : r, i1 = o->overlay ? ntracks : r + 1;
    for (int i = i0; i < i1; i++)
        row_poses(cr, &tracks[i], i, i0, ntracks, o, L, &rc_cam, st, y0);
    if (L->show_labels) row_names(cr, tracks, i0, i1, L->margin, y0);
    cairo_restore(cr);
    if (r > 0) { /* separator */
        cairo_set_source_rgb(cr, 0.82, 0.81, 0.78);
        cairo_set_line_width(cr, 1);
        cairo_move_to(cr, 0, y0 + 0.5);
        cairo_line_to(cr, L->W, y0 + 0.5);
        cairo_stroke(cr);
    }
}

int gpdm_viz_filmstrip_write(const char *path, const gpdm_viz_track *tracks, int ntracks,
                             const gpdm_viz_strip_opts *oin, gpdm_err *err)
{
    gpdm_viz_strip_opts o;
    if (oin) o = *oin;
    else gpdm_viz_strip_opts_init(&o);
    int rc = strip_check(path, tracks, ntracks, err);
    if (rc) return rc;
    strip_layout L;
    strip_plan(&o, tracks, ntracks, &L);
    gpdm_viz_camera cam;
    rc = strip_fit(path, tracks, ntracks, &o, &L, &cam, err);
    if (rc) return rc;
    const gpdm_viz_track *t0 = &tracks[0];
    strip_size(&o, t0, cam.cx, &L);
    gpdm_viz_canvas cv;
    rc = gpdm_viz_canvas_open(&cv, path, L.W, L.Htot, err);
    if (rc) return rc;
    cairo_t *cr = cv.cr;
    if (o.title) {
        gpdm_viz_text(cr, L.margin, 23, 16, 1, 0, STRIP_INK, o.title);
        if (L.head_w <= L.W) gpdm_viz_text(cr, L.W - L.margin, 23, 11, 0, 1, STRIP_GREY, L.info);
    }
    double spacing = gpdm_viz_grid_spacing(t0->unit_m, L.height * 2);
    gpdm_viz_stick_style st;
    gpdm_viz_stick_style_init(&st);
    if (L.H < 200) st.line_w = 2, st.joint_r = 2;
    for (int r = 0; r < L.rows; r++)
        strip_row(cr, tracks, ntracks, &o, &L, &cam, spacing, &st, r);
    return gpdm_viz_canvas_commit(&cv, err);
}
