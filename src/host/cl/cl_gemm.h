/* cl_gemm: the host side of gemm.cl's gpdm_gemm_p8, the packed-A product that the CPU forms
 * of the sampler (gen_cl.c) and of the reconstruction (recon_cl.c) share. What the kernel
 * computes, its packed layouts (gpdm_linalg_pack8 writes A) and the launch shape are in
 * src/cl/gemm.cl; this sets its 18 arguments from one description and enqueues it. */
#ifndef GPDM_CL_GEMM_H
#define GPDM_CL_GEMM_H

#include "cl/cl_util.h"

/*   C_b = alpha A_b B_b + beta C_b,  b < nb       (field names as gemm.cl's arguments) */
typedef struct gpdm_cl_p8 {
    int M, N, K;
    double alpha;
    cl_mem A;  /* packed, batch stride sa */
    long sa;
    int tri;   /* 0 dense, 1 A lower, 2 A upper */
    cl_mem B;  /* K x N column-major, ldb, batch stride sb */
    int ldb;
    long sb;
    double beta;
    cl_mem C;  /* column-major (ldc, sc) when pn == 0, else packed in batches of pn columns */
    int ldc;
    long sc;
    int pn, lower;
    cl_mem Ct; /* C^T packed in batches of tpn columns when tpn > 0 (NULL otherwise) */
    int tpn;
    int nb;    /* batches, >= 1 */
} gpdm_cl_p8;

/* Enqueues kernel k (gpdm_gemm_p8 built with GEMM_P8_NB = nbcols) for p on queue q, without
 * waiting; ev (may be NULL): its event. Nothing is enqueued when M, N or nb is 0. */
int gpdm_cl_gemm_p8(cl_command_queue q, cl_kernel k, int nbcols, const gpdm_cl_p8 *p,
                    cl_event *ev, gpdm_err *err);

#endif
