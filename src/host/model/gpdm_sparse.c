/* gpdm_sparse: the sparse (DTC / FITC) GPDM objective and its gradient (see the header and
 * docs/sparse.md, whose section numbers the comments below cite).
 *
 * One GP (gpdm_sparse_gp, n points, m inducing points, d output columns T, noise s):
 *   Knm  n x m  noise-free kernel k(x_i, z_j)          Rnm  its RBF part (dynamics GP only)
 *   Kmm  m x m  noise-free kernel among the z_j         Rmm  its RBF part (dynamics GP only)
 *   Lm   m x m  lower Cholesky factor of Kmm + jitter I
 *   Vt   n x m  Knm Lm^-T                    (Q = Vt Vt^T)
 *   lam  n      Lambda: s (DTC), s + kd_i - |Vt_i|^2 (FITC), kd = diag of the noise-free K
 *   S1   n x m  Lambda^-1 Vt
 *   Ap   m x m  lower Cholesky factor of A' = I + Vt^T Lambda^-1 Vt
 *   B    n x d  Sigma^-1 T = Lambda^-1 T - S1 A'^-1 S1^T T
 *   ln|Sigma| = sum ln lam_i + ln|A'|
 * and for the gradient, with c the term's weight (1; lambda for the dynamics), dd the
 * ln|Sigma| multiplier (D; q) and Bw = B diag(w):
 *   G = c (dd/2 Sigma^-1 - 1/2 Bw Bw^T) = dL/dSigma (never formed)
 *   H  = Vt^T Bw (m x d),  P = Sigma^-1 Vt = S1 A'^-1 (n x m, in F first)
 *   g_i = G_ii = c (dd/2 (1/lam_i - P_i . S1_i) - 1/2 |Bw_i|^2)       (dL/dLambda_ii)
 *   F  = dL/dKnm = (c dd P - c Bw H^T [- 2 diag(g) Vt]) Lm^-1
 *   Gm = dL/dKmm = -Lm^-T (c dd/2 (I - A'^-1) - c/2 H H^T [- Vt^T diag(g) Vt]) Lm^-1
 *   dL/ds = sum_i g_i;  FITC: dL/dkd_i = g_i
 * ([...] = FITC only). Cost: 5 n m^2 + 6 n m d + O(m^3) flops (FITC 7 n m^2 + 6 n m d), the
 * kernel builds n m (q + 1) with n m exponentials, the contraction 4 n m q in GEMMs; memory
 * 4 n m + 4 m^2 + 2 n d + O(n q) doubles (5 n m + 5 m^2 for the dynamics GP). The X gradient
 * contracts F with dK/dx over both arguments of Knm (x_i and the tied z_j = x_{I_j}) and Gm
 * with dK/dz over Kmm. No allocation during evaluation. */
#include "model/gpdm_sparse.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cblas.h>

#include "core/gpdm_linalg.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

static const double LN_2PI = 1.8378770664093454835606594728112;

/* ---- options, index sets ---------------------------------------------------------------- */

void gpdm_sparse_opts_init(gpdm_sparse_opts *o, int M)
{
    o->M = M;
    o->kind = GPDM_SPARSE_DTC;
    o->place = GPDM_SPARSE_PLACE_EVEN;
    o->jitter_rel = GPDM_SPARSE_JITTER_REL;
}

static double eff_jitter_rel(const gpdm_sparse_opts *o)
{
    return o->jitter_rel < 0 ? GPDM_SPARSE_JITTER_REL : o->jitter_rel;
}

int gpdm_sparse_opts_check(const gpdm_sparse_opts *o, gpdm_err *err)
{
    if (!o) return gpdm_err_set(err, GPDM_ERR_INVALID, "sparse objective: no options given");
    if (o->M < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sparse objective: M = %d inducing points (must be >= 1)", o->M);
    if (o->kind != GPDM_SPARSE_DTC && o->kind != GPDM_SPARSE_FITC)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sparse objective: unknown kind %d (dtc or fitc)", (int)o->kind);
    if (o->place != GPDM_SPARSE_PLACE_EVEN && o->place != GPDM_SPARSE_PLACE_SPREAD)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sparse objective: unknown inducing placement %d (even or spread)",
                            (int)o->place);
    double j = eff_jitter_rel(o);
    if (!(j >= 0 && j <= 1e-2))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sparse objective: jitter floor %g is not in [0, 1e-2]", j);
    return GPDM_OK;
}

const char *gpdm_sparse_kind_name(gpdm_sparse_kind k)
{
    return k == GPDM_SPARSE_FITC ? "fitc" : "dtc";
}

/* Index of s among the n words (-1: none, or s NULL). */
static int word_index(const char *s, const char *const *words, int n)
{
    for (int i = 0; s && i < n; i++)
        if (!strcmp(s, words[i])) return i;
    return -1;
}

int gpdm_sparse_kind_parse(const char *s, gpdm_sparse_kind *k)
{
    static const char *const words[] = {"dtc", "fitc"}; /* in gpdm_sparse_kind order */
    const int i = word_index(s, words, 2);
    if (i >= 0) *k = (gpdm_sparse_kind)i;
    return i >= 0;
}

const char *gpdm_sparse_place_name(gpdm_sparse_place pl)
{
    return pl == GPDM_SPARSE_PLACE_SPREAD ? "spread" : "even";
}

int gpdm_sparse_place_parse(const char *s, gpdm_sparse_place *pl)
{
    static const char *const words[] = {"even", "spread"}; /* in gpdm_sparse_place order */
    const int i = word_index(s, words, 2);
    if (i >= 0) *pl = (gpdm_sparse_place)i;
    return i >= 0;
}

/* M (<= total) points spread over S groups of len[s] points (group s starting at off[s] in
 * the point list): floor(M len[s] / total) each, the M - sum of those left over going one
 * each to the groups with the largest remainders (ties: the lower s; a group with a positive
 * remainder always has room), placed evenly inside each group. */
static void spread(int S, const long *len, const long *off, long total, int M, int *idx)
{
    long given = 0;
    for (int s = 0; s < S; s++)
        given += (long)((long long)M * len[s] / total);
    const long left = M - given;
    int k = 0;
    for (int s = 0; s < S; s++) {
        long ms = (long)((long long)M * len[s] / total);
        const long long rs = (long long)M * len[s] % total;
        if (left > 0 && rs > 0) {
            long better = 0;
            for (int u = 0; u < S; u++) {
                const long long ru = (long long)M * len[u] % total;
                if (ru > rs || (ru == rs && u < s)) better++;
            }
            if (better < left) ms++;
        }
        for (long j = 0; j < ms; j++)
            idx[k++] = (int)(off[s] + (2 * j + 1) * len[s] / (2 * ms));
    }
}

/* Sequence lengths (frames, or pairs = frames - 2) and offsets in the point list. */
static void seq_lengths(const gpdm_obj_problem *p, int pairs, long *len, long *off, long *total)
{
    long t = 0;
    for (int s = 0; s < p->S; s++) {
        long end = s + 1 < p->S ? p->starts[s + 1] : p->N;
        long n = end - p->starts[s] - (pairs ? 2 : 0);
        len[s] = n > 0 ? n : 0;
        off[s] = t;
        t += len[s];
    }
    *total = t;
}

static int imin(int a, int b)
{
    return a < b ? a : b;
}

/* spread() needs S longs twice; the index sets are computed at init only, so a small
 * allocation there is fine (evaluation never calls this). */
static int index_sets(const gpdm_obj_problem *p, int M, int *iy, int *jx)
{
    long *len = malloc(2 * (size_t)p->S * sizeof *len);
    if (!len) return GPDM_ERR_NOMEM;
    long *off = len + p->S, total;
    if (iy) {
        seq_lengths(p, 0, len, off, &total);
        spread(p->S, len, off, total, imin(M, p->N), iy);
    }
    if (jx) {
        seq_lengths(p, 1, len, off, &total);
        if (total > 0) spread(p->S, len, off, total, (int)(M < total ? M : total), jx);
    }
    free(len);
    return GPDM_OK;
}

void gpdm_sparse_index_sets(const gpdm_obj_problem *p, int M, int *iy, int *jx)
{
    (void)index_sets(p, M, iy, jx);
}

/* ---- the spread placement (farthest-point over the poses) -------------------------------- */

/* The points of one farthest-point selection: point j stands for the k frames base[j],
 * base[j] - 1, ..., base[j] - k + 1 of Y (frames: base j, k 1; pairs of target t: base t - 1,
 * k 2, i.e. [y_{t-1}; y_{t-2}]). */
typedef struct place_points {
    int n, k;
    int *base;  /* n */
    int *seeds; /* the first point of each sequence that has one */
    int nseed;
} place_points;

/* Squared distance between points a and b (frame bases) over the D columns of Y. */
static double place_dist2(const gpdm_obj_problem *p, int k, int a, int b)
{
    double s = 0;
    for (int c = 0; c < p->D; c++) {
        const double *y = p->Y + (size_t)c * (size_t)p->ldy;
        for (int l = 0; l < k; l++) {
            const double d = y[a - l] - y[b - l];
            s += d * d;
        }
    }
    return s;
}

/* Fills pts with the frames (pairs = 0) or the dynamics pairs (pairs = 1) of p. */
static void place_points_fill(const gpdm_obj_problem *p, int pairs, place_points *pts)
{
    pts->n = pts->nseed = 0;
    pts->k = pairs ? 2 : 1;
    for (int s = 0; s < p->S; s++) {
        const int end = s + 1 < p->S ? p->starts[s + 1] : p->N;
        const int first = p->starts[s] + (pairs ? 2 : 0);
        if (first < end) pts->seeds[pts->nseed++] = pts->n;
        for (int t = first; t < end; t++)
            pts->base[pts->n++] = pairs ? t - 1 : t;
    }
}

static int cmp_int(const void *a, const void *b)
{
    const int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

/* m (<= pts->n) of pts by max-min distance into out, sorted; mind: n doubles of scratch (the
 * distance of each point to the chosen ones, -1 once chosen). */
static void place_farthest(const gpdm_obj_problem *p, const place_points *pts, int m, double *mind,
                           int *out)
{
    const int n = pts->n, nseed = m >= pts->nseed ? pts->nseed : 1;
    if (m >= n) {
        for (int j = 0; j < n; j++)
            out[j] = j;
        return;
    }
    for (int j = 0; j < n; j++)
        mind[j] = HUGE_VAL;
    for (int c = 0; c < m; c++) {
        int pick = c < nseed ? pts->seeds[c] : 0;
        for (int j = 0; c >= nseed && j < n; j++)
            if (mind[j] > mind[pick]) pick = j;
        out[c] = pick;
        mind[pick] = -1.0;
        for (int j = 0; j < n; j++) {
            if (mind[j] < 0) continue;
            const double d = place_dist2(p, pts->k, pts->base[pick], pts->base[j]);
            if (d < mind[j]) mind[j] = d;
        }
    }
    qsort(out, (size_t)m, sizeof *out, cmp_int);
}

static int spread_sets(const gpdm_obj_problem *p, int M, int *iy, int *jx)
{
    int *ints = malloc(2 * (size_t)p->N * sizeof *ints);
    double *mind = malloc((size_t)p->N * sizeof *mind);
    if (!ints || !mind) {
        free(ints);
        free(mind);
        return GPDM_ERR_NOMEM;
    }
    place_points pts = {0, 0, ints, ints + p->N, 0};
    if (iy) {
        place_points_fill(p, 0, &pts);
        place_farthest(p, &pts, imin(M, pts.n), mind, iy);
    }
    if (jx) {
        place_points_fill(p, 1, &pts);
        if (pts.n > 0) place_farthest(p, &pts, imin(M, pts.n), mind, jx);
    }
    free(ints);
    free(mind);
    return GPDM_OK;
}

int gpdm_sparse_place_sets(const gpdm_obj_problem *p, int M, gpdm_sparse_place pl, int *iy,
                           int *jx)
{
    if (pl == GPDM_SPARSE_PLACE_EVEN) return index_sets(p, M, iy, jx);
    if (pl == GPDM_SPARSE_PLACE_SPREAD) return spread_sets(p, M, iy, jx);
    return GPDM_ERR_INVALID;
}

/* ---- problem pieces shared with the exact objective (same rules, same values) ------------ */

static double eff_kappa2(const gpdm_obj_problem *p)
{
    return p->kappa2 > 0.0 ? p->kappa2 : GPDM_OBJ_KAPPA2_DEFAULT;
}

typedef gpdm_obj_hyp hyp; /* the hyperparameters as the exact objective resolves them */

static int all_finite(const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* ---- workspace --------------------------------------------------------------------------- */

/* doubles of one GP with din-dimensional inputs: Knm Vt S1 F (+ Rnm), Kmm Lm Ap Gm (+ Rmm),
 * lam kd g, B Bw (Bw only when weighted), Z H, and for the contractions Zc (m x din), EZ
 * (2 n x din), EtX (2 m x din), rs (n), cs (m) */
static size_t gp_doubles(size_t n, size_t m, size_t d, size_t din, int rbf_split, int weighted)
{
    return (4 + (size_t)rbf_split) * n * m + (4 + (size_t)rbf_split) * m * m + 3 * n +
           (1 + (size_t)weighted) * n * d + 2 * m * d + m * din + 2 * n * din + 2 * m * din + n + m;
}

static void sizes(const gpdm_obj_problem *p, const gpdm_sparse_opts *o, size_t *Nd, size_t *my,
                  size_t *mx)
{
    *Nd = (size_t)(p->N - 2 * p->S);
    *my = (size_t)imin(o->M, p->N);
    *mx = o->M < (long)*Nd ? (size_t)o->M : *Nd;
}

size_t gpdm_sparse_work_size(const gpdm_obj_problem *p, const gpdm_sparse_opts *o)
{
    if (!p || !o || p->S < 1 || (long)p->N < 2L * p->S || p->D < 1 || p->q < 1 || o->M < 1)
        return 0;
    size_t N = (size_t)p->N, D = (size_t)p->D, q = (size_t)p->q, Nd, my, mx;
    sizes(p, o, &Nd, &my, &mx);
    size_t mmax = my > mx ? my : mx;
    return gp_doubles(N, my, D, q, 0, 1) + gp_doubles(Nd, mx, q, 2 * q, 1, 0) + 5 * Nd * q + 3 * D +
           (N > mmax ? N : mmax) + N * q + 7 + D;
}

void gpdm_sparse_work_free(gpdm_sparse_work *w)
{
    if (!w) return;
    free(w->mem);
    free(w->starts);
    memset(w, 0, sizeof *w);
}

/* Takes one GP's buffers from *mp (gp_doubles(n, m, d, din, rbf_split, weighted) doubles). */
static void gp_carve(gpdm_sparse_gp *g, int n, int m, int d, int din, int rbf_split, int weighted,
                     double **mp)
{
    double *p = *mp;
    const size_t nm = (size_t)n * m, mm = (size_t)m * m, nd = (size_t)n * d, md = (size_t)m * d;
    g->n = n;
    g->m = m;
    g->d = d;
    g->din = din;
    g->Knm = p, p += nm;
    g->Rnm = g->Knm;
    if (rbf_split) g->Rnm = p, p += nm;
    g->Vt = p, p += nm;
    g->S1 = p, p += nm;
    g->F = p, p += nm;
    g->Kmm = p, p += mm;
    g->Rmm = g->Kmm;
    if (rbf_split) g->Rmm = p, p += mm;
    g->Lm = p, p += mm;
    g->Ap = p, p += mm;
    g->Gm = p, p += mm;
    g->lam = p, p += n;
    g->kd = p, p += n;
    g->g = p, p += n;
    g->B = p, p += nd;
    g->Bw = g->B;
    if (weighted) g->Bw = p, p += nd;
    g->Z = p, p += md;
    g->H = p, p += md;
    g->Zc = p, p += (size_t)m * din;
    g->EZ = p, p += 2 * (size_t)n * din;
    g->EtX = p, p += 2 * (size_t)m * din;
    g->rs = p, p += n;
    g->cs = p, p += m;
    *mp = p;
}

int gpdm_sparse_work_init(gpdm_sparse_work *w, const gpdm_obj_problem *p, const gpdm_sparse_opts *o,
                          gpdm_err *err)
{
    memset(w, 0, sizeof *w);
    int st = gpdm_obj_problem_check(p, err);
    if (st) return st;
    if ((st = gpdm_sparse_opts_check(o, err))) return st;
    size_t Nd, my, mx;
    sizes(p, o, &Nd, &my, &mx);
    const size_t nd = gpdm_sparse_work_size(p, o);
    const size_t nint = (size_t)p->S + my + mx + Nd + (size_t)p->D;
    w->mem = malloc(nd * sizeof(double));
    w->starts = malloc(nint * sizeof(int));
    if (!w->mem || !w->starts) {
        gpdm_sparse_work_free(w);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "sparse objective: out of memory (N=%d, M=%d)",
                            p->N, o->M);
    }
    w->N = p->N;
    w->D = p->D;
    w->q = p->q;
    w->S = p->S;
    w->Nd = (int)Nd;
    w->M = o->M;
    w->my = (int)my;
    w->mx = (int)mx;
    w->kind = o->kind;
    w->jitter_rel = eff_jitter_rel(o);
    memcpy(w->starts, p->starts, (size_t)p->S * sizeof(int));
    w->iy = w->starts + p->S;
    w->jx = w->iy + my;
    w->pair_t = w->jx + mx;
    w->cols = w->pair_t + Nd;
    if (gpdm_sparse_place_sets(p, o->M, o->place, w->iy, w->jx)) {
        gpdm_sparse_work_free(w);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "sparse objective: out of memory");
    }
    double *m = w->mem;
    gp_carve(&w->y, p->N, (int)my, p->D, p->q, 0, 1, &m);
    gp_carve(&w->x, (int)Nd, (int)mx, p->q, 2 * p->q, 1, 0, &m);
    size_t q = (size_t)p->q, D = (size_t)p->D, N = (size_t)p->N;
    w->U = m, m += 2 * q * Nd;
    w->dU = m, m += 2 * q * Nd;
    w->Xo = m, m += q * Nd;
    w->cy = m, m += D;
    w->wv = m, m += D;
    w->wact = m, m += D;
    size_t mmax = my > mx ? my : mx;
    w->scratch = m, m += N > mmax ? N : mmax;
    w->theta = m;
    /* the pairs never change for these sequences */
    int np = 0;
    for (int s = 0; s < p->S; s++) {
        int end = s + 1 < p->S ? p->starts[s + 1] : p->N;
        for (int t = p->starts[s] + 2; t < end; t++)
            w->pair_t[np++] = t;
    }
    return GPDM_OK;
}

static int work_matches(const gpdm_obj_problem *p, const gpdm_sparse_work *w, gpdm_err *err)
{
    if (!w || !w->mem || w->N != p->N || w->D != p->D || w->q != p->q || w->S != p->S ||
        memcmp(w->starts, p->starts, (size_t)p->S * sizeof(int)))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sparse objective: workspace was not built for this problem's sizes "
                            "and sequences");
    return GPDM_OK;
}

/* ---- one GP: factorisation, solve, gradient (docs/sparse.md 2-3) ------------------- */

/* Re-records the linalg message as "sparse objective: WHAT: message". */
static int prefix_err(gpdm_err *err, int st, const char *what)
{
    return gpdm_err_prefix(err, st, "sparse objective: %s", what);
}

/* From Knm, Kmm, kd (filled by the caller) and the noise s: Lm, Vt, lam, S1, Ap, ldet. */
static int gp_factor(gpdm_sparse_gp *g, double s, int fitc, double jrel, double *scr,
                     const char *what, gpdm_err *err)
{
    const int n = g->n, m = g->m;
    const size_t nm = (size_t)n * m;
    memcpy(g->Lm, g->Kmm, (size_t)m * m * sizeof(double));
    double md = 0;
    for (int j = 0; j < m; j++)
        md += g->Kmm[IDX(j, j, m)];
    md /= m;
    const double floor = jrel * md;
    for (int j = 0; j < m; j++)
        g->Lm[IDX(j, j, m)] += floor;
    double extra = 0;
    int st = gpdm_linalg_chol(m, g->Lm, m, GPDM_LINALG_JITTER_MAX_REL, scr, &extra, err);
    if (st) return prefix_err(err, st, what);
    g->jitter = extra; /* the escalation only: the floor is always there */
    memcpy(g->Vt, g->Knm, nm * sizeof(double));
    cblas_dtrsm(CblasColMajor, CblasRight, CblasLower, CblasTrans, CblasNonUnit, n, m, 1.0, g->Lm,
                m, g->Vt, n);
    for (int i = 0; i < n; i++)
        g->lam[i] = s;
    if (fitc) {
        for (int i = 0; i < n; i++)
            g->lam[i] += g->kd[i];
        for (int j = 0; j < m; j++) {
            const double *v = g->Vt + IDX(0, j, n);
            for (int i = 0; i < n; i++)
                g->lam[i] -= v[i] * v[i];
        }
    }
    double sl = 0;
    for (int i = 0; i < n; i++) {
        if (!(g->lam[i] > 0) || !isfinite(g->lam[i]))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                "sparse objective: %s: noise diagonal %g at point %d is not > 0",
                                what, g->lam[i], i + 1);
        sl += log(g->lam[i]);
    }
    /* A' = I + (Lambda^-1/2 Vt)^T (Lambda^-1/2 Vt): F holds the scaled copy for the moment
     * (scr: 1/lam, g->g: 1/sqrt(lam) as scratch here) */
    for (int i = 0; i < n; i++) {
        scr[i] = 1.0 / g->lam[i];
        g->g[i] = sqrt(scr[i]);
    }
    for (int j = 0; j < m; j++) {
        const double *v = g->Vt + IDX(0, j, n);
        double *f = g->F + IDX(0, j, n), *s1 = g->S1 + IDX(0, j, n);
        for (int i = 0; i < n; i++) {
            f[i] = v[i] * g->g[i];
            s1[i] = v[i] * scr[i];
        }
    }
    cblas_dsyrk(CblasColMajor, CblasLower, CblasTrans, m, n, 1.0, g->F, n, 0.0, g->Ap, m);
    for (int j = 0; j < m; j++)
        g->Ap[IDX(j, j, m)] += 1.0;
    gpdm_linalg_sym_fill_upper(m, g->Ap, m);
    if ((st = gpdm_linalg_chol(m, g->Ap, m, 0.0, NULL, NULL, err)))
        return prefix_err(err, st, what);
    g->ldet = sl + gpdm_linalg_chol_logdet(m, g->Ap, m);
    return GPDM_OK;
}

/* B = Sigma^-1 T (T: n x d, ld ldt). */
static int gp_solve(gpdm_sparse_gp *g, const double *T, int ldt, gpdm_err *err)
{
    const int n = g->n, m = g->m, d = g->d;
    for (int k = 0; k < d; k++) {
        const double *t = T + IDX(0, k, ldt);
        double *b = g->B + IDX(0, k, n);
        for (int i = 0; i < n; i++)
            b[i] = t[i] / g->lam[i];
    }
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, m, d, n, 1.0, g->S1, n, T, ldt, 0.0, g->Z,
                m);
    int st = gpdm_linalg_chol_solve(m, d, g->Ap, m, g->Z, m, err);
    if (st) return st;
    cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, n, d, m, -1.0, g->S1, n, g->Z, m, 1.0,
                g->B, n);
    return GPDM_OK;
}

/* From gp_factor / gp_solve state: F = dL/dKnm, Gm = dL/dKmm (and for FITC g = dL/dLambda)
 * for the term c (dd/2 ln|Sigma| + 1/2 tr(Sigma^-1 T W^2 T^T)); w: d column weights or NULL
 * (ones). Returns sum_i g_i = dL/ds. Uses (docs/sparse.md section 3):
 *   H = Vt^T Bw = Z diag(w)   (Vt^T Sigma^-1 T = A'^-1 S1^T T, what gp_solve left in Z)
 *   DTC:  tr Sigma^-1 = (n - m + tr A'^-1) / s, F = (c dd S1 A'^-1 - c Bw H^T) Lm^-1
 *   FITC: P = S1 A'^-1, g_i = c (dd/2 (1/lam_i - P_i . S1_i) - 1/2 |Bw_i|^2),
 *         F = (c dd P - c Bw H^T - 2 diag(g) Vt) Lm^-1
 *   Gm = -Lm^-T (c dd/2 (I - A'^-1) - c/2 H H^T [- Vt^T diag(g) Vt]) Lm^-1
 * Overwrites S1 (FITC). */
static double gp_grad(gpdm_sparse_gp *g, double c, double dd, const double *w, int fitc,
                      gpdm_err *err, int *st)
{
    const int n = g->n, m = g->m, d = g->d;
    const size_t nm = (size_t)n * m, mm = (size_t)m * m;
    *st = GPDM_OK;
    for (int k = 0; k < d; k++) {
        const double wk = w ? w[k] : 1.0;
        if (w) {
            const double *b = g->B + IDX(0, k, n);
            double *o = g->Bw + IDX(0, k, n);
            for (int i = 0; i < n; i++)
                o[i] = b[i] * wk;
        }
        for (int j = 0; j < m; j++)
            g->H[IDX(j, k, m)] = g->Z[IDX(j, k, m)] * wk;
    }
    double bw2 = 0;
    for (size_t k = 0; k < (size_t)n * d; k++)
        bw2 += g->Bw[k] * g->Bw[k];
    double trG = 0;
    if (fitc) {
        /* P = S1 A'^-1 = S1 R^-T R^-1 into F */
        memcpy(g->F, g->S1, nm * sizeof(double));
        cblas_dtrsm(CblasColMajor, CblasRight, CblasLower, CblasTrans, CblasNonUnit, n, m, 1.0,
                    g->Ap, m, g->F, n);
        cblas_dtrsm(CblasColMajor, CblasRight, CblasLower, CblasNoTrans, CblasNonUnit, n, m, 1.0,
                    g->Ap, m, g->F, n);
        double *gi = g->g;
        for (int i = 0; i < n; i++)
            gi[i] = 1.0 / g->lam[i];
        for (int j = 0; j < m; j++) {
            const double *pp = g->F + IDX(0, j, n), *s1 = g->S1 + IDX(0, j, n);
            for (int i = 0; i < n; i++)
                gi[i] -= pp[i] * s1[i];
        }
        for (int i = 0; i < n; i++)
            gi[i] *= 0.5 * dd;
        for (int k = 0; k < d; k++) {
            const double *b = g->Bw + IDX(0, k, n);
            for (int i = 0; i < n; i++)
                gi[i] -= 0.5 * b[i] * b[i];
        }
        for (int i = 0; i < n; i++) {
            gi[i] *= c;
            trG += gi[i];
        }
        cblas_dgemm(CblasColMajor, CblasNoTrans, CblasTrans, n, m, d, -c, g->Bw, n, g->H, m, c * dd,
                    g->F, n);
        for (int j = 0; j < m; j++) {
            const double *v = g->Vt + IDX(0, j, n);
            double *f = g->F + IDX(0, j, n);
            for (int i = 0; i < n; i++)
                f[i] -= 2.0 * gi[i] * v[i];
        }
        cblas_dtrsm(CblasColMajor, CblasRight, CblasLower, CblasNoTrans, CblasNonUnit, n, m, 1.0,
                    g->Lm, m, g->F, n);
    }
    /* A'^-1 into Gm */
    *st = gpdm_linalg_chol_inverse(m, g->Ap, m, g->Gm, m, err);
    if (*st) return 0;
    if (!fitc) {
        double tra = 0;
        for (int j = 0; j < m; j++)
            tra += g->Gm[IDX(j, j, m)];
        const double s = g->lam[0];
        trG = c * (0.5 * dd * ((double)(n - m) + tra) / s - 0.5 * bw2);
        /* F = (c dd S1 A'^-1 - c Bw H^T) Lm^-1: the two terms nearly cancel where K_mm is
         * ill-conditioned, so they are combined before Lm^-1 amplifies them */
        cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, n, m, m, c * dd, g->S1, n, g->Gm, m,
                    0.0, g->F, n);
        cblas_dgemm(CblasColMajor, CblasNoTrans, CblasTrans, n, m, d, -c, g->Bw, n, g->H, m, 1.0,
                    g->F, n);
        cblas_dtrsm(CblasColMajor, CblasRight, CblasLower, CblasNoTrans, CblasNonUnit, n, m, 1.0,
                    g->Lm, m, g->F, n);
    }
    const double h = 0.5 * c * dd;
    for (size_t k = 0; k < mm; k++)
        g->Gm[k] *= -h;
    for (int j = 0; j < m; j++)
        g->Gm[IDX(j, j, m)] += h;
    cblas_dgemm(CblasColMajor, CblasNoTrans, CblasTrans, m, m, d, -0.5 * c, g->H, m, g->H, m, 1.0,
                g->Gm, m);
    if (fitc) {
        for (int j = 0; j < m; j++) {
            const double *v = g->Vt + IDX(0, j, n);
            double *s1 = g->S1 + IDX(0, j, n);
            for (int i = 0; i < n; i++)
                s1[i] = g->g[i] * v[i];
        }
        cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, m, m, n, -1.0, g->Vt, n, g->S1, n, 1.0,
                    g->Gm, m);
    }
    cblas_dtrsm(CblasColMajor, CblasLeft, CblasLower, CblasTrans, CblasNonUnit, m, m, -1.0, g->Lm,
                m, g->Gm, m);
    cblas_dtrsm(CblasColMajor, CblasRight, CblasLower, CblasNoTrans, CblasNonUnit, m, m, 1.0, g->Lm,
                m, g->Gm, m);
    return trG;
}

/* The contraction of e (n x m: dL/dK_ij times the kernel's RBF part at (x_i, z_j)) with the RBF
 * derivative, in GEMM form (docs/sparse.md section 3): with rs, cs the row and column sums of
 * e, EZ = e Z (n x din), EtX = e^T X (m x din),
 *   sum_j e_ij (x_i - z_j) = rs_i x_i - EZ_i,   sum_i e_ij (x_i - z_j) = EtX_j - cs_j z_j,
 *   sum_ij e_ij |x_i - z_j|^2 = sum_i rs_i |x_i|^2 + sum_j cs_j |z_j|^2 - 2 sum_i x_i . EZ_i.
 * Adds -beta (rs_i x_i - EZ_i) into gx row i and beta (EtX_j - cs_j z_j) into gz row j;
 * returns sum e in s[0], sum e r^2 in s[1]. X: n x din (ld ldx), Z: m x din (ld m); gx ld ldg,
 * gz ld ldz. Uses g->EZ, g->EtX (first halves), g->rs, g->cs. */
static void rbf_contract(gpdm_sparse_gp *g, const double *e, const double *X, int ldx, double beta,
                         double *gx, int ldg, double *gz, int ldz, const int *zrow, double s[2])
{
    const int n = g->n, m = g->m, din = g->din;
    const double *Z = g->Zc;
    double *EZ = g->EZ, *EtX = g->EtX, *rs = g->rs, *cs = g->cs;
    cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, n, din, m, 1.0, e, n, Z, m, 0.0, EZ, n);
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, m, din, n, 1.0, e, n, X, ldx, 0.0, EtX, m);
    memset(rs, 0, (size_t)n * sizeof *rs);
    double se = 0, ser = 0;
    for (int j = 0; j < m; j++) {
        const double *ej = e + IDX(0, j, n);
        double cj = 0;
        for (int i = 0; i < n; i++) {
            rs[i] += ej[i];
            cj += ej[i];
        }
        cs[j] = cj;
        se += cj;
        double zz = 0;
        for (int k = 0; k < din; k++)
            zz += Z[IDX(j, k, m)] * Z[IDX(j, k, m)];
        ser += cj * zz;
    }
    for (int k = 0; k < din; k++) {
        for (int i = 0; i < n; i++) {
            const double x = X[IDX(i, k, ldx)];
            ser += rs[i] * x * x - 2.0 * x * EZ[IDX(i, k, n)];
            gx[IDX(i, k, ldg)] += -beta * (rs[i] * x - EZ[IDX(i, k, n)]);
        }
        for (int j = 0; j < m; j++)
            gz[IDX(zrow[j], k, ldz)] += beta * (EtX[IDX(j, k, m)] - cs[j] * Z[IDX(j, k, m)]);
    }
    s[0] += se;
    s[1] += ser;
}

/* ---- the pose GP --------------------------------------------------------------------- */

static double sqdist(const double *A, int lda, int i, const double *B, int ldb, int j, int dim)
{
    double r2 = 0;
    for (int d = 0; d < dim; d++) {
        double df = A[IDX(i, d, lda)] - B[IDX(j, d, ldb)];
        r2 += df * df;
    }
    return r2;
}

/* Knm = b1 exp(-b2/2 |x_i - x_{I_j}|^2), Kmm among the x_{I_j}, kd = b1. */
static void y_kernels(const gpdm_sparse_work *w, const double *X, const hyp *h)
{
    const gpdm_sparse_gp *g = &w->y;
    const int N = w->N, m = g->m, q = w->q;
    const double b1 = h->b[0], hb2 = 0.5 * h->b[1];
    for (int j = 0; j < m; j++) {
        const int zj = w->iy[j];
        for (int i = 0; i < N; i++)
            g->Knm[IDX(i, j, N)] = b1 * exp(-hb2 * sqdist(X, N, i, X, N, zj, q));
        for (int i = 0; i < m; i++)
            g->Kmm[IDX(i, j, m)] = g->Knm[IDX(w->iy[i], j, N)];
    }
    for (int i = 0; i < N; i++)
        g->kd[i] = b1;
}

/* The pose terms y_logdet, y_trace into t; Sigma_Y^-1 Y in w->y.B, c_k in w->cy. */
static int y_terms(const gpdm_obj_problem *p, const double *X, const hyp *h, gpdm_sparse_work *w,
                   gpdm_obj_terms *t, gpdm_err *err)
{
    gpdm_sparse_gp *g = &w->y;
    const int N = w->N, D = w->D;
    y_kernels(w, X, h);
    int st = gp_factor(g, 1.0 / h->b[2], w->kind == GPDM_SPARSE_FITC, w->jitter_rel, w->scratch,
                       "K_mm of Y", err);
    if (st) return st;
    w->jitter_y = g->jitter;
    if ((st = gp_solve(g, p->Y, p->ldy, err))) return st;
    double tr = 0;
    for (int k = 0; k < D; k++) {
        const double *y = p->Y + IDX(0, k, p->ldy), *b = g->B + IDX(0, k, N);
        double s = 0;
        for (int i = 0; i < N; i++)
            s += y[i] * b[i];
        w->cy[k] = s;
        tr += w->wv[k] * w->wv[k] * s;
    }
    t->y_logdet = 0.5 * D * g->ldet;
    t->y_trace = 0.5 * tr;
    return GPDM_OK;
}

/* dL/dX of the pose terms (added into gX) and dL/d ln b (written at lay->ib). */
static int y_grad(const gpdm_obj_layout *lay, const double *X, const hyp *h, gpdm_sparse_work *w,
                  double *grad, gpdm_err *err)
{
    gpdm_sparse_gp *g = &w->y;
    const int N = w->N, m = g->m, q = w->q, fitc = w->kind == GPDM_SPARSE_FITC;
    int st;
    const double trG = gp_grad(g, 1.0, (double)w->D, w->wv, fitc, err, &st);
    if (st) return st;
    const double b2 = h->b[1];
    double *gX = grad, sE = 0, sEr = 0;
    /* Knm: k(x_i, z_j), z_j = x_{I_j}: both arguments move. e = F .* Knm in place. */
    for (size_t k = 0; k < (size_t)N * m; k++)
        g->F[k] *= g->Knm[k];
    for (int j = 0; j < m; j++)
        for (int d = 0; d < q; d++)
            g->Zc[IDX(j, d, m)] = X[IDX(w->iy[j], d, N)];
    double s2[2] = {0, 0};
    rbf_contract(g, g->F, X, N, b2, gX, N, gX, N, w->iy, s2);
    sE = s2[0];
    sEr = s2[1];
    /* Kmm: k(z_i, z_j) */
    for (int j = 0; j < m; j++) {
        const int zj = w->iy[j];
        for (int i = 0; i < m; i++) {
            const int zi = w->iy[i];
            const double e = g->Gm[IDX(i, j, m)] * g->Kmm[IDX(i, j, m)];
            double r2 = 0;
            for (int d = 0; d < q; d++) {
                double df = X[IDX(zi, d, N)] - X[IDX(zj, d, N)];
                r2 += df * df;
            }
            sE += e;
            sEr += e * r2;
            const double cc = -b2 * e;
            for (int d = 0; d < q; d++) {
                double df = cc * (X[IDX(zi, d, N)] - X[IDX(zj, d, N)]);
                gX[IDX(zi, d, N)] += df;
                gX[IDX(zj, d, N)] -= df;
            }
        }
    }
    if (fitc) sE += h->b[0] * trG; /* kd = b1 */
    const double gb[3] = {sE + 1.0, -0.5 * b2 * sEr + 1.0, -trG / h->b[2] + 1.0};
    for (int j = 0; j < 3; j++)
        if (lay->ib[j] >= 0) grad[lay->ib[j]] = h->act_b[j] * gb[j];
    return GPDM_OK;
}

/* ---- the dynamics GP ------------------------------------------------------------------- */

static void x_pairs(const double *X, gpdm_sparse_work *w)
{
    const int N = w->N, q = w->q, Nd = w->Nd;
    for (int pi = 0; pi < Nd; pi++) {
        const int tt = w->pair_t[pi];
        for (int d = 0; d < q; d++) {
            w->U[IDX(pi, d, Nd)] = X[IDX(tt - 1, d, N)];
            w->U[IDX(pi, q + d, Nd)] = X[IDX(tt - 2, d, N)];
            w->Xo[IDX(pi, d, Nd)] = X[IDX(tt, d, N)];
        }
    }
}

/* Rnm = a1 exp(-a2/2 |u_i - u_{J_j}|^2), Knm = Rnm + a3 u_i . u_{J_j}; Rmm, Kmm likewise;
 * kd = a1 + a3 |u_i|^2. */
static void x_kernels(gpdm_sparse_work *w, const hyp *h)
{
    gpdm_sparse_gp *g = &w->x;
    const int n = g->n, m = g->m, q2 = 2 * w->q;
    const double a1 = h->a[0], ha2 = 0.5 * h->a[1], a3 = h->a[2];
    const double *U = w->U;
    for (int j = 0; j < m; j++) {
        const int zj = w->jx[j];
        for (int i = 0; i < n; i++) {
            double r2 = 0, dot = 0;
            for (int d = 0; d < q2; d++) {
                double ui = U[IDX(i, d, n)], uj = U[IDX(zj, d, n)];
                r2 += (ui - uj) * (ui - uj);
                dot += ui * uj;
            }
            const double r = a1 * exp(-ha2 * r2);
            g->Rnm[IDX(i, j, n)] = r;
            g->Knm[IDX(i, j, n)] = r + a3 * dot;
        }
        for (int i = 0; i < m; i++) {
            g->Rmm[IDX(i, j, m)] = g->Rnm[IDX(w->jx[i], j, n)];
            g->Kmm[IDX(i, j, m)] = g->Knm[IDX(w->jx[i], j, n)];
        }
    }
    for (int i = 0; i < n; i++) {
        double uu = 0;
        for (int d = 0; d < q2; d++)
            uu += U[IDX(i, d, n)] * U[IDX(i, d, n)];
        g->kd[i] = a1 + a3 * uu;
    }
}

/* The dynamics terms x_logdet, x_trace (Nd > 0); Sigma_X^-1 X_out in w->x.B. */
static int x_terms(const gpdm_obj_problem *p, const hyp *h, gpdm_sparse_work *w, gpdm_obj_terms *t,
                   gpdm_err *err)
{
    gpdm_sparse_gp *g = &w->x;
    const int Nd = w->Nd, q = w->q;
    x_kernels(w, h);
    int st = gp_factor(g, 1.0 / h->a[3], w->kind == GPDM_SPARSE_FITC, w->jitter_rel, w->scratch,
                       "K_mm of X", err);
    if (st) return st;
    w->jitter_x = g->jitter;
    if ((st = gp_solve(g, w->Xo, Nd, err))) return st;
    double tr = 0;
    for (size_t i = 0; i < (size_t)Nd * (size_t)q; i++)
        tr += w->Xo[i] * g->B[i];
    t->x_logdet = p->lambda * 0.5 * q * g->ldet;
    t->x_trace = p->lambda * 0.5 * tr;
    return GPDM_OK;
}

/* Adds the contraction of one kernel block (rows ri of n, columns ci; dK, R, the inputs U)
 * into dU and the sums s = {sum dK.R, sum dK.R.r^2, sum dK.(u.u')}. rows / cols: index maps
 * (NULL = identity). */
static void x_contract(int nr, const int *rows, int nc, const int *cols, const double *dK, int ldk,
                       const double *R, const double *U, int n, int q2, double a2, double a3,
                       double *dU, double s[3])
{
    for (int j = 0; j < nc; j++) {
        const int zj = cols[j];
        for (int ii = 0; ii < nr; ii++) {
            const int zi = rows ? rows[ii] : ii;
            const double gk = dK[IDX(ii, j, ldk)], er = gk * R[IDX(ii, j, ldk)];
            double r2 = 0, dot = 0;
            for (int d = 0; d < q2; d++) {
                double ui = U[IDX(zi, d, n)], uj = U[IDX(zj, d, n)];
                r2 += (ui - uj) * (ui - uj);
                dot += ui * uj;
            }
            s[0] += er;
            s[1] += er * r2;
            s[2] += gk * dot;
            const double cr = -a2 * er, cl = a3 * gk;
            for (int d = 0; d < q2; d++) {
                double ui = U[IDX(zi, d, n)], uj = U[IDX(zj, d, n)], df = ui - uj;
                dU[IDX(zi, d, n)] += cr * df + cl * uj;
                dU[IDX(zj, d, n)] += -cr * df + cl * ui;
            }
        }
    }
}

/* dL/dX of the dynamics terms (added into gX), dL/d ln a (before the activity factor) into ga. */
static int x_grad(const gpdm_obj_problem *p, const hyp *h, gpdm_sparse_work *w, double *gX,
                  double ga[4], gpdm_err *err)
{
    gpdm_sparse_gp *g = &w->x;
    const int N = w->N, q = w->q, Nd = w->Nd, q2 = 2 * q, m = g->m;
    const int fitc = w->kind == GPDM_SPARSE_FITC;
    const double lambda = p->lambda, a1 = h->a[0], a2 = h->a[1], a3 = h->a[2], a4 = h->a[3];
    int st;
    const double trG = gp_grad(g, lambda, (double)q, NULL, fitc, err, &st);
    if (st) return st;
    double *dU = w->dU, s[3] = {0, 0, 0};
    memset(dU, 0, (size_t)Nd * (size_t)q2 * sizeof *dU);
    /* Knm: the RBF part e = F .* Rnm (into S1) in GEMM form; the linear part a3 u_i . z_j:
     * sum_j F_ij z_j = (F Z)_i onto u_i, sum_i F_ij u_i = (F^T U)_j onto z_j */
    for (int j = 0; j < m; j++)
        for (int d = 0; d < q2; d++)
            g->Zc[IDX(j, d, m)] = w->U[IDX(w->jx[j], d, Nd)];
    for (size_t k = 0; k < (size_t)Nd * m; k++)
        g->S1[k] = g->F[k] * g->Rnm[k];
    double s2[2] = {0, 0};
    rbf_contract(g, g->S1, w->U, Nd, a2, dU, Nd, dU, Nd, w->jx, s2);
    s[0] = s2[0];
    s[1] = s2[1];
    double *FZ = g->EZ + (size_t)Nd * q2, *FtU = g->EtX + (size_t)m * q2;
    cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, Nd, q2, m, 1.0, g->F, Nd, g->Zc, m, 0.0,
                FZ, Nd);
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, m, q2, Nd, 1.0, g->F, Nd, w->U, Nd, 0.0,
                FtU, m);
    for (int d = 0; d < q2; d++) {
        for (int i = 0; i < Nd; i++) {
            s[2] += w->U[IDX(i, d, Nd)] * FZ[IDX(i, d, Nd)];
            dU[IDX(i, d, Nd)] += a3 * FZ[IDX(i, d, Nd)];
        }
        for (int j = 0; j < m; j++)
            dU[IDX(w->jx[j], d, Nd)] += a3 * FtU[IDX(j, d, m)];
    }
    /* Kmm: k(z_i, z_j) */
    x_contract(m, w->jx, m, w->jx, g->Gm, m, g->Rmm, w->U, Nd, q2, a2, a3, dU, s);
    double sg = 0, sgu = 0;
    if (fitc) /* kd_i = a1 + a3 |u_i|^2 */
        for (int i = 0; i < Nd; i++) {
            double uu = 0;
            for (int d = 0; d < q2; d++) {
                const double u = w->U[IDX(i, d, Nd)];
                uu += u * u;
                dU[IDX(i, d, Nd)] += 2.0 * a3 * g->g[i] * u;
            }
            sg += g->g[i];
            sgu += g->g[i] * uu;
        }
    ga[0] = s[0] + a1 * sg + 1.0;
    ga[1] = -0.5 * a2 * s[1] + 1.0;
    ga[2] = a3 * (s[2] + sgu) + 1.0;
    ga[3] = -trG / a4 + 1.0;
    for (int pi = 0; pi < Nd; pi++) {
        const int tt = w->pair_t[pi];
        for (int d = 0; d < q; d++) {
            gX[IDX(tt - 1, d, N)] += dU[IDX(pi, d, Nd)];
            gX[IDX(tt - 2, d, N)] += dU[IDX(pi, q + d, Nd)];
            gX[IDX(tt, d, N)] += lambda * g->B[IDX(pi, d, Nd)];
        }
    }
    return GPDM_OK;
}

/* ---- the rest of L, exactly as gpdm_objective.c ------------------------------------------ */

/* L's terms into t (with grad, the gradient); y_only: only the pose GP's terms (y_logdet,
 * y_trace, Sigma_Y^-1 Y and c_k in w; total not set), for the RMS and the W update. */
static int compute(const gpdm_obj_problem *p, const double *theta, double *grad, gpdm_obj_terms *t,
                   gpdm_sparse_work *w, int y_only, gpdm_err *err)
{
    int st = gpdm_obj_problem_check(p, err);
    if (st) return st;
    if ((st = work_matches(p, w, err))) return st;
    if (!theta) return gpdm_err_set(err, GPDM_ERR_INVALID, "sparse objective: no parameter vector");
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(p, &lay);
    if (!all_finite(theta, lay.n))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "sparse objective: non-finite parameter");
    const int N = p->N, D = p->D, q = p->q, S = p->S, Nd = w->Nd;
    const double lambda = p->lambda, *X = theta;
    hyp h;
    gpdm_obj_resolve(p, &lay, theta, &h, w->wv, w->wact);
    memset(t, 0, sizeof *t);
    t->Nd = Nd;
    w->jitter_y = w->jitter_x = 0.0;
    if (grad) memset(grad, 0, lay.n * sizeof *grad);

    if ((st = y_terms(p, X, &h, w, t, err))) return st;
    if (y_only) return GPDM_OK;
    if (grad && (st = y_grad(&lay, X, &h, w, grad, err))) return st;

    if (lambda > 0.0) {
        double ga[4] = {1.0, 1.0, 1.0, 1.0};
        if (Nd > 0) {
            x_pairs(X, w);
            if ((st = x_terms(p, &h, w, t, err))) return st;
            if (grad && (st = x_grad(p, &h, w, grad, ga, err))) return st;
        }
        if (grad)
            for (int j = 0; j < 4; j++)
                if (lay.ia[j] >= 0) grad[lay.ia[j]] = h.act_a[j] * ga[j];
        t->x_start = lambda * gpdm_obj_start_prior(p, X, grad);
    } else if (grad) {
        for (int j = 0; j < 4; j++)
            if (lay.ia[j] >= 0) grad[lay.ia[j]] = h.act_a[j];
    }

    t->constant = (0.5 * N * D + lambda * (0.5 * Nd * q + (double)S * q)) * LN_2PI;
    if (p->w_mode != GPDM_OBJ_W_OFF)
        gpdm_obj_w_terms(p, &lay, w->wv, w->wact, w->cy, 0, grad, t);
    for (int j = 0; j < 4; j++)
        t->hyp_a += log(h.a[j]);
    for (int j = 0; j < 3; j++)
        t->hyp_b += log(h.b[j]);
    t->jitter_y = w->jitter_y;
    t->jitter_x = w->jitter_x;
    t->total = t->y_logdet + t->y_trace + t->w_logdet + t->w_prior + t->x_logdet + t->x_trace +
               t->x_start + t->hyp_a + t->hyp_b + t->constant;
    if (!isfinite(t->total))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "sparse objective: L is not finite");
    if (grad && !all_finite(grad, lay.n))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "sparse objective: gradient is not finite");
    return GPDM_OK;
}

int gpdm_sparse_eval(const gpdm_obj_problem *p, const double *theta, double *f, double *grad,
                     gpdm_sparse_work *w, gpdm_err *err)
{
    gpdm_obj_terms t;
    int st = compute(p, theta, grad, &t, w, 0, err);
    if (st) return st;
    if (f) *f = t.total;
    return GPDM_OK;
}

int gpdm_sparse_terms_eval(const gpdm_obj_problem *p, const double *theta, gpdm_obj_terms *t,
                           gpdm_sparse_work *w, gpdm_err *err)
{
    if (!t) return gpdm_err_set(err, GPDM_ERR_INVALID, "sparse objective: no terms record");
    return compute(p, theta, NULL, t, w, 0, err);
}

int gpdm_sparse_w_update(const gpdm_obj_problem *p, const double *theta, double *w_out,
                         gpdm_sparse_work *w, gpdm_err *err)
{
    if (!w_out) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_sparse_w_update: NULL argument");
    gpdm_obj_terms t;
    int st = compute(p, theta, NULL, &t, w, 1, err);
    if (st) return st;
    const double ik = 1.0 / eff_kappa2(p);
    for (int k = 0; k < p->D; k++) {
        double den = w->cy[k] + ik;
        if (!(den > 0.0) || !isfinite(den))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                "gpdm_sparse_w_update: bad (Y^T Sigma^-1 Y)_kk");
        w_out[k] = sqrt((double)p->N / den);
    }
    return GPDM_OK;
}

int gpdm_sparse_model_rms(const gpdm_model *m, gpdm_sparse_work *w, double *rms, gpdm_err *err)
{
    if (!m || !w || !rms || !m->X || !m->Y)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sparse recon rms: empty model");
    gpdm_obj_problem p;
    gpdm_model_problem(m, &p);
    int st = work_matches(&p, w, err);
    if (st) return st;
    if ((st = gpdm_model_theta(m, &p, w->theta, err))) return st;
    gpdm_obj_terms t;
    if ((st = compute(&p, w->theta, NULL, &t, w, 1, err))) return st;
    const int N = m->N, D = m->D;
    int na = 0;
    for (int k = 0; k < D; k++)
        if (m->codec.col_role &&
            (m->codec.col_role[k] == GPDM_POSE_ROOT_ROT || m->codec.col_role[k] == GPDM_POSE_ANGLE))
            w->cols[na++] = k;
    if (na == 0)
        for (int k = 0; k < D; k++)
            w->cols[na++] = k;
    /* Y - Q Sigma^-1 Y = (Sigma - Q) Sigma^-1 Y = Lambda Sigma^-1 Y */
    double s = 0;
    for (int a = 0; a < na; a++) {
        const double *b = w->y.B + IDX(0, w->cols[a], N);
        for (int i = 0; i < N; i++) {
            const double r = w->y.lam[i] * b[i];
            s += r * r;
        }
    }
    *rms = sqrt(s / ((double)N * na));
    if (!isfinite(*rms)) return gpdm_err_set(err, GPDM_ERR_NUMERIC, "sparse recon rms: not finite");
    return GPDM_OK;
}

int gpdm_sparse_model_terms(const gpdm_model *m, const gpdm_sparse_opts *o, gpdm_obj_terms *t,
                            gpdm_err *err)
{
    if (!m || !t) return gpdm_err_set(err, GPDM_ERR_INVALID, "sparse objective: empty model");
    gpdm_obj_problem p;
    gpdm_model_problem(m, &p);
    gpdm_sparse_work w;
    int rc = gpdm_sparse_work_init(&w, &p, o, err);
    if (rc) return rc;
    rc = gpdm_model_theta(m, &p, w.theta, err);
    if (!rc) rc = compute(&p, w.theta, NULL, t, &w, 0, err);
    gpdm_sparse_work_free(&w);
    return rc;
}
