/* footlock_legs: planted feet through the legs' joints (footlock.h LEGS). */
#include "crowd/footlock.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap_convert.h"
#include "gen/sample.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define LEGS_W0_M   0.005 /* the 5 mm of the contact weight 1 / (h + 5 mm), as the root stage */
#define LEGS_REACH  0.9999 /* the farthest a target may be from the hip, times l1 + l2 */

/* ---- small 3-vector / 3x3 helpers (row-major, column vectors) ---- */
static void sub3(const double *a, const double *b, double *o)
{
    o[0] = a[0] - b[0], o[1] = a[1] - b[1], o[2] = a[2] - b[2];
}
static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static double norm3(const double *a) { return sqrt(dot3(a, a)); }
static void cross3(const double *a, const double *b, double *o)
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}
static void mat_vec(const double R[9], const double *v, double *o)
{
    double t[3];
    for (int r = 0; r < 3; r++) t[r] = R[3 * r] * v[0] + R[3 * r + 1] * v[1] + R[3 * r + 2] * v[2];
    memcpy(o, t, sizeof t);
}
/* Rotation by angle (radians) about unit axis n (Rodrigues). */
static void axis_angle(const double *n, double ang, double R[9])
{
    const double c = cos(ang), s = sin(ang), C = 1 - c;
    const double x = n[0], y = n[1], z = n[2];
    const double M[9] = {c + x * x * C,     x * y * C - z * s, x * z * C + y * s,
                         y * x * C + z * s, c + y * y * C,     y * z * C - x * s,
                         z * x * C - y * s, z * y * C + x * s, c + z * z * C};
    memcpy(R, M, sizeof M);
}
/* The smallest rotation taking the direction of a onto the direction of b. */
static void rot_between(const double *a, const double *b, double R[9])
{
    double n[3];
    cross3(a, b, n);
    const double s = norm3(n), c = dot3(a, b);
    if (!(s > 1e-12 * norm3(a) * norm3(b))) {
        gpdm_mat3_identity(R); /* parallel (the IK never asks for antiparallel) */
        return;
    }
    for (int k = 0; k < 3; k++) n[k] /= s;
    axis_angle(n, atan2(s, c), R);
}

/* ---- rotation channels of any order ---- */
typedef struct rotchan {
    int col[3]; /* frame columns of the three rotation channels, in file order */
    int ax[3];  /* their axes 0 x, 1 y, 2 z */
} rotchan;

/* The joint's three rotation channels of distinct axes; 0 when it has not exactly those. */
static int rotchan_of(const gpdm_joint *jt, rotchan *rc)
{
    int n = 0, seen = 0;
    for (int k = 0; k < jt->nchan; k++) {
        if (jt->chan[k] < GPDM_CH_RX) continue;
        const int a = (int)jt->chan[k] - (int)GPDM_CH_RX;
        if (n == 3 || (seen & (1 << a))) return 0;
        seen |= 1 << a;
        rc->col[n] = jt->chan_first + k;
        rc->ax[n++] = a;
    }
    return n == 3;
}

/* Angles (degrees, file order, nearest to the current ones in row) with
 * R(a1) R(a2) R(a3) = L, the BVH rule, written into row. With P the axis permutation that
 * takes (a1, a2, a3) to (z, y, x) and s = det P, P L P^T = Rz(s t1) Ry(s t2) Rx(s t3), so
 * the ZYX decomposition of the conjugate gives every order. */
static void set_rotation(const rotchan *rc, const double L[9], double *row)
{
    double P[9] = {0}, Pt[9], M[9], prev[3], deg[3];
    for (int k = 0; k < 3; k++) P[3 * (2 - k) + rc->ax[k]] = 1; /* P e_ak = e_(z, y, x)[k] */
    const double s = P[0] * (P[4] * P[8] - P[5] * P[7]) - P[1] * (P[3] * P[8] - P[5] * P[6]) +
                     P[2] * (P[3] * P[7] - P[4] * P[6]);
    gpdm_mat3_transpose(P, Pt);
    gpdm_mat3_mul(P, L, M);
    gpdm_mat3_mul(M, Pt, M);
    for (int k = 0; k < 3; k++) prev[k] = s * row[rc->col[k]];
    gpdm_euler_zyx_from_mat(M, prev, deg);
    for (int k = 0; k < 3; k++) row[rc->col[k]] = s * deg[k];
}

/* ---- one leg ---- */
typedef struct leg {
    int hip, knee, ankle; /* joint indices */
    rotchan rh, rk, ra;
} leg;

/* The legs of s from its foot joints: ankle = lfoot / rfoot (LeftFoot / RightFoot), knee
 * its parent, hip the knee's parent; each of the three with three rotation channels, the
 * hip not the root. Returns how many legs (0..2). */
static int find_legs(const gpdm_skel *s, leg L[2])
{
    int feet[GPDM_FOOTLOCK_NFEET], n = 0;
    const int nf = gpdm_footlock_feet(s, feet);
    for (int k = 0; k < nf; k++) {
        const int a = feet[k];
        const char *nm = s->joints[a].name;
        /* ankles are the foot joints that are not toes: their name has no "toe" in it */
        int toe_name = 0;
        for (const char *p = nm; *p && !toe_name; p++)
            toe_name = (p[0] | 32) == 't' && (p[1] | 32) == 'o' && (p[2] | 32) == 'e';
        if (toe_name) continue;
        const int kn = s->joints[a].parent, hp = kn > 0 ? s->joints[kn].parent : -1;
        if (kn <= 0 || hp <= 0 || n == 2) continue;
        leg g = {hp, kn, a, {{0}, {0}}, {{0}, {0}}, {{0}, {0}}};
        if (!rotchan_of(&s->joints[hp], &g.rh) || !rotchan_of(&s->joints[kn], &g.rk) ||
            !rotchan_of(&s->joints[a], &g.ra))
            continue;
        L[n++] = g;
    }
    return n;
}

/* Correction d (T x 2, horizontal x z, metres) that keeps leg g's ankle on its anchors: per
 * run of contact frames (two or more), the anchor is the weighted mean of the ankle's
 * horizontal positions over the run (weights 1 / (h + 5 mm)) and d_t = anchor - position.
 * has[t] says whether frame t is in such a run; pairs counts the run's frame pairs. */
static void leg_correction(const double *P, int T, int nj, const leg *g, double band_m,
                           double unit_m, double *d, unsigned char *has, int *pairs)
{
    const int j = g->ankle;
    memset(d, 0, sizeof(double) * 2 * (size_t)T);
    memset(has, 0, (size_t)T);
#define PJ(t, c) (P[((size_t)(t) * nj + j) * 3 + (c)] * unit_m)
    double low = INFINITY;
    for (int t = 0; t < T; t++) low = fmin(low, PJ(t, 1));
    for (int t = 0; t < T;) {
        if (PJ(t, 1) > low + band_m) {
            t++;
            continue;
        }
        int e = t;
        while (e + 1 < T && PJ(e + 1, 1) <= low + band_m) e++;
        if (e > t) {
            double ax = 0, az = 0, aw = 0;
            for (int u = t; u <= e; u++) {
                const double w = 1.0 / (PJ(u, 1) - low + LEGS_W0_M);
                ax += w * PJ(u, 0), az += w * PJ(u, 2), aw += w;
            }
            ax /= aw, az /= aw;
            for (int u = t; u <= e; u++) {
                d[2 * u] = ax - PJ(u, 0);
                d[2 * u + 1] = az - PJ(u, 2);
                has[u] = 1;
            }
            *pairs += e - t;
        }
        t = e + 1;
    }
#undef PJ
}

/* Outside the contacts, d eases from its value at the contact's edge to zero over R frames
 * (raised cosine); a gap shorter than 2 R blends the two edges linearly instead, so the
 * swinging foot carries the change from one anchor to the next without a jolt. */
static void leg_ease(double *d, const unsigned char *has, int T, int R)
{
    int last = -1; /* last contact frame before the gap */
    for (int t = 0; t <= T; t++) {
        if (t < T && !has[t]) continue;
        const int a = last, b = t < T ? t : -1; /* gap (a, b): frames a+1 .. b-1 (or to T-1) */
        const int lo = a + 1, hi = (b >= 0 ? b : T) - 1;
        if (lo <= hi) {
            if (a >= 0 && b >= 0 && b - a <= 2 * R) {
                for (int u = lo; u <= hi; u++) {
                    const double f = (double)(u - a) / (b - a);
                    for (int c = 0; c < 2; c++) d[2 * u + c] = (1 - f) * d[2 * a + c] + f * d[2 * b + c];
                }
            } else {
                for (int u = lo; u <= hi; u++) {
                    double v[2] = {0, 0};
                    if (a >= 0 && u - a < R) {
                        const double w = 0.5 * (1 + cos(M_PI * (u - a) / R));
                        v[0] += w * d[2 * a], v[1] += w * d[2 * a + 1];
                    }
                    if (b >= 0 && b - u < R) {
                        const double w = 0.5 * (1 + cos(M_PI * (b - u) / R));
                        v[0] += w * d[2 * b], v[1] += w * d[2 * b + 1];
                    }
                    d[2 * u] = v[0], d[2 * u + 1] = v[1];
                }
            }
        }
        last = t;
    }
}

/* Two-bone IK of leg g in one frame: the ankle moves by (dx, 0, dz) file units, the foot
 * keeps its world orientation. pos / rot: this frame's FK. axis_prev: the knee's bend axis
 * of the previous frame (for a straight leg), updated. Returns 1 when the target was out of
 * reach (the leg straightened towards it). */
static int leg_ik(const gpdm_skel *s, const leg *g, const double *pos, const double *rot,
                  double dx, double dz, double *row, double axis_prev[3])
{
    const double *H = pos + 3 * g->hip, *K = pos + 3 * g->knee, *A = pos + 3 * g->ankle;
    const double T[3] = {A[0] + dx, A[1], A[2] + dz};
    double u[3], v[3], w[3], n[3];
    sub3(H, K, u); /* knee -> hip */
    sub3(A, K, v); /* knee -> ankle */
    sub3(T, H, w); /* hip -> target */
    const double l1 = norm3(u), l2 = norm3(v);
    double dist = norm3(w);
    int out = 0;
    if (dist > LEGS_REACH * (l1 + l2)) dist = LEGS_REACH * (l1 + l2), out = 1;
    if (dist < fabs(l1 - l2) * 1.0001 + 1e-9) dist = fabs(l1 - l2) * 1.0001 + 1e-9;
    /* 1. the knee: the angle between thigh and shin that puts the ankle at dist from the hip */
    cross3(u, v, n);
    double nn = norm3(n);
    if (nn > 1e-6 * l1 * l2) {
        for (int k = 0; k < 3; k++) n[k] /= nn;
        memcpy(axis_prev, n, sizeof n);
    } else {
        memcpy(n, axis_prev, sizeof n);
    }
    const double th0 = atan2(nn, dot3(u, v));
    const double c1 = fmax(-1.0, fmin(1.0, (l1 * l1 + l2 * l2 - dist * dist) / (2 * l1 * l2)));
    double R1[9], R2[9], A1[3];
    axis_angle(n, acos(c1) - th0, R1);
    mat_vec(R1, v, A1);
    for (int k = 0; k < 3; k++) A1[k] += K[k] - H[k]; /* hip -> new ankle */
    /* 2. the hip: swing the leg so the ankle points at the target */
    rot_between(A1, w, R2);
    /* world rotations: Qh' = R2 Qh, Qk' = R2 R1 Qk, Qa' = Qa; locals against the parents */
    const double *Qp = rot + 9 * s->joints[g->hip].parent, *Qh = rot + 9 * g->hip,
                 *Qk = rot + 9 * g->knee, *Qa = rot + 9 * g->ankle;
    double Qh1[9], Qk1[9], Lh[9], Lk[9], La[9], t9[9];
    gpdm_mat3_mul(R2, Qh, Qh1);
    gpdm_mat3_mul(R2, R1, t9);
    gpdm_mat3_mul(t9, Qk, Qk1);
    gpdm_mat3_transpose(Qp, t9);
    gpdm_mat3_mul(t9, Qh1, Lh);
    gpdm_mat3_transpose(Qh1, t9);
    gpdm_mat3_mul(t9, Qk1, Lk);
    gpdm_mat3_transpose(Qk1, t9);
    gpdm_mat3_mul(t9, Qa, La);
    set_rotation(&g->rh, Lh, row);
    set_rotation(&g->rk, Lk, row);
    set_rotation(&g->ra, La, row);
    return out;
}

int gpdm_footlock_legs(const gpdm_skel *s, gpdm_motion *mot, double unit_m,
                       const gpdm_footlock_opts *o, gpdm_footlock_legs_stat *stat, gpdm_err *err)
{
    gpdm_footlock_legs_stat st;
    memset(&st, 0, sizeof st);
    if (!s || !mot || !o || !(unit_m > 0) || !isfinite(unit_m) || mot->nframes < 0 ||
        mot->nchan != s->nchan || (mot->nframes > 0 && !mot->data))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "footlock legs: bad arguments");
    if (s->kind != GPDM_SKEL_BVH)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "footlock legs: needs a BVH-kind skeleton");
    if (!(o->contact_m > 0) || !isfinite(o->contact_m) || !(o->ease_s >= 0) || o->ease_s > 10 ||
        !(o->legs_smooth >= 0) || o->legs_smooth > 1000)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "footlock legs: contact band must be > 0 m, "
                                                   "easing 0 .. 10 s, smoothing 0 .. 1000 frames");
    leg L[2];
    const int nl = find_legs(s, L), T = mot->nframes, nj = s->njoints;
    st.legs = nl;
    if (nl == 0 || T < 2) {
        if (stat) *stat = st;
        return GPDM_OK;
    }
    const double ft = mot->frame_time > 0 ? mot->frame_time : 1.0 / 30;
    const int R = o->ease_s > 0 ? (int)fmax(1, lround(o->ease_s / ft)) : 1;
    double *P = malloc(sizeof(double) * 3 * (size_t)T * nj);
    double *Q = malloc(sizeof(double) * 9 * (size_t)T * nj);
    double *d = malloc(sizeof(double) * 2 * (size_t)T);
    double *zero = calloc(2 * (size_t)T, sizeof *zero);
    unsigned char *has = malloc((size_t)T);
    if (!P || !Q || !d || !zero || !has) {
        free(P), free(Q), free(d), free(zero), free(has);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "footlock legs: out of memory");
    }
    for (int t = 0; t < T; t++)
        gpdm_skel_fk(s, mot->data + (size_t)t * mot->nchan, P + (size_t)t * 3 * nj,
                     Q + (size_t)t * 9 * nj);
    int rc = GPDM_OK;
    for (int q = 0; q < nl; q++) {
        leg_correction(P, T, nj, &L[q], o->contact_m, unit_m, d, has, &st.contact_pairs);
        leg_ease(d, has, T, R);
        /* the sampler's low-pass around zero (sample.h PIPELINE 6), as the root stage's */
        if (o->legs_smooth > 0 &&
            (rc = gpdm_sample_smooth_deviation(d, zero, T, 2, o->legs_smooth, err)) != 0)
            break;
        double axis[3];
        /* a straight first frame bends about the knee joint's own x axis in the world */
        const double *Qk0 = Q + 9 * (size_t)L[q].knee;
        axis[0] = Qk0[0], axis[1] = Qk0[3], axis[2] = Qk0[6];
        for (int t = 0; t < T; t++) {
            const double m = hypot(d[2 * t], d[2 * t + 1]);
            st.max_shift_m = fmax(st.max_shift_m, m);
            if (!(m > 1e-9)) continue;
            st.out_of_reach += leg_ik(s, &L[q], P + (size_t)t * 3 * nj, Q + (size_t)t * 9 * nj,
                                      d[2 * t] / unit_m, d[2 * t + 1] / unit_m,
                                      mot->data + (size_t)t * mot->nchan, axis);
        }
    }
    free(P), free(Q), free(d), free(zero), free(has);
    if (rc) return rc;
    for (size_t i = 0; i < (size_t)T * mot->nchan; i++)
        if (!isfinite(mot->data[i]))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC, "footlock legs: a joint angle is not finite");
    if (stat) *stat = st;
    return GPDM_OK;
}
