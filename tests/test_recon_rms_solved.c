/* test_recon_rms_solved: the learning curve's RMS taken from the objective's state
 * (gpdm_obj_backend_solved_y + gpdm_model_recon_rms_solved, what learn.c's curve does after
 * an evaluation at the curve's point) equals gpdm_model_recon_rms (its own factorisation) at
 * the same theta, on 1 and 2 threads, with all columns and with a subset of angle columns;
 * and the state is refused (NULL) at any other point, after a failed evaluation, and by the
 * backends that do not keep it. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model/backend.h"
#include "model/gpdm_model.h"
#include "test_util.h"

enum { N = 70, D = 7, Q = 3 };

static void run(int threads, int angles)
{
    uint64_t rng = 7 + (uint64_t)threads;
    double *Y = malloc(sizeof(double) * N * D), *X = malloc(sizeof(double) * N * Q);
    for (int i = 0; i < N * D; i++) Y[i] = test_urand(&rng) - 0.5;
    for (int t = 0; t < N; t++)
        for (int d = 0; d < Q; d++) X[t + d * N] = sin(0.2 * t + d) + 0.05 * test_urand(&rng);
    int starts[2] = {0, N};
    gpdm_obj_problem p;
    gpdm_obj_problem_defaults(&p);
    p.Y = Y, p.ldy = N, p.N = N, p.D = D, p.q = Q, p.S = 1, p.starts = starts;
    const double a[4] = {0.2, 1.5, 0.5, 100.0}, b[3] = {1.0, 2.0, 40.0};
    double *theta = malloc(sizeof(double) * gpdm_obj_nparams(&p));
    double *grad = malloc(sizeof(double) * gpdm_obj_nparams(&p));
    gpdm_err err = {0};
    CHECK(gpdm_obj_pack(&p, X, N, a, b, NULL, theta, &err) == 0, "pack: %s", err.msg);
    gpdm_obj_backend *be = NULL;
    CHECK(gpdm_obj_backend_create("ref", &p, NULL, &be, &err) == 0, "create: %s", err.msg);
    gpdm_obj_backend_set_threads(be, threads);

    /* a model over the same Y: X and b from theta (gpdm_model_set_theta's job) */
    gpdm_model m;
    memset(&m, 0, sizeof m);
    m.N = N, m.D = D, m.q = Q, m.S = 1;
    m.X = malloc(sizeof(double) * N * Q);
    m.Y = Y;
    gpdm_pose_role roles[D];
    if (angles) {
        for (int k = 0; k < D; k++) roles[k] = k % 3 ? GPDM_POSE_ANGLE : GPDM_POSE_TRANS;
        m.codec.col_role = roles;
    }
    CHECK(gpdm_obj_backend_solved_y(be, theta, NULL, NULL) == NULL, "no state before an eval");
    for (int step = 0; step < 3; step++) {
        double f;
        theta[0] += 0.01 * step;
        CHECK(gpdm_obj_backend_eval(be, theta, &f, step == 1 ? NULL : grad, &err) == 0,
              "eval: %s", err.msg);
        gpdm_obj_unpack(&p, theta, m.X, m.a, m.b, NULL);
        int ld = 0;
        double jy = -1, r_state = -1, r_own = -2;
        const double *By = gpdm_obj_backend_solved_y(be, theta, &ld, &jy);
        CHECK(By && ld == N && jy >= 0, "state at the evaluated point (threads %d)", threads);
        if (By) CHECK(gpdm_model_recon_rms_solved(&m, By, ld, jy, &r_state, &err) == 0, "%s",
                      err.msg);
        CHECK(gpdm_model_recon_rms(&m, NULL, &r_own, &err) == 0, "recon rms: %s", err.msg);
        CHECK_CLOSE(r_state, r_own, 1e-12, 0, "RMS from the objective's state");
        /* another point: refused */
        double keep = theta[N * Q - 1];
        theta[N * Q - 1] = nextafter(keep, 1e300);
        CHECK(gpdm_obj_backend_solved_y(be, theta, NULL, NULL) == NULL, "other point refused");
        theta[N * Q - 1] = keep;
    }
    /* a failed evaluation leaves no state */
    double f, save = theta[1];
    theta[1] = NAN;
    CHECK(gpdm_obj_backend_eval(be, theta, &f, grad, &err) != 0, "NaN theta fails");
    CHECK(gpdm_obj_backend_solved_y(be, theta, NULL, NULL) == NULL, "no state after a failure");
    theta[1] = save;
    CHECK(gpdm_obj_backend_solved_y(be, theta, NULL, NULL) == NULL,
          "no state for the point before the failure");
    gpdm_obj_backend_free(&be);

    /* the sparse backend keeps none */
    gpdm_backend_opts bo = {NULL, 0, 20, 0};
    if (gpdm_obj_backend_create("sparse", &p, &bo, &be, &err) == 0) {
        CHECK(gpdm_obj_backend_eval(be, theta, &f, grad, &err) == 0, "sparse eval: %s", err.msg);
        CHECK(gpdm_obj_backend_solved_y(be, theta, NULL, NULL) == NULL, "sparse: no state");
        gpdm_obj_backend_free(&be);
    }
    free(m.X), free(theta), free(grad), free(X), free(Y);
}

int main(void)
{
    run(1, 0);
    run(2, 0);
    run(1, 1);
    run(2, 1);
    return test_summary();
}
