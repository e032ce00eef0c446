/* test_viz: pictures checked as data - sizes, not blank, stick-figure joints at the pixels
 * a known camera puts them, latent curves inside their plot area, report links that
 * resolve, SVG well-formed, MP4 through ffmpeg (or a clean UNSUPPORTED without it), and no
 * output left behind on failure. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "mocap/mocap.h"
#include "test_util.h"
#include "viz/viz.h"

static int exists(const char *p)
{
    struct stat sb;
    return stat(p, &sb) == 0;
}

static int no_temp_left(const char *dir)
{
    char cmd[4300];
    snprintf(cmd, sizeof cmd, "ls '%s' | grep -q '\\.tmp\\.'", dir);
    return system(cmd) != 0;
}

typedef struct img {
    cairo_surface_t *s;
    int w, h, stride;
    const unsigned char *d;
} img;

static int img_load(img *im, const char *path)
{
    im->s = cairo_image_surface_create_from_png(path);
    if (cairo_surface_status(im->s) != CAIRO_STATUS_SUCCESS) {
        cairo_surface_destroy(im->s);
        im->s = NULL;
        return 0;
    }
    im->w = cairo_image_surface_get_width(im->s);
    im->h = cairo_image_surface_get_height(im->s);
    im->stride = cairo_image_surface_get_stride(im->s);
    im->d = cairo_image_surface_get_data(im->s);
    return 1;
}

static void img_free(img *im)
{
    if (im->s) cairo_surface_destroy(im->s);
    im->s = NULL;
}

static void px_rgb(const img *im, int x, int y, int rgb[3])
{
    uint32_t v = *(const uint32_t *)(im->d + (size_t)y * im->stride + (size_t)x * 4);
    rgb[0] = (v >> 16) & 255;
    rgb[1] = (v >> 8) & 255;
    rgb[2] = v & 255;
}

static int near_col(const int rgb[3], gpdm_viz_rgb c, int tol)
{
    int e[3] = {(int)lround(c.r * 255), (int)lround(c.g * 255), (int)lround(c.b * 255)};
    for (int k = 0; k < 3; k++)
        if (abs(rgb[k] - e[k]) > tol) return 0;
    return 1;
}

/* a pixel within +-r of (x, y) has colour c */
static int col_near(const img *im, double x, double y, int r, gpdm_viz_rgb c, int tol)
{
    int cx = (int)floor(x), cy = (int)floor(y);
    for (int dy = -r; dy <= r; dy++)
        for (int dx = -r; dx <= r; dx++) {
            int X = cx + dx, Y = cy + dy, rgb[3];
            if (X < 0 || Y < 0 || X >= im->w || Y >= im->h) continue;
            px_rgb(im, X, Y, rgb);
            if (near_col(rgb, c, tol)) return 1;
        }
    return 0;
}

/* fraction of pixels that differ from the background, and number of distinct colours */
static double non_bg(const img *im, int *ndistinct)
{
    gpdm_viz_rgb bg = gpdm_viz_background();
    long n = 0;
    enum { HS = 4096 };
    static uint32_t seen[HS];
    memset(seen, 0, sizeof seen);
    int nd = 0;
    for (int y = 0; y < im->h; y++)
        for (int x = 0; x < im->w; x++) {
            int rgb[3];
            px_rgb(im, x, y, rgb);
            if (!near_col(rgb, bg, 2)) n++;
            uint32_t key = (uint32_t)(rgb[0] << 16 | rgb[1] << 8 | rgb[2]) + 1;
            uint32_t h = (key * 2654435761u) % HS;
            while (seen[h] && seen[h] != key) h = (h + 1) % HS;
            if (!seen[h] && nd < HS - 1) seen[h] = key, nd++;
        }
    *ndistinct = nd;
    return (double)n / ((double)im->w * im->h);
}

static int check_png(const char *path, int w, int h, double min_frac, int min_colours)
{
    img im;
    if (!CHECK(img_load(&im, path), "%s: readable PNG", path)) return 0;
    int ok = CHECK(w <= 0 || im.w == w, "%s: width %d, want %d", path, im.w, w);
    ok &= CHECK(h <= 0 || im.h == h, "%s: height %d, want %d", path, im.h, h);
    int nd;
    double fr = non_bg(&im, &nd);
    ok &= CHECK(fr >= min_frac, "%s: %.4f of pixels drawn, want >= %.4f", path, fr, min_frac);
    ok &= CHECK(nd >= min_colours, "%s: %d distinct colours, want >= %d", path, nd, min_colours);
    img_free(&im);
    return ok;
}

/* ---- a 3-joint skeleton with known positions ------------------------------------------ */
static void tiny_skel(gpdm_skel *s)
{
    memset(s, 0, sizeof *s);
    s->kind = GPDM_SKEL_BVH;
    s->length_unit = 1;
    gpdm_joint j;
    memset(&j, 0, sizeof j);
    gpdm_mat3_identity(j.C);
    snprintf(j.name, sizeof j.name, "root");
    j.parent = -1;
    j.nchan = 3;
    j.chan[0] = GPDM_CH_TX, j.chan[1] = GPDM_CH_TY, j.chan[2] = GPDM_CH_TZ;
    gpdm_skel_add_joint(s, &j);
    memset(&j, 0, sizeof j);
    gpdm_mat3_identity(j.C);
    snprintf(j.name, sizeof j.name, "spine");
    j.parent = 0;
    j.offset[1] = 10;
    j.chan_first = -1;
    gpdm_skel_add_joint(s, &j);
    snprintf(j.name, sizeof j.name, "arm_end");
    j.parent = 1;
    j.is_end = 1;
    j.offset[1] = 0;
    j.offset[2] = 5;
    gpdm_skel_add_joint(s, &j);
}

static void test_camera(void)
{
    gpdm_viz_camera cam;
    gpdm_viz_camera_init(&cam, GPDM_VIEW_SIDE, 0, 0, 200, 100);
    double p[3] = {0, 2, 3}, x, y, d;
    CHECK(gpdm_viz_camera_project(&cam, p, &x, &y, &d), "side projects");
    CHECK_CLOSE(x, 100 + 3, 0, 1e-12, "side: +z goes right");
    CHECK_CLOSE(y, 50 - 2, 0, 1e-12, "side: +y goes up");
    /* yaw 90: travel along +x goes right */
    gpdm_viz_camera_init(&cam, GPDM_VIEW_SIDE, 90, 0, 200, 100);
    double q[3] = {4, 0, 0};
    gpdm_viz_camera_project(&cam, q, &x, &y, NULL);
    CHECK_CLOSE(x, 104, 0, 1e-12, "yawed side: +x goes right");
    gpdm_viz_camera_init(&cam, GPDM_VIEW_TOP, 0, 0, 200, 100);
    double r[3] = {1, 7, 2};
    gpdm_viz_camera_project(&cam, r, &x, &y, NULL);
    CHECK_CLOSE(x, 102, 0, 1e-12, "top: +z right");
    CHECK_CLOSE(y, 49, 0, 1e-12, "top: +x up (walker's left)");
    /* fit: every point inside the rectangle with the margin, and the box touches it */
    double pts[3 * 5] = {0, 0, 0, 1, 2, 3, -4, 5, 1, 2, -1, 8, 3, 3, 3};
    for (int v = 0; v < 4; v++)
        for (int persp = 0; persp < 2; persp++) {
            gpdm_viz_camera_init(&cam, (gpdm_viz_view)v, 30, persp, 300, 200);
            CHECK(gpdm_viz_camera_fit(&cam, pts, 5, 10, 20, 280, 160, 5) == GPDM_OK, "fit");
            double lo[2] = {1e9, 1e9}, hi[2] = {-1e9, -1e9};
            for (int i = 0; i < 5; i++) {
                CHECK(gpdm_viz_camera_project(&cam, pts + 3 * i, &x, &y, NULL), "visible");
                lo[0] = fmin(lo[0], x), hi[0] = fmax(hi[0], x);
                lo[1] = fmin(lo[1], y), hi[1] = fmax(hi[1], y);
            }
            CHECK(lo[0] >= 15 - 1e-6 && hi[0] <= 285 + 1e-6 && lo[1] >= 25 - 1e-6 && hi[1] <= 175 + 1e-6,
                  "view %d persp %d: fitted box [%g %g]x[%g %g] inside [15 285]x[25 175]", v, persp,
                  lo[0], hi[0], lo[1], hi[1]);
            CHECK(fabs(hi[0] - lo[0] - 270) < 1e-6 || fabs(hi[1] - lo[1] - 150) < 1e-6,
                  "view %d persp %d: fit fills one direction", v, persp);
        }
    double bad[3] = {NAN, 0, 0};
    CHECK(gpdm_viz_camera_fit(&cam, bad, 1, 0, 0, 100, 100, 2) == GPDM_ERR_INVALID,
          "fit with no finite point is refused");
    gpdm_viz_view vv;
    CHECK(gpdm_viz_view_parse("three-quarter", &vv) && vv == GPDM_VIEW_THREE_QUARTER, "parse 3q");
    CHECK(!gpdm_viz_view_parse("diagonal", &vv), "unknown view rejected");
}

static void test_stick_pixels(const char *dir)
{
    gpdm_skel s;
    tiny_skel(&s);
    gpdm_motion m = {0};
    CHECK(gpdm_motion_alloc(&m, 2, s.nchan, 1.0 / 30, NULL) == GPDM_OK, "motion alloc");
    m.data[s.nchan + 2] = 3; /* frame 1: root moved by z = 3 */
    gpdm_viz_track t;
    CHECK(gpdm_viz_track_fk(&t, &s, &m, NULL) == GPDM_OK, "fk track");
    CHECK(t.njoints == 3 && t.nframes == 2, "track size");
    CHECK_CLOSE(gpdm_viz_track_joint(&t, 1, 2)[2], 8, 0, 1e-12, "fk: end at z = 3 + 5");
    /* known camera: side view, 10 px per unit, world origin at pixel (60, 150) */
    gpdm_viz_camera cam;
    gpdm_viz_camera_init(&cam, GPDM_VIEW_SIDE, 0, 0, 200, 200);
    cam.scale = 10;
    cam.cx = 60;
    cam.cy = 150;
    const char *path = "stick.png";
    char full[4200];
    snprintf(full, sizeof full, "%s/%s", dir, path);
    gpdm_viz_canvas cv;
    CHECK(gpdm_viz_canvas_open(&cv, full, 200, 200, NULL) == GPDM_OK, "canvas");
    gpdm_viz_rgb col = gpdm_viz_palette(2);
    gpdm_viz_stick_style st;
    gpdm_viz_stick_style_init(&st);
    st.joint_r = 3;
    gpdm_viz_stick_draw(cv.cr, &cam, &t, 1, NULL, col, &st);
    CHECK(gpdm_viz_canvas_commit(&cv, NULL) == GPDM_OK, "commit");
    img im;
    if (CHECK(img_load(&im, full), "read back")) {
        gpdm_viz_rgb jc = gpdm_viz_joint_color(col), bg = gpdm_viz_background();
        /* expected pixels: (60 + 10 z, 150 - 10 y) */
        double ex[3][2] = {{90, 150}, {90, 50}, {140, 50}};
        for (int j = 0; j < 2; j++)
            CHECK(col_near(&im, ex[j][0], ex[j][1], 1, jc, 6), "joint %d dot at (%g, %g)", j,
                  ex[j][0], ex[j][1]);
        /* the end site has no dot: the bone's round cap covers it */
        CHECK(col_near(&im, ex[2][0], ex[2][1], 1, col, 6) && !col_near(&im, ex[2][0], ex[2][1], 1, jc, 30),
              "end site at (%g, %g) in bone colour", ex[2][0], ex[2][1]);
        CHECK(!col_near(&im, ex[2][0] + 4, ex[2][1], 0, col, 40), "nothing beyond the end site");
        CHECK(col_near(&im, 90, 100, 0, col, 6), "bone colour midway up the spine");
        CHECK(col_near(&im, 115, 50, 0, col, 6), "bone colour along the arm");
        CHECK(col_near(&im, 30, 100, 0, bg, 2), "background away from the figure");
        CHECK(!col_near(&im, 60, 150, 3, jc, 30), "no joint at the frame-0 root position");
        img_free(&im);
    }
    gpdm_viz_track_free(&t);
    gpdm_viz_track_free(&t); /* idempotent */
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

static int load_walk(gpdm_viz_track *t, const char *motion)
{
    gpdm_skel s = {0};
    gpdm_motion m = {0};
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_mocap_load(test_data("cmu/07.asf"), test_data(motion), &s, &m, &err);
    if (!rc) rc = gpdm_viz_track_fk(t, &s, &m, &err);
    if (rc) printf("load %s: %s\n", motion, err.msg);
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
    return rc;
}

static void test_filmstrip(const char *dir, const gpdm_viz_track *walk, const gpdm_viz_track *walk2)
{
    char p[4200];
    gpdm_err err;
    gpdm_viz_strip_opts o;
    gpdm_viz_strip_opts_init(&o);
    o.every = 40;
    o.height = 150;
    o.width = 400;
    snprintf(p, sizeof p, "%s/strip.png", dir);
    CHECK(gpdm_viz_filmstrip_write(p, walk, 1, &o, &err) == GPDM_OK, "filmstrip: %s", err.msg);
    check_png(p, 400, 150, 0.01, 8);
    CHECK(walk->head_a >= 0 && walk->head_b > walk->head_a, "CMU head found");
    int nleft = 0, nright = 0;
    for (int j = 0; j < walk->njoints; j++) nleft += walk->side[j] < 0, nright += walk->side[j] > 0;
    CHECK(nleft == nright && nleft >= 10, "left/right limbs %d/%d", nleft, nright);
    /* centred cells: width by frame count */
    gpdm_viz_strip_opts_init(&o);
    o.every = 50;
    o.height = 120;
    o.centred = 1;
    o.title = "centred";
    snprintf(p, sizeof p, "%s/cells.png", dir);
    CHECK(gpdm_viz_filmstrip_write(p, walk, 1, &o, &err) == GPDM_OK, "cells: %s", err.msg);
    img im;
    if (img_load(&im, p)) {
        CHECK(im.h == 120 + 34, "cells height %d", im.h);
        int ncell = (walk->nframes + 49) / 50;
        CHECK(im.w >= ncell * 0.3 * 120, "cells width %d grows with %d frames", im.w, ncell);
        img_free(&im);
    }
    /* two motions, rows and overlay; SVG */
    gpdm_viz_track two[2] = {*walk, *walk2};
    two[0].color = GPDM_VIZ_COLOR_TRAIN;
    two[1].color = 3;
    gpdm_viz_strip_opts_init(&o);
    o.every = 60;
    o.height = 110;
    snprintf(p, sizeof p, "%s/rows.png", dir);
    CHECK(gpdm_viz_filmstrip_write(p, two, 2, &o, &err) == GPDM_OK, "rows: %s", err.msg);
    if (img_load(&im, p)) {
        CHECK(im.h == 220, "two rows: height %d", im.h);
        int found = 0;
        for (int y = 110; y < 220 && !found; y++)
            for (int x = 0; x < im.w && !found; x++) found = col_near(&im, x, y, 0, gpdm_viz_palette(3), 4);
        CHECK(found, "second row drawn in palette colour 3");
        img_free(&im);
    }
    o.overlay = 1;
    o.view = GPDM_VIEW_THREE_QUARTER;
    o.perspective = 1;
    snprintf(p, sizeof p, "%s/overlay.svg", dir);
    CHECK(gpdm_viz_filmstrip_write(p, two, 2, &o, &err) == GPDM_OK, "svg: %s", err.msg);
    size_t len = 0;
    char *svg = test_read_file(p, &len);
    CHECK(svg && len > 200 && !strncmp(svg, "<?xml", 5) && strstr(svg, "<svg"), "svg header");
    if (svg) {
        size_t e = len;
        while (e > 0 && (svg[e - 1] == '\n' || svg[e - 1] == ' ')) e--;
        CHECK(e >= 6 && !strncmp(svg + e - 6, "</svg>", 6), "svg ends with </svg>");
        /* balanced tags, roughly: every '<' has a '>' after it */
        int depth = 0, ok = 1;
        for (size_t i = 0; i < len; i++) {
            if (svg[i] == '<') ok &= depth == 0, depth = 1;
            else if (svg[i] == '>') ok &= depth == 1, depth = 0;
        }
        CHECK(ok && depth == 0, "svg angle brackets balanced");
    }
    free(svg);
    /* failures leave nothing */
    snprintf(p, sizeof p, "%s/nope/strip.png", dir);
    CHECK(gpdm_viz_filmstrip_write(p, walk, 1, NULL, &err) == GPDM_ERR_IO, "missing folder: IO error");
    snprintf(p, sizeof p, "%s/strip.gif", dir);
    CHECK(gpdm_viz_filmstrip_write(p, walk, 1, NULL, &err) == GPDM_ERR_INVALID && !exists(p),
          "unknown extension refused");
    CHECK(gpdm_viz_filmstrip_write(p, walk, 0, NULL, &err) == GPDM_ERR_INVALID, "no tracks refused");
}

static void test_plots(const char *dir)
{
    char p[4200];
    gpdm_err err;
    enum { N = 120, C = 4 };
    double f[N], acc[C * N], step[C * N], s2[C * N];
    for (int i = 0; i < N; i++) {
        f[i] = 1000 * exp(-i / 20.0) - 350;
        for (int c = 0; c < C; c++) {
            acc[c * N + i] = 0.65 + 0.3 * exp(-i / 15.0) * cos(i * 0.3 + c);
            step[c * N + i] = 0.05 * (1 + c) * exp(-i / 40.0) + 1e-3;
            s2[c * N + i] = 1e-3 * (1 + c) * exp(i / 25.0);
        }
    }
    snprintf(p, sizeof p, "%s/learn.png", dir);
    CHECK(gpdm_viz_plot_learning_curve(p, f, N, NULL, &err) == GPDM_OK, "learning curve: %s", err.msg);
    check_png(p, 640, 400, 0.05, 20);
    snprintf(p, sizeof p, "%s/warmup.png", dir);
    CHECK(gpdm_viz_plot_warmup(p, acc, step, N, C, 0.65, &err) == GPDM_OK, "warm-up: %s", err.msg);
    check_png(p, 720, 620, 0.05, 20);
    snprintf(p, sizeof p, "%s/sigma2.svg", dir);
    CHECK(gpdm_viz_plot_sigma2(p, s2, N, C, 30, &err) == GPDM_OK, "sigma2: %s", err.msg);
    CHECK(exists(p), "sigma2 svg written");
    /* curve pixels in the plot area: a red series, everything red must be inside */
    gpdm_viz_plot_opts o;
    gpdm_viz_plot_opts_init(&o);
    o.title = "area";
    o.xlabel = "x";
    o.ylabel = "y";
    gpdm_viz_series s = {.y = f, .n = N, .color = 2, .label = "red"};
    gpdm_viz_canvas cv;
    snprintf(p, sizeof p, "%s/area.png", dir);
    CHECK(gpdm_viz_canvas_open(&cv, p, 500, 300, NULL) == GPDM_OK, "canvas");
    gpdm_viz_rect r = {0, 0, 500, 300}, a;
    gpdm_viz_plot_draw(cv.cr, r, &o, &s, 1, &a);
    gpdm_viz_canvas_commit(&cv, NULL);
    img im;
    if (img_load(&im, p)) {
        int nred = 0, outside = 0, xmin = 9999, xmax = -1;
        for (int y = 0; y < im.h; y++)
            for (int x = 0; x < im.w; x++) {
                int rgb[3];
                px_rgb(&im, x, y, rgb);
                if (!near_col(rgb, gpdm_viz_palette(2), 3)) continue;
                nred++;
                if (x < a.x - 1 || x > a.x + a.w + 1 || y < a.y - 1 || y > a.y + a.h + 1) outside++;
                if (x < xmin) xmin = x;
                if (x > xmax) xmax = x;
            }
        CHECK(nred > 200 && outside == 0, "line plot: %d curve pixels, %d outside the area", nred, outside);
        CHECK(xmax - xmin > 0.9 * a.w, "line plot: curve spans the x range (%d..%d of %g)", xmin, xmax, a.w);
        img_free(&im);
    }
    CHECK(gpdm_viz_plot_learning_curve(p, f, 0, NULL, &err) == GPDM_ERR_INVALID, "empty curve refused");

    /* the model's learning curve (row-major rows iteration, L, |g|, rms as gpdm_model.h) */
    {
        double rows[N * 4];
        for (int i = 0; i < N; i++) {
            rows[4 * i] = 100 + i; /* a resumed curve need not start at 0 */
            rows[4 * i + 1] = f[i];
            rows[4 * i + 2] = 1;
            rows[4 * i + 3] = i == 7 ? -1 : 2.0 * exp(-i / 30.0) + 0.4; /* -1: unknown */
        }
        gpdm_viz_learning lc = {rows, rows + 1, rows + 3, N, 4};
        snprintf(p, sizeof p, "%s/learning.png", dir);
        CHECK(gpdm_viz_plot_learning(p, &lc, "curve", &err) == GPDM_OK, "learning: %s", err.msg);
        check_png(p, GPDM_VIZ_LEARNING_W, GPDM_VIZ_LEARNING_H, 0.05, 20);
        /* the RMS panel holds the third palette colour; the two others do not have it */
        img li;
        if (img_load(&li, p)) {
            int top = 0, bottom = 0;
            for (int y = 0; y < li.h; y++)
                for (int x = 0; x < li.w; x++) {
                    int rgb[3];
                    px_rgb(&li, x, y, rgb);
                    if (!near_col(rgb, gpdm_viz_palette(2), 3)) continue;
                    if (y < 2 * li.h / 3) top++;
                    else bottom++;
                }
            CHECK(bottom > 200 && top == 0, "learning: rms in the bottom panel (%d, %d above)",
                  bottom, top);
            img_free(&li);
        }
        lc.rms = NULL; /* no RMS: two panels */
        snprintf(p, sizeof p, "%s/learning2.svg", dir);
        CHECK(gpdm_viz_plot_learning(p, &lc, NULL, &err) == GPDM_OK && exists(p), "learning svg");
        snprintf(p, sizeof p, "%s/learning2.png", dir);
        CHECK(gpdm_viz_plot_learning(p, &lc, NULL, &err) == GPDM_OK, "learning 2 panels");
        check_png(p, GPDM_VIZ_LEARNING_W, 2 * (GPDM_VIZ_LEARNING_H / 3), 0.05, 20);
        lc.n = 0;
        CHECK(gpdm_viz_plot_learning(p, &lc, NULL, &err) == GPDM_ERR_INVALID, "empty refused");
    }

    /* a band: shaded pixels (the series colour blended with white) between lo and hi */
    {
        double lo[N], hi[N], mid[N];
        for (int i = 0; i < N; i++) {
            mid[i] = sin(i * 0.1);
            lo[i] = mid[i] - 0.4;
            hi[i] = mid[i] + 0.4;
        }
        gpdm_viz_series b = {.y = mid, .n = N, .color = 0, .lo = lo, .hi = hi, .width = 1};
        snprintf(p, sizeof p, "%s/band.png", dir);
        CHECK(gpdm_viz_canvas_open(&cv, p, 500, 300, NULL) == GPDM_OK, "canvas");
        gpdm_viz_plot_opts_init(&o);
        o.ymin = -2;
        o.ymax = 2;
        gpdm_viz_plot_draw(cv.cr, r, &o, &b, 1, &a);
        gpdm_viz_canvas_commit(&cv, NULL);
        if (img_load(&im, p)) {
            gpdm_viz_rgb c = gpdm_viz_palette(0), tint = gpdm_viz_mix((gpdm_viz_rgb){1, 1, 1}, c, 0.22);
            int shaded = 0, outside = 0;
            for (int y = 0; y < im.h; y++)
                for (int x = 0; x < im.w; x++) {
                    int rgb[3];
                    px_rgb(&im, x, y, rgb);
                    if (!near_col(rgb, tint, 4)) continue;
                    shaded++;
                    /* y of the band centre at this x: the band is 0.8 of 4 units high */
                    double t = (x - a.x) / a.w, yc = a.y + a.h * (0.5 - 0.25 * sin(t * (N - 1) * 0.1));
                    if (fabs(y - yc) > 0.1 * a.h + 3) outside++;
                }
            CHECK(shaded > 0.1 * a.w * a.h && outside == 0,
                  "band: %d shaded pixels (area %g), %d away from the band", shaded, a.w * a.h,
                  outside);
            img_free(&im);
        }
    }
}

static void test_latent(const char *dir)
{
    enum { N = 90, Q = 3, NS = 3 };
    double X0[N * Q], X1[N * Q], S[NS][60 * Q];
    for (int i = 0; i < N; i++) {
        double t = 2 * 3.14159265358979 * i / 45.0;
        X0[i] = cos(t) + 0.2 * sin(3 * t), X0[i + N] = sin(t), X0[i + 2 * N] = 0.3 * sin(2 * t);
        X1[i] = 2 * cos(t), X1[i + N] = sin(t), X1[i + 2 * N] = 0.5 * cos(t);
    }
    for (int k = 0; k < NS; k++)
        for (int i = 0; i < 60; i++) {
            double t = 2 * 3.14159265358979 * i / 45.0 + k;
            S[k][i] = 2.1 * cos(t), S[k][i + 60] = 1.05 * sin(t), S[k][i + 120] = 0.5 * cos(t) + 0.1 * k;
        }
    int starts[3] = {0, 45, 90};
    gpdm_viz_traj init = {.X = X0, .n = N, .q = Q, .starts = starts, .nseq = 2, .label = "PCA",
                          .color = GPDM_VIZ_COLOR_AUTO, .points = 1};
    gpdm_viz_traj learned = init;
    learned.X = X1;
    learned.label = "learned";
    char p[4200];
    gpdm_err err;
    snprintf(p, sizeof p, "%s/latent_compare.png", dir);
    CHECK(gpdm_viz_plot_latent_compare(p, "PCA vs learned", &init, &learned, &err) == GPDM_OK,
          "latent compare: %s", err.msg);
    check_png(p, 840, 36 + 760, 0.05, 20);
    gpdm_viz_traj train = learned, samp[NS];
    train.color = GPDM_VIZ_COLOR_TRAIN;
    train.label = "training";
    for (int k = 0; k < NS; k++)
        samp[k] = (gpdm_viz_traj){.X = S[k], .n = 60, .q = Q, .color = GPDM_VIZ_COLOR_AUTO, .label = "chain"};
    snprintf(p, sizeof p, "%s/latent_samples.png", dir);
    CHECK(gpdm_viz_plot_latent_samples(p, "samples", &train, samp, NS, &err) == GPDM_OK,
          "latent samples: %s", err.msg);
    check_png(p, 840, 36 + 380, 0.05, 20);
    /* curve pixels of one chain (palette 2) inside the panels' data areas */
    samp[2].color = 2;
    gpdm_viz_traj all[2] = {train, samp[2]};
    gpdm_viz_latent_panel pan[2] = {{"2-D", all, 2, 0}, {"3-D", all, 2, 1}};
    gpdm_viz_rect area[2];
    snprintf(p, sizeof p, "%s/latent_area.png", dir);
    CHECK(gpdm_viz_latent_write(p, NULL, pan, 2, 2, 300, 300, area, &err) == GPDM_OK, "latent: %s", err.msg);
    img im;
    if (img_load(&im, p)) {
        CHECK(im.w == 600 && im.h == 300, "latent size %dx%d", im.w, im.h);
        for (int k = 0; k < 2; k++) {
            int n = 0, out = 0, x0 = 9999, x1 = -1;
            for (int y = 0; y < im.h; y++)
                for (int x = k * 300; x < (k + 1) * 300; x++) {
                    int rgb[3];
                    px_rgb(&im, x, y, rgb);
                    if (!near_col(rgb, gpdm_viz_palette(2), 3)) continue;
                    n++;
                    gpdm_viz_rect a = area[k];
                    if (x < a.x - 1 || x > a.x + a.w + 1 || y < a.y - 1 || y > a.y + a.h + 1) out++;
                    if (x < x0) x0 = x;
                    if (x > x1) x1 = x;
                }
            CHECK(n > 100 && out == 0, "latent panel %d: %d curve pixels, %d outside the area", k, n, out);
            CHECK(x1 - x0 > 0.3 * area[k].w, "latent panel %d: the curve spans %d px", k, x1 - x0);
        }
        img_free(&im);
    }
    gpdm_viz_traj flat = init;
    flat.q = 2;
    gpdm_viz_latent_panel bad = {"bad", &flat, 1, 1};
    snprintf(p, sizeof p, "%s/latent_bad.png", dir);
    CHECK(gpdm_viz_latent_write(p, NULL, &bad, 1, 1, 0, 0, NULL, &err) == GPDM_ERR_INVALID && !exists(p),
          "3-D panel of a q = 2 trajectory refused, nothing written");
}

static void test_crowd(const char *dir, const gpdm_viz_track *walk)
{
    enum { NC = 6 };
    gpdm_viz_track crowd[NC];
    int ok = 1;
    for (int i = 0; i < NC; i++) {
        ok &= gpdm_viz_track_alloc(&crowd[i], walk->njoints, walk->nframes, walk->parent, NULL) == GPDM_OK;
        if (!ok) break;
        memcpy(crowd[i].pos, walk->pos, sizeof(double) * 3 * walk->njoints * walk->nframes);
        memcpy(crowd[i].side, walk->side, walk->njoints);
        crowd[i].head_a = walk->head_a, crowd[i].head_b = walk->head_b;
        crowd[i].fps = walk->fps, crowd[i].unit_m = walk->unit_m;
        double um = walk->unit_m;
        gpdm_viz_track_place(&crowd[i], 25.0 * i - 60, (i % 3) * 1.2 / um, (i / 3) * 1.5 / um);
    }
    CHECK(ok, "crowd tracks");
    if (!ok) return;
    /* place keeps the first root and rotates about it */
    CHECK_CLOSE(crowd[0].pos[0], walk->pos[0], 0, 1e-9, "place: first root x kept (no move)");
    char p[4200];
    gpdm_err err;
    gpdm_viz_crowd_opts o;
    gpdm_viz_crowd_opts_init(&o);
    o.width = 480;
    o.height = 320;
    o.title = "crowd";
    snprintf(p, sizeof p, "%s/crowd_3q.png", dir);
    CHECK(gpdm_viz_crowd_write(p, crowd, NC, &o, &err) == GPDM_OK, "crowd 3q: %s", err.msg);
    check_png(p, 480, 320, 0.03, 20);
    img im;
    if (img_load(&im, p)) {
        int ncol = 0;
        for (int c = 0; c < NC; c++) {
            int found = 0;
            for (int y = 0; y < im.h && !found; y++)
                for (int x = 0; x < im.w && !found; x++) found = col_near(&im, x, y, 0, gpdm_viz_palette(c), 3);
            ncol += found;
        }
        CHECK(ncol == NC, "crowd: %d of %d chain colours present", ncol, NC);
        img_free(&im);
    }
    o.view = GPDM_VIEW_TOP;
    o.frame = 100;
    snprintf(p, sizeof p, "%s/crowd_top.png", dir);
    CHECK(gpdm_viz_crowd_write(p, crowd, NC, &o, &err) == GPDM_OK, "crowd top: %s", err.msg);
    check_png(p, 480, 320, 0.03, 20);
    for (int i = 0; i < NC; i++) gpdm_viz_track_free(&crowd[i]);
}

static void test_video(const char *dir, const gpdm_viz_track *walk)
{
    char p[4200], ff[4096];
    gpdm_err err;
    gpdm_viz_anim_opts o;
    gpdm_viz_anim_opts_init(&o);
    o.width = 160;
    o.height = 120;
    o.every = 20;
    snprintf(p, sizeof p, "%s/walk.mp4", dir);
    /* no ffmpeg: a clear UNSUPPORTED and nothing written */
    setenv("GPDM_FFMPEG", "/nonexistent/ffmpeg", 1);
    int rc = gpdm_viz_anim_motions(p, walk, 1, &o, &err);
    CHECK(rc == GPDM_ERR_UNSUPPORTED && strstr(err.msg, "ffmpeg") && !exists(p),
          "missing ffmpeg: UNSUPPORTED (%s)", err.msg);
    /* an ffmpeg that fails: error, no output, no temp files */
    if (access("/bin/false", X_OK) == 0) {
        setenv("GPDM_FFMPEG", "/bin/false", 1);
        gpdm_err_clear(&err);
        rc = gpdm_viz_anim_motions(p, walk, 1, &o, &err);
        CHECK(rc == GPDM_ERR_IO && !exists(p) && no_temp_left(dir), "failing ffmpeg: IO error, nothing left (%s)",
              err.msg);
    }
    unsetenv("GPDM_FFMPEG");
    if (!gpdm_viz_ffmpeg_find(ff, sizeof ff)) {
        printf("SKIP: no ffmpeg, MP4 output not checked\n");
        return;
    }
    gpdm_err_clear(&err);
    rc = gpdm_viz_anim_motions(p, walk, 1, &o, &err);
    CHECK(rc == GPDM_OK, "mp4: %s", err.msg);
    size_t len = 0;
    char *buf = test_read_file(p, &len);
    CHECK(buf && len > 1000 && !memcmp(buf + 4, "ftyp", 4), "mp4 starts with an ftyp box (%zu bytes)", len);
    free(buf);
    CHECK(no_temp_left(dir), "no temp files after the mp4");
    /* side by side and crowd */
    gpdm_viz_track two[2] = {*walk, *walk};
    two[1].color = 1;
    snprintf(p, sizeof p, "%s/two.mp4", dir);
    o.width = 320;
    CHECK(gpdm_viz_anim_motions(p, two, 2, &o, &err) == GPDM_OK && exists(p), "side by side mp4: %s", err.msg);
    snprintf(p, sizeof p, "%s/crowd.mp4", dir);
    o.max_frames = 8;
    CHECK(gpdm_viz_anim_crowd(p, two, 2, &o, &err) == GPDM_OK && exists(p), "crowd mp4: %s", err.msg);
    snprintf(p, sizeof p, "%s/odd.mp4", dir);
    gpdm_viz_video v;
    CHECK(gpdm_viz_video_open(&v, p, 161, 120, 30, &err) == GPDM_ERR_INVALID, "odd width refused");
}

/* href="..." and src="..." values of an HTML text */
static int check_links(const char *html, const char *page_dir, int *nlinks)
{
    int ok = 1;
    *nlinks = 0;
    const char *attrs[2] = {"href=\"", "src=\""};
    for (int a = 0; a < 2; a++)
        for (const char *p = strstr(html, attrs[a]); p; p = strstr(p + 1, attrs[a])) {
            const char *v = p + strlen(attrs[a]), *e = strchr(v, '"');
            if (!e) return 0;
            char url[2048], dec[2048];
            snprintf(url, sizeof url, "%.*s", (int)(e - v), v);
            size_t o = 0;
            for (size_t i = 0; url[i] && o + 1 < sizeof dec; i++) {
                unsigned hx;
                if (url[i] == '%' && sscanf(url + i + 1, "%2x", &hx) == 1) dec[o++] = (char)hx, i += 2;
                else dec[o++] = url[i];
            }
            dec[o] = '\0';
            char full[4300];
            snprintf(full, sizeof full, "%s/%s", page_dir, dec);
            ok &= CHECK(dec[0] != '/' && !strstr(dec, "://"), "link '%s' is relative", url);
            ok &= CHECK(exists(full), "link '%s' resolves (%s)", url, full);
            (*nlinks)++;
        }
    return ok;
}

static void test_report(const char *dir)
{
    char run[4200], p[4400], cmd[9000];
    snprintf(run, sizeof run, "%s/run", dir);
    int cl = snprintf(cmd, sizeof cmd,
             "mkdir -p '%s/sub' '%s/elsewhere' && cp '%s/learn.png' '%s/a.png' && cp '%s/learn.png' "
             "'%s/my pic.png' && cp '%s/overlay.svg' '%s/sub/b.svg' && echo hi > '%s/notes.txt' && "
             "echo x > '%s/.hidden' && echo x > '%s/c.png.tmp.77'",
             run, dir, dir, run, dir, run, dir, run, run, run, run);
    CHECK(cl < (int)sizeof cmd && system(cmd) == 0, "report fixture");
    snprintf(p, sizeof p, "%s/summary.json", run);
    const char *js = "{\"objective\": -1234.5678, \"iterations\": 200, \"converged\": true,\n"
                     " \"name\": \"walk <07_01>\", \"hyper\": {\"a\": [1, 2.5, 0.01, 3], \"b\": {\"x\": 1}},\n"
                     " \"trace\": [1,2,3,4,5,6,7,8,9,10,11]}\n";
    test_write_file(p, js, strlen(js));
    snprintf(p, sizeof p, "%s/bad.json", run);
    test_write_file(p, "{\"a\": ", 6);
    gpdm_err err;
    CHECK(gpdm_viz_report_write(run, NULL, "Run", &err) == GPDM_OK, "report: %s", err.msg);
    snprintf(p, sizeof p, "%s/index.html", run);
    char *html = test_read_file(p, NULL);
    if (CHECK(html != NULL, "index.html written")) {
        int n;
        check_links(html, run, &n);
        CHECK(n >= 8, "report has %d links", n);
        CHECK(!strstr(html, "http"), "no http in the report");
        CHECK(strstr(html, "my%20pic.png") != NULL, "space percent-encoded");
        CHECK(strstr(html, "sub/b.svg") != NULL, "subfolder picture listed");
        CHECK(strstr(html, "-1234.5678") && strstr(html, "hyper.a") && !strstr(html, "<th>hyper.b.x"),
              "key numbers shown");
        CHECK(strstr(html, "walk &lt;07_01&gt;") != NULL, "text escaped");
        CHECK(!strstr(html, ".hidden") && !strstr(html, ".tmp.77"), "hidden and temp files skipped");
        CHECK(strstr(html, "not valid JSON") != NULL, "bad JSON shown as text");
        CHECK(!strstr(html, "index.html"), "the page does not list itself");
    }
    free(html);
    /* a page in another folder links back with ../ */
    snprintf(p, sizeof p, "%s/elsewhere/page.html", dir);
    CHECK(gpdm_viz_report_write(run, p, NULL, &err) == GPDM_OK, "report elsewhere: %s", err.msg);
    html = test_read_file(p, NULL);
    if (html) {
        char pd[4300];
        snprintf(pd, sizeof pd, "%s/elsewhere", dir);
        int n;
        check_links(html, pd, &n);
        CHECK(n >= 8 && strstr(html, "../run/a.png"), "links from elsewhere (%d)", n);
    }
    free(html);
    snprintf(p, sizeof p, "%s/nope", dir);
    CHECK(gpdm_viz_report_write(p, NULL, NULL, &err) == GPDM_ERR_IO, "missing run folder refused");
    snprintf(p, sizeof p, "%s/page.png", dir);
    CHECK(gpdm_viz_report_write(run, p, NULL, &err) == GPDM_ERR_INVALID && !exists(p), "non-html output refused");
}

int main(void)
{
    const char *dir = test_tmpdir();
    printf("pictures in %s\n", dir);
    test_camera();
    test_stick_pixels(dir);
    test_plots(dir);
    test_latent(dir);
    gpdm_viz_track walk = {0}, walk2 = {0};
    if (!exists(test_data("cmu/07.asf"))) {
        printf("SKIP: no mocap data; filmstrip, crowd, video and report parts not run\n");
        return test_summary();
    }
    if (CHECK(load_walk(&walk, "cmu/07_01.amc") == GPDM_OK && load_walk(&walk2, "cmu/07_02.amc") == GPDM_OK,
              "load walks")) {
        test_filmstrip(dir, &walk, &walk2);
        test_crowd(dir, &walk);
        test_video(dir, &walk);
        test_report(dir);
    }
    gpdm_viz_track_free(&walk);
    gpdm_viz_track_free(&walk2);
    return test_summary();
}
