/* viz_report3d: the report page's interactive 3-D crowd view - its assets (three.js
 * copies, the embedded viewer script, the crowd's scene as a script) and its HTML section.
 * Why the scene is a script and what each file holds: viz_report3d.h. */
#include "viz/viz_report3d.h"

#include <ctype.h>
#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "core/gpdm_io.h"
#include "viz/viz_web_sources.h"

#define R3_MAX_URIS 64

static int is_file(const char *path)
{
    struct stat sb;
    return !stat(path, &sb) && S_ISREG(sb.st_mode);
}

void gpdm_viz_report3d_assets_dir(const char *page_path, char *out, size_t n)
{
    const char *sl = strrchr(page_path, '/'), *dot = strrchr(page_path, '.');
    size_t stem = dot && (!sl || dot > sl + 1) ? (size_t)(dot - page_path) : strlen(page_path);
    snprintf(out, n, "%.*s_assets", (int)stem, page_path);
}

int gpdm_viz_report3d_is_assets(const char *dir, const char *name)
{
    size_t n = strlen(name), k = strlen("_assets");
    char page[PATH_MAX + 16];
    if (n <= k || strcmp(name + n - k, "_assets")) return 0;
    for (int ext = 0; ext < 2; ext++)
        if (snprintf(page, sizeof page, "%s/%.*s.%s", dir, (int)(n - k), name,
                     ext ? "htm" : "html") < (int)sizeof page &&
            is_file(page))
            return 1;
    return 0;
}

static int holds_crowd(const char *dir)
{
    char a[PATH_MAX + 32], b[PATH_MAX + 32];
    snprintf(a, sizeof a, "%s/crowd.json", dir);
    snprintf(b, sizeof b, "%s/scene.gltf", dir);
    return is_file(a) && is_file(b);
}

static int cmp_str(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

int gpdm_viz_report3d_find(const char *root, char *out, size_t n)
{
    if (holds_crowd(root)) {
        snprintf(out, n, "%s", root);
        return 1;
    }
    DIR *d = opendir(root);
    if (!d) return 0;
    char *names[256];
    int k = 0;
    struct dirent *e;
    while (k < 256 && (e = readdir(d)))
        if (e->d_name[0] != '.' && (names[k] = strdup(e->d_name))) k++;
    closedir(d);
    qsort(names, (size_t)k, sizeof *names, cmp_str);
    int found = 0;
    for (int i = 0; i < k; i++) {
        char sub[PATH_MAX];
        if (!found && snprintf(sub, sizeof sub, "%s/%s", root, names[i]) < (int)sizeof sub &&
            holds_crowd(sub)) {
            snprintf(out, n, "%s", sub);
            found = 1;
        }
        free(names[i]);
    }
    return found;
}

/* ---- whole files ---------------------------------------------------------------------- */

/* *buf (malloc'd, NUL-terminated, *len bytes) = the file at path, at most max bytes.
 * Returns 0 when read, 1 when missing or unreadable, 2 when larger than max. */
static int slurp(const char *path, size_t max, char **buf /* OUT */, size_t *len /* OUT */)
{
    *buf = NULL;
    *len = 0;
    if (!is_file(path)) return 1;
    FILE *in = fopen(path, "rb");
    if (!in) return 1;
    int rc = 1;
    long sz = -1;
    if (!fseek(in, 0, SEEK_END)) sz = ftell(in);
    if (sz >= 0 && (unsigned long)sz > max) rc = 2;
    else if (sz >= 0 && !fseek(in, 0, SEEK_SET) && (*buf = malloc((size_t)sz + 1))) {
        *len = fread(*buf, 1, (size_t)sz, in);
        (*buf)[*len] = '\0';
        rc = *len == (size_t)sz && !ferror(in) ? 0 : 1;
    }
    fclose(in);
    if (rc) {
        free(*buf);
        *buf = NULL;
    }
    return rc;
}

static int write_bytes(const char *path, const char *data, size_t len, gpdm_err *err)
{
    gpdm_afile af;
    int rc = gpdm_afile_open(&af, path, err);
    if (rc) return rc;
    if (fwrite(data, 1, len, af.fp) != len) {
        gpdm_afile_abort(&af);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot write: %s", path, strerror(errno));
    }
    return gpdm_afile_commit(&af, err);
}

/* ---- the glTF's external files: a JSON walk that keeps buffers[].uri and images[].uri --- */

typedef struct r3_json {
    const char *s;
    size_t i, n;
    char *uris[R3_MAX_URIS]; /* malloc'd, JSON-unescaped */
    int nuris, too_many;
} r3_json;

static void rj_ws(r3_json *j)
{
    while (j->i < j->n && strchr(" \t\r\n", j->s[j->i]) && j->s[j->i]) j->i++;
}

static int hexval(char c)
{
    return c >= '0' && c <= '9' ? c - '0'
           : c >= 'a' && c <= 'f' ? c - 'a' + 10
           : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                  : -1;
}

/* A JSON string at j->i; its unescaped text into out[n] when out is given (a longer one,
 * or one with a \u escape outside ASCII, gives out[0] = '\0'). Returns 0 on bad JSON. */
static int rj_string(r3_json *j, char *out, size_t n)
{
    size_t o = 0;
    int keep = out != NULL;
    if (j->i >= j->n || j->s[j->i] != '"') return 0;
    j->i++;
    while (j->i < j->n) {
        unsigned char c = (unsigned char)j->s[j->i++];
        if (c == '"') {
            if (out) out[keep ? o : 0] = '\0';
            return 1;
        }
        if (c < 32) return 0;
        if (c == '\\') {
            if (j->i >= j->n) return 0;
            switch (j->s[j->i++]) {
            case '"': c = '"'; break;
            case '\\': c = '\\'; break;
            case '/': c = '/'; break;
            case 'b': c = '\b'; break;
            case 'f': c = '\f'; break;
            case 'n': c = '\n'; break;
            case 'r': c = '\r'; break;
            case 't': c = '\t'; break;
            case 'u': {
                int v = 0;
                for (int k = 0; k < 4; k++) {
                    int h = j->i < j->n ? hexval(j->s[j->i++]) : -1;
                    if (h < 0) return 0;
                    v = v * 16 + h;
                }
                if (v < 1 || v > 126) keep = 0;
                c = (unsigned char)v;
                break;
            }
            default: return 0;
            }
        }
        if (keep && o + 1 < n) out[o++] = (char)c;
        else keep = 0;
    }
    return 0;
}

static int rj_value(r3_json *j, int depth, int collect);

/* an array (collect: of objects whose "uri" members are kept) or object at j->i */
static int rj_container(r3_json *j, int depth, int collect)
{
    char close = j->s[j->i] == '{' ? '}' : ']';
    int obj = close == '}';
    j->i++;
    rj_ws(j);
    if (j->i < j->n && j->s[j->i] == close) {
        j->i++;
        return 1;
    }
    for (;;) {
        rj_ws(j);
        int sub = 0; /* what the member's value is: 1 buffers/images array, 2 a uri */
        if (obj) {
            char k[16];
            if (!rj_string(j, k, sizeof k)) return 0;
            if (depth == 1 && (!strcmp(k, "buffers") || !strcmp(k, "images"))) sub = 1;
            if (collect == 2 && !strcmp(k, "uri")) sub = 2;
            rj_ws(j);
            if (j->i >= j->n || j->s[j->i] != ':') return 0;
            j->i++;
            rj_ws(j);
        } else if (collect == 1) sub = 3; /* an element of buffers/images */
        if (sub == 2 && j->i < j->n && j->s[j->i] == '"') {
            char uri[PATH_MAX];
            if (!rj_string(j, uri, sizeof uri)) return 0;
            if (j->nuris == R3_MAX_URIS || !uri[0]) j->too_many = 1;
            else if (!(j->uris[j->nuris++] = strdup(uri))) return 0;
        } else if (!rj_value(j, depth + 1, sub == 1 ? 1 : sub == 3 ? 2 : 0)) return 0;
        rj_ws(j);
        if (j->i >= j->n) return 0;
        if (j->s[j->i] == ',') {
            j->i++;
            continue;
        }
        if (j->s[j->i] != close) return 0;
        j->i++;
        return 1;
    }
}

static int rj_value(r3_json *j, int depth, int collect)
{
    rj_ws(j);
    if (j->i >= j->n || depth > 64) return 0;
    char c = j->s[j->i];
    if (c == '{' || c == '[') return rj_container(j, depth, collect);
    if (c == '"') return rj_string(j, NULL, 0);
    size_t a = j->i;
    while (j->i < j->n && strchr("+-.0123456789eEtruefalsn", j->s[j->i]) && j->s[j->i]) j->i++;
    return j->i > a;
}

static void rj_free(r3_json *j)
{
    for (int k = 0; k < j->nuris; k++) free(j->uris[k]);
    j->nuris = 0;
}

/* The file a relative URI names inside dir (percent-decoded into out[n]); 0 for data:
 * and other schemes, absolute paths and paths that climb out with "..". */
static int uri_path(const char *dir, const char *uri, char *out, size_t n)
{
    char rel[PATH_MAX];
    size_t o = 0;
    if (uri[0] == '/' || strchr(uri, '\\') || strcspn(uri, ":") < strcspn(uri, "/")) return 0;
    for (const char *p = uri; *p; p++) {
        int c = (unsigned char)*p;
        if (c == '%' && hexval(p[1]) >= 0 && hexval(p[2]) >= 0) {
            c = hexval(p[1]) * 16 + hexval(p[2]);
            p += 2;
        }
        if (!c || o + 1 >= sizeof rel) return 0;
        rel[o++] = (char)c;
    }
    rel[o] = '\0';
    for (const char *p = rel; (p = strstr(p, "..")); p += 2)
        if ((p == rel || p[-1] == '/') && (!p[2] || p[2] == '/')) return 0;
    return snprintf(out, n, "%s/%s", dir, rel) < (int)n;
}

/* ---- writing the scene script --------------------------------------------------------- */

/* s[len] as a JavaScript string literal: quotes, backslashes, control characters, '<'
 * (no "</script>" even inline) and U+2028/U+2029 escaped; other UTF-8 bytes as they are */
static void put_js_string(FILE *f, const char *s, size_t len)
{
    fputc('"', f);
    for (size_t i = 0; i < len; i++) {
        unsigned char c = (unsigned char)s[i];
        if (c == '"' || c == '\\') fprintf(f, "\\%c", c);
        else if (c == '\n') fputs("\\n", f);
        else if (c < 32 || c == '<') fprintf(f, "\\u%04x", c);
        else if (c == 0xE2 && i + 2 < len && (unsigned char)s[i + 1] == 0x80 &&
                 ((unsigned char)s[i + 2] == 0xA8 || (unsigned char)s[i + 2] == 0xA9)) {
            fprintf(f, "\\u%s", (unsigned char)s[i + 2] == 0xA8 ? "2028" : "2029");
            i += 2;
        } else fputc(c, f);
        if (c == '\n') fputs("\\\n", f); /* keep the script's lines short */
    }
    fputc('"', f);
}

static void put_base64(FILE *f, const unsigned char *b, size_t len)
{
    static const char T[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    fputc('"', f);
    for (size_t i = 0; i < len; i += 3) {
        unsigned v = (unsigned)b[i] << 16;
        if (i + 1 < len) v |= (unsigned)b[i + 1] << 8;
        if (i + 2 < len) v |= b[i + 2];
        char q[4] = {T[v >> 18 & 63], T[v >> 12 & 63], i + 1 < len ? T[v >> 6 & 63] : '=',
                     i + 2 < len ? T[v & 63] : '='};
        fwrite(q, 1, 4, f);
        if (i % 57000 == 56997) fputs("\\\n", f); /* a line break every 76,000 characters */
    }
    fputc('"', f);
}

/* what the scene script holds, read from the crowd folder */
typedef struct r3_scene {
    char *gltf, *crowd;
    size_t gltf_len, crowd_len;
    r3_json j;                       /* the glTF's URIs */
    char *file[R3_MAX_URIS];         /* the bytes each relative URI names (NULL: left alone) */
    size_t file_len[R3_MAX_URIS];
    char why[2 * PATH_MAX + 512];    /* why there is no view ("" when there is one) */
} r3_scene;

static void scene_free(r3_scene *sc)
{
    for (int k = 0; k < sc->j.nuris; k++) free(sc->file[k]);
    rj_free(&sc->j);
    free(sc->gltf);
    free(sc->crowd);
    memset(sc, 0, sizeof *sc);
}

/* Reads crowd_dir's scene.gltf, crowd.json and the glTF's files into sc; sc->why says
 * what stops the view. */
static void scene_read(const char *crowd_dir, r3_scene *sc)
{
    char p[PATH_MAX + 32];
    size_t left = GPDM_REPORT3D_MAX_BYTES;
    snprintf(p, sizeof p, "%s/scene.gltf", crowd_dir);
    int rc = slurp(p, left, &sc->gltf, &sc->gltf_len);
    if (rc) {
        snprintf(sc->why, sizeof sc->why, "%s: %s", p, rc == 2 ? "too large to embed" : "cannot read");
        return;
    }
    left -= sc->gltf_len;
    sc->j = (r3_json){.s = sc->gltf, .n = sc->gltf_len};
    int ok = memchr(sc->gltf, '\0', sc->gltf_len) == NULL && sc->gltf_len &&
             sc->gltf[0] == '{' && rj_value(&sc->j, 1, 0);
    if (ok) {
        rj_ws(&sc->j);
        ok = sc->j.i == sc->j.n;
    }
    if (!ok || sc->j.too_many) {
        snprintf(sc->why, sizeof sc->why, "%s: %s", p,
                 ok ? "names too many files to embed" : "not valid glTF JSON");
        return;
    }
    for (int k = 0; k < sc->j.nuris; k++) {
        char fp[PATH_MAX + 8];
        if (!strncmp(sc->j.uris[k], "data:", 5)) continue;
        if (!uri_path(crowd_dir, sc->j.uris[k], fp, sizeof fp)) {
            snprintf(sc->why, sizeof sc->why, "%s: its file \"%.200s\" is not inside its folder",
                     p, sc->j.uris[k]);
            return;
        }
        rc = slurp(fp, left, &sc->file[k], &sc->file_len[k]);
        if (rc) {
            snprintf(sc->why, sizeof sc->why, "%s: %s", fp,
                     rc == 2 ? "the scene is too large to embed" : "cannot read");
            return;
        }
        left -= sc->file_len[k];
    }
    snprintf(p, sizeof p, "%s/crowd.json", crowd_dir);
    rc = slurp(p, left, &sc->crowd, &sc->crowd_len);
    if (rc) snprintf(sc->why, sizeof sc->why, "%s: %s", p, rc == 2 ? "too large to embed" : "cannot read");
}

static int write_scene_script(const char *path, const r3_scene *sc, gpdm_err *err)
{
    gpdm_afile af;
    int rc = gpdm_afile_open(&af, path, err);
    if (rc) return rc;
    FILE *f = af.fp;
    fputs("/* written by gpdm report (src/host/viz/viz_report3d.c): the crowd's scene.gltf, the\n"
          " * files it names (base64) and crowd.json, as a script because a page opened from\n"
          " * file:// may load scripts but not fetch files. Read by crowd_view.js. */\n"
          "window.GPDM_CROWD_SCENE = {\n\"gltf\": ",
          f);
    put_js_string(f, sc->gltf, sc->gltf_len);
    fputs(",\n\"crowd\": ", f);
    put_js_string(f, sc->crowd, sc->crowd_len);
    fputs(",\n\"files\": {", f);
    int first = 1;
    for (int k = 0; k < sc->j.nuris; k++) {
        if (!sc->file[k]) continue;
        fputs(first ? "\n" : ",\n", f);
        first = 0;
        put_js_string(f, sc->j.uris[k], strlen(sc->j.uris[k]));
        fputs(": ", f);
        put_base64(f, (const unsigned char *)sc->file[k], sc->file_len[k]);
    }
    fputs("}\n};\n", f);
    if (ferror(f)) {
        gpdm_afile_abort(&af);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot write: %s", path, strerror(errno));
    }
    return gpdm_afile_commit(&af, err);
}

/* ---- three.js ------------------------------------------------------------------------- */

/* the three.js files the page loads: where each is in a three.js folder, its copy's name */
static const struct {
    const char *src, *alt, *dst;
} THREE_FILES[] = {
    {"three.min.js", "build/three.min.js", "three.min.js"},
    {"examples/js/controls/OrbitControls.js", NULL, "OrbitControls.js"},
    {"examples/js/loaders/GLTFLoader.js", NULL, "GLTFLoader.js"},
};
#define N_THREE ((int)(sizeof THREE_FILES / sizeof THREE_FILES[0]))

/* src[k][n] = the three.js files under GPDM_THREEJS_DIR (else the default folder), or the
 * first missing one in missing[n] (returns 0) */
static int three_find(char src[N_THREE][PATH_MAX], char *missing, size_t n)
{
    const char *dir = getenv("GPDM_THREEJS_DIR");
    if (!dir || !dir[0]) dir = GPDM_REPORT3D_THREEJS_DIR;
    for (int k = 0; k < N_THREE; k++) {
        snprintf(src[k], PATH_MAX, "%s/%s", dir, THREE_FILES[k].src);
        if (!is_file(src[k]) && THREE_FILES[k].alt) {
            char alt[PATH_MAX];
            snprintf(alt, sizeof alt, "%s/%s", dir, THREE_FILES[k].alt);
            if (is_file(alt)) snprintf(src[k], PATH_MAX, "%s", alt);
        }
        if (!is_file(src[k])) {
            snprintf(missing, n, "%.*s", PATH_MAX - 1, src[k]);
            return 0;
        }
    }
    return 1;
}

static int copy_file(const char *src, const char *dst, gpdm_err *err)
{
    char *buf;
    size_t len;
    if (slurp(src, (size_t)64 << 20, &buf, &len))
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot read", src);
    int rc = write_bytes(dst, buf, len, err);
    free(buf);
    return rc;
}

/* ---- the section ---------------------------------------------------------------------- */

static void put_note(FILE *f, const char *what)
{
    fputs("<h2>3-D view</h2>\n<p class=\"note\">", f);
    for (const char *p = what; *p; p++) {
        if (*p == '<') fputs("&lt;", f);
        else if (*p == '>') fputs("&gt;", f);
        else if (*p == '&') fputs("&amp;", f);
        else fputc(*p, f);
    }
    fputs("</p>\n", f);
}

/* assets_dir/three/ copies of src and the embedded viewer files */
static int write_static_assets(const char *assets_dir, char src[N_THREE][PATH_MAX],
                               gpdm_err *err)
{
    char p[PATH_MAX + 64];
    snprintf(p, sizeof p, "%s/three", assets_dir);
    int rc = gpdm_mkdir_p(p, "report", err);
    for (int k = 0; !rc && k < N_THREE; k++) {
        snprintf(p, sizeof p, "%s/three/%s", assets_dir, THREE_FILES[k].dst);
        rc = copy_file(src[k], p, err);
    }
    for (size_t k = 0; !rc && k < gpdm_web_sources_count; k++) {
        snprintf(p, sizeof p, "%s/%s", assets_dir, gpdm_web_sources[k].name);
        rc = write_bytes(p, gpdm_web_sources[k].text, gpdm_web_sources[k].len, err);
    }
    return rc;
}

/* the link A/NAME, A percent-encoded but for unreserved characters and '/' */
static void put_href(FILE *f, const char *assets_rel, const char *name)
{
    for (const unsigned char *p = (const unsigned char *)assets_rel; *p; p++) {
        if (isalnum(*p) || strchr("-._~/", *p)) fputc(*p, f);
        else fprintf(f, "%%%02X", *p);
    }
    fprintf(f, "/%s", name);
}

/* one <script defer src="A/NAME"> (deferred: run in order once the page is parsed) */
static void put_script(FILE *f, const char *assets_rel, const char *name)
{
    fputs("<script defer charset=\"utf-8\" src=\"", f);
    put_href(f, assets_rel, name);
    fputs("\"></script>\n", f);
}

int gpdm_viz_report3d_put(FILE *f, const char *crowd_dir, const char *assets_dir,
                          const char *assets_rel, gpdm_err *err)
{
    char src[N_THREE][PATH_MAX], missing[PATH_MAX + 200];
    if (!three_find(src, missing, sizeof missing)) {
        char why[PATH_MAX + 400];
        snprintf(why, sizeof why,
                 "The interactive 3-D view needs three.js: install the Debian package "
                 "libjs-three (or set GPDM_THREEJS_DIR to a three.js r111 folder); %s is "
                 "missing.",
                 missing);
        put_note(f, why);
        return GPDM_OK;
    }
    r3_scene *sc = calloc(1, sizeof *sc);
    if (!sc) return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", crowd_dir);
    scene_read(crowd_dir, sc);
    int rc = GPDM_OK;
    if (sc->why[0]) {
        char why[sizeof sc->why + 40];
        snprintf(why, sizeof why, "No 3-D view: %s.", sc->why);
        put_note(f, why);
    } else {
        char p[PATH_MAX + 64];
        snprintf(p, sizeof p, "%s/crowd_scene.js", assets_dir);
        rc = write_static_assets(assets_dir, src, err);
        if (!rc) rc = write_scene_script(p, sc, err);
    }
    if (!rc && !sc->why[0]) {
        fputs("<h2>3-D view</h2>\n<link rel=\"stylesheet\" href=\"", f);
        put_href(f, assets_rel, "crowd_view.css");
        fputs("\">\n<div id=\"gpdm3d\" class=\"gpdm3d\"><noscript><p class=\"note\">The 3-D "
              "view needs JavaScript.</p></noscript></div>\n",
              f);
        for (int k = 0; k < N_THREE; k++) {
            char name[64];
            snprintf(name, sizeof name, "three/%s", THREE_FILES[k].dst);
            put_script(f, assets_rel, name);
        }
        put_script(f, assets_rel, "crowd_scene.js");
        put_script(f, assets_rel, "crowd_view.js");
    }
    scene_free(sc);
    free(sc);
    return rc;
}
