/* gen_pred: which predictors generation runs on - the paper's EXACT ones over every training
 * point, or the SPARSE (inducing-point) ones - and the sparse predictors' construction, the
 * scalar reference (double, CBLAS/LAPACKE). Derivation, cost and measured error:
 * docs/sparse.md, "Sampling from a sparse model". Owner: sample.
 *
 * THE SPARSE PREDICTORS. For one GP of docs/sparse.md (n training inputs, m tied inducing
 * inputs z_j, noise-free kernel k, noise s, targets T: the dynamics GP with the pairs u_t and
 * X_out, or the pose GP with the frames x_i and Y), Lambda = s I (DTC) or diag(K_f - Q) + s I
 * (FITC) and Sigma_m = (K_mm + K_mn Lambda^-1 K_nm)^-1, the predictive of a new input u is
 *   mean      mu(u)      = k_m(u)^T A_m,            A_m = Sigma_m K_mn Lambda^-1 T   (m x d)
 *   variance  sigma^2(u) = k(u, u) + s - k_m(u)^T B_m k_m(u),  B_m = K_mm^-1 - Sigma_m
 * (both kinds: they differ in Lambda only; the new points take the exact test conditional).
 * That is the exact predictive with the training inputs replaced by the m inducing inputs,
 * K_X^-1 by B_m and K_X^-1 X_out by A_m, so every energy path (gen_dyn.h joint and markov,
 * reference and OpenCL: gen_cl.h) and the reconstruction (recon.h, reference and OpenCL)
 * run unchanged on gpdm_dyn / gpdm_recon made by their _init_predictor with
 *   U = the inducing inputs,  L L^T = B_m^-1,  A = A_m.
 * From the sparse objective's factor state (gpdm_sparse.c: Lm Lm^T = K_mm + jitter,
 * A' = I + Vt^T Lambda^-1 Vt = R R^T, Z = A'^-1 S1^T T):
 *   A_m = Lm^-T Z,   B_m = Lm^-T (I - A'^-1) Lm^-1,
 *   L = Lm D^-T with D upper triangular, D D^T = I - A'^-1 (Cholesky of the reversed matrix),
 * so nothing of size n x n is ever formed: O(n m^2 + n m d) once, then every energy
 * evaluation costs O(m) per new pair instead of O(N_d). With m >= n (every point inducing)
 * B_m = (K + s I)^-1 and A_m = (K + s I)^-1 T exactly: the sparse predictor is the exact one
 * (to roundoff and K_mm's jitter floor; tests/test_gen_sparse.c). I - A'^-1 is factored with
 * gpdm_linalg_chol's jitter escalation; a jitter e there lowers S by at most e k(u, u).
 *
 * SELECTION (gpdm_gen_pred_resolve): form AUTO (the default) takes the model's own - the
 * sparse predictor with the model's learn.inducing M and learn.sparse kind when it was learned
 * with --inducing; on an exact model the exact one below GPDM_GEN_PRED_AUTO_MIN_PAIRS dynamics
 * pairs and from there on the sparse dtc one over M = ceil(N_d / 2) points placed by the
 * poses (spread) - the AUTO RULE: on the eight CMU clips at full rate the crowds' quality
 * measures equal the exact predictor's and sampling is ~2-3x faster, while 100 evenly spaced
 * points ruin a long varied clip (docs/sparse.md section 13); an explicit inducing M or kind
 * also selects the sparse
 * predictor (on an exact model too: faster sampling at large N_d); form EXACT forces the exact
 * predictor, SPARSE the sparse one (an exact model then needs inducing M). The inducing sets
 * are gpdm_sparse_place_sets' with the placement of a model learned with --inducing (its
 * learn.inducing_placement: the learning's own sets; even for an old model) and placed by the
 * poses (spread) on an exact model, by the rule or with --inducing M alike (on 10_01 at full
 * rate, M 100: jitter x2.46 spread vs x5.70 even; docs/sparse.md section 13), so the
 * predictor is deterministic: m_X = min(M, N_d) pairs,
 * m_Y = min(M, N) frames; the K_mm jitter floor is GPDM_SPARSE_JITTER_REL (the learning's).
 *
 * OWNERSHIP. The model is borrowed during each call; gpdm_dyn / gpdm_recon own what they get
 * (their _free). The builders allocate O(N M) scratch (gpdm_sparse_work) and free it. */
#ifndef GPDM_GEN_PRED_H
#define GPDM_GEN_PRED_H

#include <stddef.h>

#include "core/gpdm_status.h"
#include "gen/gen_dyn.h"
#include "gen/recon.h"
#include "model/gpdm_model.h"
#include "model/gpdm_sparse.h"

typedef enum gpdm_gen_pred_form {
    GPDM_GEN_PRED_AUTO = 0, /* the model's own (default) */
    GPDM_GEN_PRED_EXACT,    /* over every training point (the paper's) */
    GPDM_GEN_PRED_SPARSE    /* over the inducing points */
} gpdm_gen_pred_form;

#define GPDM_GEN_PRED_KIND_MODEL (-1) /* gpdm_gen_pred_opts.kind: the model's learn.sparse */

/* What was asked for (`gpdm sample` / `gpdm crowd` --predictor, --inducing, --sparse). */
typedef struct gpdm_gen_pred_opts {
    gpdm_gen_pred_form form; /* default AUTO */
    int inducing;            /* 0 (default): the model's learn.inducing; M > 0 */
    int kind;                /* GPDM_GEN_PRED_KIND_MODEL (default) or a gpdm_sparse_kind */
} gpdm_gen_pred_opts;

/* The AUTO RULE (SELECTION): an exact model with at least this many dynamics pairs samples
 * with the sparse dtc predictor over ceil(N_d / GPDM_GEN_PRED_AUTO_SHARE) spread points. */
#define GPDM_GEN_PRED_AUTO_MIN_PAIRS 200
#define GPDM_GEN_PRED_AUTO_SHARE 2

/* What runs (gpdm_gen_pred_resolve). */
typedef struct gpdm_gen_pred_choice {
    int sparse;         /* 0: exact; 1: sparse with o */
    int by_rule;        /* 1: sparse by the AUTO RULE on an exact model */
    int from_model;     /* 1: sparse with the model's own learn.inducing M */
    int nd;             /* the model's dynamics pairs N_d */
    gpdm_sparse_opts o; /* M, kind, the jitter floor (sparse only) */
    int m_x, m_y;       /* predictor points: dynamics pairs, pose frames */
} gpdm_gen_pred_choice;

void gpdm_gen_pred_opts_init(gpdm_gen_pred_opts *p /* OUT */);
/* "auto" / "exact" / "sparse": returns 1 and sets *f on those words, else 0. */
int gpdm_gen_pred_form_parse(const char *s, gpdm_gen_pred_form *f /* OUT */);
/* The model-free rules, one GPDM_ERR_INVALID line each: an unknown form or kind, inducing < 0,
 * form EXACT with inducing or kind. */
int gpdm_gen_pred_opts_check(const gpdm_gen_pred_opts *p, gpdm_err *err);
/* The choice for model m (SELECTION). GPDM_ERR_INVALID: the opts' rules; a sparse predictor
 * on a model learned exactly without inducing M; M < 2q + 1 (the dynamics inputs have 2q
 * dimensions, the learning's rule). */
int gpdm_gen_pred_resolve(const gpdm_model *m, const gpdm_gen_pred_opts *p,
                          gpdm_gen_pred_choice *c /* OUT */, gpdm_err *err);
/* One line (no newline) into buf: "exact (314 pairs, 316 frames)", "sparse dtc, M 50 (50
 * pairs, 50 frames)" or, by the AUTO RULE, "sparse dtc, M 157 (157 pairs, 157 frames; auto:
 * 314 pairs >= 200, M = N_d / 2)". */
void gpdm_gen_pred_describe(const gpdm_gen_pred_choice *c, char *buf, size_t n);

/* The choice as the JSON member "predictor" of an open object (sample.json, crowd.json):
 * {"form": "exact" | "sparse", ["kind": "dtc" | "fitc", "inducing": M, "placement": P,
 * "rule": "auto" (by the AUTO RULE) | "model" | "asked",] "pairs": m_x, "frames": m_y}. */
struct gpdm_json;
void gpdm_gen_pred_json(struct gpdm_json *j, const gpdm_gen_pred_choice *c);

/* The dynamics predictor (OUT) and the pose predictor (OUT) of model m in the chosen form;
 * either may be NULL (both NULL: nothing to do). Exact: gpdm_dyn_init / gpdm_recon_init of
 * the model; sparse: THE SPARSE PREDICTORS above, at the model's state. Statuses as those
 * inits and gpdm_sparse_eval (sparse: GPDM_ERR_NUMERIC for a K_mm or I - A'^-1 that the
 * jitter escalation cannot make positive definite). On failure both are left freed. */
int gpdm_gen_pred_build(const gpdm_model *m, const gpdm_gen_pred_choice *c, gpdm_dyn *d /* OUT */,
                        gpdm_recon *r /* OUT */, gpdm_err *err);

#endif
