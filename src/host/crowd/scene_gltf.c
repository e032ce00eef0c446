/* scene_gltf: several animated skeletons in one glTF 2.0 file (+ .bin); see scene_gltf.h. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/gpdm_io.h"
#include "crowd/scene_gltf.h"

#define GLTF_FLOAT          5126
#define GLTF_USHORT         5123
#define GLTF_ARRAY_BUFFER   34962
#define GLTF_ELEMENT_BUFFER 34963

void gpdm_gltf_opts_init(gpdm_gltf_opts *o)
{
    o->bones = 1;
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

/* ---- a growing binary buffer and the accessor table ------------------------------------ */
typedef struct acc {
    size_t view_off, view_len; /* its own bufferView */
    int ctype, count, ncomp, target;
    double mn[4], mx[4];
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

/* Appends count x ncomp values as float (or ushort) with min/max; returns accessor index or
 * -1 on allocation failure. */
static int add_acc(gl *g, const double *v, int count, int ncomp, int ctype, int target)
{
    size_t csz = ctype == GLTF_FLOAT ? 4 : 2, bytes = (size_t)count * ncomp * csz;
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
        double s;
        if (ctype == GLTF_FLOAT) {
            float f = (float)v[i];
            memcpy(dst + 4 * i, &f, 4); /* little-endian hosts (x86, arm64) as glTF requires */
            s = f;
        } else {
            uint16_t u = (uint16_t)v[i];
            memcpy(dst + 2 * i, &u, 2);
            s = u;
        }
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

/* unit quaternion turning +y onto direction d (|d| = 1) */
static void quat_y_to(const double d[3], double q[4])
{
    if (d[1] < -1 + 1e-12) {
        q[0] = 1, q[1] = q[2] = q[3] = 0;
        return;
    }
    double x = d[2], y = 0, z = -d[0], w = 1 + d[1], n = sqrt(x * x + y * y + z * z + w * w);
    q[0] = x / n, q[1] = y / n, q[2] = z / n, q[3] = w / n;
}

typedef struct agent_idx {
    int time_acc, trans_acc;
    int *rot_acc; /* per joint, -1: static */
} agent_idx;

/* length of a bone (joint offset d); bones of length <= 1e-6 get no node */
static double bone_len(const double d[3])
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
        if (m->nchan != s->nchan || m->nframes < 1 || !(m->frame_time > 0))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "gltf: agent %d: motion does not fit its skeleton", i);
        for (size_t k = 0; k < (size_t)m->nframes * m->nchan; k++)
            if (!isfinite(m->data[k]))
                return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                    "gltf: agent %d: non-finite motion value", i);
        for (int j = 0; j < s->njoints; j++)
            if (s->joints[j].parent >= j)
                return gpdm_err_set(err, GPDM_ERR_INVALID, "gltf: agent %d: joint order", i);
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

/* the bone mesh all agents share: an octahedron along +y, base at 0, tip at 1 */
static void add_bone_mesh(gl *g, int *pos_acc, int *idx_acc)
{
    static const double V[6 * 3] = {0,    0,   0, 0.5, 0.2, 0,    0, 0.2, 0.5,
                                    -0.5, 0.2, 0, 0,   0.2, -0.5, 0, 1,   0};
    double I[24];
    for (int i = 0; i < 4; i++) {
        int a = 1 + i, b = 1 + (i + 1) % 4;
        I[6 * i + 0] = a, I[6 * i + 1] = b, I[6 * i + 2] = 0; /* lower cone */
        I[6 * i + 3] = a, I[6 * i + 4] = 5, I[6 * i + 5] = b; /* upper cone */
    }
    *pos_acc = add_acc(g, V, 6, 3, GLTF_FLOAT, GLTF_ARRAY_BUFFER);
    *idx_acc = add_acc(g, I, 24, 1, GLTF_USHORT, GLTF_ELEMENT_BUFFER);
}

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

/* the root's translation (offset + its channels) at every frame (tmp: 3 F scratch values) */
static int root_path(gl *g, const gpdm_skel *s, const gpdm_motion *m, double *tmp)
{
    for (int f = 0; f < m->nframes; f++) {
        double L[9], t[3];
        gpdm_skel_joint_local(s, 0, m->data + (size_t)f * m->nchan, L, t);
        for (int k = 0; k < 3; k++)
            tmp[3 * f + k] = s->joints[0].offset[k] + t[k];
    }
    return add_acc(g, tmp, m->nframes, 3, GLTF_FLOAT, 0);
}

/* rot_acc[j]: the rotation accessor of joint j (sign-continuous quaternions), -1 for a joint
 * without channels or whose stored rotation never changes (tmp: 4 F scratch values) */
static void joint_rotations(gl *g, const gpdm_skel *s, const gpdm_motion *m, double *tmp,
                            int *rot_acc)
{
    const int F = m->nframes;
    for (int j = 0; j < s->njoints; j++) {
        rot_acc[j] = -1;
        if (s->joints[j].nchan == 0) continue;
        int moves = 0;
        for (int f = 0; f < F; f++) {
            double L[9], t[3];
            gpdm_skel_joint_local(s, j, m->data + (size_t)f * m->nchan, L, t);
            gpdm_gltf_quat_from_mat(L, f ? tmp + 4 * (f - 1) : NULL, tmp + 4 * f);
            if (f &&
                ((float)tmp[4 * f] != (float)tmp[0] || (float)tmp[4 * f + 1] != (float)tmp[1] ||
                 (float)tmp[4 * f + 2] != (float)tmp[2] || (float)tmp[4 * f + 3] != (float)tmp[3]))
                moves = 1;
        }
        if (moves || F == 1) rot_acc[j] = add_acc(g, tmp, F, 4, GLTF_FLOAT, 0);
    }
}

/* every agent's animation accessors into g and ix; g->nomem set on allocation failure */
static void add_agents(gl *g, const gpdm_gltf_agent *ag, int n, agent_idx *ix)
{
    double *tmp = NULL;
    for (int i = 0; i < n && !g->nomem; i++) {
        const gpdm_skel *s = ag[i].skel;
        const gpdm_motion *m = ag[i].motion;
        ix[i].rot_acc = malloc(sizeof(int) * (size_t)s->njoints);
        free(tmp);
        tmp = malloc(sizeof(double) * 4 * (size_t)m->nframes);
        if (!ix[i].rot_acc || !tmp) {
            g->nomem = 1;
            break;
        }
        ix[i].time_acc = agent_times(g, ag, ix, i, tmp);
        ix[i].trans_acc = root_path(g, s, m, tmp);
        joint_rotations(g, s, m, tmp, ix[i].rot_acc);
    }
    free(tmp);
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

/* the list of the scene's root nodes; first[i]: agent i's group node, first[n]: the node
 * count. Node numbering: per agent a group node, then J joint nodes, then its bone nodes. */
static void put_scene_roots(FILE *f, const gpdm_gltf_agent *ag, int n, int bones, int *first)
{
    int nodes = 0;
    for (int i = 0; i < n; i++) {
        first[i] = nodes;
        const gpdm_skel *s = ag[i].skel;
        int nb = 0;
        if (bones)
            for (int j = 1; j < s->njoints; j++)
                if (bone_len(s->joints[j].offset) > 1e-6) nb++;
        nodes += 1 + s->njoints + nb;
        fprintf(f, "%s%d", i ? "," : "", first[i]);
    }
    first[n] = nodes;
}

/* joint j's node of agent a (joint nodes from j0, bone nodes from bone): rest transform of
 * frame 0, children = child joints, then the bones to them */
static void put_joint_node(FILE *f, const gpdm_gltf_agent *a, int j, int j0, int bone, int bones)
{
    const gpdm_skel *s = a->skel;
    const gpdm_joint *jt = &s->joints[j];
    const int J = s->njoints;
    double L[9], t[3], q[4], tr[3];
    gpdm_skel_joint_local(s, j, a->motion->data, L, t);
    gpdm_gltf_quat_from_mat(L, NULL, q);
    for (int k = 0; k < 3; k++)
        tr[k] = jt->offset[k] + (j == 0 ? t[k] : 0);
    char nm[GPDM_NAME_MAX + 64];
    snprintf(nm, sizeof nm, "%s:%s", a->name, jt->name);
    fprintf(f, ",\n{\"name\":");
    put_str(f, nm);
    fprintf(f, ",\"translation\":");
    put_vec(f, tr, 3);
    fprintf(f, ",\"rotation\":");
    put_vec(f, q, 4);
    int nc = 0;
    for (int k = j + 1; k < J; k++)
        if (s->joints[k].parent == j) fprintf(f, "%s%d", nc++ ? "," : ",\"children\":[", j0 + k);
    if (bones) {
        int bk = bone;
        for (int k = 1; k < J; k++) {
            if (!(bone_len(s->joints[k].offset) > 1e-6)) continue;
            if (s->joints[k].parent == j) fprintf(f, "%s%d", nc++ ? "," : ",\"children\":[", bk);
            bk++;
        }
    }
    if (nc) fputc(']', f);
    fputc('}', f);
}

/* agent a's bone nodes: the mesh turned onto each bone, scaled to its length */
static void put_bone_nodes(FILE *f, const gpdm_gltf_agent *a, int mesh, double bone_width)
{
    const gpdm_skel *s = a->skel;
    for (int k = 1; k < s->njoints; k++) {
        const double *d = s->joints[k].offset;
        double len = bone_len(d);
        if (!(len > 1e-6)) continue;
        double u[3] = {d[0] / len, d[1] / len, d[2] / len}, q[4];
        quat_y_to(u, q);
        double w = fmin(bone_width, 0.5 * len);
        double sc[3] = {w, len, w};
        char nm[GPDM_NAME_MAX + 64];
        snprintf(nm, sizeof nm, "%s:%s.bone", a->name, s->joints[k].name);
        fprintf(f, ",\n{\"name\":");
        put_str(f, nm);
        fprintf(f, ",\"rotation\":");
        put_vec(f, q, 4);
        fprintf(f, ",\"scale\":");
        put_vec(f, sc, 3);
        fprintf(f, ",\"mesh\":%d}", mesh);
    }
}

/* the "nodes" array: per agent its group node, joint nodes and bone nodes */
static void put_nodes(FILE *f, const gpdm_gltf_agent *ag, int n, const gpdm_gltf_opts *o,
                      const int *first)
{
    fprintf(f, "\"nodes\":[");
    for (int i = 0; i < n; i++) {
        const int J = ag[i].skel->njoints, j0 = first[i] + 1;
        fprintf(f, "%s\n{\"name\":", i ? "," : "");
        put_str(f, ag[i].name);
        fprintf(f, ",\"children\":[%d]}", j0);
        for (int j = 0; j < J; j++)
            put_joint_node(f, &ag[i], j, j0, j0 + J, o->bones);
        if (o->bones) put_bone_nodes(f, &ag[i], i, o->bone_width);
    }
    fprintf(f, "],\n");
}

/* one bone mesh and one material (the agent's colour) per agent */
static void put_meshes(FILE *f, const gpdm_gltf_agent *ag, int n, int pos_acc, int idx_acc)
{
    fprintf(f, "\"meshes\":[");
    for (int i = 0; i < n; i++) {
        fprintf(f, "%s\n{\"name\":", i ? "," : "");
        put_str(f, ag[i].name);
        fprintf(f,
                ",\"primitives\":[{\"attributes\":{\"POSITION\":%d},\"indices\":%d,"
                "\"material\":%d,\"mode\":4}]}",
                pos_acc, idx_acc, i);
    }
    fprintf(f, "],\n\"materials\":[");
    for (int i = 0; i < n; i++) {
        double c[4] = {ag[i].rgb[0], ag[i].rgb[1], ag[i].rgb[2], 1};
        for (int k = 0; k < 3; k++)
            c[k] = fmin(1, fmax(0, isfinite(c[k]) ? c[k] : 0.5));
        fprintf(f, "%s\n{\"name\":", i ? "," : "");
        put_str(f, ag[i].name);
        fprintf(f, ",\"doubleSided\":true,\"pbrMetallicRoughness\":{\"baseColorFactor\":");
        put_vec(f, c, 4);
        fprintf(f, ",\"metallicFactor\":0,\"roughnessFactor\":0.8}}");
    }
    fprintf(f, "],\n");
}

/* one animation, channels for every agent: its root's translation, then its moving joints */
static void put_animation(FILE *f, const gpdm_gltf_agent *ag, int n, const agent_idx *ix,
                          const int *first)
{
    fprintf(f, "\"animations\":[{\"name\":\"crowd\",\"channels\":[");
    int ns = 0;
    for (int i = 0; i < n; i++) {
        const int j0 = first[i] + 1;
        fprintf(f, "%s\n{\"sampler\":%d,\"target\":{\"node\":%d,\"path\":\"translation\"}}",
                ns ? "," : "", ns, j0);
        ns++;
        for (int j = 0; j < ag[i].skel->njoints; j++)
            if (ix[i].rot_acc[j] >= 0) {
                fprintf(f, ",\n{\"sampler\":%d,\"target\":{\"node\":%d,\"path\":\"rotation\"}}", ns,
                        j0 + j);
                ns++;
            }
    }
    fprintf(f, "],\n\"samplers\":[");
    for (int i = 0; i < n; i++) {
        fprintf(f, "%s\n{\"input\":%d,\"output\":%d,\"interpolation\":\"LINEAR\"}", i ? "," : "",
                ix[i].time_acc, ix[i].trans_acc);
        for (int j = 0; j < ag[i].skel->njoints; j++)
            if (ix[i].rot_acc[j] >= 0)
                fprintf(f, ",\n{\"input\":%d,\"output\":%d,\"interpolation\":\"LINEAR\"}",
                        ix[i].time_acc, ix[i].rot_acc[j]);
    }
    fprintf(f, "]}],\n");
}

/* accessors, their bufferViews (one each) and the buffer (its uri: bin_name) */
static void put_buffers(FILE *f, const gl *g, const char *bin_name)
{
    static const char *type_name[5] = {"", "SCALAR", "", "VEC3", "VEC4"};
    fprintf(f, "\"accessors\":[");
    for (int a = 0; a < g->na; a++) {
        const acc *A = &g->a[a];
        fprintf(f,
                "%s\n{\"bufferView\":%d,\"componentType\":%d,\"count\":%d,\"type\":\"%s\",\"min\":",
                a ? "," : "", a, A->ctype, A->count, type_name[A->ncomp]);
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
static int write_json(const char *path, const gpdm_gltf_agent *ag, int n, const gpdm_gltf_opts *o,
                      const gl *g, const agent_idx *ix, int pos_acc, int idx_acc,
                      const char *bin_name, gpdm_err *err)
{
    gpdm_afile jf;
    int rc = gpdm_afile_open(&jf, path, err);
    if (rc) return rc;
    FILE *f = jf.fp;
    fprintf(f, "{\"asset\":{\"version\":\"2.0\",\"generator\":");
    put_str(f, o->generator ? o->generator : "gpdm crowd");
    fprintf(f, "},\n\"extras\":{\"units\":\"m\",\"up\":\"+y\",\"agents\":%d},\n", n);
    fprintf(f, "\"scene\":0,\n\"scenes\":[{\"name\":\"crowd\",\"nodes\":[");
    int *first = malloc(sizeof(int) * (size_t)(n + 1));
    if (!first) {
        gpdm_afile_abort(&jf);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "gltf: out of memory");
    }
    put_scene_roots(f, ag, n, o->bones, first);
    fprintf(f, "]}],\n");
    put_nodes(f, ag, n, o, first);
    if (o->bones) put_meshes(f, ag, n, pos_acc, idx_acc);
    put_animation(f, ag, n, ix, first);
    put_buffers(f, g, bin_name);
    fprintf(f, "\n}\n");
    free(first);
    return gpdm_afile_commit(&jf, err);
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
    int pos_acc = -1, idx_acc = -1;
    agent_idx *ix = calloc((size_t)n, sizeof *ix);
    if (!ix) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "gltf: out of memory");
    } else {
        if (o.bones) add_bone_mesh(&g, &pos_acc, &idx_acc);
        add_agents(&g, ag, n, ix);
        if (g.nomem) rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "gltf: out of memory");
        if (!rc) rc = write_bin(bin_path, &g, err); /* the binary buffer first */
        if (!rc) rc = write_json(path, ag, n, &o, &g, ix, pos_acc, idx_acc, bin_name, err);
        for (int i = 0; i < n; i++)
            free(ix[i].rot_acc);
    }
    free(ix);
    free(g.bin);
    free(g.a);
    return rc;
}
