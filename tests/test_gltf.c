/* test_gltf: the crowd's glTF 2.0 scene writer (crowd/scene_gltf.h), checked on the files it
 * writes, parsed back here with a small JSON reader. Synthetic BVH-kind skeletons, no data
 * folder: a branched one (a zero-length joint that gets no limb, End Sites, a non-root joint
 * with translation channels, mixed channel orders), a one-joint one (the marker limb) and a
 * 300-joint chain (UNSIGNED_SHORT joint indices); four agents, two on the same skeleton
 * (shared body accessors), with different frame counts. Checked:
 *   - buffer and accessors: the .bin's length, every bufferView inside it and 4-byte
 *     aligned, count x components x size = byteLength, min/max = the stored values;
 *   - nodes: one parent each, scene roots = the parentless nodes (group + body per agent);
 *   - skins: joints = the agent's joint nodes in skeleton order, parents first, skeleton =
 *     root; inverse bind matrix x the joint's world matrix at the bind pose (FK with every
 *     rotation channel 0, translations of frame 0; computed here) = identity;
 *   - body meshes: JOINTS_0 (UNSIGNED_BYTE, or SHORT past 256 joints) and WEIGHTS_0 (FLOAT)
 *     VEC4, one influence of weight 1 per vertex, each limb's base on its joint and tip on a
 *     child joint in the bind pose, indices in range (and never the type's largest value);
 *   - the one animation: the node transforms it gives at every frame, composed up the node
 *     tree, = gpdm_skel_fk of the motion (positions and rotations); times f * frame_time;
 *   - the scene's extras: fps, frame_time, frames;
 *   - same input, same bytes; bad input: one error code, no file.
 * Khronos' glTF validator is not used: it is an npm package (gltf-validator), in neither
 * Debian nor PyPI, the only registries CI reaches; these structural checks stand in for it,
 * and tests/cli_blender_gltf.sh has Blender's importer read a real crowd. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "crowd/scene_gltf.h"
#include "test_util.h"

/* ---- a small JSON reader (enough for what the writer emits, and strict about it) -------- */
enum { J_NULL, J_BOOL, J_NUM, J_STR, J_ARR, J_OBJ };
typedef struct jv {
    int type, n; /* n: items of an array or object */
    double num;
    char *str;
    struct jv *items; /* array items / object values */
    char **keys;      /* object keys */
} jv;

typedef struct jp {
    const char *p;
    int bad;
} jp;

static void ws(jp *s)
{
    while (*s->p == ' ' || *s->p == '\n' || *s->p == '\t' || *s->p == '\r')
        s->p++;
}

static char *jstring(jp *s)
{
    size_t cap = 16, n = 0;
    char *o = malloc(cap);
    s->p++; /* the opening quote */
    while (*s->p && *s->p != '"') {
        char c = *s->p++;
        if (c == '\\') {
            c = *s->p++;
            if (c == 'u') { /* only what the writer emits: \u00XX */
                unsigned v = 0;
                if (sscanf(s->p, "%4x", &v) != 1) s->bad = 1;
                s->p += 4;
                c = (char)v;
            } else if (c == 'n')
                c = '\n';
            else if (c != '"' && c != '\\' && c != '/')
                s->bad = 1;
        }
        if (n + 2 > cap) o = realloc(o, cap *= 2);
        o[n++] = c;
    }
    if (*s->p != '"')
        s->bad = 1;
    else
        s->p++;
    o[n] = 0;
    return o;
}

static void jparse(jp *s, jv *v);

static void jcontainer(jp *s, jv *v, int obj)
{
    char close = obj ? '}' : ']';
    v->type = obj ? J_OBJ : J_ARR;
    s->p++;
    ws(s);
    int cap = 0;
    while (!s->bad && *s->p != close) {
        if (v->n == cap) {
            cap = cap ? 2 * cap : 4;
            v->items = realloc(v->items, sizeof(jv) * (size_t)cap);
            if (obj) v->keys = realloc(v->keys, sizeof(char *) * (size_t)cap);
        }
        if (obj) {
            ws(s);
            if (*s->p != '"') {
                s->bad = 1;
                return;
            }
            v->keys[v->n] = jstring(s);
            ws(s);
            if (*s->p++ != ':') s->bad = 1;
        }
        memset(&v->items[v->n], 0, sizeof(jv));
        jparse(s, &v->items[v->n++]);
        ws(s);
        if (*s->p == ',')
            s->p++;
        else if (*s->p != close)
            s->bad = 1;
        ws(s);
    }
    if (*s->p == close) s->p++;
}

static void jparse(jp *s, jv *v)
{
    ws(s);
    memset(v, 0, sizeof *v);
    if (*s->p == '{' || *s->p == '[') {
        jcontainer(s, v, *s->p == '{');
    } else if (*s->p == '"') {
        v->type = J_STR;
        v->str = jstring(s);
    } else if (!strncmp(s->p, "true", 4) || !strncmp(s->p, "false", 5)) {
        v->type = J_BOOL;
        v->num = *s->p == 't';
        s->p += *s->p == 't' ? 4 : 5;
    } else if (!strncmp(s->p, "null", 4)) {
        s->p += 4;
    } else {
        char *e;
        v->type = J_NUM;
        v->num = strtod(s->p, &e);
        if (e == s->p) s->bad = 1;
        s->p = e;
    }
}

static void jfree(jv *v)
{
    for (int i = 0; i < v->n; i++) {
        jfree(&v->items[i]);
        if (v->keys) free(v->keys[i]);
    }
    free(v->items);
    free(v->keys);
    free(v->str);
}

static const jv NONE = {J_NULL, 0, 0, NULL, NULL, NULL};

static const jv *jget(const jv *o, const char *key)
{
    if (o->type == J_OBJ)
        for (int i = 0; i < o->n; i++)
            if (!strcmp(o->keys[i], key)) return &o->items[i];
    return &NONE;
}

static const jv *jat(const jv *a, int i)
{
    return a->type == J_ARR && i >= 0 && i < a->n ? &a->items[i] : &NONE;
}

static int jint(const jv *v)
{
    return v->type == J_NUM ? (int)v->num : -1;
}

/* ---- the scene read back --------------------------------------------------------------- */
typedef struct scene {
    jv root;
    unsigned char *bin;
    size_t nbin;
    const jv *nodes, *accs, *views;
    int *parent; /* per node, -1 for a root */
} scene;

static int comps(const char *type)
{
    return !strcmp(type, "SCALAR") ? 1
           : !strcmp(type, "VEC3") ? 3
           : !strcmp(type, "VEC4") ? 4
           : !strcmp(type, "MAT4") ? 16
                                   : 0;
}

static size_t csize(int ct)
{
    return ct == 5121 ? 1 : ct == 5123 ? 2 : (ct == 5125 || ct == 5126) ? 4 : 0;
}

/* accessor a's values as doubles (malloc'd, count x comps), checked against its bufferView,
 * alignment and min/max; NULL when it is malformed (a failed check says why) */
static double *acc_values(const scene *sc, int a, int *count, int *nc)
{
    const jv *A = jat(sc->accs, a), *V = jat(sc->views, jint(jget(A, "bufferView")));
    int ct = jint(jget(A, "componentType")),
        k = comps(jget(A, "type")->str ? jget(A, "type")->str : "");
    *count = jint(jget(A, "count"));
    *nc = k;
    size_t off = (size_t)jint(jget(V, "byteOffset")) + (size_t)(jget(A, "byteOffset")->num);
    size_t len = (size_t)jint(jget(V, "byteLength")), cs = csize(ct);
    if (!CHECK(k && cs && *count > 0 && len == (size_t)*count * k * cs && off % 4 == 0 &&
                   off + len <= sc->nbin && jint(jget(V, "buffer")) == 0,
               "accessor %d: count %d x %d x %zu = byteLength %zu, offset %zu aligned, in buffer",
               a, *count, k, cs, len, off))
        return NULL;
    double *v = malloc(sizeof(double) * (size_t)*count * k);
    for (size_t i = 0; i < (size_t)*count * k; i++) {
        const unsigned char *p = sc->bin + off + i * cs;
        if (ct == 5126) {
            float f;
            memcpy(&f, p, 4);
            v[i] = f;
        } else if (ct == 5121) {
            v[i] = *p;
        } else if (ct == 5123) {
            unsigned short u;
            memcpy(&u, p, 2);
            v[i] = u;
        } else {
            unsigned u;
            memcpy(&u, p, 4);
            v[i] = u;
        }
    }
    int mm = jget(A, "min")->n == k && jget(A, "max")->n == k;
    for (int c = 0; mm && c < k; c++) {
        double lo = INFINITY, hi = -INFINITY;
        for (int r = 0; r < *count; r++)
            lo = fmin(lo, v[r * k + c]), hi = fmax(hi, v[r * k + c]);
        double jmn = jat(jget(A, "min"), c)->num, jmx = jat(jget(A, "max"), c)->num;
        if (ct == 5126) jmn = (float)jmn, jmx = (float)jmx;
        mm = jmn == lo && jmx == hi;
    }
    CHECK(mm, "accessor %d: min/max = the stored values", a);
    return v;
}

static int scene_read(scene *sc, const char *path, const char *bin_path)
{
    memset(sc, 0, sizeof *sc);
    size_t n;
    char *txt = test_read_file(path, &n);
    sc->bin = (unsigned char *)test_read_file(bin_path, &sc->nbin);
    if (!CHECK(txt && sc->bin, "%s and its .bin read back", path)) {
        free(txt);
        return -1;
    }
    jp s = {txt, 0};
    jparse(&s, &sc->root);
    ws(&s);
    int ok = CHECK(!s.bad && !*s.p && sc->root.type == J_OBJ, "%s: valid JSON", path);
    free(txt);
    if (!ok) return -1;
    sc->nodes = jget(&sc->root, "nodes");
    sc->accs = jget(&sc->root, "accessors");
    sc->views = jget(&sc->root, "bufferViews");
    const jv *buf = jat(jget(&sc->root, "buffers"), 0);
    CHECK(!strcmp(jget(jget(&sc->root, "asset"), "version")->str, "2.0") &&
              jget(&sc->root, "buffers")->n == 1 && jint(jget(buf, "byteLength")) == (int)sc->nbin,
          "asset 2.0, one buffer of the .bin's length (%zu)", sc->nbin);
    sc->parent = malloc(sizeof(int) * (size_t)(sc->nodes->n + 1));
    for (int i = 0; i < sc->nodes->n; i++)
        sc->parent[i] = -1;
    int one = 1;
    for (int i = 0; i < sc->nodes->n; i++) {
        const jv *ch = jget(jat(sc->nodes, i), "children");
        for (int k = 0; k < ch->n; k++) {
            int c = jint(jat(ch, k));
            if (c < 0 || c >= sc->nodes->n || sc->parent[c] >= 0)
                one = 0;
            else
                sc->parent[c] = i;
        }
    }
    CHECK(one, "every node has at most one parent");
    int nroot = 0, rootsok = 1;
    const jv *roots = jget(jat(jget(&sc->root, "scenes"), 0), "nodes");
    for (int i = 0; i < sc->nodes->n; i++)
        nroot += sc->parent[i] < 0;
    for (int k = 0; k < roots->n; k++)
        rootsok &= sc->parent[jint(jat(roots, k))] < 0;
    CHECK(rootsok && nroot == roots->n, "scene roots = the %d parentless nodes", nroot);
    for (int a = 0; a < sc->accs->n; a++) { /* every accessor once: bounds and min/max */
        int cnt, nc;
        free(acc_values(sc, a, &cnt, &nc));
    }
    return 0;
}

static void scene_free(scene *sc)
{
    jfree(&sc->root);
    free(sc->bin);
    free(sc->parent);
}

/* ---- synthetic skeletons and motions --------------------------------------------------- */
static void add(gpdm_skel *s, const char *name, int parent, double x, double y, double z,
                const char *chans)
{
    gpdm_joint j;
    memset(&j, 0, sizeof j);
    snprintf(j.name, sizeof j.name, "%s", name);
    j.parent = parent;
    j.offset[0] = x, j.offset[1] = y, j.offset[2] = z;
    gpdm_mat3_identity(j.C);
    j.is_end = !*chans;
    for (const char *c = chans; *c; c += 2) /* "TXRZ..." pairs */
        j.chan[j.nchan++] = (gpdm_chan)((c[0] == 'R' ? 3 : 0) + (c[1] - 'X'));
    gpdm_skel_add_joint(s, &j);
}

static void skel_tree(gpdm_skel *s)
{
    memset(s, 0, sizeof *s);
    s->kind = GPDM_SKEL_BVH;
    s->length_unit = 1;
    add(s, "hips", -1, 0.1, 0, -0.2, "TXTYTZRZRYRX"); /* 0 */
    add(s, "spine", 0, 0, 0.12, 0, "RZRXRY");         /* 1 */
    add(s, "neck", 1, 0, 0.3, 0.05, "RXRYRZ");        /* 2 */
    add(s, "head_end", 2, 0, 0.15, 0, "");            /* 3 */
    add(s, "lhip", 0, 0, 0, 0, "RZRYRX");             /* 4: zero length, no limb */
    add(s, "lknee", 4, 0.1, -0.4, 0, "RX");           /* 5 */
    add(s, "lfoot_end", 5, 0, -0.4, 0.02, "");        /* 6 */
    add(s, "arm", 1, -0.2, 0.25, 0, "TXTYTZRYRX");    /* 7: translation channels */
    add(s, "hand_end", 7, -0.25, 0, 0, "");           /* 8 */
}

static void skel_point(gpdm_skel *s)
{
    memset(s, 0, sizeof *s);
    s->kind = GPDM_SKEL_BVH;
    s->length_unit = 1;
    add(s, "only", -1, 0, 0, 0, "TXTYTZRYRXRZ");
}

static void skel_chain(gpdm_skel *s, int J)
{
    memset(s, 0, sizeof *s);
    s->kind = GPDM_SKEL_BVH;
    s->length_unit = 1;
    add(s, "c0", -1, 0, 0, 0, "TXTYTZRZ");
    for (int j = 1; j < J; j++) {
        char nm[16];
        snprintf(nm, sizeof nm, "c%d", j);
        add(s, nm, j - 1, 0, 0.01, 0.002, "RZRX");
    }
}

/* F random frames: translations +-1 m (the root lifted 1 m), rotations +-90 degrees */
static void motion_rand(const gpdm_skel *s, int F, double ft, uint64_t seed, gpdm_motion *m)
{
    gpdm_motion_alloc(m, F, s->nchan, ft, NULL);
    uint64_t st = seed;
    for (int f = 0; f < F; f++)
        for (int j = 0; j < s->njoints; j++)
            for (int k = 0; k < s->joints[j].nchan; k++) {
                double u = test_urand(&st);
                int c = s->joints[j].chan[k];
                m->data[(size_t)f * s->nchan + s->joints[j].chan_first + k] =
                    c >= GPDM_CH_RX ? 90 * u : u + (j == 0 && c == GPDM_CH_TY);
            }
}

/* ---- the checks ------------------------------------------------------------------------ */
static void qmat(const double *q, double R[9])
{
    double x = q[0], y = q[1], z = q[2], w = q[3];
    double M[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - z * w),     2 * (x * z + y * w),
                   2 * (x * y + z * w),     1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                   2 * (x * z - y * w),     2 * (y * z + x * w),     1 - 2 * (x * x + y * y)};
    memcpy(R, M, sizeof M);
}

static int index_of(const jv *arr, int v)
{
    for (int k = 0; k < arr->n; k++)
        if (jint(jat(arr, k)) == v) return k;
    return -1;
}

/* the skin and body of agent a (skin index i): joints, IBMs, JOINTS_0/WEIGHTS_0, limbs */
static void check_skin(const scene *sc, const gpdm_gltf_agent *a, int i, int *acc_ids)
{
    const gpdm_skel *s = a->skel;
    const int J = s->njoints;
    const jv *sk = jat(jget(&sc->root, "skins"), i), *joints = jget(sk, "joints");
    int grp = -1;
    for (int k = 0; k < sc->nodes->n; k++)
        if (!strcmp(jget(jat(sc->nodes, k), "name")->str ? jget(jat(sc->nodes, k), "name")->str
                                                         : "",
                    a->name))
            grp = k;
    int ok = grp >= 0 && joints->n == J && jint(jget(sk, "skeleton")) == grp + 1 &&
             !strcmp(jget(sk, "name")->str, a->name);
    for (int j = 0; ok && j < J; j++) {
        char want[GPDM_NAME_MAX + 64];
        snprintf(want, sizeof want, "%s:%s", a->name, s->joints[j].name);
        const int nd = jint(jat(joints, j));
        ok = nd == grp + 1 + j && !strcmp(jget(jat(sc->nodes, nd), "name")->str, want) &&
             (j == 0 ? sc->parent[nd] == grp
                     : index_of(joints, sc->parent[nd]) == s->joints[j].parent);
    }
    CHECK(ok, "%s: skin joints = its joint nodes in skeleton order, parents first", a->name);
    const int body = grp + J + 1;
    const jv *bn = jat(sc->nodes, body);
    CHECK(jint(jget(bn, "mesh")) == i && jint(jget(bn, "skin")) == i && sc->parent[body] < 0,
          "%s: body node %d (a scene root) with mesh and skin %d", a->name, body, i);
    /* the bind pose, computed here: rotation channels 0, frame 0's translations */
    double *frame = malloc(sizeof(double) * (size_t)s->nchan), *P = malloc(sizeof(double) * 12 * J);
    double *Q = P + 3 * J;
    memcpy(frame, a->motion->data, sizeof(double) * (size_t)s->nchan);
    for (int j = 0; j < J; j++)
        for (int k = 0; k < s->joints[j].nchan; k++)
            if (s->joints[j].chan[k] >= GPDM_CH_RX) frame[s->joints[j].chan_first + k] = 0;
    gpdm_skel_fk(s, frame, P, Q);
    int cnt, nc;
    double *M = acc_values(sc, jint(jget(sk, "inverseBindMatrices")), &cnt, &nc), worst = 0;
    if (M && CHECK(cnt == J && nc == 16, "%s: %d inverse bind matrices", a->name, cnt))
        for (int j = 0; j < J; j++)
            for (int r = 0; r < 4; r++)
                for (int c = 0; c < 4; c++) { /* (IBM W)[r][c], IBM column-major */
                    double v = 0;
                    for (int t = 0; t < 4; t++) {
                        double w = t == 3 ? (c == 3) : c < 3 ? Q[9 * j + 3 * t + c] : P[3 * j + t];
                        v += M[16 * j + 4 * t + r] * w;
                    }
                    worst = fmax(worst, fabs(v - (r == c)));
                }
    CHECK(M && worst < 1e-5, "%s: inverse bind matrix x bind world = I (max error %.2e)", a->name,
          worst);
    free(M);
    /* the body mesh */
    const jv *prim = jat(jget(jat(jget(&sc->root, "meshes"), i), "primitives"), 0);
    const jv *att = jget(prim, "attributes");
    acc_ids[0] = jint(jget(att, "POSITION")), acc_ids[1] = jint(jget(att, "JOINTS_0"));
    acc_ids[2] = jint(jget(att, "WEIGHTS_0")), acc_ids[3] = jint(jget(prim, "indices"));
    int nv, n1, n2, ni, c0, c1, c2, c3;
    double *pos = acc_values(sc, acc_ids[0], &nv, &c0), *jn = acc_values(sc, acc_ids[1], &n1, &c1);
    double *wt = acc_values(sc, acc_ids[2], &n2, &c2), *ix = acc_values(sc, acc_ids[3], &ni, &c3);
    int jct = jint(jget(jat(sc->accs, acc_ids[1]), "componentType"));
    int ict = jint(jget(jat(sc->accs, acc_ids[3]), "componentType"));
    int limbs = 0;
    for (int k = 1; k < J; k++)
        limbs += sqrt(s->joints[k].offset[0] * s->joints[k].offset[0] +
                      s->joints[k].offset[1] * s->joints[k].offset[1] +
                      s->joints[k].offset[2] * s->joints[k].offset[2]) > 1e-6;
    if (!limbs) limbs = 1; /* the marker */
    ok = pos && jn && wt && ix && c0 == 3 && c1 == 4 && c2 == 4 && c3 == 1 && nv == 6 * limbs &&
         n1 == nv && n2 == nv && ni == 24 * limbs && jint(jget(prim, "mode")) == 4 &&
         jct == (J <= 256 ? 5121 : 5123) && ict == (nv <= 65535 ? 5123 : 5125) &&
         jint(jget(jat(sc->accs, acc_ids[2]), "componentType")) == 5126;
    CHECK(ok, "%s: %d limbs, %d vertices; JOINTS_0 %d, WEIGHTS_0 float, indices %d", a->name, limbs,
          nv, jct, ict);
    if (ok) {
        int wok = 1, iok = 1;
        double lworst = 0;
        for (int v = 0; v < nv; v++)
            wok &= wt[4 * v] == 1 && wt[4 * v + 1] == 0 && wt[4 * v + 2] == 0 &&
                   wt[4 * v + 3] == 0 && jn[4 * v] < J && jn[4 * v + 1] == 0 &&
                   jn[4 * v + 2] == 0 && jn[4 * v + 3] == 0 && jn[4 * v] == jn[4 * (v - v % 6)];
        for (int k = 0; k < ni; k++)
            iok &= ix[k] < nv && ix[k] != (ict == 5123 ? 65535 : 4294967295.0);
        for (int l = 0; wok && l < limbs; l++) {
            const int p = (int)jn[24 * l];
            double tip = INFINITY, base = 0;
            for (int c = 0; c < 3; c++)
                base = fmax(base, fabs(pos[18 * l + c] - P[3 * p + c]));
            for (int k = 0; k < J; k++)
                if (s->joints[k].parent == p)
                    tip = fmin(tip, fmax(fabs(pos[18 * l + 15] - P[3 * k]),
                                         fmax(fabs(pos[18 * l + 16] - P[3 * k + 1]),
                                              fabs(pos[18 * l + 17] - P[3 * k + 2]))));
            if (limbs == 1 && J == 1) /* the marker: 2 bone widths up from the root */
                tip = fmax(fabs(pos[15] - P[0]),
                           fmax(fabs(pos[16] - P[1] - 0.08), fabs(pos[17] - P[2])));
            lworst = fmax(lworst, fmax(base, tip));
        }
        CHECK(wok && iok,
              "%s: one influence of weight 1 per vertex, a limb's on one joint; "
              "indices in range",
              a->name);
        CHECK(wok && lworst < 1e-5,
              "%s: limbs from their joint to a child in the bind pose "
              "(max error %.2e m)",
              a->name, lworst);
    }
    free(pos), free(jn), free(wt), free(ix);
    free(frame), free(P);
}

/* agent a's joints moved by the animation, composed up the nodes, = gpdm_skel_fk, every frame */
static void check_motion(const scene *sc, const gpdm_gltf_agent *a, int grp)
{
    const gpdm_skel *s = a->skel;
    const gpdm_motion *m = a->motion;
    const int J = s->njoints, F = m->nframes;
    const jv *an = jat(jget(&sc->root, "animations"), 0), *chs = jget(an, "channels");
    double **tr = calloc((size_t)J, sizeof *tr), **rq = calloc((size_t)J, sizeof *rq);
    int ok = 1, tok = 1;
    for (int c = 0; c < chs->n; c++) {
        const jv *ch = jat(chs, c), *tg = jget(ch, "target");
        const int j = jint(jget(tg, "node")) - grp - 1;
        if (j < 0 || j >= J) continue;
        const jv *smp = jat(jget(an, "samplers"), jint(jget(ch, "sampler")));
        int n, k, tn, tk;
        double *v = acc_values(sc, jint(jget(smp, "output")), &n, &k);
        double *t = acc_values(sc, jint(jget(smp, "input")), &tn, &tk);
        ok &= v && t && n == F && tn == F && tk == 1 &&
              !strcmp(jget(smp, "interpolation")->str, "LINEAR");
        for (int f = 0; t && f < tn; f++)
            tok &= t[f] == (float)(f * m->frame_time);
        free(t);
        if (!strcmp(jget(tg, "path")->str, "rotation") && k == 4)
            free(rq[j]), rq[j] = v;
        else if (!strcmp(jget(tg, "path")->str, "translation") && k == 3)
            free(tr[j]), tr[j] = v;
        else
            ok = 0, free(v);
    }
    CHECK(ok && tok && tr[0],
          "%s: LINEAR samplers at t = f x frame_time, the root's translation "
          "animated",
          a->name);
    double *P = malloc(sizeof(double) * 12 * J), *G = malloc(sizeof(double) * 12 * J);
    double pw = 0, rw = 0;
    for (int f = 0; ok && f < F; f++) {
        gpdm_skel_fk(s, m->data + (size_t)f * m->nchan, P, P + 3 * J);
        for (int j = 0; j < J; j++) {
            const jv *nd = jat(sc->nodes, grp + 1 + j);
            double t[3], q[4], R[9], o[3];
            for (int c = 0; c < 3; c++)
                t[c] = tr[j] ? tr[j][3 * f + c] : jat(jget(nd, "translation"), c)->num;
            for (int c = 0; c < 4; c++)
                q[c] = rq[j] ? rq[j][4 * f + c] : jat(jget(nd, "rotation"), c)->num;
            qmat(q, R);
            const int p = s->joints[j].parent;
            if (p < 0) {
                memcpy(G + 3 * J + 9 * j, R, sizeof R), memcpy(G + 3 * j, t, sizeof t);
            } else {
                const double *Qp = G + 3 * J + 9 * p;
                for (int r = 0; r < 3; r++)
                    o[r] = Qp[3 * r] * t[0] + Qp[3 * r + 1] * t[1] + Qp[3 * r + 2] * t[2];
                for (int r = 0; r < 3; r++)
                    G[3 * j + r] = G[3 * p + r] + o[r];
                gpdm_mat3_mul(Qp, R, G + 3 * J + 9 * j);
            }
            for (int c = 0; c < 3; c++)
                pw = fmax(pw, fabs(G[3 * j + c] - P[3 * j + c]));
            for (int c = 0; c < 9; c++)
                rw = fmax(rw, fabs(G[3 * J + 9 * j + c] - P[3 * J + 9 * j + c]));
        }
    }
    CHECK(ok && pw < 1e-5 && rw < 1e-5,
          "%s: animated joints = FK at all %d frames (positions "
          "%.2e m, rotations %.2e)",
          a->name, F, pw, rw);
    for (int j = 0; j < J; j++)
        free(tr[j]), free(rq[j]);
    free(tr), free(rq), free(P), free(G);
}

static void test_scene(void)
{
    gpdm_skel tree, point;
    skel_tree(&tree);
    skel_point(&point);
    gpdm_motion mo[4];
    motion_rand(&tree, 11, 1.0 / 30, 1, &mo[0]);
    motion_rand(&tree, 11, 1.0 / 30, 2, &mo[1]);
    motion_rand(&point, 11, 1.0 / 30, 3, &mo[2]);
    motion_rand(&tree, 7, 1.0 / 30, 4, &mo[3]);
    gpdm_gltf_agent ag[4] = {{&tree, &mo[0], "a\"0", {1, 0, 0}},
                             {&tree, &mo[1], "a1", {0, 1, 0}},
                             {&point, &mo[2], "dot", {0, 0, 1}},
                             {&tree, &mo[3], "short", {0.5, 0.5, 0.5}}};
    char path[512], bin[512], path2[512], bin2[512];
    const char *dir = test_tmpdir();
    snprintf(path, sizeof path, "%s/s.gltf", dir), snprintf(bin, sizeof bin, "%s/s.bin", dir);
    dir = test_tmpdir();
    snprintf(path2, sizeof path2, "%s/s.gltf", dir), snprintf(bin2, sizeof bin2, "%s/s.bin", dir);
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_gltf_write_scene(path, ag, 4, NULL, &err);
    CHECK(rc == 0, "write 4 agents: %s", err.msg);
    CHECK(gpdm_gltf_write_scene(path2, ag, 4, NULL, &err) == 0, "write again");
    size_t l1, l2, b1, b2;
    char *x1 = test_read_file(path, &l1), *x2 = test_read_file(path2, &l2);
    char *y1 = test_read_file(bin, &b1), *y2 = test_read_file(bin2, &b2);
    CHECK(x1 && x2 && y1 && y2 && strcmp(path, path2) && b1 == b2 && !memcmp(y1, y2, b1) &&
              l1 == l2 && !strcmp(x1, x2),
          "same input, same bytes");
    free(x1), free(x2), free(y1), free(y2);
    scene sc;
    if (rc || scene_read(&sc, path, bin)) return;
    CHECK(sc.nodes->n == 3 * (9 + 2) + (1 + 2), "%d nodes: per agent group + joints + body",
          sc.nodes->n);
    const jv *ex = jget(jat(jget(&sc.root, "scenes"), 0), "extras");
    CHECK(jget(ex, "fps")->num == 30 && jget(ex, "frame_time")->num == 1.0 / 30 &&
              jint(jget(ex, "frames")) == 11 && !strcmp(jget(ex, "animation")->str, "crowd"),
          "scene extras: fps 30, frame_time 1/30, frames 11 (the longest agent)");
    CHECK(jget(&sc.root, "animations")->n == 1 && jget(&sc.root, "skins")->n == 4 &&
              jget(&sc.root, "meshes")->n == 4 && jget(&sc.root, "materials")->n == 4,
          "one animation; 4 skins, meshes, materials");
    int ids[4][4], grp = 0;
    for (int i = 0; i < 4; i++) {
        check_skin(&sc, &ag[i], i, ids[i]);
        check_motion(&sc, &ag[i], grp);
        grp += ag[i].skel->njoints + 2;
    }
    CHECK(ids[0][1] == ids[1][1] && ids[0][2] == ids[1][2] && ids[0][3] == ids[1][3] &&
              ids[0][1] == ids[3][1] && ids[0][0] != ids[1][0] && ids[0][1] != ids[2][1],
          "agents on one skeleton share JOINTS_0, WEIGHTS_0, indices, not POSITION");
    scene_free(&sc);
    for (int i = 0; i < 4; i++)
        gpdm_motion_free(&mo[i]);
    gpdm_skel_free(&tree);
    gpdm_skel_free(&point);
}

static void test_long_chain(void)
{
    gpdm_skel s;
    skel_chain(&s, 300);
    gpdm_motion m;
    motion_rand(&s, 3, 0.01, 9, &m);
    gpdm_gltf_agent a = {&s, &m, "chain", {0.2, 0.4, 0.6}};
    const char *dir = test_tmpdir();
    char path[512], bin[512];
    snprintf(path, sizeof path, "%s/chain.gltf", dir),
        snprintf(bin, sizeof bin, "%s/chain.bin", dir);
    gpdm_err err;
    gpdm_err_clear(&err);
    scene sc;
    int ids[4];
    if (CHECK(gpdm_gltf_write_scene(path, &a, 1, NULL, &err) == 0, "300 joints: %s", err.msg) &&
        !scene_read(&sc, path, bin)) {
        check_skin(&sc, &a, 0, ids);
        check_motion(&sc, &a, 0);
        CHECK(jget(jget(jat(jget(&sc.root, "scenes"), 0), "extras"), "fps")->num == 100, "fps 100");
        scene_free(&sc);
    }
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

static void test_errors(void)
{
    gpdm_skel s;
    skel_tree(&s);
    gpdm_motion m;
    motion_rand(&s, 4, 0.1, 5, &m);
    gpdm_gltf_agent a = {&s, &m, "x", {1, 1, 1}};
    const char *dir = test_tmpdir();
    char path[512], bin[512];
    snprintf(path, sizeof path, "%s/bad.gltf", dir), snprintf(bin, sizeof bin, "%s/bad.bin", dir);
    struct stat st;
    gpdm_err err;
    gpdm_err_clear(&err);
    CHECK(gpdm_gltf_write_scene(path, &a, 0, NULL, &err) == GPDM_ERR_INVALID, "no agents");
    m.data[5] = NAN;
    gpdm_err_clear(&err);
    CHECK(gpdm_gltf_write_scene(path, &a, 1, NULL, &err) == GPDM_ERR_NUMERIC, "NaN: %s", err.msg);
    m.data[5] = 0;
    s.kind = GPDM_SKEL_ASF;
    gpdm_err_clear(&err);
    CHECK(gpdm_gltf_write_scene(path, &a, 1, NULL, &err) == GPDM_ERR_INVALID, "ASF skeleton");
    s.kind = GPDM_SKEL_BVH;
    s.joints[3].parent = 5;
    gpdm_err_clear(&err);
    CHECK(gpdm_gltf_write_scene(path, &a, 1, NULL, &err) == GPDM_ERR_INVALID, "joint order: %s",
          err.msg);
    s.joints[3].parent = 2;
    m.nchan--;
    gpdm_err_clear(&err);
    CHECK(gpdm_gltf_write_scene(path, &a, 1, NULL, &err) == GPDM_ERR_INVALID, "channel count");
    m.nchan++;
    CHECK(stat(path, &st) != 0 && stat(bin, &st) != 0, "no file written on an error");
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

int main(void)
{
    test_scene();
    test_long_chain();
    test_errors();
    return test_summary();
}
