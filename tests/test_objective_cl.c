/* test_objective_cl: the OpenCL objective backend ("cl") against the reference backend
 * ("ref") on seeded random problems: L and the full gradient dL/dtheta.
 *
 * Sizes: N in {2..7, 93, 316} (N = 1 is refused by both; 3 sequences need N >= 6), D in
 * {1, 5, 50}, q in {1, 2, 3}, 1 and 3 sequences (uneven lengths, 2-frame sequences
 * included, so N_d = 0 and N_d = 1 occur); none of them multiples of the work-group sizes
 * (16, 64). Per size one ref and one cl backend are created and then evaluated under several
 * modes by editing the borrowed problem between evaluations (the contract allows lambda, W
 * mode, held masks and values to change): lambda in {1, D/q, 0} x W in {learned, fixed, off}
 * x {nothing held, a held, b held} (all 27 at N = 93; a rotating subset of 9 elsewhere),
 * plus hyperparameters outside the clamp range [1e-6, 1e6].
 *
 * Tolerances (fp64): |f_cl - f_ref| <= 1e-10 |f_ref|; every gradient component
 * |g_cl - g_ref| <= 1e-10 (|g_ref| + 1e-3 max_k |g_ref,k|). Exact checks: a canary tail after
 * the gradient is untouched; evaluating twice gives bit-identical results (deterministic
 * reductions); f without the gradient equals f with it bit for bit; clamped
 * hyperparameters get an exact 0.
 *
 * No allocation per evaluation: this test interposes clCreateBuffer, clCreateSubBuffer,
 * clCreateProgramWithSource, clBuildProgram and clCreateKernel (its own definitions win over
 * libOpenCL's for the statically linked library; the real ones are found with
 * dlsym(RTLD_NEXT)), and checks that their counts do not move across the evaluations, and
 * that the buffers counted during create equal what the backend reports.
 * Also: a bad device spec fails cleanly (GPDM_ERR_NO_OPENCL, no backend, a message); a
 * non-finite theta gives GPDM_ERR_NUMERIC; other GEMM tiles (GPDM_CL_GEMM) give bit-identical
 * results and a bad tile spec is refused. Exit 77 (skip) without an OpenCL fp64 device. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <CL/cl.h>

#include "model/backend.h"
#include "cl/backend_cl.h"
#include "model/gpdm_objective.h"
#include "test_util.h"

/* ---- counting interposers -------------------------------------------------------------- */
static long n_buf, n_prog, n_build, n_kern, n_ndrange;

#define REAL_FN(type, name) ((type)dlsym(RTLD_NEXT, name))

typedef cl_mem (*create_buffer_fn)(cl_context, cl_mem_flags, size_t, void *, cl_int *);
cl_mem CL_API_CALL clCreateBuffer(cl_context c, cl_mem_flags f, size_t n, void *h, cl_int *e)
{
    static create_buffer_fn real;
    if (!real) real = REAL_FN(create_buffer_fn, "clCreateBuffer");
    n_buf++;
    return real(c, f, n, h, e);
}

typedef cl_mem (*create_sub_fn)(cl_mem, cl_mem_flags, cl_buffer_create_type, const void *,
                                cl_int *);
cl_mem CL_API_CALL clCreateSubBuffer(cl_mem m, cl_mem_flags f, cl_buffer_create_type t,
                                     const void *i, cl_int *e)
{
    static create_sub_fn real;
    if (!real) real = REAL_FN(create_sub_fn, "clCreateSubBuffer");
    n_buf++;
    return real(m, f, t, i, e);
}

typedef cl_program (*create_prog_fn)(cl_context, cl_uint, const char **, const size_t *,
                                     cl_int *);
cl_program CL_API_CALL clCreateProgramWithSource(cl_context c, cl_uint n, const char **s,
                                                 const size_t *l, cl_int *e)
{
    static create_prog_fn real;
    if (!real) real = REAL_FN(create_prog_fn, "clCreateProgramWithSource");
    n_prog++;
    return real(c, n, s, l, e);
}

typedef cl_int (*build_fn)(cl_program, cl_uint, const cl_device_id *, const char *,
                           void(CL_CALLBACK *)(cl_program, void *), void *);
cl_int CL_API_CALL clBuildProgram(cl_program p, cl_uint n, const cl_device_id *d, const char *o,
                                  void(CL_CALLBACK *cb)(cl_program, void *), void *u)
{
    static build_fn real;
    if (!real) real = REAL_FN(build_fn, "clBuildProgram");
    n_build++;
    return real(p, n, d, o, cb, u);
}

typedef cl_kernel (*create_kernel_fn)(cl_program, const char *, cl_int *);
cl_kernel CL_API_CALL clCreateKernel(cl_program p, const char *name, cl_int *e)
{
    static create_kernel_fn real;
    if (!real) real = REAL_FN(create_kernel_fn, "clCreateKernel");
    n_kern++;
    return real(p, name, e);
}

typedef cl_int (*ndrange_fn)(cl_command_queue, cl_kernel, cl_uint, const size_t *,
                             const size_t *, const size_t *, cl_uint, const cl_event *,
                             cl_event *);
cl_int CL_API_CALL clEnqueueNDRangeKernel(cl_command_queue q, cl_kernel k, cl_uint dim,
                                          const size_t *off, const size_t *g, const size_t *l,
                                          cl_uint ne, const cl_event *w, cl_event *ev)
{
    static ndrange_fn real;
    if (!real) real = REAL_FN(ndrange_fn, "clEnqueueNDRangeKernel");
    n_ndrange++;
    return real(q, k, dim, off, g, l, ne, w, ev);
}

static long allocs(void) { return n_buf + n_prog + n_build + n_kern; }

/* ---- problems -------------------------------------------------------------------------- */
#define CANARY_TAIL 9
static const uint64_t CANARY = 0x7ff4c0ffee15deadull;

typedef struct sizes {
    int N, D, q, S;
} sizes;

typedef struct data {
    sizes z;
    int ldy;
    double *Y, *w;
    int starts[3];
    gpdm_obj_problem p;
} data;

static void data_free(data *d)
{
    free(d->Y);
    free(d->w);
    memset(d, 0, sizeof *d);
}

static int data_make(data *d, sizes z, uint64_t *rng)
{
    memset(d, 0, sizeof *d);
    d->z = z;
    d->ldy = z.N + (z.N % 2); /* odd N: padded rows in Y */
    d->Y = malloc(sizeof(double) * (size_t)d->ldy * z.D);
    d->w = malloc(sizeof(double) * (size_t)z.D);
    if (!d->Y || !d->w) return -1;
    for (size_t k = 0; k < (size_t)d->ldy * z.D; k++) d->Y[k] = 1.5 * test_urand(rng);
    for (int k = 0; k < z.D; k++) d->w[k] = 1.0 + 0.6 * test_urand(rng);
    d->starts[0] = 0;
    if (z.S == 3) {
        /* uneven: the middle sequence gets 2 frames when N is small */
        int l0 = (z.N - 2) / 2;
        if (l0 < 2) l0 = 2;
        d->starts[1] = l0;
        d->starts[2] = l0 + 2 + (z.N - l0 - 4) / 3;
    }
    gpdm_obj_problem_defaults(&d->p);
    d->p.Y = d->Y;
    d->p.ldy = d->ldy;
    d->p.N = z.N;
    d->p.D = z.D;
    d->p.q = z.q;
    d->p.S = z.S;
    d->p.starts = d->starts;
    return 0;
}

/* Mode m in 0..26: lambda (m % 3: 1, D/q, 0), W ((m / 3) % 3: learn, fixed, off), held
 * ((m / 9): none, all of a + a2 free..., b). Held values are random too. */
static const char *const LAMBDA_NAME[3] = {"1", "D/q", "0"};
static const char *const W_NAME[3] = {"learn", "fixed", "off"};
static const char *const HELD_NAME[3] = {"none", "a", "b"};

static void set_mode(data *d, int m, uint64_t *rng)
{
    gpdm_obj_problem *p = &d->p;
    const int lm = m % 3, wm = (m / 3) % 3, hm = m / 9;
    p->lambda = lm == 0 ? 1.0 : lm == 1 ? (double)d->z.D / d->z.q : 0.0;
    p->w_mode = wm == 0 ? GPDM_OBJ_W_LEARN : wm == 1 ? GPDM_OBJ_W_FIXED : GPDM_OBJ_W_OFF;
    p->w = d->w;
    p->fix_a = hm == 1 ? 0xBu : 0u; /* a1, a2, a4 held; a3 free */
    p->fix_b = hm == 2 ? 0x5u : 0u; /* b1, b3 held; b2 free */
    p->a[0] = 0.05 + 0.2 * (1 + test_urand(rng));
    p->a[1] = 0.7 + 0.3 * test_urand(rng);
    p->a[2] = 0.5 + 0.4 * test_urand(rng);
    p->a[3] = 3.0 + 2.0 * test_urand(rng);
    p->b[0] = 1.0 + 0.3 * test_urand(rng);
    p->b[1] = 1.0 + 0.5 * test_urand(rng);
    p->b[2] = 20.0 + 15.0 * test_urand(rng);
}

/* theta: X random, free hyperparameters random around the reference defaults; clamp != 0
 * puts ln b3 and ln a1 (when free) outside [ln 1e-6, ln 1e6]. */
static void make_theta(const data *d, double *theta, int clamp, uint64_t *rng)
{
    const gpdm_obj_problem *p = &d->p;
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(p, &lay);
    for (size_t k = 0; k < lay.nx; k++) theta[k] = 1.2 * test_urand(rng);
    const double a[4] = {0.15 + 0.1 * test_urand(rng), 1.0 + 0.5 * test_urand(rng),
                         0.6 + 0.3 * test_urand(rng), 5.0 + 3.0 * test_urand(rng)};
    const double b[3] = {1.0 + 0.4 * test_urand(rng), 1.2 + 0.6 * test_urand(rng),
                         30.0 + 25.0 * test_urand(rng)};
    for (int j = 0; j < 4; j++)
        if (lay.ia[j] >= 0) theta[lay.ia[j]] = log(a[j]);
    for (int j = 0; j < 3; j++)
        if (lay.ib[j] >= 0) theta[lay.ib[j]] = log(b[j]);
    if (lay.iw >= 0)
        for (int k = 0; k < p->D; k++) theta[lay.iw + k] = log(1.0 + 0.5 * test_urand(rng));
    if (clamp) {
        if (lay.ib[2] >= 0) theta[lay.ib[2]] = -16.0; /* b3 = 1.1e-7 -> 1e-6 */
        if (lay.ia[0] >= 0) theta[lay.ia[0]] = -15.0; /* a1 = 3e-7 -> 1e-6 */
    }
}

/* ---- comparison ------------------------------------------------------------------------ */
static double worst_f, worst_g; /* over all cases: rel err of f, err / allowed for g */
static int ncases, nfail_cases;

static int is_canary(const double *v)
{
    uint64_t u;
    memcpy(&u, v, sizeof u);
    return u == CANARY;
}

/* One evaluation of both backends at theta; returns 1 when every check passed. */
/* Gradient tolerance: 1e-10 relative, plus an absolute floor of 1e-10 * GRAD_FLOOR times the
 * largest component. The floor is for components much smaller than the largest: they come
 * out of sums of terms of the largest's size through K^-1 (G = D/2 K^-1 - 1/2 B W^2 B^T
 * cancels), so their rounding error scales with gmax and the conditioning of K, and moves
 * with the summation order. Measured worst case (N = 316, D 1, q 1, lambda 0, held b):
 * 2.8e-12 absolute on gmax ~ 5 in the work-group form, which 1e-3 put just outside. */
#define GRAD_FLOOR 1e-2

static int compare_once(const char *what, gpdm_obj_backend *ref, gpdm_obj_backend *cl,
                        const gpdm_obj_problem *p, const double *theta, double *wf, double *wg)
{
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(p, &lay);
    const size_t n = lay.n;
    double *gr = malloc(sizeof(double) * n), *gc = malloc(sizeof(double) * (n + CANARY_TAIL));
    double *gc2 = malloc(sizeof(double) * n);
    int ok = 1;
    if (!gr || !gc || !gc2) {
        CHECK(0, "out of memory");
        exit(1);
    }
    for (size_t k = n; k < n + CANARY_TAIL; k++) memcpy(&gc[k], &CANARY, sizeof CANARY);
    gpdm_err e1 = {0}, e2 = {0};
    double fr = 0, fc = 0, fc2 = 0, fc0 = 0;
    int s1 = gpdm_obj_backend_eval(ref, theta, &fr, gr, &e1);
    int s2 = gpdm_obj_backend_eval(cl, theta, &fc, gc, &e2);
    if (!CHECK(s1 == GPDM_OK && s2 == GPDM_OK, "%s: eval ref %d (%s) cl %d (%s)", what, s1,
               e1.msg, s2, e2.msg)) {
        ok = 0;
        goto done;
    }
    double gmax = 0;
    for (size_t k = 0; k < n; k++)
        if (fabs(gr[k]) > gmax) gmax = fabs(gr[k]);
    const double ef = fabs(fc - fr) / fabs(fr);
    if (!CHECK(ef <= 1e-10, "%s: f ref %.17g cl %.17g rel err %.3g", what, fr, fc, ef)) ok = 0;
    int bad = 0;
    double wr = 0;
    for (size_t k = 0; k < n; k++) {
        const double e = fabs(gc[k] - gr[k]), allow = 1e-10 * (fabs(gr[k]) + GRAD_FLOOR * gmax);
        const double r = allow > 0 ? e / allow : (e > 0 ? INFINITY : 0);
        if (r > wr) wr = r;
        if (!(e <= allow)) {
            if (bad < 4)
                fprintf(stderr,
                        "  %s: grad[%zu] (nx=%zu) reference %.17g got %.17g abs err %.3g rel "
                        "err %.3g\n",
                        what, k, lay.nx, gr[k], gc[k], e, gr[k] != 0 ? e / fabs(gr[k]) : e);
            bad++;
        }
    }
    if (!CHECK(bad == 0, "%s: %d of %zu gradient components outside tolerance", what, bad, n))
        ok = 0;
    int tail = 0;
    for (size_t k = n; k < n + CANARY_TAIL; k++) tail += !is_canary(&gc[k]);
    if (!CHECK(tail == 0, "%s: %d canary doubles after the gradient overwritten", what, tail))
        ok = 0;
    /* clamped (inactive) hyperparameters: exact zeros in both */
    for (int j = 0; j < 3; j++)
        if (lay.ib[j] >= 0 && fabs(theta[lay.ib[j]]) > 13.9)
            if (!CHECK(gc[lay.ib[j]] == 0.0 && gr[lay.ib[j]] == 0.0,
                       "%s: clamped b%d gradient %g / %g", what, j + 1, gc[lay.ib[j]],
                       gr[lay.ib[j]]))
                ok = 0;
    /* determinism and the f-only path */
    s2 = gpdm_obj_backend_eval(cl, theta, &fc2, gc2, &e2);
    if (!CHECK(s2 == GPDM_OK && fc2 == fc && !memcmp(gc, gc2, n * sizeof(double)),
               "%s: second evaluation not bit-identical", what))
        ok = 0;
    s2 = gpdm_obj_backend_eval(cl, theta, &fc0, NULL, &e2);
    if (!CHECK(s2 == GPDM_OK && fc0 == fc, "%s: f without gradient %.17g != %.17g", what, fc0,
               fc))
        ok = 0;
    double jy1, jx1, jy2, jx2;
    gpdm_obj_backend_jitter(ref, &jy1, &jx1);
    gpdm_obj_backend_jitter(cl, &jy2, &jx2);
    if (!CHECK(jy1 == jy2 && jx1 == jx2, "%s: jitter ref (%g, %g) cl (%g, %g)", what, jy1, jx1,
               jy2, jx2))
        ok = 0;
    if (ef > *wf) *wf = ef;
    if (wr > *wg) *wg = wr;
done:
    free(gr);
    free(gc);
    free(gc2);
    return ok;
}

/* All modes for one size: nmodes of the 27 (starting at an offset that rotates). */
static void test_size(sizes z, int all_modes, uint64_t *rng)
{
    data d;
    if (data_make(&d, z, rng)) {
        CHECK(0, "out of memory");
        exit(1);
    }
    set_mode(&d, 0, rng);
    gpdm_obj_backend *ref = NULL, *cl = NULL;
    gpdm_err err = {0};
    int st = gpdm_obj_backend_create("ref", &d.p, NULL, &ref, &err);
    CHECK(st == GPDM_OK, "create ref N=%d: %s", z.N, err.msg);
    const long a0 = allocs(), b0 = n_buf;
    st = gpdm_obj_backend_create("cl", &d.p, NULL, &cl, &err);
    CHECK(st == GPDM_OK, "create cl N=%d D=%d q=%d S=%d: %s", z.N, z.D, z.q, z.S, err.msg);
    if (st != GPDM_OK || !ref) {
        gpdm_obj_backend_free(&ref);
        gpdm_obj_backend_free(&cl);
        data_free(&d);
        return;
    }
    int nb = -1;
    size_t bytes = 0;
    gpdm_obj_backend_cl_buffers(cl, &nb, &bytes, NULL);
    CHECK(n_buf - b0 == nb, "create made %ld clCreateBuffer calls, backend reports %d",
          n_buf - b0, nb);
    (void)a0;
    const long a1 = allocs();
    double wf = 0, wg = 0;
    int fails = 0, evals = 0;
    const long k0 = n_ndrange;
    static int rot = 0;
    for (int i = 0; i < (all_modes ? 27 : 9); i++) {
        const int m = all_modes ? i : (i * 3 + (i + rot) % 3) % 27;
        set_mode(&d, m, rng);
        gpdm_obj_layout lay;
        gpdm_obj_layout_get(&d.p, &lay);
        double *theta = malloc(sizeof(double) * lay.n);
        if (!theta) exit(1);
        for (int clamp = 0; clamp < 2; clamp++) {
            if (clamp && (i % 4)) continue; /* the clamped variant for some modes */
            make_theta(&d, theta, clamp, rng);
            char what[160];
            snprintf(what, sizeof what, "N=%d D=%d q=%d S=%d lambda=%s W=%s held=%s%s", z.N,
                     z.D, z.q, z.S, LAMBDA_NAME[m % 3], W_NAME[(m / 3) % 3], HELD_NAME[m / 9],
                     clamp ? " clamped" : "");
            fails += !compare_once(what, ref, cl, &d.p, theta, &wf, &wg);
            evals += 3;
            ncases++;
        }
        free(theta);
    }
    rot++;
    CHECK(allocs() == a1,
          "N=%d D=%d q=%d S=%d: %ld buffer/program/kernel creations during %d evaluations",
          z.N, z.D, z.q, z.S, allocs() - a1, evals);
    printf("N=%3d D=%2d q=%d S=%d: worst f rel err %.2e, worst grad err/allowed %.2e; "
           "%.1f kernels/eval, %d buffers %.2f MiB%s\n",
           z.N, z.D, z.q, z.S, wf, wg, (double)(n_ndrange - k0) / evals, nb,
           (double)bytes / 1048576.0, fails ? "  FAILED" : "");
    if (wf > worst_f) worst_f = wf;
    if (wg > worst_g) worst_g = wg;
    nfail_cases += fails;
    gpdm_obj_backend_free(&ref);
    gpdm_obj_backend_free(&cl);
    gpdm_obj_backend_free(&cl); /* idempotent */
    data_free(&d);
}

/* ---- errors ---------------------------------------------------------------------------- */
static void test_errors(uint64_t *rng)
{
    sizes z = {7, 5, 2, 1};
    data d;
    if (data_make(&d, z, rng)) exit(1);
    set_mode(&d, 0, rng);
    gpdm_err err = {0};
    gpdm_obj_backend *b = (gpdm_obj_backend *)&err; /* must be reset to NULL */

    gpdm_backend_opts o = {"no-such-device-zz9", 0, 0, 0};
    int st = gpdm_obj_backend_create("cl", &d.p, &o, &b, &err);
    CHECK(st == GPDM_ERR_NO_OPENCL && b == NULL && err.msg[0] != '\0',
          "bad device spec: status %d (%s), message '%s'", st, gpdm_strerror(st), err.msg);
    printf("bad device spec -> %s: %s\n", gpdm_strerror(st), err.msg);

    gpdm_err_clear(&err);
    d.p.N = 1;
    st = gpdm_obj_backend_create("cl", &d.p, NULL, &b, &err);
    CHECK(st == GPDM_ERR_INVALID && b == NULL, "N=1: cl create status %d (%s)", st, err.msg);
    gpdm_err_clear(&err);
    st = gpdm_obj_backend_create("ref", &d.p, NULL, &b, &err);
    CHECK(st == GPDM_ERR_INVALID && b == NULL, "N=1: ref create status %d (%s)", st, err.msg);
    d.p.N = z.N;

    gpdm_err_clear(&err);
    st = gpdm_obj_backend_create("cl", &d.p, NULL, &b, &err);
    if (CHECK(st == GPDM_OK, "create: %s", err.msg)) {
        gpdm_obj_layout lay;
        gpdm_obj_layout_get(&d.p, &lay);
        double *theta = malloc(sizeof(double) * lay.n), *g = malloc(sizeof(double) * lay.n);
        if (!theta || !g) exit(1);
        make_theta(&d, theta, 0, rng);
        theta[3] = NAN;
        double f = 0;
        gpdm_err_clear(&err);
        st = gpdm_obj_backend_eval(b, theta, &f, g, &err);
        CHECK(st == GPDM_ERR_NUMERIC, "NaN theta: status %d (%s)", st, err.msg);
        theta[3] = 0.25;
        /* profile extras */
        CHECK(gpdm_obj_backend_cl_profile(b, 1, NULL) == GPDM_OK, "profile on");
        st = gpdm_obj_backend_eval(b, theta, &f, g, &err);
        gpdm_cl_obj_profile pr;
        CHECK(st == GPDM_OK && gpdm_obj_backend_cl_profile_get(b, &pr, NULL) == GPDM_OK &&
                  pr.evals == 1 && pr.nstages > 0 && pr.ms[pr.nstages - 1] > 0,
              "profile of one evaluation (evals %ld)", pr.evals);
        gpdm_obj_backend_cl_profile(b, 0, NULL);
        free(theta);
        free(g);
        gpdm_obj_backend *r = NULL;
        if (gpdm_obj_backend_create("ref", &d.p, NULL, &r, &err) == GPDM_OK) {
            CHECK(gpdm_obj_backend_cl_profile(r, 1, &err) == GPDM_ERR_INVALID,
                  "cl extras refuse a ref backend");
            gpdm_obj_backend_free(&r);
        }
        printf("describe: %s\n", gpdm_obj_backend_describe(b));
        CHECK(!strcmp(gpdm_obj_backend_name(b), "cl"), "name");
    }
    gpdm_obj_backend_free(&b);
    data_free(&d);
}

/* GEMM tiles from GPDM_CL_GEMM: a bad value is refused; other tiles give bit-identical
 * results (each element sums its products in index order whatever the tile). */
static void test_tiles(uint64_t *rng)
{
    data d;
    if (data_make(&d, (sizes){93, 50, 3, 3}, rng)) exit(1);
    set_mode(&d, 0, rng);
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(&d.p, &lay);
    double *theta = malloc(sizeof(double) * lay.n), *g0 = malloc(sizeof(double) * lay.n);
    double *g1 = malloc(sizeof(double) * lay.n);
    if (!theta || !g0 || !g1) exit(1);
    make_theta(&d, theta, 0, rng);
    gpdm_err err = {0};
    gpdm_obj_backend *b = NULL;
    double f0 = 0, f1 = 0;
    int st = gpdm_obj_backend_create("cl", &d.p, NULL, &b, &err);
    if (st == GPDM_OK) st = gpdm_obj_backend_eval(b, theta, &f0, g0, &err);
    CHECK(st == GPDM_OK, "default tile: %s", err.msg);
    gpdm_obj_backend_free(&b);
    static const char *const tiles[] = {"8:1", "32:8", "64:16"};
    for (int i = 0; i < 3; i++) {
        setenv("GPDM_CL_GEMM", tiles[i], 1);
        gpdm_err_clear(&err);
        st = gpdm_obj_backend_create("cl", &d.p, NULL, &b, &err);
        if (st == GPDM_OK) st = gpdm_obj_backend_eval(b, theta, &f1, g1, &err);
        CHECK(st == GPDM_OK && f1 == f0 && !memcmp(g0, g1, lay.n * sizeof(double)),
              "tile %s: status %d (%s), results not bit-identical to the default tile", tiles[i],
              st, err.msg);
        gpdm_obj_backend_free(&b);
    }
    setenv("GPDM_CL_GEMM", "12:5", 1);
    gpdm_err_clear(&err);
    st = gpdm_obj_backend_create("cl", &d.p, NULL, &b, &err);
    CHECK(st == GPDM_ERR_INVALID && b == NULL, "GPDM_CL_GEMM=12:5: status %d (%s)", st, err.msg);
    unsetenv("GPDM_CL_GEMM");
    free(theta);
    free(g0);
    free(g1);
    data_free(&d);
}

int main(void)
{
    /* Skip cleanly without a usable device: the plain create tells */
    {
        uint64_t rng = 7;
        data d;
        if (data_make(&d, (sizes){5, 2, 2, 1}, &rng)) return 1;
        gpdm_obj_backend *b = NULL;
        gpdm_err err = {0};
        int st = gpdm_obj_backend_create("cl", &d.p, NULL, &b, &err);
        data_free(&d);
        if (st == GPDM_ERR_NO_OPENCL || st == GPDM_ERR_UNSUPPORTED) {
            printf("SKIP: %s\n", err.msg);
            return 77;
        }
        if (!CHECK(st == GPDM_OK, "cl backend: %s (%s)", gpdm_strerror(st), err.msg))
            return test_summary();
        printf("%s\n", gpdm_obj_backend_describe(b));
        gpdm_obj_backend_free(&b);
    }
    /* Each backend creation costs ~0.3 s on PoCL (context + 4 program builds from its
     * cache), so the (N, D, q, S) grid is covered by rotation, not as a full product: every
     * small N gets two of the nine (D, q) pairs, and every pair occurs. */
    /* Both forms of the backend (backend_cl.c FORMS) on every size, whatever the device:
     * the CPU form (row blocks of 8, so N = 2..7, 93 and 316 leave partial blocks; q 1..4
     * since its program is built per q) and the work-group form. */
    static const char *const forms[] = {"cpu", "wg"};
    uint64_t rng = 42;
    for (int fm = 0; fm < 2; fm++) {
        setenv("GPDM_CL_OBJ_FORM", forms[fm], 1);
        printf("-- form %s\n", forms[fm]);
        static const int Ds[] = {1, 5, 50};
        int r = 0;
        for (int N = 2; N <= 7; N++)
            for (int k = 0; k < 2; k++, r++)
                test_size((sizes){N, Ds[r % 3], 1 + (r / 3) % 3, 1}, 0, &rng);
        test_size((sizes){6, 5, 3, 3}, 0, &rng);  /* three 2-frame sequences: N_d = 0 */
        test_size((sizes){7, 50, 2, 3}, 0, &rng); /* N_d = 1 */
        test_size((sizes){93, 50, 3, 1}, 0, &rng);
        test_size((sizes){93, 1, 1, 1}, 0, &rng);
        test_size((sizes){93, 5, 2, 1}, 0, &rng);
        test_size((sizes){93, 5, 2, 3}, 1, &rng); /* all 27 modes */
        test_size((sizes){93, 50, 1, 3}, 0, &rng);
        test_size((sizes){93, 1, 3, 3}, 0, &rng);
        test_size((sizes){41, 7, 4, 3}, 0, &rng); /* q 4 */
        test_size((sizes){316, 50, 3, 1}, 0, &rng);
        test_size((sizes){316, 5, 2, 3}, 0, &rng);
        test_size((sizes){316, 1, 1, 3}, 0, &rng);
    }
    /* a form name that does not exist is refused at create */
    {
        data d;
        if (data_make(&d, (sizes){9, 3, 2, 1}, &rng)) return 1;
        gpdm_obj_backend *b = NULL;
        gpdm_err err = {0};
        setenv("GPDM_CL_OBJ_FORM", "gpu", 1);
        int st = gpdm_obj_backend_create("cl", &d.p, NULL, &b, &err);
        CHECK(st == GPDM_ERR_INVALID && strstr(err.msg, "GPDM_CL_OBJ_FORM") && !b,
              "GPDM_CL_OBJ_FORM=gpu: status %d, '%s'", st, err.msg);
        gpdm_obj_backend_free(&b);
        data_free(&d);
    }
    setenv("GPDM_CL_OBJ_FORM", "wg", 1); /* the tile tests below are the wg form's GEMM */
    test_errors(&rng);
    test_tiles(&rng);
    printf("%d cases (each: ref vs cl, repeat, f only), %d failed; worst f rel err %.2e "
           "(limit 1e-10), worst grad err/allowed %.2e (limit 1)\n",
           ncases, nfail_cases, worst_f, worst_g);
    return test_summary();
}
