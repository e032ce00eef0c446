/* test_crowd: crowd placement (crowd.h) and the crowd scene.
 *  - placement on synthetic root paths: every layout's geometry (grid rows/columns, line,
 *    circle chord = spacing, random points >= spacing apart), the minimum distance for every
 *    pair at every frame checked by an independent brute force (rotation via gpdm_rot_axis),
 *    converging paths that need re-placements, offsets in range and varied, determinism
 *    (same seed -> same placement, another seed -> another), an impossible request failing
 *    with one clear line, bad options;
 *  - quaternions of the glTF writer: q -> matrix gives R back, continuity of signs;
 *  - the whole pipeline on a small model learned here from 07_01 (subsample 4): build, write,
 *    previews; then every written BVH is READ BACK, its root FK'd at every frame, and every
 *    pair of agents checked at every frame against the minimum distance; frame 0 roots at
 *    the placement's points; pictures exist, have their size and are not blank.
 * GPDM_TEST_QUICK=1 shrinks the model, agents and iterations (sanitizer runs). */
#include <cairo.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "crowd/crowd.h"
#include "model/learn.h"
#include "mocap/mocap_bvh.h"
#include "model/model_io.h"
#include "crowd/scene_gltf.h"
#include "test_util.h"
#include "viz/viz.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static int quick;

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* ---- synthetic paths --------------------------------------------------------------------- */

/* n paths of len frames: agent i walks at speed v_i (m/frame) along yaw0 with a sideways
 * sway of amplitude sway; speeds vary per agent. */
static double *make_paths(int n, int len, double yaw0_deg, double v, double sway, uint64_t seed)
{
    double *xz = malloc(sizeof(double) * 2 * (size_t)n * len);
    uint64_t st = seed;
    double a = yaw0_deg * M_PI / 180;
    for (int i = 0; i < n; i++) {
        double vi = v * (1 + 0.1 * test_urand(&st)), ph = 3 * test_urand(&st);
        for (int f = 0; f < len; f++) {
            double fwd = vi * f, side = sway * sin(0.2 * f + ph);
            /* forward (sin a, cos a), side (cos a, -sin a) */
            xz[((size_t)i * len + f) * 2] = fwd * sin(a) + side * cos(a);
            xz[((size_t)i * len + f) * 2 + 1] = fwd * cos(a) - side * sin(a);
        }
    }
    return xz;
}

/* independent world position: R = gpdm_rot_axis(1, h) applied to (dx, 0, dz) */
static void world_ref(const gpdm_crowd_paths *p, const gpdm_crowd_agent *a, int i, int t, double *x,
                      double *z)
{
    double R[9];
    gpdm_rot_axis(1, a->heading_deg, R);
    const double *r0 = p->xz + ((size_t)i * p->len + a->offset) * 2, *r = r0 + 2 * t;
    double v[3] = {r[0] - r0[0], 0, r[1] - r0[1]};
    *x = a->x + R[0] * v[0] + R[1] * v[1] + R[2] * v[2];
    *z = a->z + R[6] * v[0] + R[7] * v[1] + R[8] * v[2];
}

/* brute-force smallest distance over all pairs and frames */
static double brute_min(const gpdm_crowd_paths *p, const gpdm_crowd_placement *pl)
{
    double best = INFINITY;
    for (int i = 0; i < p->n; i++)
        for (int j = i + 1; j < p->n; j++)
            for (int t = 0; t < p->T; t++) {
                double xi, zi, xj, zj;
                world_ref(p, &pl->agent[i], i, t, &xi, &zi);
                world_ref(p, &pl->agent[j], j, t, &xj, &zj);
                double d = hypot(xi - xj, zi - zj);
                if (d < best) best = d;
            }
    return best;
}

static void test_layouts(void)
{
    gpdm_err err;
    const int n = 7, T = 5, len = 5;
    double *xz = calloc(2 * (size_t)n * len, sizeof(double)); /* standing still */
    gpdm_crowd_paths p = {n, T, len, xz};
    gpdm_crowd_place_opts o;
    gpdm_crowd_placement pl;
    memset(&pl, 0, sizeof pl);
    for (int L = 0; L < 4; L++) {
        gpdm_crowd_place_opts_init(&o);
        o.layout = (gpdm_crowd_layout)L;
        o.heading_jitter = 0;
        o.spacing = 2;
        o.min_dist = 1.5;
        gpdm_err_clear(&err);
        int rc = gpdm_crowd_place(&p, &o, &pl, &err);
        if (!CHECK(rc == 0, "layout %s: %s", gpdm_crowd_layout_name(o.layout), err.msg)) continue;
        CHECK(pl.spacing == 2 && pl.replaced == 0 && pl.grows == 0,
              "layout %s: placed without re-placement (spacing %g, %d)",
              gpdm_crowd_layout_name(o.layout), pl.spacing, pl.replaced);
        /* nearest neighbour of every agent at the spacing (grid/line/circle), >= (random) */
        double dmin = INFINITY, cx = 0, cz = 0;
        for (int i = 0; i < n; i++) {
            cx += pl.agent[i].x / n, cz += pl.agent[i].z / n;
            for (int j = i + 1; j < n; j++)
                dmin =
                    fmin(dmin, hypot(pl.agent[i].x - pl.agent[j].x, pl.agent[i].z - pl.agent[j].z));
        }
        if (L == GPDM_CROWD_RANDOM)
            CHECK(dmin >= 2 - 1e-12, "random: points %g apart (>= spacing 2)", dmin);
        else
            CHECK_CLOSE(dmin, 2, 1e-12, 1e-12, "nearest neighbour = spacing");
        CHECK_CLOSE(pl.closest, dmin, 1e-12, 1e-12,
                    "closest of standing agents = nearest layout pair");
        if (L != GPDM_CROWD_RANDOM) {
            CHECK(fabs(cx) < 1e-9 && fabs(cz) < 1e-9 + (L == GPDM_CROWD_GRID ? 2.0 : 0),
                  "layout %s centred (%g %g)", gpdm_crowd_layout_name(o.layout), cx, cz);
        }
        if (L == GPDM_CROWD_GRID) {
            /* 3 columns: agents 0..2 row 0 (front, largest z), 6 alone in row 2, centred */
            CHECK(pl.agent[0].z == pl.agent[2].z && pl.agent[0].z > pl.agent[3].z,
                  "grid rows: row 0 in front");
            CHECK(pl.agent[6].x == 0, "grid: last partial row centred (x %g)", pl.agent[6].x);
            for (int i = 0; i < n; i++)
                CHECK(pl.agent[i].heading_deg == 0, "grid heading 0");
        }
        if (L == GPDM_CROWD_CIRCLE) {
            double R = hypot(pl.agent[0].x, pl.agent[0].z);
            CHECK_CLOSE(R, 2 / (2 * sin(M_PI / n)), 1e-12, 1e-12, "circle radius from the chord");
            /* heading along the counter-clockwise tangent: yaw of (-sin th, cos th) */
            for (int i = 0; i < n; i++) {
                double th = atan2(pl.agent[i].z, pl.agent[i].x);
                double h = pl.agent[i].heading_deg * M_PI / 180;
                CHECK(fabs(sin(h) - -sin(th)) < 1e-9 && fabs(cos(h) - cos(th)) < 1e-9,
                      "circle agent %d faces along the circle", i);
            }
        }
    }
    /* one agent: nothing to check, closest INF */
    gpdm_crowd_paths p1 = {1, T, len, xz};
    gpdm_crowd_place_opts_init(&o);
    CHECK(gpdm_crowd_place(&p1, &o, &pl, &err) == 0 && pl.n == 1 && isinf(pl.closest) &&
              pl.closest_a == -1,
          "one agent");
    gpdm_crowd_placement_free(&pl);
    gpdm_crowd_placement_free(&pl); /* idempotent */
    free(xz);
}

static void test_guarantee(void)
{
    gpdm_err err;
    /* 36 walkers, 150 frames of 1.4 m/s at 30 fps with sway, wide heading jitter: the paths
     * converge; re-placement must resolve every pair, for every layout */
    const int n = 36, T = 150, off = 20, len = T + off;
    double *xz = make_paths(n, len, 30, 1.4 / 30, 0.05, 11);
    gpdm_crowd_paths p = {n, T, len, xz};
    gpdm_crowd_placement pl, pl2;
    memset(&pl, 0, sizeof pl);
    memset(&pl2, 0, sizeof pl2);
    int total_replaced = 0;
    for (int L = 0; L < 4; L++) {
        gpdm_crowd_place_opts o;
        gpdm_crowd_place_opts_init(&o);
        o.layout = (gpdm_crowd_layout)L;
        o.heading_jitter = 25;
        o.spacing = 1.5;
        o.min_dist = 0.9;
        o.travel_yaw = 30;
        o.max_offset = off;
        o.seed = 5;
        gpdm_err_clear(&err);
        int rc = gpdm_crowd_place(&p, &o, &pl, &err);
        if (!CHECK(rc == 0, "%s: %s", gpdm_crowd_layout_name(o.layout), err.msg)) continue;
        double bm = brute_min(&p, &pl);
        CHECK(bm >= 0.9, "%s: every pair at every frame >= 0.9 m (brute force %g)",
              gpdm_crowd_layout_name(o.layout), bm);
        CHECK_CLOSE(pl.closest, bm, 1e-9, 1e-12, "reported closest = brute force");
        total_replaced += pl.replaced;
        int omin = off, omax = 0;
        for (int i = 0; i < n; i++) {
            omin = pl.agent[i].offset < omin ? pl.agent[i].offset : omin;
            omax = pl.agent[i].offset > omax ? pl.agent[i].offset : omax;
            double x, z;
            world_ref(&p, &pl.agent[i], i, 0, &x, &z);
            if (!CHECK(x == pl.agent[i].x && z == pl.agent[i].z, "frame 0 at the placed point"))
                break;
        }
        CHECK(omin >= 0 && omax <= off && omax > omin, "offsets in 0..%d and varied (%d..%d)", off,
              omin, omax);
        printf("layout %-6s: spacing %.3g m, %d rounds, %d re-placements, %d growths, closest "
               "%.3f m\n",
               gpdm_crowd_layout_name(o.layout), pl.spacing, pl.rounds, pl.replaced, pl.grows,
               pl.closest);
        /* determinism */
        rc = gpdm_crowd_place(&p, &o, &pl2, &err);
        int same = rc == 0;
        for (int i = 0; same && i < n; i++)
            same = !memcmp(&pl.agent[i], &pl2.agent[i], sizeof pl.agent[i]);
        CHECK(same, "%s: same seed, same placement", gpdm_crowd_layout_name(o.layout));
        o.seed = 6;
        rc = gpdm_crowd_place(&p, &o, &pl2, &err);
        int differ = 0;
        for (int i = 0; rc == 0 && i < n; i++)
            differ |= pl.agent[i].heading_deg != pl2.agent[i].heading_deg;
        CHECK(rc == 0 && differ, "%s: another seed, other headings",
              gpdm_crowd_layout_name(o.layout));
    }
    CHECK(total_replaced > 0, "converging paths needed re-placements (%d)", total_replaced);

    /* impossible: no growth, no rounds, neighbours closer than allowed */
    gpdm_crowd_place_opts o;
    gpdm_crowd_place_opts_init(&o);
    o.spacing = 1;
    o.min_dist = 2;
    o.max_grow = 0;
    o.max_rounds = 3;
    o.heading_jitter = 0;
    gpdm_err_clear(&err);
    int rc = gpdm_crowd_place(&p, &o, &pl, &err);
    CHECK(rc == GPDM_ERR_NUMERIC && strstr(err.msg, "cannot keep") && !strchr(err.msg, '\n') &&
              pl.agent == NULL && pl.closest < 2,
          "impossible placement fails with one line: %s", err.msg);
    /* spacing growth resolves it when allowed */
    o.max_grow = 12;
    rc = gpdm_crowd_place(&p, &o, &pl, &err);
    CHECK(rc == 0 && pl.grows > 0 && pl.spacing > 1 && brute_min(&p, &pl) >= 2,
          "growing spacing resolves it (spacing %g, %d growths)", pl.spacing, pl.grows);
    /* bad options */
    gpdm_crowd_place_opts_init(&o);
    o.spacing = 0;
    CHECK(gpdm_crowd_place(&p, &o, &pl, &err) == GPDM_ERR_INVALID, "spacing 0 refused");
    gpdm_crowd_place_opts_init(&o);
    o.heading_jitter = 200;
    CHECK(gpdm_crowd_place(&p, &o, &pl, &err) == GPDM_ERR_INVALID, "jitter 200 refused");
    gpdm_crowd_place_opts_init(&o);
    o.max_offset = off + 1;
    CHECK(gpdm_crowd_place(&p, &o, &pl, &err) == GPDM_ERR_INVALID, "offset past the path refused");
    xz[17] = NAN;
    gpdm_crowd_place_opts_init(&o);
    CHECK(gpdm_crowd_place(&p, &o, &pl, &err) == GPDM_ERR_INVALID, "non-finite path refused: %s",
          err.msg);
    gpdm_crowd_placement_free(&pl);
    gpdm_crowd_placement_free(&pl2);
    free(xz);

    /* gpdm_crowd_min_distance on a known case */
    double W[3 * 2 * 2] = {0, 0, 0, 1, 3, 0, 3, 1, 0, 5, 1.5, 1.2};
    int a, b, f;
    double d = gpdm_crowd_min_distance(W, 3, 2, &a, &b, &f);
    CHECK_CLOSE(d, hypot(1.5, 0.2), 1e-15, 0, "min distance of 3 paths");
    CHECK(a == 0 && b == 2 && f == 1, "closest pair 0-2 at frame 1 (%d %d %d)", a, b, f);
}

static void test_quat(void)
{
    uint64_t st = 3;
    double prev[4], maxerr = 0;
    int cont = 1;
    for (int k = 0; k < 2000; k++) {
        double deg[3];
        if (k < 1000)
            for (int i = 0; i < 3; i++)
                deg[i] = 180 * test_urand(&st);
        else /* a smooth path through all branches of the conversion */
            deg[0] = 0.9 * k, deg[1] = 0.37 * k, deg[2] = -0.55 * k;
        double R[9], q[4];
        gpdm_euler_to_mat("ZYX", deg, 0, R);
        gpdm_gltf_quat_from_mat(R, k > 1000 ? prev : NULL, q);
        double x = q[0], y = q[1], z = q[2], w = q[3];
        double Q[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - z * w),     2 * (x * z + y * w),
                       2 * (x * y + z * w),     1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                       2 * (x * z - y * w),     2 * (y * z + x * w),     1 - 2 * (x * x + y * y)};
        for (int i = 0; i < 9; i++)
            maxerr = fmax(maxerr, fabs(Q[i] - R[i]));
        if (k > 1000)
            cont &= prev[0] * q[0] + prev[1] * q[1] + prev[2] * q[2] + prev[3] * q[3] > 0.9;
        memcpy(prev, q, sizeof prev);
    }
    CHECK(maxerr < 1e-12, "quaternion -> matrix gives R back (max error %g)", maxerr);
    CHECK(cont, "quaternion signs continuous along a smooth path");
}

/* ---- the whole pipeline --------------------------------------------------------------- */

static int png_check(const char *path, int minw, int minh)
{
    cairo_surface_t *s = cairo_image_surface_create_from_png(path);
    if (cairo_surface_status(s) != CAIRO_STATUS_SUCCESS) {
        cairo_surface_destroy(s);
        return CHECK(0, "%s: not a readable PNG", path);
    }
    int w = cairo_image_surface_get_width(s), h = cairo_image_surface_get_height(s);
    int stride = cairo_image_surface_get_stride(s);
    const unsigned char *d = cairo_image_surface_get_data(s);
    /* not blank: count pixels that differ from the top-left (background) pixel */
    uint32_t bg;
    memcpy(&bg, d, 4);
    long diff = 0;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            uint32_t px;
            memcpy(&px, d + (size_t)y * stride + 4 * (size_t)x, 4);
            diff += px != bg;
        }
    cairo_surface_destroy(s);
    return CHECK(w >= minw && h >= minh && diff > (long)w * h / 100,
                 "%s: %d x %d (>= %d x %d), %.1f%% drawn", path, w, h, minw, minh,
                 100.0 * diff / ((double)w * h));
}

static void svg_check(const char *path)
{
    size_t len = 0;
    char *t = test_read_file(path, &len);
    int paths = 0;
    for (char *p = t; p && (p = strstr(p, "<path")); p++)
        paths++;
    CHECK(t && len > 2000 && strstr(t, "<svg") && paths > 20, "%s: SVG with %d paths (%zu bytes)",
          path, paths, len);
    free(t);
}

/* progress recorder: the per-chain values each HMC report carries must average to the
 * report's own means (at a mass-window end too, where the step-size search reuses the
 * driver's acceptance buffer) */
typedef struct chain_rec {
    int reports, bad_mean, bad_eps, missing;
} chain_rec;

static int on_chain_progress(void *inst, const gpdm_sample_report *r)
{
    chain_rec *cr = inst;
    if (!strcmp(r->stage, "optimise")) return 0;
    cr->reports++;
    if (r->chains < 1 || !r->chain_accept || !r->chain_eps) {
        cr->missing++;
        return 0;
    }
    double ma = 0, me = 0;
    for (int c = 0; c < r->chains; c++) {
        ma += r->chain_accept[c];
        me += r->chain_eps[c];
        if (!(r->chain_accept[c] >= 0 && r->chain_accept[c] <= 1)) cr->bad_mean++;
    }
    if (fabs(ma / r->chains - r->mean_accept) > 1e-12) cr->bad_mean++;
    if (fabs(me / r->chains - r->eps) > 1e-12 * r->eps) cr->bad_eps++;
    return 0;
}

static void test_pipeline(void)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    const char *tmp = test_tmpdir();
    double t0 = now_s();
    const char *mot[1] = {test_data("cmu/07_01.amc")};
    gpdm_learn_settings ls;
    gpdm_learn_settings_init(&ls);
    ls.subsample = 4;
    ls.max_iter = quick ? 40 : 150;
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_learn_result lr;
    int rc = gpdm_learn_files(test_data("cmu/07.asf"), mot, 1, &ls, 0, NULL, NULL, &m, &lr, &err);
    if (!CHECK(rc == 0, "learn: %s", err.msg)) return;
    char mpath[4200];
    snprintf(mpath, sizeof mpath, "%s/m.gpdm", tmp);
    rc = gpdm_model_io_save(mpath, &m, &err);
    CHECK(rc == 0, "save: %s", err.msg);
    gpdm_skel skel;
    memset(&skel, 0, sizeof skel);
    char used[GPDM_MODEL_PATH_MAX];
    rc = gpdm_sample_load_skeleton(&m, mpath, NULL, &skel, used, &err);
    if (!CHECK(rc == 0, "skeleton: %s", err.msg)) goto out_model;
    printf("model: N %d, %d iterations, %.2f s\n", m.N, lr.iterations, now_s() - t0);

    gpdm_crowd_settings s;
    gpdm_crowd_settings_init(&s);
    s.agents = quick ? 5 : 9;
    s.frames = quick ? 20 : 40;
    s.phase_jitter = 1;
    s.phase_max = 8;
    s.place.layout = GPDM_CROWD_GRID;
    s.place.spacing = 1.0;
    s.place.min_dist = 0.8;
    s.place.heading_jitter = 25;
    s.sample.seed = 3;
    s.sample.warmup = quick ? 8 : 20;
    s.sample.iters = quick ? 3 : 6;
    s.sample.leapfrog = 5;
    s.sample.opt_iters = 30;
    /* the joint energy and every agent's own warm-up (the defaults are markov and pooled:
     * checked below) */
    s.sample.mode = GPDM_DYN_JOINT;
    s.sample.pool = 0;
    chain_rec crec = {0};
    s.sample.progress = on_chain_progress;
    s.sample.progress_inst = &crec;
    gpdm_crowd cr;
    gpdm_crowd_init(&cr);
    t0 = now_s();
    rc = gpdm_crowd_build(&m, &skel, &s, &cr, &err);
    if (!CHECK(rc == 0, "build: %s", err.msg)) goto out_skel;
    printf("crowd: %d agents x %d frames (sampled %d), %.2f s; closest %.3f m, %d re-placements, "
           "spacing %.3g\n",
           cr.n, cr.T, cr.len, now_s() - t0, cr.closest, cr.place.replaced, cr.place.spacing);
    CHECK(cr.len == cr.T + 8 && cr.max_offset == 8, "sampled T + max offset frames (%d)", cr.len);
    CHECK_CLOSE(cr.unit_m, 0.0254 / 0.45, 1e-12, 0, "CMU unit in metres");
    /* (the drift guard's redraw runs report too: a multiple of one run's iterations) */
    printf("pipeline: tau %.4g, %d agents redrawn, %d still beyond %g l (drift max %.3f l)\n",
           cr.tau, cr.redrawn, cr.drifted, s.max_drift, cr.variety.drift_ls_max);
    CHECK(crec.reports > 0 && crec.reports % (s.sample.warmup + s.sample.iters) == 0 &&
              !crec.missing && !crec.bad_mean && !crec.bad_eps,
          "per-chain HMC values in every report (%d reports, %d missing, %d/%d off the means)",
          crec.reports, crec.missing, crec.bad_mean, crec.bad_eps);
    {
        /* per-chain traces, every entry recorded; chains adapt their own step sizes */
        int nan = 0;
        double lo = INFINITY, hi = 0;
        for (size_t k = 0; k < (size_t)cr.n * cr.nwarm; k++)
            nan += !isfinite(cr.warm_accept[k]) || !isfinite(cr.warm_eps[k]);
        for (int i = 0; i < cr.n; i++) {
            double e = cr.warm_eps[(size_t)i * cr.nwarm + cr.nwarm - 1];
            lo = fmin(lo, e);
            hi = fmax(hi, e);
        }
        CHECK(cr.nwarm == s.sample.warmup && !nan && hi > lo,
              "warm-up traces per chain (%d missing; last step sizes %g .. %g)", nan, lo, hi);
    }
    char dir[4200];
    snprintf(dir, sizeof dir, "%s/crowd", tmp);
    rc = gpdm_crowd_write(dir, mpath, used, &m, &s, &cr, &err);
    CHECK(rc == 0, "write: %s", err.msg);

    /* read every BVH back, FK the roots, check every pair at every frame */
    const int n = cr.n, T = cr.T;
    double *W = malloc(sizeof(double) * 2 * (size_t)n * T);
    int read_ok = 1;
    for (int i = 0; i < n && read_ok; i++) {
        char f[64], path[4300];
        gpdm_crowd_agent_file(i, f, sizeof f);
        snprintf(path, sizeof path, "%s/%s", dir, f);
        gpdm_skel bs;
        gpdm_motion bm;
        rc = gpdm_bvh_read(path, &bs, &bm, &err);
        if (!CHECK(rc == 0 && bm.nframes == T, "%s: read back (%s)", path, err.msg)) {
            read_ok = 0;
            break;
        }
        double *pos = malloc(sizeof(double) * 3 * (size_t)bs.njoints);
        double height = 0;
        for (int t = 0; t < T; t++) {
            gpdm_skel_fk(&bs, bm.data + (size_t)t * bm.nchan, pos, NULL);
            W[((size_t)i * T + t) * 2] = pos[0];
            W[((size_t)i * T + t) * 2 + 1] = pos[2];
            if (t == 0) height = pos[1];
        }
        CHECK(height > 0.7 && height < 1.2, "agent %d: hip %.3f m above the floor (metres)", i,
              height);
        CHECK(fabs(W[(size_t)i * T * 2] - cr.place.agent[i].x) < 1e-9 &&
                  fabs(W[(size_t)i * T * 2 + 1] - cr.place.agent[i].z) < 1e-9,
              "agent %d: frame 0 root at its placed point (%g %g vs %g %g)", i,
              W[(size_t)i * T * 2], W[(size_t)i * T * 2 + 1], cr.place.agent[i].x,
              cr.place.agent[i].z);
        free(pos);
        gpdm_skel_free(&bs);
        gpdm_motion_free(&bm);
    }
    if (read_ok) {
        int violations = 0;
        double best = INFINITY;
        for (int i = 0; i < n; i++)
            for (int j = i + 1; j < n; j++)
                for (int t = 0; t < T; t++) {
                    double d =
                        hypot(W[((size_t)i * T + t) * 2] - W[((size_t)j * T + t) * 2],
                              W[((size_t)i * T + t) * 2 + 1] - W[((size_t)j * T + t) * 2 + 1]);
                    best = fmin(best, d);
                    violations += d < s.place.min_dist;
                }
        CHECK(violations == 0,
              "written BVHs: every pair at every frame >= %.2f m (%d violations, "
              "closest %.4f m)",
              s.place.min_dist, violations, best);
        CHECK_CLOSE(best, cr.closest, 1e-6, 1e-9, "closest from the files = reported");
        /* the agents walk: root travel of agent 0 over the clip > 0.3 m */
        double tr = hypot(W[((size_t)T - 1) * 2] - W[0], W[((size_t)T - 1) * 2 + 1] - W[1]);
        CHECK(tr > 0.3, "agent 0 walks %.2f m", tr);
    }
    free(W);

    /* scene files exist */
    char path[4300];
    struct stat st;
    snprintf(path, sizeof path, "%s/scene.gltf", dir);
    CHECK(stat(path, &st) == 0 && st.st_size > 1000, "scene.gltf written");
    {
        /* the skinned form (its structure: test_gltf, cli_crowd.sh, cli_blender_gltf.sh) */
        size_t gl = 0;
        char *gs = test_read_file(path, &gl);
        char want[96];
        snprintf(want, sizeof want, "\"extras\":{\"fps\":%.9g,", 1.0 / cr.motion[0].frame_time);
        CHECK(gs && strstr(gs, "\"skins\":[") && strstr(gs, "\"inverseBindMatrices\":") &&
                  strstr(gs, "\"JOINTS_0\":") && strstr(gs, "\"WEIGHTS_0\":") &&
                  strstr(gs, "\"name\":\"agent_000:body\",\"mesh\":0,\"skin\":0}") &&
                  strstr(gs, want),
              "scene.gltf: skins, skinned body meshes, the fps in the scene's extras");
        free(gs);
    }
    snprintf(path, sizeof path, "%s/scene.bin", dir);
    CHECK(stat(path, &st) == 0 && st.st_size > 1000, "scene.bin written");
    snprintf(path, sizeof path, "%s/crowd.json", dir);
    size_t jl = 0;
    char *js = test_read_file(path, &jl);
    CHECK(js && strstr(js, "\"agents\": [") && strstr(js, "\"offset_frames\"") &&
              strstr(js, "\"chain_diagnostics\""),
          "manifest lists the agents");
    free(js);

    /* previews (no videos here: cli_crowd.sh makes them) */
    int skipped = -1;
    t0 = now_s();
    rc = gpdm_crowd_previews(dir, &m, &skel, &cr, 0, &skipped, &err);
    CHECK(rc == 0 && skipped == 0, "previews: %s", err.msg);
    printf("previews: %.2f s\n", now_s() - t0);
    static const struct {
        const char *name;
        int w, h;
    } pngs[] = {{"latent_init_learned.png", 400, 300},
                {"latent_samples.png", 400, 300},
                {"motions.png", 300, 400},
                {"crowd_top.png", 1200, 800},
                {"crowd_three_quarter.png", 1200, 800},
                {"hmc_warmup.png", 700, 600},
                {"sigma2.png", 400, 300},
                {"learning_curve.png", GPDM_VIZ_LEARNING_W, GPDM_VIZ_LEARNING_H}};
    for (size_t k = 0; k < sizeof pngs / sizeof pngs[0]; k++) {
        snprintf(path, sizeof path, "%s/previews/%s", dir, pngs[k].name);
        png_check(path, pngs[k].w, pngs[k].h);
    }
    snprintf(path, sizeof path, "%s/previews/latent_init_learned.svg", dir);
    svg_check(path);
    snprintf(path, sizeof path, "%s/previews/latent_samples.svg", dir);
    svg_check(path);
    snprintf(path, sizeof path, "%s/previews/learning_curve.svg", dir);
    svg_check(path);

    /* bad settings */
    gpdm_crowd bad;
    gpdm_crowd_init(&bad);
    gpdm_crowd_settings sb = s;
    sb.agents = 0;
    CHECK(gpdm_crowd_build(&m, &skel, &sb, &bad, &err) == GPDM_ERR_INVALID, "0 agents refused");
    sb = s;
    sb.frames = 2;
    CHECK(gpdm_crowd_build(&m, &skel, &sb, &bad, &err) == GPDM_ERR_INVALID, "2 frames refused");
    gpdm_crowd_free(&bad);
    gpdm_crowd_free(&cr);
    gpdm_crowd_free(&cr); /* idempotent */
out_skel:
    gpdm_skel_free(&skel);
out_model:
    gpdm_model_free(&m);
}

/* the aligned distance on synthetic motions, exact cases */
static void test_distance(void)
{
    enum { T = 80, NA = 3, SH = 6 };
    double a[T * NA], b[T * NA], c[T * NA];
    for (int t = 0; t < T; t++)
        for (int k = 0; k < NA; k++) {
            a[t * NA + k] = 20 * sin(0.19 * t + k);
            b[t * NA + k] = 20 * sin(0.19 * (t + SH) + k); /* a, SH frames ahead */
            c[t * NA + k] = a[t * NA + k] + (k == 1 ? 3.0 : 0.0);
        }
    int sh = 99;
    double d = gpdm_crowd_pose_distance(a, b, T, NA, 10, &sh);
    CHECK(d < 1e-12 && sh == -SH, "shifted copy: distance %g at shift %d (want 0 at %d)", d, sh,
          -SH);
    double d0 = gpdm_crowd_pose_distance(a, b, T, NA, 0, &sh);
    CHECK(d0 > 5 && sh == 0, "without alignment the shifted copy differs (%g)", d0);
    d = gpdm_crowd_pose_distance(a, c, T, NA, 10, &sh);
    CHECK_CLOSE(d, 3.0 / sqrt(3.0), 1e-12, 0, "one column offset by 3: RMS 3/sqrt(3)");
    CHECK(sh == 0, "offset copy aligned at shift 0 (%d)", sh);
    CHECK(gpdm_crowd_pose_distance(a, b, T, NA, 1000, &sh) < 1e-12, "shift capped at T/2, ok");
}

/* A small model, learned here (07_01 subsampled by 4). */
static int small_model(gpdm_model *m, gpdm_skel *skel, char *mpath, size_t n)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    const char *mot[1] = {test_data("cmu/07_01.amc")};
    gpdm_learn_settings ls;
    gpdm_learn_settings_init(&ls);
    ls.subsample = 4;
    ls.max_iter = quick ? 40 : 150;
    gpdm_model_init(m);
    gpdm_learn_result lr;
    int rc = gpdm_learn_files(test_data("cmu/07.asf"), mot, 1, &ls, 0, NULL, NULL, m, &lr, &err);
    if (!CHECK(rc == 0, "learn: %s", err.msg)) return rc;
    snprintf(mpath, n, "%s/small.gpdm", test_tmpdir());
    rc = gpdm_model_io_save(mpath, m, &err);
    if (!rc) rc = gpdm_sample_load_skeleton(m, mpath, NULL, skel, NULL, &err);
    CHECK(rc == 0, "model: %s", err.msg);
    return rc;
}

/* variety grows with tau; drift measured against brute force; the drift guard redraws */
static void test_variety(void)
{
    gpdm_model m;
    gpdm_skel skel;
    memset(&skel, 0, sizeof skel);
    char mpath[4200];
    if (small_model(&m, &skel, mpath, sizeof mpath)) {
        gpdm_model_free(&m);
        return;
    }
    gpdm_err err;
    gpdm_crowd_settings s;
    gpdm_crowd_settings_init(&s);
    s.agents = quick ? 4 : 6;
    s.frames = quick ? 20 : 40;
    s.place.min_dist = 0;
    s.sample.seed = 5;
    s.sample.warmup = quick ? 8 : 20;
    s.sample.iters = quick ? 3 : 6;
    s.sample.leapfrog = 5;
    s.sample.opt_iters = 30;
    s.max_drift = 0; /* measure only */
    s.tau_auto = 0;  /* the taus below as given */
    s.tempo = 0;     /* the temperature's own effect (THE TEMPO has test_tempo) */
    double spread[2] = {0, 0};
    const double taus[2] = {1, 256};
    for (int k = 0; k < 2; k++) {
        s.sample.tau = taus[k];
        gpdm_crowd c;
        gpdm_crowd_init(&c);
        gpdm_err_clear(&err);
        if (!CHECK(gpdm_crowd_build(&m, &skel, &s, &c, &err) == 0, "build tau %g: %s", taus[k],
                   err.msg))
            continue;
        const gpdm_crowd_variety *v = &c.variety;
        spread[k] = v->spread_mean_deg;
        printf("variety tau %g: spread %.4f deg (min %.4f, pair %d-%d), drift %.3f l, %d pairs\n",
               taus[k], v->spread_mean_deg, v->spread_min_deg, v->min_a, v->min_b, v->drift_ls_max,
               v->pairs);
        CHECK(v->pairs == c.n * (c.n - 1) / 2 && v->columns > 10 && v->max_shift > 0,
              "all %d pairs over %d joint-angle columns", v->pairs, v->columns);
        CHECK(v->spread_min_deg <= v->spread_mean_deg && v->min_a >= 0 && v->min_a < v->min_b,
              "most similar pair");
        /* drift and the most similar agent, against brute force */
        const int T = c.res.T, q = c.res.q;
        int bad = 0;
        for (int i = 0; i < c.n; i++) {
            double worst = 0;
            for (int t = 0; t < T; t++) {
                double best = INFINITY;
                for (int j = 0; j < m.N; j++) {
                    double d2 = 0;
                    for (int e = 0; e < q; e++) {
                        double u = c.res.latent[((size_t)i * T + t) * q + e] - m.X[j + e * m.N];
                        d2 += u * u;
                    }
                    best = fmin(best, d2);
                }
                worst = fmax(worst, sqrt(best));
            }
            bad += fabs(worst - c.diag[i].drift) > 1e-12 * fmax(1, worst) ||
                   fabs(c.diag[i].drift_ls - worst * sqrt(m.a[1])) > 1e-9 * fmax(1, worst);
            bad += c.diag[i].similar < 0 || c.diag[i].similar == i ||
                   c.diag[i].similar_deg < v->spread_min_deg;
        }
        CHECK(!bad, "tau %g: %d agents with a wrong drift or most similar agent", taus[k], bad);
        CHECK(c.drifted == 0 && c.redrawn == 0, "guard off: nothing redrawn or flagged");
        gpdm_crowd_free(&c);
    }
    CHECK(spread[1] > 3 * spread[0] && spread[0] > 0,
          "tau 256 spreads the agents more than tau 1 (%g vs %g deg)", spread[1], spread[0]);

    /* THE TEMPERATURE: tau = max(1, a4 (R s)^2), s the median over the training latents of
     * the distance to the nearest one that is not within GPDM_CROWD_NN_SKIP frames of it in
     * its sequence (brute force here; one sequence) */
    {
        double st[4096], step;
        int k = 0;
        for (int i = 0; i < m.N && k < 4096; i++) {
            double best = INFINITY;
            for (int j = 0; j < m.N; j++) {
                if (abs(i - j) <= GPDM_CROWD_NN_SKIP) continue;
                double d2 = 0;
                for (int e = 0; e < m.q; e++) d2 += pow(m.X[j + e * m.N] - m.X[i + e * m.N], 2);
                best = fmin(best, d2);
            }
            st[k++] = sqrt(best);
        }
        int below = 0, above = 0;
        const int K = s.sample.warmup + s.sample.iters;
        const double tau = gpdm_crowd_auto_tau(&m, 0.2, K, &step);
        for (int i = 0; i < k; i++) {
            below += st[i] < step;
            above += st[i] > step;
        }
        CHECK(abs(below - above) <= 1 && step > 0, "step %g is the median (%d below, %d above)",
              step, below, above);
        CHECK_CLOSE(tau, fmax(1, m.a[3] * pow(0.2 * step, 2) * 50.0 / K), 1e-12, 0, "auto tau");
        CHECK_CLOSE(gpdm_crowd_auto_tau(&m, 0.2, 4 * K, NULL), fmax(1, tau / 4), 1e-12, 0,
                    "4x the iterations: a quarter of the temperature");
        CHECK(gpdm_crowd_auto_tau(&m, 0, K, NULL) == 1, "variety 0: tau 1");
        gpdm_crowd_settings sa = s;
        sa.tau_auto = 1;
        sa.variety = 0.2;
        gpdm_crowd ca;
        gpdm_crowd_init(&ca);
        /* the default markov energy: tau times GPDM_CROWD_MARKOV_TAU (crowd.h THE TEMPERATURE) */
        const double want = fmax(1, tau * GPDM_CROWD_MARKOV_TAU);
        if (CHECK(sa.sample.mode == GPDM_DYN_MARKOV && gpdm_crowd_build(&m, &skel, &sa, &ca, &err) == 0,
                  "auto tau build: %s", err.msg))
            CHECK(ca.tau == want && ca.step == step, "the crowd samples at the auto tau %g (%g)",
                  want, ca.tau);
        gpdm_crowd_free(&ca);
        sa.sample.mode = GPDM_DYN_JOINT;
        gpdm_crowd_init(&ca);
        if (CHECK(gpdm_crowd_build(&m, &skel, &sa, &ca, &err) == 0, "auto tau joint: %s", err.msg))
            CHECK(ca.tau == tau, "joint energy: the auto tau itself %g (%g)", tau, ca.tau);
        /* the pooled warm-up (default): the pilot's warm-up traces are recorded */
        int nan = 0;
        for (size_t k = 0; ca.warm_accept && k < (size_t)ca.warm_chains * ca.nwarm; k++)
            nan += !isfinite(ca.warm_accept[k]) || !isfinite(ca.warm_eps[k]);
        CHECK(sa.sample.pool == GPDM_CROWD_POOL_AUTO && ca.res.pool_chains == ca.warm_chains && ca.warm_accept && !nan &&
                  ca.nwarm == sa.sample.warmup,
              "pooled: %d pilot chains' warm-up traces (%d missing)", ca.warm_chains, nan);
        gpdm_crowd_free(&ca);
    }

    /* the guard: a limit below every agent's drift flags them all; redraws keep a motion only
     * when it drifts less, with the redraw run's seed and chain */
    s.sample.tau = 1;
    s.max_drift = 1e-9;
    s.redraw = 0;
    gpdm_crowd c0, c1;
    gpdm_crowd_init(&c0);
    gpdm_crowd_init(&c1);
    if (CHECK(gpdm_crowd_build(&m, &skel, &s, &c0, &err) == 0, "guard, 0 rounds: %s", err.msg))
        CHECK(c0.drifted == c0.n && c0.redrawn == 0, "0 rounds: all %d flagged (%d), none redrawn",
              c0.n, c0.drifted);
    s.redraw = 2;
    if (CHECK(gpdm_crowd_build(&m, &skel, &s, &c1, &err) == 0, "guard, 2 rounds: %s", err.msg) &&
        c0.diag) {
        int bad = 0, redrawn = 0;
        for (int i = 0; i < c1.n; i++) {
            if (c1.src_redraws[i] == 0) {
                bad += c1.src_seed[i] != s.sample.seed || c1.src_chain[i] != i ||
                       c1.diag[i].drift != c0.diag[i].drift;
                continue;
            }
            redrawn++;
            const uint64_t want =
                s.sample.seed + (uint64_t)c1.src_redraws[i] * 0x9E3779B97F4A7C15ull;
            bad += c1.src_redraws[i] > 2 || c1.src_seed[i] != want || c1.src_chain[i] < 0 ||
                   c1.src_chain[i] >= c1.n || !(c1.diag[i].drift < c0.diag[i].drift);
        }
        CHECK(!bad && redrawn == c1.redrawn && c1.drifted == c1.n,
              "2 rounds: %d redrawn (%d bad records), all still flagged at this limit", redrawn,
              bad);
        printf("guard: %d of %d agents redrawn to a smaller drift\n", redrawn, c1.n);
    }
    gpdm_crowd_free(&c0);
    gpdm_crowd_free(&c1);
    s.max_drift = -1;
    CHECK(gpdm_crowd_build(&m, &skel, &s, &c0, &err) == GPDM_ERR_INVALID, "negative guard refused");
    gpdm_crowd_free(&c0);
    gpdm_skel_free(&skel);
    gpdm_model_free(&m);
}

int main(void)
{
    const char *qe = getenv("GPDM_TEST_QUICK");
    quick = qe && *qe && strcmp(qe, "0");
    test_layouts();
    test_guarantee();
    test_quat();
    test_distance();
    test_require_data();
    test_pipeline();
    test_variety();
    return test_summary();
}
