/* viz_common: palette, output canvases (PNG/SVG through gpdm_afile) and text helpers
 * shared by the viz_* renderers. */
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include <cairo-svg.h>

#include "viz/viz.h"

/* Tableau 10 (qualitative, distinguishable, print-friendly). */
static const unsigned palette_hex[GPDM_VIZ_PALETTE_SIZE] = {
    0x4e79a7, 0xf28e2b, 0xe15759, 0x76b7b2, 0x59a14f,
    0xedc948, 0xb07aa1, 0xff9da7, 0x9c755f, 0xbab0ac,
};

static gpdm_viz_rgb from_hex(unsigned h)
{
    gpdm_viz_rgb c = {((h >> 16) & 255) / 255.0, ((h >> 8) & 255) / 255.0, (h & 255) / 255.0};
    return c;
}

gpdm_viz_rgb gpdm_viz_palette(int i)
{
    if (i < 0) return from_hex(0x3b3f46); /* training clip: dark slate */
    return from_hex(palette_hex[i % GPDM_VIZ_PALETTE_SIZE]);
}

int gpdm_viz_color_index(int color, int pos)
{
    if (color == GPDM_VIZ_COLOR_AUTO || color < GPDM_VIZ_COLOR_AUTO) return pos < 0 ? 0 : pos;
    return color;
}

gpdm_viz_rgb gpdm_viz_background(void) { return from_hex(0xf7f6f2); }

gpdm_viz_rgb gpdm_viz_mix(gpdm_viz_rgb a, gpdm_viz_rgb b, double t)
{
    gpdm_viz_rgb c = {a.r + (b.r - a.r) * t, a.g + (b.g - a.g) * t, a.b + (b.b - a.b) * t};
    return c;
}

gpdm_viz_rgb gpdm_viz_joint_color(gpdm_viz_rgb bone)
{
    gpdm_viz_rgb black = {0, 0, 0};
    return gpdm_viz_mix(bone, black, 0.45);
}

gpdm_viz_format gpdm_viz_format_of(const char *path)
{
    const char *dot = path ? strrchr(path, '.') : NULL;
    if (!dot || strchr(dot, '/')) return GPDM_VIZ_FMT_UNKNOWN;
    char ext[8] = {0};
    size_t n = strlen(dot + 1);
    if (n == 0 || n >= sizeof ext) return GPDM_VIZ_FMT_UNKNOWN;
    for (size_t i = 0; i < n; i++) ext[i] = (char)tolower((unsigned char)dot[1 + i]);
    if (!strcmp(ext, "png")) return GPDM_VIZ_FMT_PNG;
    if (!strcmp(ext, "svg")) return GPDM_VIZ_FMT_SVG;
    if (!strcmp(ext, "mp4")) return GPDM_VIZ_FMT_MP4;
    return GPDM_VIZ_FMT_UNKNOWN;
}

static cairo_status_t write_fp(void *closure, const unsigned char *data, unsigned int len)
{
    FILE *fp = closure;
    return fwrite(data, 1, len, fp) == len ? CAIRO_STATUS_SUCCESS : CAIRO_STATUS_WRITE_ERROR;
}

int gpdm_viz_canvas_open(gpdm_viz_canvas *c, const char *path, int width, int height,
                         gpdm_err *err)
{
    memset(c, 0, sizeof *c);
    c->fmt = gpdm_viz_format_of(path);
    if (c->fmt != GPDM_VIZ_FMT_PNG && c->fmt != GPDM_VIZ_FMT_SVG)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: unknown picture type (expected .png or .svg)",
                            path);
    if (width < 1 || height < 1 || width > 16384 || height > 16384)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: picture size %dx%d out of range (1..16384)",
                            path, width, height);
    int rc = gpdm_afile_open(&c->af, path, err);
    if (rc) return rc;
    c->width = width;
    c->height = height;
    if (c->fmt == GPDM_VIZ_FMT_PNG)
        c->surf = cairo_image_surface_create(CAIRO_FORMAT_ARGB32, width, height);
    else
        c->surf = cairo_svg_surface_create_for_stream(write_fp, c->af.fp, width, height);
    if (cairo_surface_status(c->surf) != CAIRO_STATUS_SUCCESS) {
        const char *why = cairo_status_to_string(cairo_surface_status(c->surf));
        gpdm_viz_canvas_abort(c);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: cannot create a %dx%d surface: %s", path,
                            width, height, why);
    }
    c->cr = cairo_create(c->surf);
    gpdm_viz_rgb bg = gpdm_viz_background();
    cairo_set_source_rgb(c->cr, bg.r, bg.g, bg.b);
    cairo_paint(c->cr);
    return GPDM_OK;
}

int gpdm_viz_canvas_commit(gpdm_viz_canvas *c, gpdm_err *err)
{
    if (!c->surf) return gpdm_err_set(err, GPDM_ERR_INVALID, "viz canvas: not open");
    cairo_status_t st = c->cr ? cairo_status(c->cr) : CAIRO_STATUS_SUCCESS;
    if (c->cr) cairo_destroy(c->cr);
    c->cr = NULL;
    if (st == CAIRO_STATUS_SUCCESS) {
        if (c->fmt == GPDM_VIZ_FMT_PNG)
            st = cairo_surface_write_to_png_stream(c->surf, write_fp, c->af.fp);
        else {
            cairo_surface_finish(c->surf);
            st = cairo_surface_status(c->surf);
        }
    }
    cairo_surface_destroy(c->surf);
    c->surf = NULL;
    if (st != CAIRO_STATUS_SUCCESS) {
        char p[4096];
        snprintf(p, sizeof p, "%s", c->af.path);
        gpdm_afile_abort(&c->af);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot write picture: %s", p,
                            cairo_status_to_string(st));
    }
    return gpdm_afile_commit(&c->af, err);
}

void gpdm_viz_canvas_abort(gpdm_viz_canvas *c)
{
    if (c->cr) cairo_destroy(c->cr);
    c->cr = NULL;
    if (c->surf) {
        /* an SVG surface writes its remains into the temp file, which is removed next */
        cairo_surface_destroy(c->surf);
    }
    c->surf = NULL;
    gpdm_afile_abort(&c->af);
}

void gpdm_viz_text(cairo_t *cr, double x, double y, double size, int bold, double align,
                   gpdm_viz_rgb col, const char *s)
{
    if (!s || !*s) return;
    cairo_save(cr);
    cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL,
                           bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
    cairo_set_font_size(cr, size);
    cairo_text_extents_t ext;
    cairo_text_extents(cr, s, &ext);
    cairo_move_to(cr, x - align * ext.x_advance, y);
    cairo_set_source_rgb(cr, col.r, col.g, col.b);
    cairo_show_text(cr, s);
    cairo_restore(cr);
}

double gpdm_viz_text_width(double size, int bold, const char *s)
{
    if (!s || !*s) return 0;
    cairo_surface_t *surf = cairo_image_surface_create(CAIRO_FORMAT_ARGB32, 1, 1);
    cairo_t *cr = cairo_create(surf);
    cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL,
                           bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
    cairo_set_font_size(cr, size);
    cairo_text_extents_t ext;
    cairo_text_extents(cr, s, &ext);
    cairo_destroy(cr);
    cairo_surface_destroy(surf);
    return ext.x_advance;
}
