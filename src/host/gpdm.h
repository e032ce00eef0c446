/* gpdm.h: the public header of libgpdm. Include this one file to use the library; each
 * module's own header states its job, layout and ownership rules.
 *
 *   status, errors ........ gpdm_status.h
 *   files ................. gpdm_io.h (line reader, atomic writes), gpdm_json.h
 *   motion capture ........ mocap_skel.h (model, FK), mocap.h (load by extension),
 *                           mocap_asf.h, mocap_amc.h, mocap_bvh.h, mocap_convert.h,
 *                           mocap_retarget.h (several skeletons, one pose vector)
 *   pose vectors .......... pose.h (spec section 1)
 *   OpenCL runtime ........ cl_util.h (devices, context), cl_program.h (kernel builds)
 *   kernels (reference) ... kern_rbf.h
 *   learning .............. gpdm_linalg.h, gpdm_objective.h, backend.h (ref | cl),
 *                           opt.h (SCG), pca.h */
#ifndef GPDM_H
#define GPDM_H

#include "core/gpdm_status.h"
#include "core/gpdm_io.h"
#include "core/gpdm_json.h"
#include "mocap/mocap_skel.h"
#include "mocap/mocap.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_amc.h"
#include "mocap/mocap_bvh.h"
#include "mocap/mocap_convert.h"
#include "mocap/mocap_retarget.h"
#include "mocap/pose.h"
#include "cl/cl_util.h"
#include "cl/cl_program.h"
#include "model/kern_rbf.h"
#include "core/gpdm_linalg.h"
#include "model/gpdm_objective.h"
#include "model/gpdm_sparse.h"
#include "model/backend.h"
#include "model/opt.h"
#include "model/pca.h"

#endif
