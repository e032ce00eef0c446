/* crowd: placement with the minimum-distance guarantee, the crowd build (sample, place,
 * decode, trim, convert to metres) and the scene files (BVH per agent, glTF, manifest). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "crowd/crowd.h"
#include "core/gpdm_io.h"
#include "core/gpdm_json.h"
#include "core/gpdm_rng.h"
#include "mocap/mocap.h"
#include "mocap/mocap_bvh.h"
#include "mocap/mocap_convert.h"
#include "mocap/pose.h"
#include "crowd/scene_gltf.h"
#include "viz/viz.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int gpdm_crowd_layout_parse(const char *s, gpdm_crowd_layout *out)
{
    static const char *names[] = {"grid", "random", "line", "circle"};
    for (int i = 0; i < 4; i++)
        if (s && !strcmp(s, names[i])) {
            *out = (gpdm_crowd_layout)i;
            return 1;
        }
    return 0;
}

const char *gpdm_crowd_layout_name(gpdm_crowd_layout l)
{
    switch (l) {
    case GPDM_CROWD_GRID: return "grid";
    case GPDM_CROWD_RANDOM: return "random";
    case GPDM_CROWD_LINE: return "line";
    case GPDM_CROWD_CIRCLE: return "circle";
    }
    return "?";
}

/* ---- placement ------------------------------------------------------------------------- */

void gpdm_crowd_place_opts_init(gpdm_crowd_place_opts *o)
{
    memset(o, 0, sizeof *o);
    o->layout = GPDM_CROWD_GRID;
    o->spacing = GPDM_CROWD_SPACING_M;
    o->min_dist = GPDM_CROWD_MIN_DIST_M;
    o->heading_jitter = GPDM_CROWD_HEADING_DEG;
    o->seed = 1;
    o->max_rounds = GPDM_CROWD_ROUNDS;
    o->max_grow = GPDM_CROWD_GROWS;
    o->grow = GPDM_CROWD_GROW;
}

void gpdm_crowd_placement_free(gpdm_crowd_placement *p)
{
    if (!p) return;
    free(p->agent);
    memset(p, 0, sizeof *p);
}

/* R(h) (x, z): gpdm_rot_axis(1, h) applied to (x, 0, z) */
static void rot_y(double h_deg, double x, double z, double *ox, double *oz)
{
    double a = h_deg * (M_PI / 180.0), c = cos(a), s = sin(a);
    *ox = c * x + s * z;
    *oz = -s * x + c * z;
}

void gpdm_crowd_world(const gpdm_crowd_paths *p, const gpdm_crowd_agent *a, int i, int t, double *x,
                      double *z)
{
    const double *r0 = p->xz + ((size_t)i * (size_t)p->len + (size_t)a->offset) * 2;
    const double *r = r0 + 2 * (size_t)t;
    double dx, dz;
    rot_y(a->heading_deg, r[0] - r0[0], r[1] - r0[1], &dx, &dz);
    *x = a->x + dx;
    *z = a->z + dz;
}

double gpdm_crowd_min_distance(const double *xz, int n, int T, int *a, int *b, int *frame)
{
    double best = INFINITY;
    int ba = -1, bb = -1, bf = -1;
    for (int i = 0; i < n; i++)
        for (int j = i + 1; j < n; j++) {
            const double *p = xz + (size_t)i * T * 2, *q = xz + (size_t)j * T * 2;
            for (int t = 0; t < T; t++) {
                double dx = p[2 * t] - q[2 * t], dz = p[2 * t + 1] - q[2 * t + 1];
                double d = dx * dx + dz * dz;
                if (d < best || (isnan(d) && ba < 0)) {
                    best = d;
                    ba = i, bb = j, bf = t;
                }
            }
        }
    if (a) *a = ba;
    if (b) *b = bb;
    if (frame) *frame = bf;
    return isfinite(best) ? sqrt(best) : best;
}

/* Layout points P (n x 2) and facing yaws F (n) at spacing s. */
static void layout_points(const gpdm_crowd_place_opts *o, int n, double s, double *P, double *F)
{
    switch (o->layout) {
    case GPDM_CROWD_GRID: {
        int cols = (int)ceil(sqrt((double)n)), rows = (n + cols - 1) / cols;
        for (int i = 0; i < n; i++) {
            int c = i % cols, r = i / cols;
            /* the last, partly filled row is centred too */
            int in_row = (r == rows - 1) ? n - r * cols : cols;
            P[2 * i] = (c - 0.5 * (in_row - 1)) * s;
            P[2 * i + 1] = (0.5 * (rows - 1) - r) * s;
            F[i] = 0;
        }
        break;
    }
    case GPDM_CROWD_LINE:
        for (int i = 0; i < n; i++) {
            P[2 * i] = (i - 0.5 * (n - 1)) * s;
            P[2 * i + 1] = 0;
            F[i] = 0;
        }
        break;
    case GPDM_CROWD_CIRCLE: {
        double R = n > 1 ? s / (2 * sin(M_PI / n)) : 0;
        for (int i = 0; i < n; i++) {
            double th = 2 * M_PI * i / n;
            P[2 * i] = R * cos(th);
            P[2 * i + 1] = R * sin(th);
            /* counter-clockwise seen from above (+y towards the eye, x right, z down on
             * screen): direction d(th) of increasing th, i.e. (-sin th, cos th) in (x, z);
             * yaw = atan2(dx, dz) */
            F[i] = atan2(-sin(th), cos(th)) * (180.0 / M_PI);
        }
        break;
    }
    case GPDM_CROWD_RANDOM: {
        double L = 1.6 * s * sqrt((double)n);
        for (int i = 0; i < n; i++) {
            gpdm_rng r = gpdm_rng_make(o->seed, (uint32_t)i);
            double bx = 0, bz = 0, bd = -1;
            for (int d = 0; d < 200; d++) {
                double x =
                    (gpdm_rng_uniform(r, (uint32_t)d, GPDM_RNG_SUB(GPDM_RNG_PLACEMENT, 1), 0) -
                     0.5) *
                    L;
                double z =
                    (gpdm_rng_uniform(r, (uint32_t)d, GPDM_RNG_SUB(GPDM_RNG_PLACEMENT, 1), 1) -
                     0.5) *
                    L;
                double near = INFINITY;
                for (int k = 0; k < i; k++) {
                    double dx = x - P[2 * k], dz = z - P[2 * k + 1];
                    double dd = dx * dx + dz * dz;
                    if (dd < near) near = dd;
                }
                if (near > bd) bd = near, bx = x, bz = z;
                if (near >= s * s) break;
            }
            P[2 * i] = bx;
            P[2 * i + 1] = bz;
            F[i] = 0;
        }
        break;
    }
    }
}

/* Heading, offset and position of agent i at attempt a (a = 0: the layout's own). */
static void place_agent(const gpdm_crowd_place_opts *o, int i, int a, double s, const double *P,
                        const double *F, gpdm_crowd_agent *ag)
{
    gpdm_rng r = gpdm_rng_make(o->seed, (uint32_t)i);
    const uint32_t pu = GPDM_RNG_SUB(GPDM_RNG_PLACEMENT, 0);
    double u0 = gpdm_rng_uniform(r, (uint32_t)a, pu, 0);
    ag->heading_deg = F[i] - o->travel_yaw + o->heading_jitter * pow(0.7, a) * (2 * u0 - 1);
    if (o->max_offset > 0) {
        int off = (int)floor(gpdm_rng_uniform(r, 0, pu, 1) * (o->max_offset + 1));
        ag->offset = off > o->max_offset ? o->max_offset : off;
    } else {
        ag->offset = 0;
    }
    ag->x = P[2 * i];
    ag->z = P[2 * i + 1];
    if (a > 0) {
        double rr = 0.15 * s * fmin(1.0, a / 3.0) * gpdm_rng_uniform(r, (uint32_t)a, pu, 2);
        double ph = 2 * M_PI * gpdm_rng_uniform(r, (uint32_t)a, pu, 3);
        ag->x += rr * cos(ph);
        ag->z += rr * sin(ph);
    }
}

/* World paths W (n x T x 2) and floor boxes (n x 4) of every agent. */
static void world_paths(const gpdm_crowd_paths *p, const gpdm_crowd_agent *ag, double *W,
                        double *box)
{
    for (int i = 0; i < p->n; i++) {
        double *b = box + 4 * i;
        b[0] = b[2] = INFINITY;
        b[1] = b[3] = -INFINITY;
        for (int t = 0; t < p->T; t++) {
            double *w = W + ((size_t)i * p->T + t) * 2;
            gpdm_crowd_world(p, &ag[i], i, t, &w[0], &w[1]);
            b[0] = fmin(b[0], w[0]);
            b[1] = fmax(b[1], w[0]);
            b[2] = fmin(b[2], w[1]);
            b[3] = fmax(b[3], w[1]);
        }
    }
}

/* For every pair closer than dmin at some frame, marks one of the two for re-placement:
 * the one re-placed fewer times so far (a tie: the higher index), unless one of them is
 * already marked; away (n x 2) gets the unit direction from the partner to the marked agent
 * at the pair's closest frame and deficit (n) the distance missing. Returns the number of
 * agents marked. Pairs whose boxes are >= dmin apart cannot violate (skipped exactly). */
static int find_violations(const gpdm_crowd_paths *p, const gpdm_crowd_agent *ag, const double *W,
                           const double *box, double dmin, unsigned char *bad, double *away,
                           double *deficit)
{
    const int n = p->n, T = p->T;
    const double d2 = dmin * dmin;
    int nbad = 0;
    memset(bad, 0, (size_t)n);
    for (int i = 0; i < n; i++)
        for (int j = i + 1; j < n; j++) {
            if (bad[i] || bad[j]) continue;
            const double *bi = box + 4 * i, *bj = box + 4 * j;
            double gx = fmax(0, fmax(bi[0] - bj[1], bj[0] - bi[1]));
            double gz = fmax(0, fmax(bi[2] - bj[3], bj[2] - bi[3]));
            if (gx * gx + gz * gz >= d2) continue;
            const double *a = W + (size_t)i * T * 2, *b = W + (size_t)j * T * 2;
            double best = INFINITY;
            int bt = -1;
            for (int t = 0; t < T; t++) {
                double dx = a[2 * t] - b[2 * t], dz = a[2 * t + 1] - b[2 * t + 1];
                double d = dx * dx + dz * dz;
                if (!(d >= best)) best = d, bt = t;
            }
            if (best >= d2) continue;
            int k = ag[i].replaced < ag[j].replaced ? i : j, o = k == i ? j : i;
            const double *pk = W + ((size_t)k * T + bt) * 2, *po = W + ((size_t)o * T + bt) * 2;
            double ux = pk[0] - po[0], uz = pk[1] - po[1], un = hypot(ux, uz);
            if (!(un > 1e-12)) ux = 1, uz = 0, un = 1; /* on top of each other: any direction */
            bad[k] = 1;
            away[2 * k] = ux / un;
            away[2 * k + 1] = uz / un;
            deficit[k] = dmin - sqrt(best);
            nbad++;
        }
    return nbad;
}

int gpdm_crowd_place(const gpdm_crowd_paths *p, const gpdm_crowd_place_opts *o,
                     gpdm_crowd_placement *out, gpdm_err *err)
{
    gpdm_crowd_placement_free(out);
    if (!p || !o || !p->xz || p->n < 1 || p->T < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: no paths to place");
    if (!(o->spacing > 0) || !isfinite(o->spacing))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: spacing must be > 0 (got %g)",
                            o->spacing);
    if (!(o->min_dist >= 0) || !isfinite(o->min_dist))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: minimum distance must be >= 0 (got %g)",
                            o->min_dist);
    if (!(o->heading_jitter >= 0 && o->heading_jitter <= 180))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "crowd: heading jitter must be 0 .. 180 degrees (got %g)",
                            o->heading_jitter);
    if (!isfinite(o->travel_yaw))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: travel yaw is not finite");
    if (o->max_offset < 0 || p->len < p->T + o->max_offset)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "crowd: paths of %d frames cannot show %d frames with offsets up to %d",
                            p->len, p->T, o->max_offset);
    if (o->max_rounds < 0 || o->max_grow < 0 || !(o->grow > 1) || !isfinite(o->grow))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: bad re-placement limits");
    const int n = p->n, T = p->T;
    for (size_t k = 0; k < (size_t)n * p->len * 2; k++)
        if (!isfinite(p->xz[k]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: root path of agent %d is not finite",
                                (int)(k / ((size_t)p->len * 2)));
    gpdm_crowd_agent *ag = calloc((size_t)n, sizeof *ag);
    double *P = malloc(sizeof(double) * 2 * (size_t)n), *F = malloc(sizeof(double) * (size_t)n);
    double *W = malloc(sizeof(double) * 2 * (size_t)n * (size_t)T);
    double *box = malloc(sizeof(double) * 4 * (size_t)n);
    unsigned char *bad = malloc((size_t)n);
    double *away = malloc(sizeof(double) * 2 * (size_t)n),
           *deficit = malloc(sizeof(double) * (size_t)n);
    double *push = malloc(sizeof(double) * 2 * (size_t)n);
    int rc = GPDM_OK;
    if (!ag || !P || !F || !W || !box || !bad || !away || !deficit || !push) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
        goto done;
    }
    int ok = 0, g, r = 0;
    double s = o->spacing;
    for (g = 0; g <= o->max_grow && !ok; g++) {
        s = o->spacing * pow(o->grow, g);
        layout_points(o, n, s, P, F);
        for (int i = 0; i < n; i++) {
            place_agent(o, i, 0, s, P, F, &ag[i]);
            ag[i].replaced = 0;
            push[2 * i] = push[2 * i + 1] = 0;
        }
        for (r = 0;; r++) {
            world_paths(p, ag, W, box);
            if (o->min_dist <= 0 ||
                find_violations(p, ag, W, box, o->min_dist, bad, away, deficit) == 0) {
                ok = 1;
                break;
            }
            if (r >= o->max_rounds) break;
            for (int i = 0; i < n; i++)
                if (bad[i]) {
                    ag[i].replaced++;
                    /* pushed away from the partner by what was missing (+ 2% of the
                     * spacing), at most half a spacing in all, plus the seeded nudge */
                    double px = push[2 * i] + away[2 * i] * (deficit[i] + 0.02 * s);
                    double pz = push[2 * i + 1] + away[2 * i + 1] * (deficit[i] + 0.02 * s);
                    double pn = hypot(px, pz);
                    if (pn > 0.5 * s) px *= 0.5 * s / pn, pz *= 0.5 * s / pn;
                    push[2 * i] = px;
                    push[2 * i + 1] = pz;
                    place_agent(o, i, ag[i].replaced, s, P, F, &ag[i]);
                    ag[i].x += px;
                    ag[i].z += pz;
                }
        }
    }
    out->closest =
        gpdm_crowd_min_distance(W, n, T, &out->closest_a, &out->closest_b, &out->closest_frame);
    if (!ok) {
        rc = gpdm_err_set(err, GPDM_ERR_NUMERIC,
                          "crowd: cannot keep %d agents %.3g m apart: agents %d and %d come "
                          "%.3g m close at frame %d even at spacing %.3g m (%d spacing growths, "
                          "%d re-placement rounds each); give a larger --spacing, a smaller "
                          "--min-distance or less --heading-jitter",
                          n, o->min_dist, out->closest_a, out->closest_b, out->closest,
                          out->closest_frame, s, o->max_grow, o->max_rounds);
        goto done;
    }
    out->n = n;
    out->agent = ag;
    ag = NULL;
    out->spacing = s;
    out->rounds = r;
    out->grows = g - 1;
    for (int i = 0; i < n; i++)
        out->replaced += out->agent[i].replaced;
done:
    free(ag);
    free(P);
    free(F);
    free(W);
    free(box);
    free(bad);
    free(away);
    free(deficit);
    free(push);
    if (rc) {
        double keep = out->closest;
        int a = out->closest_a, b = out->closest_b, f = out->closest_frame;
        gpdm_crowd_placement_free(out);
        out->closest = keep;
        out->closest_a = a, out->closest_b = b, out->closest_frame = f;
    }
    return rc;
}

/* ---- the whole scene ------------------------------------------------------------------- */

void gpdm_crowd_settings_init(gpdm_crowd_settings *s)
{
    memset(s, 0, sizeof *s);
    s->agents = GPDM_CROWD_AGENTS;
    s->frames = 0;
    gpdm_crowd_place_opts_init(&s->place);
    gpdm_sample_settings_init(&s->sample);
    s->smooth_s = GPDM_CROWD_SMOOTH_S;
    s->tempo = GPDM_CROWD_TEMPO;
    s->sample.init = GPDM_SAMPLE_INIT_TRAINING;
    s->sample.start_frame = GPDM_SAMPLE_START_SEQUENCES; /* one sequence: frame 0 */
    s->sample.mode = GPDM_CROWD_MODE;
    s->sample.pool = GPDM_CROWD_POOL_AUTO;
    s->sample.warmup = GPDM_CROWD_WARMUP;
    s->sample.iters = GPDM_CROWD_ITERS;
    s->foot_lock = 1;
    gpdm_footlock_opts_init(&s->lock);
    s->max_drift = GPDM_CROWD_MAX_DRIFT;
    s->redraw = GPDM_CROWD_REDRAW;
    s->tau_auto = 1;
    s->variety = GPDM_CROWD_VARIETY;
    s->pool_per = GPDM_CROWD_POOL_PER;
}

void gpdm_crowd_preset_apply(gpdm_crowd_settings *s, gpdm_sample_preset p)
{
    s->sample.preset = p;
    s->sample.pool = GPDM_CROWD_POOL_AUTO;
    switch (p) {
    case GPDM_SAMPLE_PRESET_FAST:
        s->sample.warmup = GPDM_CROWD_FAST_WARMUP;
        s->sample.iters = GPDM_CROWD_FAST_ITERS;
        s->pool_per = GPDM_CROWD_FAST_POOL_PER;
        break;
    case GPDM_SAMPLE_PRESET_BEST:
        s->sample.warmup = GPDM_CROWD_BEST_WARMUP;
        s->sample.iters = GPDM_CROWD_BEST_ITERS;
        s->pool_per = GPDM_CROWD_BEST_POOL_PER;
        break;
    case GPDM_SAMPLE_PRESET_BALANCED:
        s->sample.warmup = GPDM_CROWD_WARMUP;
        s->sample.iters = GPDM_CROWD_ITERS;
        s->pool_per = GPDM_CROWD_POOL_PER;
        break;
    }
}

int gpdm_crowd_pool_rule(int pool, int n, int per)
{
    if (pool != GPDM_CROWD_POOL_AUTO) return pool;
    if (per < 1) per = 1;
    const int k = (int)(((long)n + per - 1) / per);
    return k > GPDM_CROWD_POOL ? k : GPDM_CROWD_POOL;
}

int gpdm_crowd_pool_of(int pool, int n)
{
    return gpdm_crowd_pool_rule(pool, n, GPDM_CROWD_POOL_PER);
}

void gpdm_crowd_init(gpdm_crowd *c)
{
    memset(c, 0, sizeof *c);
    gpdm_sample_result_init(&c->res);
}

void gpdm_crowd_free(gpdm_crowd *c)
{
    if (!c) return;
    gpdm_sample_result_free(&c->res);
    gpdm_crowd_placement_free(&c->place);
    free(c->rel);
    free(c->lock);
    free(c->lock_stat);
    free(c->legs_stat);
    gpdm_quality_result_free(&c->quality);
    gpdm_skel_free(&c->skel);
    if (c->motion)
        for (int i = 0; i < c->n; i++)
            gpdm_motion_free(&c->motion[i]);
    free(c->motion);
    free(c->warm_accept);
    free(c->warm_eps);
    free(c->diag);
    free(c->src_seed);
    free(c->src_chain);
    free(c->src_redraws);
    memset(c, 0, sizeof *c);
    gpdm_sample_result_init(&c->res);
}

typedef struct prog_wrap {
    gpdm_sample_progress user;
    void *inst;
    gpdm_crowd *c;
} prog_wrap;

static int on_progress(void *inst, const gpdm_sample_report *r)
{
    prog_wrap *w = inst;
    gpdm_crowd *c = w->c;
    /* the agents' own warm-up, or the pooled warm-up's pilot (its first nwarm iterations) */
    if ((!strcmp(r->stage, "warmup") || !strcmp(r->stage, "pool")) && c->warm_accept &&
        r->iteration >= 1 && r->iteration <= c->nwarm && r->chains == c->warm_chains &&
        r->chain_accept && r->chain_eps) {
        for (int i = 0; i < c->warm_chains; i++) {
            c->warm_accept[(size_t)i * c->nwarm + r->iteration - 1] = r->chain_accept[i];
            c->warm_eps[(size_t)i * c->nwarm + r->iteration - 1] = r->chain_eps[i];
        }
    }
    return w->user ? w->user(w->inst, r) : 0;
}

/* metres per file unit of skel (see UNITS) */
static double scene_unit(const gpdm_skel *skel, double given)
{
    if (given > 0) return given;
    double u = gpdm_skel_unit_m(skel);
    return u > 0 ? u : gpdm_skel_guess_unit_m(skel, NULL);
}

static gpdm_sample_stat stat_of(const double *v, size_t n)
{
    gpdm_sample_stat s = {NAN, NAN, NAN, NAN};
    if (n == 0) return s;
    double sum = 0, ss = 0, mn = v[0], mx = v[0];
    for (size_t i = 0; i < n; i++) {
        sum += v[i];
        mn = fmin(mn, v[i]);
        mx = fmax(mx, v[i]);
    }
    const double mean = sum / (double)n;
    for (size_t i = 0; i < n; i++)
        ss += (v[i] - mean) * (v[i] - mean);
    s.mean = mean;
    s.sd = n > 1 ? sqrt(ss / (double)(n - 1)) : 0;
    s.min = mn;
    s.max = mx;
    return s;
}

/* Moves motion j of r (M = k) into motion o of res (same T, q, D; draws_out 1). */
static void take_motion(gpdm_sample_result *res, int o, const gpdm_sample_result *r, int j)
{
    const int T = res->T, q = res->q, D = res->D;
    const size_t ld = (size_t)res->M * T, ldr = (size_t)r->M * T;
    res->chain[o] = r->chain[j];
    res->motion[o] = r->motion[j];
    res->motion[o].chain = o;
    memcpy(res->latent + (size_t)o * T * q, r->latent + (size_t)j * T * q,
           sizeof(double) * (size_t)T * q);
    for (int col = 0; col < D; col++)
        memcpy(res->poses + (size_t)o * T + col * ld, r->poses + (size_t)j * T + col * ldr,
               sizeof(double) * (size_t)T);
    memcpy(res->sigma2 + (size_t)o * T, r->sigma2 + (size_t)j * T, sizeof(double) * (size_t)T);
    memcpy(res->nearest + (size_t)o * T, r->nearest + (size_t)j * T, sizeof(double) * (size_t)T);
}

/* The drift guard (crowd.h, THE DRIFT GUARD) on c->res, then c->variety and c->diag anew. */
/* THE TEMPO re-times the sampled motions (and then measures their variety again) */
static int tempo_redoes(const gpdm_crowd_settings *s, const gpdm_crowd *c)
{
    return s->tempo > 0 && c->len >= 3;
}

static int redraw_drifted(const gpdm_model *m, const gpdm_crowd_settings *s,
                          const gpdm_sample_settings *ss, gpdm_crowd *c, int max_shift,
                          gpdm_err *err)
{
    const int n = c->n;
    int *idx = malloc(sizeof(int) * (size_t)n), *kstart = malloc(sizeof(int) * (size_t)n);
    gpdm_sample_result r;
    gpdm_sample_result_init(&r);
    int rc = idx && kstart ? GPDM_OK : gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    for (int round = 1; !rc && round <= s->redraw; round++) {
        int k = 0;
        for (int i = 0; i < n; i++)
            if (c->diag[i].drift_ls > s->max_drift) idx[k++] = i;
        if (!k) break;
        c->rounds = round;
        gpdm_sample_settings rs = *ss;
        /* the first run's counts and temperature (a time budget's choice included), no
         * budget of its own (crowd.h THE PRESETS AND THE TIME BUDGET) */
        rs.warmup = c->res.warmup;
        rs.iters = c->res.iters;
        rs.tau = c->res.tau;
        rs.time_budget = 0;
        rs.tau_of = NULL;
        rs.chains = k;
        rs.seed = ss->seed + (uint64_t)round * 0x9E3779B97F4A7C15ull;
        if (ss->start_frame == GPDM_SAMPLE_START_SEQUENCES) { /* each agent keeps its sequence */
            for (int j = 0; j < k; j++)
                kstart[j] = c->res.chain[idx[j]].start_frame;
            rs.start_frames = kstart;
        }
        rs.progress =
            s->sample.progress; /* the caller's: the crowd's traces stay the first run's */
        rs.progress_inst = s->sample.progress_inst;
        rc = gpdm_sample_run(m, &rs, &r, err);
        if (rc) break;
        int back = 0; /* agents this round brought within the limit */
        for (int j = 0; j < k; j++) {
            const int i = idx[j];
            const double dr = gpdm_crowd_latent_drift(m, r.latent + (size_t)j * r.T * r.q, r.T) /
                              c->variety.ls_dyn;
            if (!(dr < c->diag[i].drift_ls) || r.motion[j].fallback) continue;
            take_motion(&c->res, i, &r, j);
            c->diag[i].drift_ls = dr; /* recomputed below with the rest */
            c->src_seed[i] = rs.seed;
            c->src_chain[i] = j;
            c->src_redraws[i] = round;
            back += dr <= s->max_drift;
        }
        gpdm_sample_result_free(&r);
        if (!back) break; /* the drift is the model's, not the draw's: more rounds cost only */
    }
    free(idx);
    free(kstart);
    if (rc) return rc;
    gpdm_sample_result *res = &c->res;
    const size_t MT = (size_t)res->M * res->T;
    double *cm = calloc((size_t)n, sizeof(double)), *cn = calloc((size_t)n, sizeof(double));
    if (!cm || !cn) {
        free(cm);
        free(cn);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    }
    res->fallbacks = 0;
    c->redrawn = 0;
    for (int i = 0; i < n; i++) {
        cm[i] = res->motion[i].sigma2_mean;
        cn[i] = res->motion[i].nearest_mean;
        res->fallbacks += res->motion[i].fallback != 0;
        c->redrawn += c->src_redraws[i] > 0;
    }
    res->sigma2_stat = stat_of(res->sigma2, MT);
    res->nearest_stat = stat_of(res->nearest, MT);
    res->chain_sigma2_stat = stat_of(cm, (size_t)n);
    res->chain_nearest_stat = stat_of(cn, (size_t)n);
    free(cm);
    free(cn);
    rc = gpdm_crowd_variety_compute(m, res, max_shift, !tempo_redoes(s, c), &c->variety, c->diag,
                                    err);
    c->drifted = 0;
    for (int i = 0; i < n && !rc; i++)
        c->drifted += c->diag[i].drift_ls > s->max_drift;
    return rc;
}

static int crowd_settings_check(const gpdm_crowd_settings *s, gpdm_err *err)
{
    if (s->agents < 1) return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: agents must be >= 1");
    if (s->frames != 0 && s->frames < 3)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: frames must be >= 3 (or 0: the default)");
    if (s->phase_max < 0 || s->phase_max > 1000000)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "crowd: phase offset must be 0 .. 1000000 frames");
    if (!(s->unit_m >= 0) || !isfinite(s->unit_m))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: unit must be > 0 metres");
    if (s->tau_auto && (!(s->variety >= 0) || !(s->variety <= 100)))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: variety %g (0 .. 100)", s->variety);
    if (!(s->tempo >= 0 && s->tempo <= 0.5))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: tempo variation must be 0 .. 0.5");
    if (!(s->smooth_s >= 0 && s->smooth_s <= 100))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: smoothing must be 0 .. 100 s");
    if (s->pool_per < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: agents per pilot chain must be >= 1");
    if (!(s->max_drift >= 0) || !isfinite(s->max_drift) || s->redraw < 0 || s->redraw > 1000)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "crowd: drift guard %g length scales, %d rounds (>= 0, 0..1000)",
                            s->max_drift, s->redraw);
    return GPDM_OK;
}

/* THE LENGTH (crowd.h): the start frame's sequence and whether it is cyclic into c->cycle,
 * c->avail, and the scene frames c->T (c->max_offset set before). */
/* START_SEQUENCES (sample.h; the crowd's default): the sequences the agents start from, as
 * the sampler draws them (slots: the pilots of the pooled warm-up). The crowd is cyclic when
 * every one is; else its length is bounded by the non-cyclic one with the fewest frames
 * (cyclic ones wrap around their loop): its cycle into c->cycle, its frames into c->avail,
 * its first frame into *K. All cyclic: the first one's cycle, the fewest frames of all. */
static int sequences_length(const gpdm_model *m, const gpdm_crowd_settings *s, gpdm_crowd *c,
                            int *K, gpdm_err *err)
{
    const int n = s->agents, P = gpdm_crowd_pool_rule(s->sample.pool, n, s->pool_per);
    int *starts = malloc(sizeof(int) * (size_t)n);
    if (!starts) return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    int rc = gpdm_sample_sequence_starts(m, n, P > 0 && s->sample.warmup > 0 ? P : n, starts, err);
    int have = 0, bound = 0; /* bound: a non-cyclic sequence sets the length */
    for (int q = 0; q < m->S && !rc; q++) {
        int used = 0;
        for (int i = 0; i < n && !used; i++)
            used = starts[i] == m->starts[q];
        if (!used) continue;
        gpdm_cycle cy;
        rc = gpdm_cycle_find(m, q, c->frame_time, &cy, err);
        const int avail = m->starts[q + 1] - m->starts[q];
        if (rc) break;
        if (!have || (!cy.cyclic && (!bound || avail < c->avail))) {
            c->cycle = cy;
            c->avail = avail;
            *K = m->starts[q];
            bound = !cy.cyclic;
        } else if (!bound && avail < c->avail) {
            c->avail = avail; /* all cyclic so far: the first one's cycle, the fewest frames */
        }
        have = 1;
    }
    free(starts);
    return rc;
}

static int crowd_length(const gpdm_model *m, const gpdm_crowd_settings *s, gpdm_crowd *c,
                        gpdm_err *err)
{
    int K = s->sample.start_frame >= 0 ? s->sample.start_frame : 0, rc;
    if (s->sample.start_frame == GPDM_SAMPLE_START_SEQUENCES) {
        rc = sequences_length(m, s, c, &K, err);
    } else {
        int seq = 0;
        while (seq + 1 < m->S && K >= m->starts[seq + 1]) seq++;
        rc = gpdm_cycle_find(m, seq, c->frame_time, &c->cycle, err);
        c->avail = m->starts[seq + 1] - K;
    }
    if (rc) return rc;
    if (s->frames > 0) {
        c->T = s->frames;
        c->length_rule = "given";
    } else if (c->cycle.cyclic) {
        c->T = (int)lround(GPDM_CROWD_CYCLIC_S / c->frame_time);
        c->length_rule = "2 s (cyclic clip)";
    } else {
        c->T = c->avail - c->max_offset;
        c->length_rule = "the clip's length";
    }
    if (c->T < 3)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "crowd: the clip has %d frames from start frame %d, %d of them phase "
                            "offsets: fewer than 3 left",
                            c->avail, K, c->max_offset);
    if (!c->cycle.cyclic && !s->extrapolate && c->T + c->max_offset > c->avail)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "crowd: the clip is not cyclic (its best loop is %.3g steps off, "
                            "cyclic needs <= %g; gpdm info MODEL): at most %d frames from start "
                            "frame %d, asked %d + %d phase offset; ask for fewer with -T, or "
                            "--extrapolate to let the dynamics run past its end",
                            c->cycle.gap_steps, GPDM_CYCLE_GAP, c->avail, K, c->T, c->max_offset);
    return GPDM_OK;
}

/* THE TEMPERATURE of K iterations (the markov energy's factor included); *step (OUT, may be
 * NULL): s. With the Laplace preconditioner the agents are posterior draws, not a diffusion
 * from one path: tau = (variety / GPDM_CROWD_VARIETY)^2, 1 at the default (and at 0). */
static double crowd_tau(const gpdm_model *m, double variety, gpdm_dyn_mode mode,
                        gpdm_sample_precond pc, int K, double *step)
{
    const double tau = gpdm_crowd_auto_tau(m, variety, K, step);
    if (pc == GPDM_SAMPLE_PRECOND_LAPLACE)
        return variety > 0 ? (variety / GPDM_CROWD_VARIETY) * (variety / GPDM_CROWD_VARIETY) : 1;
    return mode == GPDM_DYN_MARKOV ? fmax(1, tau * GPDM_CROWD_MARKOV_TAU) : tau;
}

/* THE TEMPERATURE for the counts a time budget chose (sample.h settings.tau_of) */
typedef struct crowd_tau_rule {
    const gpdm_model *m;
    double variety;
    gpdm_dyn_mode mode;
    gpdm_sample_precond precond;
} crowd_tau_rule;

static double crowd_tau_of(void *inst, int warmup, int iters)
{
    const crowd_tau_rule *r = inst;
    return crowd_tau(r->m, r->variety, r->mode, r->precond, warmup + iters, NULL);
}

/* The scene's sizes (agents, frames, unit, frame time, phase offsets) into c, and the
 * sampler's settings for it into *ss: one chain per agent, c->len frames each (the phase
 * offsets' lead-in included), at the crowd's temperature (with a time budget: tr's rule for
 * the counts it chooses), progress through pw. */
static int crowd_setup(const gpdm_model *m, const gpdm_skel *skel, const gpdm_crowd_settings *s,
                       prog_wrap *pw, crowd_tau_rule *tr, gpdm_crowd *c,
                       gpdm_sample_settings *ss /* OUT */, gpdm_err *err)
{
    c->n = s->agents;
    c->unit_m = scene_unit(skel, s->unit_m);
    c->layout = s->place.layout;
    c->min_dist = s->place.min_dist;
    c->frame_time = m->codec.frame_time * m->codec.step;
    if (!(c->frame_time > 0)) c->frame_time = 1.0 / 120;
    c->max_offset = 0;
    if (s->phase_jitter)
        c->max_offset = s->phase_max > 0 ? s->phase_max : (int)lround(1.0 / c->frame_time);
    int rc = crowd_length(m, s, c, err);
    if (rc) return rc;
    c->len = c->T + c->max_offset;
    /* THE TEMPO: a cyclic clip's agents may run up to 1 + A times faster: sample that much */
    const int nsampled = s->tempo > 0 && c->cycle.cyclic ? (int)ceil(c->len * (1 + s->tempo)) + 1 : c->len;

    *ss = s->sample;
    ss->pool = gpdm_crowd_pool_rule(ss->pool, c->n, s->pool_per);
    c->step = 0;
    ss->tau_of = NULL;
    if (s->tau_auto) {
        ss->tau = crowd_tau(m, s->variety, ss->mode, ss->precond, ss->warmup + ss->iters, &c->step);
        *tr = (crowd_tau_rule){m, s->variety, ss->mode, ss->precond};
        ss->tau_of = crowd_tau_of;
        ss->tau_inst = tr;
    }
    c->tau = ss->tau; /* a time budget's choice replaces it (crowd_sample) */
    ss->smooth = fmin(s->smooth_s / c->frame_time, 1000);
    ss->chains = c->n;
    ss->frames = nsampled;
    ss->placement = NULL;
    ss->place = GPDM_SAMPLE_PLACE_SAME;
    ss->draws_out = 1;
    ss->progress = on_progress;
    ss->progress_inst = pw;
    return GPDM_OK;
}

/* The agents' latent trajectories and poses (c->res, one chain each), the warm-up traces
 * (filled by on_progress), each agent's source seed and chain, its variety and drift
 * diagnostics, and the drift guard's redraws. */
/* SEVERAL CLIPS (crowd.h THE LENGTH): a crowd of clips that are not all cyclic is as long as
 * the shortest non-cyclic one allows; a longer non-cyclic clip then shows its most active
 * stretch of c->len frames - the window with the longest latent path, the sum of
 * |x_t+1 - x_t| over its training latents (ties: the earliest) - not its first frames (CMU
 * clips often open standing: 10_01 stands 4 s of its 6.7 s). Cyclic clips start at their
 * first frame and loop. *kout: the agents' start frames (OUT, n, the caller frees), NULL
 * when none moves (one clip, a length given with -T, a cyclic crowd, another start rule). */
static int sequence_windows(const gpdm_model *m, const gpdm_crowd_settings *s,
                            const gpdm_sample_settings *ss, const gpdm_crowd *c, int **kout,
                            gpdm_err *err)
{
    *kout = NULL;
    if (ss->start_frame != GPDM_SAMPLE_START_SEQUENCES || ss->start_frames || m->S < 2 ||
        s->frames > 0 || c->cycle.cyclic)
        return GPDM_OK;
    const int n = c->n, need = c->len, q = m->q;
    int *K = malloc(sizeof(int) * (size_t)n);
    if (!K) return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    const int slots = ss->pool > 0 && ss->warmup > 0 ? ss->pool : n;
    int rc = gpdm_sample_sequence_starts(m, n, slots, K, err);
    int moved = 0;
    for (int sq = 0; sq < m->S && !rc; sq++) {
        const int first = m->starts[sq], len = m->starts[sq + 1] - first;
        int used = 0;
        for (int i = 0; i < n; i++)
            used |= K[i] == first;
        if (!used || len <= need || need < 2) continue;
        gpdm_cycle cy;
        rc = gpdm_cycle_find(m, sq, c->frame_time, &cy, err);
        if (rc || cy.cyclic) continue;
        double sum = 0, best = -1;
        int bestK = first;
        for (int K0 = first; K0 + need <= first + len; K0++) { /* sliding window of steps */
            for (int t = K0 == first ? first : K0 + need - 2; t <= K0 + need - 2; t++) {
                double d2 = 0;
                for (int k = 0; k < q; k++) {
                    const double d = m->X[t + 1 + (size_t)k * m->N] - m->X[t + (size_t)k * m->N];
                    d2 += d * d;
                }
                sum += sqrt(d2);
            }
            if (K0 > first) {
                double d2 = 0;
                for (int k = 0; k < q; k++) {
                    const double d = m->X[K0 + (size_t)k * m->N] - m->X[K0 - 1 + (size_t)k * m->N];
                    d2 += d * d;
                }
                sum -= sqrt(d2);
            }
            if (sum > best * (1 + 1e-12)) {
                best = sum;
                bestK = K0;
            }
        }
        for (int i = 0; i < n; i++)
            if (K[i] == first) K[i] = bestK;
        moved |= bestK != first;
    }
    if (rc || !moved) {
        free(K);
        return rc;
    }
    *kout = K;
    return GPDM_OK;
}

static int crowd_sample(const gpdm_model *m, const gpdm_crowd_settings *s,
                        const gpdm_sample_settings *ss, gpdm_crowd *c, gpdm_err *err)
{
    const int n = c->n;
    if (ss->warmup > 0) {
        c->nwarm = ss->warmup;
        c->warm_chains = ss->pool > 0 && ss->pool < n ? ss->pool : n;
        const size_t nw = (size_t)ss->warmup * (size_t)c->warm_chains;
        c->warm_accept = malloc(sizeof(double) * nw);
        c->warm_eps = malloc(sizeof(double) * nw);
        if (!c->warm_accept || !c->warm_eps)
            return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
        for (size_t i = 0; i < nw; i++)
            c->warm_accept[i] = c->warm_eps[i] = NAN;
    }
    int *kwin = NULL; /* SEVERAL CLIPS: the longer non-cyclic clips' windows */
    int rc = sequence_windows(m, s, ss, c, &kwin, err);
    if (rc) return rc;
    gpdm_sample_settings run = *ss;
    if (kwin) run.start_frames = kwin;
    rc = gpdm_sample_run(m, &run, &c->res, err);
    free(kwin);
    if (rc) return rc;
    c->tau = c->res.tau;
    if (c->warm_accept && c->res.warmup < c->nwarm) { /* a time budget's shorter warm-up */
        const int w = c->res.warmup;
        for (int i = 0; i < c->warm_chains; i++)
            for (int k = 0; k < w; k++) {
                c->warm_accept[(size_t)i * w + k] = c->warm_accept[(size_t)i * c->nwarm + k];
                c->warm_eps[(size_t)i * w + k] = c->warm_eps[(size_t)i * c->nwarm + k];
            }
        c->nwarm = w;
    }
    c->diag = malloc(sizeof *c->diag * (size_t)n);
    c->src_seed = malloc(sizeof *c->src_seed * (size_t)n);
    c->src_chain = malloc(sizeof *c->src_chain * (size_t)n);
    c->src_redraws = calloc((size_t)n, sizeof *c->src_redraws);
    if (!c->diag || !c->src_seed || !c->src_chain || !c->src_redraws)
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    for (int i = 0; i < n; i++) {
        c->src_seed[i] = ss->seed;
        c->src_chain[i] = i;
    }
    const int max_shift = (int)lround(GPDM_CROWD_ALIGN_S / c->frame_time);
    rc = gpdm_crowd_variety_compute(m, &c->res, max_shift, !tempo_redoes(s, c), &c->variety,
                                    c->diag, err);
    if (!rc && s->max_drift > 0) rc = redraw_drifted(m, s, ss, c, max_shift, err);
    return rc;
}

void gpdm_crowd_tempo_clock(double A, int cyclic, uint64_t seed, int chain, int len,
                            double *tau, double *rate)
{
    const double L = len > 1 ? len - 1 : 1;
    const gpdm_rng r = gpdm_rng_make(seed, (uint32_t)chain);
    const int k = gpdm_rng_uniform(r, 0, GPDM_RNG_TEMPO, 0) < 0.5 ? 1 : 2;
    const double u = 2 * gpdm_rng_uniform(r, 0, GPDM_RNG_TEMPO, 1) - 1;
    const double phi = 2 * M_PI * gpdm_rng_uniform(r, 0, GPDM_RNG_TEMPO, 2);
    const double pace = cyclic ? 1 + A * (2 * gpdm_rng_uniform(r, 0, GPDM_RNG_TEMPO, 3) - 1) : 1;
    const double a = (cyclic ? 0.5 : 1.5) * A * u;
    const double w = 2 * M_PI * k / L, amp = a / w;
    for (int t = 0; t < len; t++) {
        tau[t] = pace * t + amp * (sin(w * t + phi) - sin(phi));
        rate[t] = pace + a * cos(w * t + phi);
    }
}

/* THE TEMPO (crowd.h): agent i's poses (column-major, ld MT, rows from its first) and
 * latents (q per frame) replayed on its own clock over its first c->len frames; buf holds
 * 3 c->len values. */
static void tempo_warp(const gpdm_model *m, const gpdm_crowd_settings *s, gpdm_crowd *c, int i,
                       double *buf)
{
    const int len = c->len, ns = c->res.T, q = c->res.q, D = c->res.D;
    double *tau = buf + len, *rate = buf + 2 * (size_t)len;
    gpdm_crowd_tempo_clock(s->tempo, c->cycle.cyclic, c->src_seed[i], c->src_chain[i], len, tau,
                           rate);
    const size_t MT = (size_t)c->res.M * ns, o = (size_t)i * ns;
    for (int j = -q; j < D; j++) { /* latent coordinates, then pose columns */
        double *v = j < 0 ? c->res.latent + o * q + (j + q) : c->res.poses + o + (size_t)j * MT;
        const size_t st = j < 0 ? (size_t)q : 1;
        const int vel = j >= 0 && m->codec.col_role[j] == GPDM_POSE_ROOT_VEL;
        for (int t = 0; t < len; t++) {
            const double tt = fmin(fmax(tau[t], 0), ns - 1);
            const int t0 = (int)floor(tt), t1 = t0 + 1 < ns ? t0 + 1 : t0;
            const double f = tt - t0;
            buf[t] = (1 - f) * v[(size_t)t0 * st] + f * v[(size_t)t1 * st];
            if (vel) buf[t] *= rate[t];
        }
        for (int t = 0; t < len; t++) v[(size_t)t * st] = buf[t];
    }
}

static int crowd_tempo(const gpdm_model *m, const gpdm_crowd_settings *s, gpdm_crowd *c,
                       gpdm_err *err)
{
    if (!tempo_redoes(s, c)) return GPDM_OK;
    double *buf = malloc(sizeof(double) * 3 * (size_t)c->len);
    if (!buf) return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    for (int i = 0; i < c->n; i++) tempo_warp(m, s, c, i, buf);
    free(buf);
    /* the variety and drift diagnostics of what will be written */
    const int max_shift = (int)lround(GPDM_CROWD_ALIGN_S / c->frame_time);
    int rc = gpdm_crowd_variety_compute(m, &c->res, max_shift, 1, &c->variety, c->diag, err);
    c->drifted = 0;
    for (int i = 0; i < c->n && !rc; i++) c->drifted += s->max_drift > 0 && c->diag[i].drift_ls > s->max_drift;
    return rc;
}

/* Each agent's root path at heading 0 relative to its first frame, metres, into c->rel
 * (n x len x 2: x, z), and the travel direction: the mean displacement over the agents
 * (walking in place: 0). */
static int crowd_root_paths(const gpdm_model *m, const gpdm_skel *skel,
                            const gpdm_crowd_settings *s, gpdm_crowd *c, gpdm_err *err)
{
    const int n = c->n;
    c->rel = malloc(sizeof(double) * 2 * (size_t)n * (size_t)c->len);
    if (!c->rel) return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    if (s->foot_lock) {
        c->lock = malloc(sizeof(double) * 2 * (size_t)n * (size_t)c->len);
        c->lock_stat = calloc((size_t)n, sizeof *c->lock_stat);
        if (!c->lock || !c->lock_stat)
            return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    }
    double sx = 0, sz = 0;
    gpdm_motion mot;
    memset(&mot, 0, sizeof mot);
    for (int i = 0; i < n; i++) {
        c->res.motion[i].start_x = c->res.motion[i].start_z = 0;
        c->res.motion[i].heading_deg = 0;
        int rc = gpdm_sample_decode(m, skel, &c->res, i, &mot, err);
        if (rc) {
            gpdm_motion_free(&mot);
            return rc;
        }
        double *lk = c->lock ? c->lock + (size_t)i * c->len * 2 : NULL;
        gpdm_motion view = mot; /* its first len frames (the sampler may have made more) */
        view.nframes = c->len < mot.nframes ? c->len : mot.nframes;
        if (lk) rc = gpdm_footlock_offsets(skel, &view, c->unit_m, &s->lock, lk, &c->lock_stat[i], err);
        if (rc) {
            gpdm_motion_free(&mot);
            return rc;
        }
        double p0[3], p[3];
        gpdm_pose_root_position(skel, mot.data, p0);
        for (int f = 0; f < c->len; f++) {
            gpdm_pose_root_position(skel, mot.data + (size_t)f * mot.nchan, p);
            c->rel[((size_t)i * c->len + f) * 2] = (p[0] - p0[0]) * c->unit_m + (lk ? lk[2 * f] : 0);
            c->rel[((size_t)i * c->len + f) * 2 + 1] =
                (p[2] - p0[2]) * c->unit_m + (lk ? lk[2 * f + 1] : 0);
        }
        sx += c->rel[((size_t)i * c->len + c->len - 1) * 2];
        sz += c->rel[((size_t)i * c->len + c->len - 1) * 2 + 1];
        gpdm_motion_free(&mot);
    }
    c->travel_yaw = hypot(sx, sz) > 1e-3 * n ? atan2(sx, sz) * (180.0 / M_PI) : 0;
    return GPDM_OK;
}

/* Agent i's foot-lock offsets (at heading 0, from its frame `offset` on) turned with its
 * heading and added to the root translation of its BVH motion bm (metres). */
static void add_lock(const gpdm_skel *bs, const gpdm_crowd *c, int i, gpdm_motion *bm)
{
    const gpdm_joint *r = &bs->joints[0];
    int cx = -1, cz = -1;
    for (int k = 0; k < r->nchan; k++) {
        if (r->chan[k] == GPDM_CH_TX) cx = r->chan_first + k;
        if (r->chan[k] == GPDM_CH_TZ) cz = r->chan_first + k;
    }
    if (cx < 0 || cz < 0) return;
    const gpdm_crowd_agent *a = &c->place.agent[i];
    const double *lk = c->lock + (size_t)i * c->len * 2;
    for (int t = 0; t < bm->nframes; t++) {
        double dx, dz;
        rot_y(a->heading_deg, lk[2 * (t + a->offset)], lk[2 * (t + a->offset) + 1], &dx, &dz);
        bm->data[(size_t)t * bm->nchan + cx] += dx;
        bm->data[(size_t)t * bm->nchan + cz] += dz;
    }
}

/* Agent i decoded at its placed start and heading, trimmed to its T frames from its phase
 * offset, as a BVH motion in metres (c->motion[i]; agent 0's BVH skeleton kept in c->skel). */
static int crowd_decode_placed(const gpdm_model *m, const gpdm_skel *skel, int i, gpdm_crowd *c,
                               gpdm_err *err)
{
    const gpdm_crowd_agent *a = &c->place.agent[i];
    const double *r0 = c->rel + ((size_t)i * c->len + a->offset) * 2;
    double dx, dz;
    rot_y(a->heading_deg, r0[0], r0[1], &dx, &dz);
    /* own frame 0 such that frame `offset` lands on the layout point */
    c->res.motion[i].start_x = (a->x - dx) / c->unit_m;
    c->res.motion[i].start_z = (a->z - dz) / c->unit_m;
    c->res.motion[i].heading_deg = a->heading_deg;
    gpdm_motion mot, trim;
    memset(&mot, 0, sizeof mot);
    memset(&trim, 0, sizeof trim);
    int rc = gpdm_sample_decode(m, skel, &c->res, i, &mot, err);
    if (!rc) rc = gpdm_motion_alloc(&trim, c->T, mot.nchan, mot.frame_time, err);
    if (rc) {
        gpdm_motion_free(&mot);
        return rc;
    }
    memcpy(trim.data, mot.data + (size_t)a->offset * mot.nchan,
           sizeof(double) * (size_t)c->T * mot.nchan);
    gpdm_motion_free(&mot);
    gpdm_skel bs;
    rc = gpdm_convert_to_bvh(skel, &trim, c->unit_m, &bs, &c->motion[i], err);
    gpdm_motion_free(&trim);
    if (rc) return rc;
    if (c->lock) add_lock(&bs, c, i, &c->motion[i]);
    if (i == 0)
        c->skel = bs;
    else
        gpdm_skel_free(&bs);
    return GPDM_OK;
}

/* The placement's guarantee, re-measured on what will be written (FK roots of the final
 * motions): the closest pair into c->closest*, an error if it is nearer than min_dist. */
static int crowd_check_spacing(const gpdm_crowd_settings *s, gpdm_crowd *c, gpdm_err *err)
{
    const int n = c->n, T = c->T;
    double *W = calloc(2 * (size_t)n * (size_t)T, sizeof(double));
    if (!W) return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    for (int i = 0; i < n; i++)
        for (int t = 0; t < T; t++) {
            double p[3];
            gpdm_pose_root_position(&c->skel, c->motion[i].data + (size_t)t * c->motion[i].nchan,
                                    p);
            W[((size_t)i * T + t) * 2] = p[0];
            W[((size_t)i * T + t) * 2 + 1] = p[2];
        }
    c->closest = gpdm_crowd_min_distance(W, n, T, &c->closest_a, &c->closest_b, &c->closest_frame);
    free(W);
    if (n > 1 && s->place.min_dist > 0 && !(c->closest >= s->place.min_dist * (1 - 1e-9)))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                            "crowd: internal error: agents %d and %d are %.6g m apart at frame %d "
                            "in the decoded motions (placement promised >= %g m)",
                            c->closest_a, c->closest_b, c->closest, c->closest_frame,
                            s->place.min_dist);
    return GPDM_OK;
}

/* The stages: sample the agents, their root paths, the placement, the placed motions and
 * the spacing check; the timings of the three phases. */
int gpdm_crowd_build(const gpdm_model *m, const gpdm_skel *skel, const gpdm_crowd_settings *s,
                     gpdm_crowd *c, gpdm_err *err)
{
    gpdm_crowd_free(c);
    if (!m || !skel || !s || !c) return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: bad arguments");
    int rc = crowd_settings_check(s, err);
    if (rc) return rc;
    const double t0 = now_s();
    prog_wrap pw = {s->sample.progress, s->sample.progress_inst, c};
    crowd_tau_rule tr;
    gpdm_sample_settings ss;
    rc = crowd_setup(m, skel, s, &pw, &tr, c, &ss, err);
    if (!rc) rc = crowd_sample(m, s, &ss, c, err);
    if (rc) goto fail;
    c->t_sample = now_s() - t0;

    const double t1 = now_s();
    rc = crowd_tempo(m, s, c, err);
    if (!rc) rc = crowd_root_paths(m, skel, s, c, err);
    if (rc) goto fail;
    gpdm_crowd_place_opts po = s->place;
    po.seed = s->sample.seed;
    po.travel_yaw = c->travel_yaw;
    po.max_offset = c->max_offset;
    gpdm_crowd_paths paths = {c->n, c->T, c->len, c->rel};
    rc = gpdm_crowd_place(&paths, &po, &c->place, err);
    if (rc) goto fail;
    c->t_place = now_s() - t1;

    const double t2 = now_s();
    c->motion = calloc((size_t)c->n, sizeof *c->motion);
    if (!c->motion) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
        goto fail;
    }
    for (int i = 0; i < c->n && !rc; i++)
        rc = crowd_decode_placed(m, skel, i, c, err);
    if (!rc && s->foot_lock && s->lock.legs) { /* footlock.h LEGS, on the placed motions */
        c->legs_stat = calloc((size_t)c->n, sizeof *c->legs_stat);
        if (!c->legs_stat) rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
        for (int i = 0; i < c->n && !rc; i++)
            rc = gpdm_footlock_legs(&c->skel, &c->motion[i], 1.0, &s->lock, &c->legs_stat[i], err);
    }
    if (!rc) rc = crowd_check_spacing(s, c, err);
    if (rc) goto fail;
    c->t_build = now_s() - t2;
    return GPDM_OK;
fail:
    gpdm_crowd_free(c);
    return rc;
}

/* ---- files ----------------------------------------------------------------------------- */

/* The sRGB transfer function inverted (IEC 61966-2-1): an sRGB component 0..1 -> linear. */
static double srgb_to_linear(double c)
{
    return c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4);
}

int gpdm_crowd_color(int i)
{
    return (i + 3 * (i / 10)) % 10;
}

void gpdm_crowd_agent_file(int i, char *buf, size_t n)
{
    snprintf(buf, n, "agents/agent_%03d.bvh", i);
}

/* manifest sections (write_manifest) */
static void manifest_placement(gpdm_json *j, const gpdm_crowd_settings *s, const gpdm_crowd *c)
{
    gpdm_json_obj_begin(j, "placement");
    gpdm_json_str(j, "layout", gpdm_crowd_layout_name(s->place.layout));
    gpdm_json_num(j, "spacing_m", s->place.spacing);
    gpdm_json_num(j, "spacing_used_m", c->place.spacing);
    gpdm_json_num(j, "min_distance_m", s->place.min_dist);
    gpdm_json_num(j, "heading_jitter_deg", s->place.heading_jitter);
    gpdm_json_num(j, "travel_yaw_deg", c->travel_yaw);
    gpdm_json_bool(j, "phase_jitter", s->phase_jitter);
    gpdm_json_int(j, "max_offset_frames", c->max_offset);
    gpdm_json_str(j, "offset_rule", "agent shows frames offset .. offset+frames-1 of its motion");
    gpdm_json_int(j, "sampled_frames", c->len);
    gpdm_json_int(j, "spacing_growths", c->place.grows);
    gpdm_json_int(j, "rounds", c->place.rounds);
    gpdm_json_int(j, "replacements", c->place.replaced);
    gpdm_json_num(j, "closest_m", c->closest);
    gpdm_json_arr_begin(j, "closest_pair");
    gpdm_json_int(j, NULL, c->closest_a);
    gpdm_json_int(j, NULL, c->closest_b);
    gpdm_json_arr_end(j);
    gpdm_json_int(j, "closest_frame", c->closest_frame);
    gpdm_json_obj_end(j);
}

static void manifest_sampling(gpdm_json *j, const gpdm_model *m, const gpdm_crowd_settings *s,
                              const gpdm_crowd *c, const char *seed)
{
    gpdm_json_obj_begin(j, "sampling");
    gpdm_json_str(j, "seed", seed);
    gpdm_json_num(j, "tau", c->tau);
    if (s->tau_auto) {
        char rule[160];
        if (s->sample.precond == GPDM_SAMPLE_PRECOND_LAPLACE)
            snprintf(rule, sizeof rule,
                     "(variety / %g)^2, 1 at variety 0 (Laplace preconditioner: posterior draws; "
                     "crowd.h THE TEMPERATURE)",
                     GPDM_CROWD_VARIETY);
        else if (s->sample.mode == GPDM_DYN_MARKOV)
            snprintf(rule, sizeof rule,
                     "max(1, %g max(1, a4 (variety * step)^2 * %d / (warmup + iters))) (markov "
                     "energy; crowd.h THE TEMPERATURE)",
                     GPDM_CROWD_MARKOV_TAU, GPDM_CROWD_VARIETY_ITERS);
        else
            snprintf(rule, sizeof rule,
                     "max(1, a4 (variety * step)^2 * %d / (warmup + iters)) (crowd.h THE "
                     "TEMPERATURE)",
                     GPDM_CROWD_VARIETY_ITERS);
        gpdm_json_str(j, "tau_rule", rule);
        gpdm_json_num(j, "variety", s->variety);
        gpdm_json_num(j, "step", c->step);
        gpdm_json_num(j, "noise_sd", sqrt(c->tau / m->a[3])); /* one-step, at this tau */
    } else {
        gpdm_json_str(j, "tau_rule", "given");
    }
    if (s->sample.start_frame == GPDM_SAMPLE_START_RANDOM)
        gpdm_json_str(j, "start_frame", "random");
    else if (s->sample.start_frame == GPDM_SAMPLE_START_SEQUENCES)
        gpdm_json_str(j, "start_frame", "sequences");
    else
        gpdm_json_int(j, "start_frame", s->sample.start_frame);
    gpdm_json_str(j, "preset", gpdm_sample_preset_name(s->sample.preset));
    gpdm_json_int(j, "warmup", c->res.warmup); /* as run: the settings', or the budget's */
    gpdm_json_int(j, "iters", c->res.iters);
    gpdm_json_int(j, "leapfrog", s->sample.leapfrog);
    gpdm_json_int(j, "pool", c->res.pool_chains);
    gpdm_json_str(j, "precond", gpdm_sample_precond_name(s->sample.precond));
    if (s->sample.pool == GPDM_CROWD_POOL_AUTO) {
        char rule[96];
        snprintf(rule, sizeof rule, "max(%d, ceil(agents / %d)) (crowd.h THE SAMPLER)",
                 GPDM_CROWD_POOL, s->pool_per);
        gpdm_json_str(j, "pool_rule", rule);
    }
    if (c->res.budget.budget_s > 0)
        gpdm_sample_budget_json(j, &c->res.budget,
                                "the sampler from its start to the end of HMC (timings.sample_s "
                                "also holds the reconstruction, the drift guard and the "
                                "variety)");
    if (c->res.pool_chains > 0) gpdm_json_num(j, "pool_eps", c->res.pool_eps);
    gpdm_json_int(j, "energy_calls", c->res.hmc.energy_calls);
    gpdm_json_int(j, "chain_evaluations", c->res.hmc.energy_calls * (long)c->res.C +
                                              c->res.pool_calls * (long)c->res.pool_chains);
    gpdm_json_num(j, "smooth_s", s->smooth_s);
    gpdm_json_num(j, "tempo", s->tempo);
    gpdm_json_str(j, "init", s->sample.init == GPDM_SAMPLE_INIT_TRAINING ? "training" : "mean");
    gpdm_json_bool(j, "foot_lock", s->foot_lock);
    if (s->foot_lock) {
        gpdm_json_num(j, "foot_contact_m", s->lock.contact_m);
        gpdm_json_num(j, "foot_lock_smooth_frames", s->lock.smooth);
        gpdm_json_bool(j, "leg_lock", s->lock.legs);
        if (s->lock.legs) {
            gpdm_json_num(j, "leg_lock_ease_s", s->lock.ease_s);
            gpdm_json_num(j, "leg_lock_smooth_frames", s->lock.legs_smooth);
        }
    }
    gpdm_json_str(j, "mode", s->sample.mode == GPDM_DYN_MARKOV ? "markov" : "joint");
    gpdm_gen_pred_json(j, &c->res.predictor);
    gpdm_json_str(j, "backend", c->res.backend_desc);
    gpdm_json_num(j, "mean_accept", c->res.hmc.mean_accept);
    gpdm_json_int(j, "divergences", c->res.hmc.total_divergences);
    gpdm_json_num(j, "rhat_logp", c->res.rhat_logp);
    gpdm_json_num(j, "ess_bulk_logp", c->res.ess_bulk_logp);
    gpdm_json_num(j, "sigma2_mean", c->res.sigma2_stat.mean);
    gpdm_json_num(j, "nearest_training_pose_deg", c->res.nearest_stat.mean);
    gpdm_json_int(j, "fallbacks", c->res.fallbacks);
    gpdm_json_obj_begin(j, "model_sizes");
    gpdm_json_int(j, "N", m->N);
    gpdm_json_int(j, "D", m->D);
    gpdm_json_int(j, "q", m->q);
    gpdm_json_obj_end(j);
    gpdm_json_obj_end(j);
}

/* agent i: file, node, placement, source seed/chain, chain diagnostics, variety */
/* the training sequence holding model row K */
static int sequence_of(const gpdm_model *m, int K)
{
    int q = 0;
    while (q + 1 < m->S && K >= m->starts[q + 1]) q++;
    return q;
}

/* START_SEQUENCES: the model's training sequences, and how many agents start from each */
static void manifest_sequences(gpdm_json *j, const gpdm_model *m, const gpdm_crowd *c)
{
    gpdm_json_arr_begin(j, "sequences");
    for (int q = 0; q < m->S; q++) {
        int agents = 0, start = m->starts[q];
        for (int i = 0; i < c->n; i++)
            if (sequence_of(m, c->res.chain[i].start_frame) == q && !agents++)
                start = c->res.chain[i].start_frame;
        gpdm_cycle cy;
        gpdm_err e;
        gpdm_err_clear(&e);
        const int cyc = gpdm_cycle_find(m, q, c->frame_time, &cy, &e) == GPDM_OK;
        gpdm_json_obj_begin(j, NULL);
        gpdm_json_int(j, "sequence", q);
        gpdm_json_str(j, "motion", q < m->nmotion ? m->motion_path[q] : "");
        gpdm_json_int(j, "first_frame", m->starts[q]);
        gpdm_json_int(j, "frames", m->starts[q + 1] - m->starts[q]);
        gpdm_json_int(j, "start_frame", start); /* its agents' (a window of a longer clip) */
        if (cyc) gpdm_json_bool(j, "cyclic", cy.cyclic);
        gpdm_json_int(j, "agents", agents);
        gpdm_json_obj_end(j);
    }
    gpdm_json_arr_end(j);
}

static void manifest_agent(gpdm_json *j, const gpdm_model *m, const gpdm_crowd_settings *s,
                           const gpdm_crowd *c, int i)
{
    const gpdm_crowd_agent *a = &c->place.agent[i];
    const gpdm_sample_chain *ch = &c->res.chain[i];
    const gpdm_sample_motion *mo = &c->res.motion[i];
    char file[64], node[32];
    gpdm_crowd_agent_file(i, file, sizeof file);
    snprintf(node, sizeof node, "agent_%03d", i);
    gpdm_json_obj_begin(j, NULL);
    gpdm_json_int(j, "id", i);
    gpdm_json_str(j, "file", file);
    gpdm_json_str(j, "node", node);
    gpdm_json_arr_begin(j, "position_m");
    gpdm_json_num(j, NULL, a->x);
    gpdm_json_num(j, NULL, a->z);
    gpdm_json_arr_end(j);
    gpdm_json_num(j, "heading_deg", a->heading_deg);
    gpdm_json_int(j, "offset_frames", a->offset);
    char aseed[32];
    snprintf(aseed, sizeof aseed, "%llu",
             (unsigned long long)(c->src_seed ? c->src_seed[i] : s->sample.seed));
    gpdm_json_str(j, "seed", aseed);
    gpdm_json_int(j, "chain", c->src_chain ? c->src_chain[i] : i);
    gpdm_json_int(j, "redraws", c->src_redraws ? c->src_redraws[i] : 0);
    gpdm_json_int(j, "replacements", a->replaced);
    /* the training sequence (model rows starts[q] ..) and clip it started from */
    const int q = sequence_of(m, ch->start_frame);
    gpdm_json_int(j, "sequence", q);
    gpdm_json_str(j, "sequence_motion", q < m->nmotion ? m->motion_path[q] : "");
    gpdm_json_obj_begin(j, "chain_diagnostics");
    gpdm_json_int(j, "start_frame", ch->start_frame);
    gpdm_json_num(j, "accept_rate", ch->accept_rate);
    gpdm_json_num(j, "accept_stat", ch->accept_stat);
    gpdm_json_num(j, "eps", ch->eps);
    gpdm_json_int(j, "divergences", ch->divergences);
    gpdm_json_int(j, "warmup_divergences", ch->warmup_divergences);
    gpdm_json_num(j, "E", mo->E);
    gpdm_json_num(j, "sigma2_mean", mo->sigma2_mean);
    gpdm_json_num(j, "sigma2_max", mo->sigma2_max);
    gpdm_json_num(j, "nearest_mean_deg", mo->nearest_mean);
    gpdm_json_num(j, "nearest_max_deg", mo->nearest_max);
    gpdm_json_str(j, "fallback",
                  mo->fallback == 0 ? "none"
                                    : (mo->fallback == 1 ? "earlier-draw" : "optimised-start"));
    gpdm_json_obj_end(j);
    if (c->has_quality) {
        const gpdm_quality_agent *qa = &c->quality.agent[i];
        gpdm_json_obj_begin(j, "quality");
        gpdm_json_num(j, "jitter_mps2", qa->jitter);
        gpdm_json_num(j, "skate_mps", qa->skate);
        gpdm_json_num(j, "nearest_mean_cm", qa->nearest_mean_cm);
        gpdm_json_num(j, "nearest_max_cm", qa->nearest_max_cm);
        gpdm_json_int(j, "most_similar_agent", qa->closest);
        gpdm_json_num(j, "most_similar_cm", qa->closest_cm);
        gpdm_json_obj_end(j);
    }
    if (c->lock_stat) {
        const gpdm_footlock_stat *ls = &c->lock_stat[i];
        gpdm_json_obj_begin(j, "foot_lock");
        gpdm_json_int(j, "contact_frame_pairs", ls->contact_pairs);
        gpdm_json_num(j, "slide_before_mps", ls->slide_before);
        gpdm_json_num(j, "max_root_offset_m", ls->max_offset_m);
        if (c->legs_stat) {
            const gpdm_footlock_legs_stat *lg = &c->legs_stat[i];
            gpdm_json_int(j, "legs", lg->legs);
            gpdm_json_int(j, "leg_contact_frame_pairs", lg->contact_pairs);
            gpdm_json_int(j, "leg_out_of_reach_frames", lg->out_of_reach);
            gpdm_json_num(j, "max_ankle_shift_m", lg->max_shift_m);
        }
        gpdm_json_obj_end(j);
    }
    if (c->diag) {
        const gpdm_crowd_diag *dg = &c->diag[i];
        gpdm_json_obj_begin(j, "variety");
        gpdm_json_int(j, "most_similar_agent", dg->similar);
        gpdm_json_num(j, "most_similar_deg", dg->similar_deg);
        gpdm_json_int(j, "most_similar_shift_frames", dg->similar_shift);
        gpdm_json_num(j, "latent_drift", dg->drift);
        gpdm_json_num(j, "latent_drift_ls", dg->drift_ls);
        gpdm_json_num(j, "sigma2_max", dg->sigma2_max);
        gpdm_json_num(j, "nearest_max_deg", dg->nearest_max);
        gpdm_json_obj_end(j);
    }
    gpdm_json_obj_end(j);
}

static void manifest_variety(gpdm_json *j, const gpdm_crowd_settings *s, const gpdm_crowd *c)
{
    const gpdm_crowd_variety *v = &c->variety;
    gpdm_json_obj_begin(j, "variety");
    gpdm_json_str(j, "measure",
                  "aligned RMS joint-angle distance between two agents, degrees "
                  "(best time shift within +-max_shift frames; crowd.h VARIETY AND DRIFT)");
    gpdm_json_num(j, "spread_mean_deg", v->spread_mean_deg);
    gpdm_json_num(j, "spread_min_deg", v->spread_min_deg);
    gpdm_json_arr_begin(j, "most_similar_pair");
    gpdm_json_int(j, NULL, v->min_a);
    gpdm_json_int(j, NULL, v->min_b);
    gpdm_json_arr_end(j);
    gpdm_json_int(j, "pairs", v->pairs);
    gpdm_json_int(j, "max_shift_frames", v->max_shift);
    gpdm_json_int(j, "angle_columns", v->columns);
    gpdm_json_num(j, "dyn_length_scale", v->ls_dyn);
    gpdm_json_num(j, "latent_drift_ls_max", v->drift_ls_max);
    gpdm_json_num(j, "max_drift_ls", s->max_drift);
    gpdm_json_int(j, "redraw_rounds", s->redraw);
    gpdm_json_int(j, "redraw_rounds_run", c->rounds);
    gpdm_json_int(j, "agents_redrawn", c->redrawn);
    gpdm_json_int(j, "agents_drifted", c->drifted);
    gpdm_json_num(j, "nearest_max_deg", c->res.nearest_stat.max);
    gpdm_json_num(j, "sigma2_max", c->res.sigma2_stat.max);
    gpdm_json_obj_end(j);
}

static int write_manifest(const char *path, const char *model_path, const char *skel_path,
                          const gpdm_model *m, const gpdm_crowd_settings *s, const gpdm_crowd *c,
                          double t_write, gpdm_err *err)
{
    gpdm_afile f;
    int rc = gpdm_afile_open(&f, path, err);
    if (rc) return rc;
    gpdm_json j;
    gpdm_json_init(&j, f.fp);
    char seed[32];
    snprintf(seed, sizeof seed, "%llu", (unsigned long long)s->sample.seed);
    gpdm_json_obj_begin(&j, NULL);
    gpdm_json_str(&j, "type", "crowd");
    gpdm_json_int(&j, "version", 1);
    gpdm_json_str(&j, "model", model_path ? model_path : "");
    gpdm_json_str(&j, "skeleton", skel_path ? skel_path : "");
    gpdm_json_str(&j, "scene", "scene.gltf");
    gpdm_json_str(&j, "scene_format", "glTF 2.0: a skin, a skinned body and an armature per agent, one animation");
    gpdm_json_str(&j, "units", "m");
    gpdm_json_str(&j, "up", "+y");
    gpdm_json_str(&j, "forward", "+z");
    gpdm_json_num(&j, "unit_m", c->unit_m);
    gpdm_json_int(&j, "agent_count", c->n);
    gpdm_json_int(&j, "frames", c->T);
    gpdm_json_num(&j, "frame_time", c->frame_time);
    gpdm_json_num(&j, "fps", 1.0 / c->frame_time);
    gpdm_json_obj_begin(&j, "clip");
    gpdm_json_bool(&j, "cyclic", c->cycle.cyclic);
    gpdm_json_int(&j, "frames_from_start", c->avail);
    gpdm_json_num(&j, "loop_gap_steps", c->cycle.gap_steps);
    gpdm_json_int(&j, "loop_start", c->cycle.loop_end < 0 ? -1 : c->cycle.loop_start - c->cycle.first);
    gpdm_json_int(&j, "loop_end", c->cycle.loop_end < 0 ? -1 : c->cycle.loop_end - c->cycle.first);
    gpdm_json_num(&j, "period_s", c->cycle.period_s);
    gpdm_json_str(&j, "length_rule", c->length_rule ? c->length_rule : "given");
    manifest_sequences(&j, m, c);
    gpdm_json_obj_end(&j);
    manifest_placement(&j, s, c);
    manifest_sampling(&j, m, s, c, seed);
    gpdm_json_arr_begin(&j, "agents");
    for (int i = 0; i < c->n; i++)
        manifest_agent(&j, m, s, c, i);
    gpdm_json_arr_end(&j);
    if (c->diag) manifest_variety(&j, s, c);
    if (c->has_quality) {
        gpdm_json_obj_begin(&j, "quality");
        gpdm_quality_json(&j, &c->quality, NULL, c->quality_train, NULL);
        gpdm_json_obj_end(&j);
    }
    gpdm_json_obj_begin(&j, "timings");
    gpdm_json_num(&j, "sample_s", c->t_sample);
    /* the first sampling run's stages (the drift guard's redraws are in sample_s only) */
    gpdm_json_num(&j, "sample_optimise_s", c->res.t_opt);
    gpdm_json_num(&j, "sample_pool_s", c->res.t_pool);
    gpdm_json_num(&j, "sample_precond_s", c->res.t_precond);
    gpdm_json_num(&j, "sample_hmc_s", c->res.t_hmc);
    gpdm_json_num(&j, "sample_reconstruct_s", c->res.t_recon);
    gpdm_json_num(&j, "place_s", c->t_place);
    gpdm_json_num(&j, "build_s", c->t_build);
    gpdm_json_num(&j, "write_s", t_write);
    gpdm_json_obj_end(&j);
    gpdm_json_obj_end(&j);
    fputc('\n', f.fp);
    return gpdm_afile_commit(&f, err);
}

int gpdm_crowd_measure(gpdm_crowd *c, const gpdm_model *m, const gpdm_skel *ts,
                       const gpdm_motion *train, const char *train_name, gpdm_err *err)
{
    if (!c || !m || !ts || !train || !c->motion)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: nothing to measure");
    gpdm_quality_input *in = calloc((size_t)c->n, sizeof *in);
    if (!in) return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    for (int i = 0; i < c->n; i++) {
        in[i].skel = &c->skel;
        in[i].motion = &c->motion[i];
        in[i].unit_m = 1.0; /* the agents are written in metres */
    }
    gpdm_quality_input ti = {ts, train, c->unit_m, train_name};
    gpdm_quality_opts o;
    gpdm_quality_opts_default(&o);
    o.subsample = m->codec.step > 0 ? m->codec.step : 1;
    gpdm_quality_result_free(&c->quality);
    c->has_quality = 0;
    int rc = gpdm_quality_measure(&ti, in, c->n, &o, &c->quality, err);
    free(in);
    if (rc) return rc;
    c->has_quality = 1;
    snprintf(c->quality_train, sizeof c->quality_train, "%s", train_name ? train_name : "");
    return GPDM_OK;
}

int gpdm_crowd_write(const char *dir, const char *model_path, const char *skel_path,
                     const gpdm_model *m, const gpdm_crowd_settings *s, const gpdm_crowd *c,
                     gpdm_err *err)
{
    if (!dir || !m || !s || !c || !c->motion)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: nothing to write");
    const double t0 = now_s();
    const size_t dl = strlen(dir);
    char path[GPDM_MODEL_PATH_MAX + 64];
    if (dl + 40 >= GPDM_MODEL_PATH_MAX)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "crowd: output folder name too long");
    int rc = gpdm_mkdir_p(dir, "crowd", err);
    snprintf(path, sizeof path, "%s/agents", dir);
    if (!rc) rc = gpdm_mkdir_p(path, "crowd", err);
    for (int i = 0; i < c->n && !rc; i++) {
        char file[64];
        gpdm_crowd_agent_file(i, file, sizeof file);
        snprintf(path, sizeof path, "%s/%s", dir, file);
        rc = gpdm_bvh_write(path, &c->skel, &c->motion[i], err);
    }
    if (rc) return rc;
    gpdm_gltf_agent *ga = calloc((size_t)c->n, sizeof *ga);
    char(*names)[32] = calloc((size_t)c->n, sizeof *names);
    if (!ga || !names) {
        free(ga);
        free(names);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "crowd: out of memory");
    }
    for (int i = 0; i < c->n; i++) {
        snprintf(names[i], sizeof names[i], "agent_%03d", i);
        gpdm_viz_rgb col = gpdm_viz_palette(gpdm_crowd_color(i));
        ga[i].skel = &c->skel;
        ga[i].motion = &c->motion[i];
        ga[i].name = names[i];
        /* the palette is sRGB (the PNG previews' colours); glTF's baseColorFactor is linear */
        ga[i].rgb[0] = srgb_to_linear(col.r);
        ga[i].rgb[1] = srgb_to_linear(col.g);
        ga[i].rgb[2] = srgb_to_linear(col.b);
    }
    gpdm_gltf_opts go;
    gpdm_gltf_opts_init(&go);
    snprintf(path, sizeof path, "%s/scene.gltf", dir);
    rc = gpdm_gltf_write_scene(path, ga, c->n, &go, err);
    free(ga);
    free(names);
    if (rc) return rc;
    snprintf(path, sizeof path, "%s/crowd.json", dir);
    return write_manifest(path, model_path, skel_path, m, s, c, now_s() - t0, err);
}
