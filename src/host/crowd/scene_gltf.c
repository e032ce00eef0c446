/* scene_gltf: skinned, animated characters in one glTF 2.0 file (+ .bin); see scene_gltf.h. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/gpdm_io.h"
#include "crowd/scene_gltf.h"

#define GLTF_UBYTE          5121
#define GLTF_USHORT         5123
#define GLTF_UINT           5125
#define GLTF_FLOAT          5126
#define GLTF_ARRAY_BUFFER   34962
#define GLTF_ELEMENT_BUFFER 34963
#define BONE_MIN            1e-6 /* metres: a shorter joint offset gets no limb */
#define LIMB_VERTS          6    /* an octahedron */
#define LIMB_INDICES        24

void gpdm_gltf_opts_init(gpdm_gltf_opts *o)
{
    o->bone_width = 0.04;
    o->generator = "gpdm crowd";
}

void gpdm_gltf_quat_from_mat(const double R[9], const double *prev, double q[4])
{
    double tr = R[0] + R[4] + R[8], x, y, z, w;
    if (tr > 0) {
        double s = sqrt(tr + 1.0) * 2;
        w = 0.25 * s;
        x = (R[7] - R[5]) / s;
        y = (R[2] - R[6]) / s;
        z = (R[3] - R[1]) / s;
    } else if (R[0] > R[4] && R[0] > R[8]) {
        double s = sqrt(1.0 + R[0] - R[4] - R[8]) * 2;
        w = (R[7] - R[5]) / s;
        x = 0.25 * s;
        y = (R[1] + R[3]) / s;
        z = (R[2] + R[6]) / s;
    } else if (R[4] > R[8]) {
        double s = sqrt(1.0 + R[4] - R[0] - R[8]) * 2;
        w = (R[2] - R[6]) / s;
        x = (R[1] + R[3]) / s;
        y = 0.25 * s;
        z = (R[5] + R[7]) / s;
    } else {
        double s = sqrt(1.0 + R[8] - R[0] - R[4]) * 2;
        w = (R[3] - R[1]) / s;
        x = (R[2] + R[6]) / s;
        y = (R[5] + R[7]) / s;
        z = 0.25 * s;
    }
    double nrm = sqrt(x * x + y * y + z * z + w * w);
    if (!(nrm > 0)) nrm = 1, x = y = z = 0, w = 1;
    q[0] = x / nrm, q[1] = y / nrm, q[2] = z / nrm, q[3] = w / nrm;
    int flip =
        prev ? (q[0] * prev[0] + q[1] * prev[1] + q[2] * prev[2] + q[3] * prev[3] < 0) : (q[3] < 0);
    if (flip)
        for (int k = 0; k < 4; k++)
            q[k] = -q[k];
}

void gpdm_gltf_bind_frame(const gpdm_skel *s, const double *frame0, double *out)
{
    memcpy(out, frame0, sizeof(double) * (size_t)s->nchan);
    for (int j = 0; j < s->njoints; j++)
        for (int k = 0; k < s->joints[j].nchan; k++)
            if (s->joints[j].chan[k] >= GPDM_CH_RX) out[s->joints[j].chan_first + k] = 0;
}

/* ---- a growing binary buffer and the accessor table ------------------------------------ */
typedef struct acc {
    size_t view_off, view_len; /* its own bufferView */
    int ctype, count, ncomp, target;
    double mn[16], mx[16];
} acc;

typedef struct gl {
    unsigned char *bin;
    size_t len, cap;
    acc *a;
    int na, capa;
    int nomem;
} gl;

static int grow(void **p, size_t need, size_t *cap, size_t elem)
{
    if (need <= *cap) return 1;
    size_t nc = *cap ? *cap : 64;
    while (nc < need)
        nc *= 2;
    void *np = realloc(*p, nc * elem);
    if (!np) return 0;
    *p = np;
    *cap = nc;
    return 1;
}

static size_t ctype_size(int ctype)
{
    return ctype == GLTF_UBYTE ? 1 : ctype == GLTF_USHORT ? 2 : 4;
}

/* stores v (a whole number in range for an integer ctype) at dst; returns the stored value */
static double put_value(unsigned char *dst, double v, int ctype)
{
    if (ctype == GLTF_FLOAT) {
        float f = (float)v;
        memcpy(dst, &f, 4); /* little-endian hosts (x86, arm64) as glTF requires */
        return f;
    }
    if (ctype == GLTF_UBYTE) {
        uint8_t u = (uint8_t)v;
        *dst = u;
        return u;
    }
    if (ctype == GLTF_USHORT) {
        uint16_t u = (uint16_t)v;
        memcpy(dst, &u, 2);
        return u;
    }
    uint32_t u = (uint32_t)v;
    memcpy(dst, &u, 4);
    return u;
}

/* Appends count x ncomp values (ncomp 1, 3, 4 or 16) of type ctype, in a new 4-byte aligned
 * bufferView, with min/max; returns the accessor index or -1 on allocation failure. */
static int add_acc(gl *g, const double *v, int count, int ncomp, int ctype, int target)
{
    size_t csz = ctype_size(ctype), bytes = (size_t)count * ncomp * csz;
    size_t pad = (4 - (g->len & 3)) & 3;
    size_t cap = g->cap;
    if (!grow((void **)&g->bin, g->len + pad + bytes, &cap, 1)) return g->nomem = 1, -1;
    g->cap = cap;
    size_t capa = (size_t)g->capa;
    if (!grow((void **)&g->a, (size_t)g->na + 1, &capa, sizeof(acc))) return g->nomem = 1, -1;
    g->capa = (int)capa;
    memset(g->bin + g->len, 0, pad);
    g->len += pad;
    acc *A = &g->a[g->na];
    memset(A, 0, sizeof *A);
    A->view_off = g->len;
    A->view_len = bytes;
    A->ctype = ctype;
    A->count = count;
    A->ncomp = ncomp;
    A->target = target;
    for (int k = 0; k < ncomp; k++)
        A->mn[k] = INFINITY, A->mx[k] = -INFINITY;
    unsigned char *dst = g->bin + g->len;
    for (size_t i = 0; i < (size_t)count * ncomp; i++) {
        double s = put_value(dst + csz * i, v[i], ctype);
        int k = (int)(i % (size_t)ncomp);
        if (s < A->mn[k]) A->mn[k] = s;
        if (s > A->mx[k]) A->mx[k] = s;
    }
    g->len += bytes;
    return g->na++;
}

static void put_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        if (*p == '"' || *p == '\\')
            fprintf(f, "\\%c", *p);
        else if (*p < 0x20)
            fprintf(f, "\\u%04x", *p);
        else
            fputc(*p, f);
    }
    fputc('"', f);
}

static void put_vec(FILE *f, const double *v, int n)
{
    fputc('[', f);
    for (int k = 0; k < n; k++)
        fprintf(f, "%s%.9g", k ? "," : "", v[k]);
    fputc(']', f);
}

/* Per agent: its accessors, and for the first agent on each skeleton (the owner) the body
 * shared by every agent on that skeleton: the limbs and the JOINTS_0/WEIGHTS_0/index
 * accessors. */
typedef struct agent_idx {
    int owner;    /* the first agent with the same skeleton */
    int nlimb;    /* owner: limbs, >= 1 */
    int *lp, *lk; /* owner: per limb its joint (parent end) and tip joint (-1: marker) */
    int joints_acc, weights_acc, idx_acc; /* owner */
    int pos_acc, ibm_acc, time_acc;
    int *rot_acc, *trans_acc; /* per joint, -1: not animated */
} agent_idx;

static double vlen(const double d[3])
{
    return sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
}

/* GPDM_OK when every agent has a BVH-kind skeleton, a fitting finite motion and joints in
 * parent-first order; else the first agent's error */
static int check_agents(const gpdm_gltf_agent *ag, int n, gpdm_err *err)
{
    for (int i = 0; i < n; i++) {
        const gpdm_skel *s = ag[i].skel;
        const gpdm_motion *m = ag[i].motion;
        if (!s || !m || !ag[i].name || s->njoints < 1 || s->kind != GPDM_SKEL_BVH)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "gltf: agent %d: needs a BVH-kind skeleton and a motion", i);
        if (m->nchan != s->nchan || m->nframes < 1 || !(m->frame_time > 0) ||
            !isfinite(m->frame_time))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "gltf: agent %d: motion does not fit its skeleton", i);
        for (size_t k = 0; k < (size_t)m->nframes * m->nchan; k++)
            if (!isfinite(m->data[k]))
                return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                    "gltf: agent %d: non-finite motion value", i);
        for (int j = 0; j < s->njoints; j++) {
            if (s->joints[j].parent >= j || (j > 0 && s->joints[j].parent < 0))
                return gpdm_err_set(err, GPDM_ERR_INVALID, "gltf: agent %d: joint order", i);
            for (int k = 0; k < 3; k++)
                if (!isfinite(s->joints[j].offset[k]))
                    return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                        "gltf: agent %d: non-finite joint offset", i);
        }
    }
    return GPDM_OK;
}

/* bin_path: path with its extension replaced by .bin; bin_name: that file's name (the
 * buffer's uri) */
static int bin_names(const char *path, char *bin_path, size_t path_sz, char *bin_name,
                     size_t name_sz, gpdm_err *err)
{
    const char *slash = strrchr(path, '/');
    const char *base = slash ? slash + 1 : path;
    const char *dot = strrchr(base, '.');
    size_t stem = dot ? (size_t)(dot - path) : strlen(path);
    if (stem + 5 >= path_sz || strlen(base) + 5 >= name_sz)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gltf: path too long");
    snprintf(bin_path, path_sz, "%.*s.bin", (int)stem, path);
    snprintf(bin_name, name_sz, "%.*s.bin", (int)(dot ? (size_t)(dot - base) : strlen(base)), base);
    return GPDM_OK;
}

/* ---- the skinned body ------------------------------------------------------------------ */

/* the limbs of skeleton s into lp/lk (J entries each): every joint k with an offset longer
 * than BONE_MIN is the tip of a limb on its parent; none: one marker limb on the root.
 * Returns the count. */
static int find_limbs(const gpdm_skel *s, int *lp, int *lk)
{
    int n = 0;
    for (int k = 1; k < s->njoints; k++)
        if (vlen(s->joints[k].offset) > BONE_MIN) lp[n] = s->joints[k].parent, lk[n++] = k;
    if (n == 0) lp[0] = 0, lk[0] = -1, n = 1;
    return n;
}

/* the octahedron's triangles (outward, counter-clockwise) over vertices 0 base, 1-4 ring
 * (+a, +b, -a, -b), 5 tip */
static void limb_indices(int first_vertex, double *I)
{
    for (int i = 0; i < 4; i++) {
        int a = 1 + i, b = 1 + (i + 1) % 4;
        I[6 * i + 0] = first_vertex + a, I[6 * i + 1] = first_vertex + b;
        I[6 * i + 2] = first_vertex; /* lower cone */
        I[6 * i + 3] = first_vertex + a, I[6 * i + 4] = first_vertex + 5;
        I[6 * i + 5] = first_vertex + b; /* upper cone */
    }
}

/* the 6 vertices (18 values) of the limb from base along d: widest (width, at most half its
 * length) a fifth of the way, in a frame (a, u, b) of the same handedness as (x, y, z) */
static void limb_vertices(const double base[3], const double d[3], double width, double *v)
{
    double len = vlen(d), u[3] = {d[0] / len, d[1] / len, d[2] / len}, a[3], b[3];
    int ax = fabs(u[0]) <= fabs(u[1]) && fabs(u[0]) <= fabs(u[2]) ? 0
             : fabs(u[1]) <= fabs(u[2])                           ? 1
                                                                  : 2;
    for (int k = 0; k < 3; k++)
        a[k] = (k == ax) - u[ax] * u[k];
    double na = vlen(a);
    for (int k = 0; k < 3; k++)
        a[k] /= na;
    b[0] = a[1] * u[2] - a[2] * u[1], b[1] = a[2] * u[0] - a[0] * u[2];
    b[2] = a[0] * u[1] - a[1] * u[0];
    double r = 0.5 * fmin(width, 0.5 * len);
    for (int k = 0; k < 3; k++) {
        double c = base[k] + 0.2 * len * u[k];
        v[k] = base[k];
        v[3 + k] = c + r * a[k];
        v[6 + k] = c + r * b[k];
        v[9 + k] = c - r * a[k];
        v[12 + k] = c - r * b[k];
        v[15 + k] = base[k] + d[k];
    }
}

/* the owner's shared body accessors: JOINTS_0, WEIGHTS_0, indices (tmp: 24 nlimb values) */
static void add_body_shared(gl *g, const gpdm_skel *s, agent_idx *x, double *tmp)
{
    const int nv = LIMB_VERTS * x->nlimb;
    for (int l = 0; l < x->nlimb; l++)
        for (int v = 0; v < LIMB_VERTS; v++) {
            double *t = tmp + 4 * (LIMB_VERTS * l + v);
            t[0] = x->lp[l], t[1] = t[2] = t[3] = 0;
        }
    x->joints_acc =
        add_acc(g, tmp, nv, 4, s->njoints <= 256 ? GLTF_UBYTE : GLTF_USHORT, GLTF_ARRAY_BUFFER);
    for (int v = 0; v < nv; v++)
        tmp[4 * v] = 1, tmp[4 * v + 1] = tmp[4 * v + 2] = tmp[4 * v + 3] = 0;
    x->weights_acc = add_acc(g, tmp, nv, 4, GLTF_FLOAT, GLTF_ARRAY_BUFFER);
    for (int l = 0; l < x->nlimb; l++)
        limb_indices(LIMB_VERTS * l, tmp + LIMB_INDICES * l);
    /* the largest value of a type is reserved (primitive restart): at most 65534 in shorts */
    x->idx_acc = add_acc(g, tmp, LIMB_INDICES * x->nlimb, 1, nv <= 65535 ? GLTF_USHORT : GLTF_UINT,
                         GLTF_ELEMENT_BUFFER);
}

/* agent a's bind pose: joint world positions P (3 J) and rotations Q (9 J); its POSITION
 * (limbs in the bind pose) and inverse bind matrix accessors. tmp: max(18 nlimb, 16 J) +
 * nchan values. */
static void add_body_agent(gl *g, const gpdm_gltf_agent *a, const agent_idx *own, double width,
                           double *P, double *Q, double *tmp, agent_idx *x)
{
    const gpdm_skel *s = a->skel;
    const int J = s->njoints;
    double *frame = tmp + (18 * own->nlimb > 16 * J ? 18 * own->nlimb : 16 * J);
    gpdm_gltf_bind_frame(s, a->motion->data, frame);
    gpdm_skel_fk(s, frame, P, Q);
    for (int l = 0; l < own->nlimb; l++) {
        const int p = own->lp[l], k = own->lk[l];
        /* joint p to its child k; the marker where there is no k or where k's translation
         * channels undo its offset */
        double d[3] = {0, 2 * width, 0}, e[3] = {0, 0, 0};
        for (int c = 0; k >= 0 && c < 3; c++)
            e[c] = P[3 * k + c] - P[3 * p + c];
        if (vlen(e) > BONE_MIN) memcpy(d, e, sizeof d);
        limb_vertices(P + 3 * p, d, width, tmp + 18 * l);
    }
    x->pos_acc = add_acc(g, tmp, LIMB_VERTS * own->nlimb, 3, GLTF_FLOAT, GLTF_ARRAY_BUFFER);
    for (int j = 0; j < J; j++) { /* inverse of [Q P; 0 1] = [Q^T  -Q^T P; 0 1], column-major */
        const double *R = Q + 9 * j, *p = P + 3 * j;
        double *M = tmp + 16 * j;
        for (int r = 0; r < 3; r++) {
            for (int c = 0; c < 3; c++)
                M[4 * c + r] = R[3 * c + r];
            M[12 + r] = -(R[r] * p[0] + R[3 + r] * p[1] + R[6 + r] * p[2]);
            M[4 * r + 3] = 0;
        }
        M[15] = 1;
    }
    x->ibm_acc = add_acc(g, tmp, J, 16, GLTF_FLOAT, 0);
}

/* ---- the animation --------------------------------------------------------------------- */

/* the times accessor of agent i: shared with an earlier agent of the same frame count and
 * frame time, else a new one (tmp: F scratch values) */
static int agent_times(gl *g, const gpdm_gltf_agent *ag, const agent_idx *ix, int i, double *tmp)
{
    const gpdm_motion *m = ag[i].motion;
    const int F = m->nframes;
    for (int k = 0; k < i; k++)
        if (ag[k].motion->nframes == F && ag[k].motion->frame_time == m->frame_time)
            return ix[k].time_acc;
    for (int f = 0; f < F; f++)
        tmp[f] = f * m->frame_time;
    return add_acc(g, tmp, F, 1, GLTF_FLOAT, 0);
}

/* 1 when some row of v (F rows of k values) differs from the first as float */
static int rows_change(const double *v, int F, int k)
{
    for (int f = 1; f < F; f++)
        for (int c = 0; c < k; c++)
            if ((float)v[k * f + c] != (float)v[c]) return 1;
    return 0;
}

/* rot_acc[j] / trans_acc[j]: joint j's rotation (sign-continuous quaternions) and translation
 * (offset + translation channels) accessors; -1 where it has no such channels or they never
 * change, except the root's translation, always there (tmp: 4 F scratch values) */
static void joint_channels(gl *g, const gpdm_skel *s, const gpdm_motion *m, double *tmp,
                           int *rot_acc, int *trans_acc)
{
    const int F = m->nframes;
    for (int j = 0; j < s->njoints; j++) {
        const gpdm_joint *jt = &s->joints[j];
        int nrot = 0, ntr = 0;
        for (int k = 0; k < jt->nchan; k++)
            jt->chan[k] >= GPDM_CH_RX ? nrot++ : ntr++;
        rot_acc[j] = trans_acc[j] = -1;
        double L[9], t[3];
        if (nrot) {
            for (int f = 0; f < F; f++) {
                gpdm_skel_joint_local(s, j, m->data + (size_t)f * m->nchan, L, t);
                gpdm_gltf_quat_from_mat(L, f ? tmp + 4 * (f - 1) : NULL, tmp + 4 * f);
            }
            if (F == 1 || rows_change(tmp, F, 4)) rot_acc[j] = add_acc(g, tmp, F, 4, GLTF_FLOAT, 0);
        }
        if (j == 0 || ntr) {
            for (int f = 0; f < F; f++) {
                gpdm_skel_joint_local(s, j, m->data + (size_t)f * m->nchan, L, t);
                for (int k = 0; k < 3; k++)
                    tmp[3 * f + k] = jt->offset[k] + t[k];
            }
            if (j == 0 || F == 1 || rows_change(tmp, F, 3))
                trans_acc[j] = add_acc(g, tmp, F, 3, GLTF_FLOAT, 0);
        }
    }
}

/* the body and animation accessors of agent i (ix[i].owner set); 0 or -1 (out of memory) */
static int add_agent(gl *g, const gpdm_gltf_agent *ag, agent_idx *ix, int i, double width)
{
    const gpdm_skel *s = ag[i].skel;
    const gpdm_motion *m = ag[i].motion;
    const int J = s->njoints;
    agent_idx *x = &ix[i], *own = &ix[x->owner];
    x->rot_acc = malloc(sizeof(int) * (size_t)J);
    x->trans_acc = malloc(sizeof(int) * (size_t)J);
    if (x->owner == i) {
        x->lp = malloc(sizeof(int) * (size_t)J);
        x->lk = malloc(sizeof(int) * (size_t)J);
    }
    size_t ntmp = (size_t)4 * m->nframes + (size_t)24 * J + (size_t)16 * J + (size_t)s->nchan;
    double *tmp = malloc(sizeof(double) * ntmp), *P = malloc(sizeof(double) * 12 * (size_t)J);
    int rc = -1;
    if (x->rot_acc && x->trans_acc && own->lp && own->lk && tmp && P) {
        if (x->owner == i) {
            x->nlimb = find_limbs(s, x->lp, x->lk);
            add_body_shared(g, s, x, tmp);
        }
        add_body_agent(g, &ag[i], own, width, P, P + 3 * J, tmp, x);
        x->time_acc = agent_times(g, ag, ix, i, tmp);
        joint_channels(g, s, m, tmp, x->rot_acc, x->trans_acc);
        rc = g->nomem ? -1 : 0;
    }
    free(tmp);
    free(P);
    return rc;
}

static int write_bin(const char *bin_path, const gl *g, gpdm_err *err)
{
    gpdm_afile bf;
    int rc = gpdm_afile_open(&bf, bin_path, err);
    if (rc) return rc;
    if (g->len && fwrite(g->bin, 1, g->len, bf.fp) != g->len) {
        gpdm_afile_abort(&bf);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: write failed", bin_path);
    }
    return gpdm_afile_commit(&bf, err);
}

/* ---- the JSON -------------------------------------------------------------------------- */

/* what write_json needs; first[i]: agent i's group node, then its J joint nodes, then its
 * body node (first[i] + J + 1); first[n]: the node count */
typedef struct scene_ctx {
    const gpdm_gltf_agent *ag;
    int n;
    const agent_idx *ix;
    const int *first;
} scene_ctx;

/* the scene: its roots (every group node and body node) and its extras (frame rate, range) */
static void put_scene(FILE *f, const scene_ctx *c)
{
    fprintf(f, "\"scene\":0,\n\"scenes\":[{\"name\":\"crowd\",\"nodes\":[");
    int frames = 0;
    for (int i = 0; i < c->n; i++) {
        fprintf(f, "%s%d,%d", i ? "," : "", c->first[i], c->first[i + 1] - 1);
        if (c->ag[i].motion->nframes > frames) frames = c->ag[i].motion->nframes;
    }
    const double ft = c->ag[0].motion->frame_time;
    fprintf(f,
            "],\"extras\":{\"fps\":%.9g,\"frame_time\":%.17g,\"frames\":%d,"
            "\"animation\":\"crowd\"}}],\n",
            1.0 / ft, ft, frames);
}

/* joint j's node of agent a (joint nodes from j0): its transform at frame 0, children = its
 * child joints */
static void put_joint_node(FILE *f, const gpdm_gltf_agent *a, int j, int j0)
{
    const gpdm_skel *s = a->skel;
    const gpdm_joint *jt = &s->joints[j];
    double L[9], t[3], q[4], tr[3];
    gpdm_skel_joint_local(s, j, a->motion->data, L, t);
    gpdm_gltf_quat_from_mat(L, NULL, q);
    for (int k = 0; k < 3; k++)
        tr[k] = jt->offset[k] + t[k];
    char nm[GPDM_NAME_MAX + 64];
    snprintf(nm, sizeof nm, "%s:%s", a->name, jt->name);
    fprintf(f, ",\n{\"name\":");
    put_str(f, nm);
    fprintf(f, ",\"translation\":");
    put_vec(f, tr, 3);
    fprintf(f, ",\"rotation\":");
    put_vec(f, q, 4);
    int nc = 0;
    for (int k = j + 1; k < s->njoints; k++)
        if (s->joints[k].parent == j) fprintf(f, "%s%d", nc++ ? "," : ",\"children\":[", j0 + k);
    if (nc) fputc(']', f);
    fputc('}', f);
}

/* the "nodes" array: per agent its group node, joint nodes and body node */
static void put_nodes(FILE *f, const scene_ctx *c)
{
    fprintf(f, "\"nodes\":[");
    for (int i = 0; i < c->n; i++) {
        const gpdm_gltf_agent *a = &c->ag[i];
        const int J = a->skel->njoints, j0 = c->first[i] + 1;
        fprintf(f, "%s\n{\"name\":", i ? "," : "");
        put_str(f, a->name);
        fprintf(f, ",\"children\":[%d]}", j0);
        for (int j = 0; j < J; j++)
            put_joint_node(f, a, j, j0);
        char nm[GPDM_NAME_MAX + 64];
        snprintf(nm, sizeof nm, "%s:body", a->name);
        fprintf(f, ",\n{\"name\":");
        put_str(f, nm);
        fprintf(f, ",\"mesh\":%d,\"skin\":%d}", i, i);
    }
    fprintf(f, "],\n");
}

/* per agent a skin (its joints in skeleton order), a body mesh and a material (its colour) */
static void put_skins_meshes(FILE *f, const scene_ctx *c)
{
    fprintf(f, "\"skins\":[");
    for (int i = 0; i < c->n; i++) {
        const int j0 = c->first[i] + 1, J = c->ag[i].skel->njoints;
        fprintf(f, "%s\n{\"name\":", i ? "," : "");
        put_str(f, c->ag[i].name);
        fprintf(f, ",\"inverseBindMatrices\":%d,\"skeleton\":%d,\"joints\":[", c->ix[i].ibm_acc,
                j0);
        for (int j = 0; j < J; j++)
            fprintf(f, "%s%d", j ? "," : "", j0 + j);
        fprintf(f, "]}");
    }
    fprintf(f, "],\n\"meshes\":[");
    for (int i = 0; i < c->n; i++) {
        const agent_idx *x = &c->ix[i], *own = &c->ix[x->owner];
        fprintf(f, "%s\n{\"name\":", i ? "," : "");
        put_str(f, c->ag[i].name);
        fprintf(f,
                ",\"primitives\":[{\"attributes\":{\"POSITION\":%d,\"JOINTS_0\":%d,"
                "\"WEIGHTS_0\":%d},\"indices\":%d,\"material\":%d,\"mode\":4}]}",
                x->pos_acc, own->joints_acc, own->weights_acc, own->idx_acc, i);
    }
    fprintf(f, "],\n\"materials\":[");
    for (int i = 0; i < c->n; i++) {
        double col[4] = {c->ag[i].rgb[0], c->ag[i].rgb[1], c->ag[i].rgb[2], 1};
        for (int k = 0; k < 3; k++)
            col[k] = fmin(1, fmax(0, isfinite(col[k]) ? col[k] : 0.5));
        fprintf(f, "%s\n{\"name\":", i ? "," : "");
        put_str(f, c->ag[i].name);
        fprintf(f, ",\"doubleSided\":true,\"pbrMetallicRoughness\":{\"baseColorFactor\":");
        put_vec(f, col, 4);
        fprintf(f, ",\"metallicFactor\":0,\"roughnessFactor\":0.8}}");
    }
    fprintf(f, "],\n");
}

/* one animation, channels for every agent: per joint its translation, then its rotation;
 * channel k uses sampler k */
static void put_animation(FILE *f, const scene_ctx *c)
{
    fprintf(f, "\"animations\":[{\"name\":\"crowd\",\"channels\":[");
    int ns = 0;
    for (int i = 0; i < c->n; i++)
        for (int j = 0; j < c->ag[i].skel->njoints; j++) {
            const int node = c->first[i] + 1 + j;
            if (c->ix[i].trans_acc[j] >= 0)
                fprintf(f, "%s\n{\"sampler\":%d,\"target\":{\"node\":%d,\"path\":\"translation\"}}",
                        ns ? "," : "", ns, node),
                    ns++;
            if (c->ix[i].rot_acc[j] >= 0)
                fprintf(f, "%s\n{\"sampler\":%d,\"target\":{\"node\":%d,\"path\":\"rotation\"}}",
                        ns ? "," : "", ns, node),
                    ns++;
        }
    fprintf(f, "],\n\"samplers\":[");
    ns = 0;
    for (int i = 0; i < c->n; i++)
        for (int j = 0; j < c->ag[i].skel->njoints; j++) {
            const int out[2] = {c->ix[i].trans_acc[j], c->ix[i].rot_acc[j]};
            for (int k = 0; k < 2; k++)
                if (out[k] >= 0)
                    fprintf(f, "%s\n{\"input\":%d,\"output\":%d,\"interpolation\":\"LINEAR\"}",
                            ns++ ? "," : "", c->ix[i].time_acc, out[k]);
        }
    fprintf(f, "]}],\n");
}

static const char *type_name(int ncomp)
{
    return ncomp == 1 ? "SCALAR" : ncomp == 3 ? "VEC3" : ncomp == 4 ? "VEC4" : "MAT4";
}

/* accessors, their bufferViews (one each) and the buffer (its uri: bin_name) */
static void put_buffers(FILE *f, const gl *g, const char *bin_name)
{
    fprintf(f, "\"accessors\":[");
    for (int a = 0; a < g->na; a++) {
        const acc *A = &g->a[a];
        fprintf(f,
                "%s\n{\"bufferView\":%d,\"componentType\":%d,\"count\":%d,\"type\":\"%s\",\"min\":",
                a ? "," : "", a, A->ctype, A->count, type_name(A->ncomp));
        put_vec(f, A->mn, A->ncomp);
        fprintf(f, ",\"max\":");
        put_vec(f, A->mx, A->ncomp);
        fputc('}', f);
    }
    fprintf(f, "],\n\"bufferViews\":[");
    for (int a = 0; a < g->na; a++) {
        const acc *A = &g->a[a];
        fprintf(f, "%s\n{\"buffer\":0,\"byteOffset\":%zu,\"byteLength\":%zu", a ? "," : "",
                A->view_off, A->view_len);
        if (A->target) fprintf(f, ",\"target\":%d", A->target);
        fputc('}', f);
    }
    fprintf(f, "],\n\"buffers\":[{\"uri\":");
    put_str(f, bin_name);
    fprintf(f, ",\"byteLength\":%zu}]", g->len);
}

/* the JSON: compact, one top-level member per line */
static int write_json(const char *path, const scene_ctx *c, const gpdm_gltf_opts *o, const gl *g,
                      const char *bin_name, gpdm_err *err)
{
    gpdm_afile jf;
    int rc = gpdm_afile_open(&jf, path, err);
    if (rc) return rc;
    FILE *f = jf.fp;
    fprintf(f, "{\"asset\":{\"version\":\"2.0\",\"generator\":");
    put_str(f, o->generator ? o->generator : "gpdm crowd");
    fprintf(f, "},\n\"extras\":{\"units\":\"m\",\"up\":\"+y\",\"agents\":%d},\n", c->n);
    put_scene(f, c);
    put_nodes(f, c);
    put_skins_meshes(f, c);
    put_animation(f, c);
    put_buffers(f, g, bin_name);
    fprintf(f, "\n}\n");
    return gpdm_afile_commit(&jf, err);
}

/* every agent's accessors into g and ix, then the .bin and the .gltf */
static int write_scene(const char *path, const char *bin_path, const char *bin_name,
                       const gpdm_gltf_agent *ag, int n, const gpdm_gltf_opts *o, gl *g,
                       agent_idx *ix, int *first, gpdm_err *err)
{
    first[0] = 0;
    for (int i = 0; i < n; i++) {
        ix[i].owner = i;
        for (int k = 0; k < i; k++)
            if (ag[k].skel == ag[i].skel) {
                ix[i].owner = k;
                break;
            }
        if (add_agent(g, ag, ix, i, o->bone_width))
            return gpdm_err_set(err, GPDM_ERR_NOMEM, "gltf: out of memory");
        first[i + 1] = first[i] + ag[i].skel->njoints + 2;
    }
    int rc = write_bin(bin_path, g, err); /* the binary buffer first */
    if (rc) return rc;
    scene_ctx c = {ag, n, ix, first};
    return write_json(path, &c, o, g, bin_name, err);
}

int gpdm_gltf_write_scene(const char *path, const gpdm_gltf_agent *ag, int n,
                          const gpdm_gltf_opts *oin, gpdm_err *err)
{
    gpdm_gltf_opts o;
    if (oin)
        o = *oin;
    else
        gpdm_gltf_opts_init(&o);
    if (!path || !ag || n < 1) return gpdm_err_set(err, GPDM_ERR_INVALID, "gltf: no agents");
    if (!(o.bone_width > 0) || !isfinite(o.bone_width)) o.bone_width = 0.04;
    int rc = check_agents(ag, n, err);
    if (rc) return rc;
    char bin_path[4096], bin_name[512];
    rc = bin_names(path, bin_path, sizeof bin_path, bin_name, sizeof bin_name, err);
    if (rc) return rc;

    gl g;
    memset(&g, 0, sizeof g);
    agent_idx *ix = calloc((size_t)n, sizeof *ix);
    int *first = malloc(sizeof(int) * (size_t)(n + 1));
    if (!ix || !first)
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "gltf: out of memory");
    else
        rc = write_scene(path, bin_path, bin_name, ag, n, &o, &g, ix, first, err);
    for (int i = 0; ix && i < n; i++) {
        free(ix[i].rot_acc);
        free(ix[i].trans_acc);
        free(ix[i].lp);
        free(ix[i].lk);
    }
    free(ix);
    free(first);
    free(g.bin);
    free(g.a);
    return rc;
}
