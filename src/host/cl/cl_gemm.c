/* cl_gemm: gpdm_gemm_p8's arguments and launch (see cl_gemm.h). */
#include "cl/cl_gemm.h"

#define ARG(i, v) GPDM_CL_TRY(clSetKernelArg(k, (i), sizeof(v), &(v)))

int gpdm_cl_gemm_p8(cl_command_queue q, cl_kernel k, int nbcols, const gpdm_cl_p8 *p,
                    cl_event *ev, gpdm_err *err)
{
    int status = GPDM_OK;
    if (p->M <= 0 || p->N <= 0 || p->nb <= 0) return GPDM_OK;
    const cl_int M = p->M, N = p->N, K = p->K, tri = p->tri, ldb = p->ldb, ldc = p->ldc,
                 pn = p->pn, lower = p->lower, tpn = p->tpn;
    const cl_long sa = p->sa, sb = p->sb, sc = p->sc;
    const cl_double alpha = p->alpha, beta = p->beta;
    const cl_mem Ct = p->Ct ? p->Ct : p->C; /* not written when tpn == 0 */
    ARG(0, M);
    ARG(1, N);
    ARG(2, K);
    ARG(3, alpha);
    ARG(4, p->A);
    ARG(5, sa);
    ARG(6, tri);
    ARG(7, p->B);
    ARG(8, ldb);
    ARG(9, sb);
    ARG(10, beta);
    ARG(11, p->C);
    ARG(12, ldc);
    ARG(13, sc);
    ARG(14, pn);
    ARG(15, lower);
    ARG(16, Ct);
    ARG(17, tpn);
    {
        const size_t nbv = (size_t)nbcols;
        const size_t global[3] = {((size_t)M + 7) / 8, ((size_t)N + nbv - 1) / nbv, (size_t)p->nb};
        GPDM_CL_TRY(clEnqueueNDRangeKernel(q, k, 3, NULL, global, NULL, 0, NULL, ev));
    }
fail:
    return status;
}
