/* viz_camera: projection of world points (y up, floor x-z) to pixels - orthographic side,
 * front and top views and a three-quarter view (orthographic or perspective) - and
 * auto-framing of a set of points into a pixel rectangle. */
#include <math.h>
#include <string.h>
#include <strings.h>

#include "viz/viz.h"

static const double PI = 3.14159265358979323846;

int gpdm_viz_view_parse(const char *s, gpdm_viz_view *out)
{
    if (!s) return 0;
    if (!strcasecmp(s, "side")) *out = GPDM_VIEW_SIDE;
    else if (!strcasecmp(s, "front")) *out = GPDM_VIEW_FRONT;
    else if (!strcasecmp(s, "top")) *out = GPDM_VIEW_TOP;
    else if (!strcasecmp(s, "three-quarter") || !strcasecmp(s, "3q") ||
             !strcasecmp(s, "three_quarter") || !strcasecmp(s, "threequarter"))
        *out = GPDM_VIEW_THREE_QUARTER;
    else return 0;
    return 1;
}

const char *gpdm_viz_view_name(gpdm_viz_view v)
{
    switch (v) {
    case GPDM_VIEW_SIDE: return "side";
    case GPDM_VIEW_FRONT: return "front";
    case GPDM_VIEW_TOP: return "top";
    case GPDM_VIEW_THREE_QUARTER: return "three-quarter";
    }
    return "?";
}

static void set3(double *d, double x, double y, double z)
{
    d[0] = x;
    d[1] = y;
    d[2] = z;
}

static void cross(const double a[3], const double b[3], double out[3])
{
    double o[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    memcpy(out, o, sizeof o);
}

static void normalise(double a[3])
{
    double n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    if (n > 0) a[0] /= n, a[1] /= n, a[2] /= n;
}

/* rotation about +y by yaw: (x, z) -> (x cos + z sin, -x sin + z cos); +z -> (sin, 0, cos) */
static void yaw_rot(double a[3], double yaw)
{
    double c = cos(yaw), s = sin(yaw);
    double x = a[0] * c + a[2] * s, z = -a[0] * s + a[2] * c;
    a[0] = x;
    a[2] = z;
}

void gpdm_viz_camera_init(gpdm_viz_camera *cam, gpdm_viz_view view, double yaw_deg,
                          int perspective, int width, int height)
{
    memset(cam, 0, sizeof *cam);
    cam->view = view;
    double up[3] = {0, 1, 0};
    /* "travel direction" is +z before the yaw */
    switch (view) {
    case GPDM_VIEW_SIDE: /* viewer at -x (the walker's left when walking +z): +z goes right */
        set3(cam->w, -1, 0, 0);
        break;
    case GPDM_VIEW_FRONT: /* viewer ahead of the walker, at +z */
        set3(cam->w, 0, 0, 1);
        break;
    case GPDM_VIEW_TOP:
        set3(cam->w, 0, 1, 0);
        set3(cam->u, 0, 0, 1); /* travel goes right */
        break;
    case GPDM_VIEW_THREE_QUARTER: {
        double el = 25.0 * PI / 180.0, az = 40.0 * PI / 180.0; /* az from the side view */
        set3(cam->w, -cos(el) * cos(az), sin(el), cos(el) * sin(az));
        break;
    }
    }
    if (view != GPDM_VIEW_TOP) {
        cross(up, cam->w, cam->u);
        normalise(cam->u);
    }
    cross(cam->w, cam->u, cam->v);
    normalise(cam->v);
    double yaw = yaw_deg * PI / 180.0;
    if (isfinite(yaw) && yaw != 0) {
        yaw_rot(cam->u, yaw);
        yaw_rot(cam->v, yaw);
        yaw_rot(cam->w, yaw);
    }
    cam->dist = 0;
    cam->scale = 1;
    cam->width = width;
    cam->height = height;
    cam->cx = width * 0.5;
    cam->cy = height * 0.5;
    /* a positive placeholder distance marks perspective until fit sets the real one */
    if (perspective && view == GPDM_VIEW_THREE_QUARTER) cam->dist = 1e9;
}

double gpdm_viz_travel_yaw(const double *pts, int n, int stride_pts, double min_travel)
{
    if (!pts || n < 2) return 0;
    if (stride_pts < 1) stride_pts = 1;
    const double *a = pts, *b = pts + (size_t)(n - 1) * 3 * (size_t)stride_pts;
    double dx = b[0] - a[0], dz = b[2] - a[2];
    if (!isfinite(dx) || !isfinite(dz) || sqrt(dx * dx + dz * dz) < min_travel) return 0;
    return atan2(dx, dz) * 180.0 / PI;
}

static void cam_coords(const gpdm_viz_camera *cam, const double p[3], double out[3])
{
    double d[3] = {p[0] - cam->target[0], p[1] - cam->target[1], p[2] - cam->target[2]};
    out[0] = cam->u[0] * d[0] + cam->u[1] * d[1] + cam->u[2] * d[2];
    out[1] = cam->v[0] * d[0] + cam->v[1] * d[1] + cam->v[2] * d[2];
    out[2] = cam->w[0] * d[0] + cam->w[1] * d[1] + cam->w[2] * d[2];
}

int gpdm_viz_camera_project(const gpdm_viz_camera *cam, const double p[3], double *px,
                            double *py, double *depth)
{
    double c[3];
    cam_coords(cam, p, c);
    double f = 1;
    if (cam->dist > 0) {
        double den = cam->dist - c[2];
        if (!(den > 1e-9 * cam->dist)) return 0;
        f = cam->dist / den;
    }
    *px = cam->cx + cam->scale * f * c[0];
    *py = cam->cy - cam->scale * f * c[1];
    if (depth) *depth = -c[2];
    return 1;
}

int gpdm_viz_camera_fit(gpdm_viz_camera *cam, const double *pts, size_t npts, double x0,
                        double y0, double w, double h, double margin)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    size_t nok = 0;
    for (size_t i = 0; i < npts; i++) {
        const double *p = pts + 3 * i;
        if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2])) continue;
        for (int k = 0; k < 3; k++) {
            if (p[k] < lo[k]) lo[k] = p[k];
            if (p[k] > hi[k]) hi[k] = p[k];
        }
        nok++;
    }
    double aw = w - 2 * margin, ah = h - 2 * margin;
    if (!nok || !(aw > 0) || !(ah > 0)) return GPDM_ERR_INVALID;
    double diag = 0;
    for (int k = 0; k < 3; k++) {
        cam->target[k] = 0.5 * (lo[k] + hi[k]);
        diag += (hi[k] - lo[k]) * (hi[k] - lo[k]);
    }
    diag = sqrt(diag);
    if (!(diag > 0)) diag = 1;
    if (cam->dist > 0) cam->dist = 3 * diag;
    /* project at scale 1 around (0, 0), then fit the projected box */
    cam->scale = 1;
    cam->cx = cam->cy = 0;
    double a0 = INFINITY, a1 = -INFINITY, b0 = INFINITY, b1 = -INFINITY;
    for (size_t i = 0; i < npts; i++) {
        const double *p = pts + 3 * i;
        double x, y;
        if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2])) continue;
        if (!gpdm_viz_camera_project(cam, p, &x, &y, NULL)) continue;
        if (x < a0) a0 = x;
        if (x > a1) a1 = x;
        if (y < b0) b0 = y;
        if (y > b1) b1 = y;
    }
    if (!(a1 >= a0)) return GPDM_ERR_INVALID;
    double ew = a1 - a0, eh = b1 - b0;
    double s = INFINITY;
    if (ew > 0) s = aw / ew;
    if (eh > 0 && ah / eh < s) s = ah / eh;
    if (!isfinite(s)) s = 1; /* a single point */
    cam->scale = s;
    cam->cx = x0 + w * 0.5 - s * 0.5 * (a0 + a1);
    cam->cy = y0 + h * 0.5 - s * 0.5 * (b0 + b1);
    return GPDM_OK;
}
