/* viz_report: one HTML page for a run folder - its pictures (PNG, SVG), animations (MP4),
 * the key numbers of its JSON files (shown preformatted too) and links to everything else.
 * Relative links only, no network, opens from file://; written atomically. */
#define _XOPEN_SOURCE 700 /* realpath */
#include <ctype.h>
#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <time.h>

#include "viz/viz.h"
#include "viz/viz_report3d.h"

#define REPORT_MAX_FILES 2000
#define REPORT_PRE_MAX (256 * 1024)
#define REPORT_ROWS_MAX 80

typedef struct rfile {
    char rel[1024]; /* path relative to the run folder */
    long long size;
} rfile;

typedef struct rlist {
    rfile *v;
    int n, cap;
} rlist;

static int cmp_rel(const void *a, const void *b)
{
    return strcmp(((const rfile *)a)->rel, ((const rfile *)b)->rel);
}

static int is_temp_name(const char *name)
{
    return name[0] == '.' || strstr(name, ".tmp.") != NULL;
}

static int list_dir(const char *root, const char *sub, int depth, const char *skip_abs,
                    rlist *L, gpdm_err *err)
{
    char dir[PATH_MAX];
    if (snprintf(dir, sizeof dir, "%s%s%s", root, sub[0] ? "/" : "", sub) >= (int)sizeof dir)
        return GPDM_OK;
    DIR *d = opendir(dir);
    if (!d) {
        if (!sub[0])
            return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot open folder: %s", root, strerror(errno));
        return GPDM_OK;
    }
    struct dirent *e;
    int rc = GPDM_OK;
    while (!rc && (e = readdir(d))) {
        if (is_temp_name(e->d_name)) continue;
        char rel[1024], full[PATH_MAX + 1100];
        if (snprintf(rel, sizeof rel, "%s%s%s", sub, sub[0] ? "/" : "", e->d_name) >= (int)sizeof rel)
            continue;
        snprintf(full, sizeof full, "%s/%s", root, rel);
        struct stat sb;
        if (stat(full, &sb)) continue;
        if (S_ISDIR(sb.st_mode)) {
            /* a report page's assets folder is the page's, not the run's */
            if (gpdm_viz_report3d_is_assets(dir, e->d_name)) continue;
            if (depth < 2) rc = list_dir(root, rel, depth + 1, skip_abs, L, err);
            continue;
        }
        if (!S_ISREG(sb.st_mode)) continue;
        char ab[PATH_MAX];
        if (skip_abs && realpath(full, ab) && !strcmp(ab, skip_abs)) continue;
        if (L->n >= REPORT_MAX_FILES) break;
        if (L->n == L->cap) {
            int nc = L->cap ? 2 * L->cap : 64;
            rfile *nv = realloc(L->v, sizeof *nv * (size_t)nc);
            if (!nv) {
                rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", root);
                break;
            }
            L->v = nv;
            L->cap = nc;
        }
        snprintf(L->v[L->n].rel, sizeof L->v[L->n].rel, "%s", rel);
        L->v[L->n].size = (long long)sb.st_size;
        L->n++;
    }
    closedir(d);
    return rc;
}

/* relative path from folder `from` to folder `to` (both absolute, canonical), with a
 * trailing '/' unless the two are the same folder */
static void rel_dir(const char *from, const char *to, char *out, size_t n)
{
    /* length of the common leading components */
    size_t i = 0, common = 0;
    for (;; i++) {
        char a = from[i], b = to[i];
        if ((a == '/' || !a) && (b == '/' || !b)) common = i;
        if (!a || !b || a != b) break;
    }
    size_t o = 0;
    out[0] = '\0';
    for (const char *p = from + common; *p; p++)
        if (*p == '/' && p[1] && o + 4 < n) {
            memcpy(out + o, "../", 4);
            o += 3;
        }
    const char *rest = to + common;
    while (*rest == '/') rest++;
    if (*rest) snprintf(out + o, n - o, "%s/", rest);
}

static void put_esc(FILE *f, const char *s, size_t len)
{
    for (size_t i = 0; i < len && s[i]; i++) {
        unsigned char c = (unsigned char)s[i];
        switch (c) {
        case '<': fputs("&lt;", f); break;
        case '>': fputs("&gt;", f); break;
        case '&': fputs("&amp;", f); break;
        case '"': fputs("&quot;", f); break;
        case '\'': fputs("&#39;", f); break;
        default:
            if (c < 32 && c != '\n' && c != '\t') fputc(' ', f);
            else fputc(c, f);
        }
    }
}

static void esc(FILE *f, const char *s) { put_esc(f, s, (size_t)-1); }

/* URL path: percent-encode everything but unreserved characters and '/' */
static void put_url(FILE *f, const char *prefix, const char *rel)
{
    const char *parts[2] = {prefix, rel};
    for (int k = 0; k < 2; k++)
        for (const unsigned char *p = (const unsigned char *)parts[k]; *p; p++) {
            if (isalnum(*p) || strchr("-._~/", *p)) fputc(*p, f);
            else fprintf(f, "%%%02X", *p);
        }
}

static const char *ext_of(const char *p)
{
    const char *d = strrchr(p, '.'), *s = strrchr(p, '/');
    return (d && (!s || d > s)) ? d + 1 : "";
}

static int ext_is(const char *p, const char *e) { return !strcasecmp(ext_of(p), e); }

/* ---- a small JSON reader for the key numbers ------------------------------------------ */
typedef struct jrow {
    char key[160];
    char val[200];
} jrow;

typedef struct jscan {
    const char *s;
    size_t i, n;
    jrow *rows;
    int nrows, bad;
} jscan;

static void jws(jscan *j)
{
    while (j->i < j->n && isspace((unsigned char)j->s[j->i])) j->i++;
}

/* reads a string into out (unescaped roughly: \uXXXX -> '?'); returns 0 on error */
static int jstr(jscan *j, char *out, size_t n)
{
    size_t o = 0;
    if (j->i >= j->n || j->s[j->i] != '"') return 0;
    j->i++;
    while (j->i < j->n) {
        char c = j->s[j->i++];
        if (c == '"') {
            if (out) out[o < n ? o : n - 1] = '\0';
            return 1;
        }
        if (c == '\\') {
            if (j->i >= j->n) return 0;
            char e = j->s[j->i++];
            c = e == 'n' ? '\n' : e == 't' ? '\t' : e == 'u' ? '?' : e;
            if (e == 'u') j->i += 4;
        } else if ((unsigned char)c < 32) return 0;
        if (out && o + 1 < n) out[o++] = c;
    }
    return 0;
}

/* Copies src into dst[sz], cut to fit (the report shows long values shortened). */
static void copy_cut(char *dst, size_t sz, const char *src)
{
    size_t n = strlen(src);
    if (n >= sz) n = sz - 1;
    memcpy(dst, src, n);
    dst[n] = '\0';
}

static void jadd(jscan *j, const char *key, const char *val)
{
    if (j->nrows >= REPORT_ROWS_MAX) return;
    copy_cut(j->rows[j->nrows].key, sizeof j->rows[j->nrows].key, key);
    copy_cut(j->rows[j->nrows].val, sizeof j->rows[j->nrows].val, val);
    j->nrows++;
}

/* scalar token text (number, true, false, null) into out */
static int jscalar(jscan *j, char *out, size_t n)
{
    size_t a = j->i;
    while (j->i < j->n && !strchr(",]} \t\r\n", j->s[j->i])) j->i++;
    size_t len = j->i - a;
    if (!len) return 0;
    char tok[64];
    snprintf(tok, sizeof tok, "%.*s", (int)(len < 63 ? len : 63), j->s + a);
    if (!strcmp(tok, "true") || !strcmp(tok, "false") || !strcmp(tok, "null")) {
        snprintf(out, n, "%s", tok);
        return 1;
    }
    char *end;
    double v = strtod(tok, &end);
    if (*end || end == tok) return 0;
    if (strlen(tok) > 12) snprintf(out, n, "%.6g", v);
    else snprintf(out, n, "%s", tok);
    return 1;
}

/* the bracket closing c when c opens an object or an array, else 0 */
static char jclose_of(char c) { return c == '{' ? '}' : c == '[' ? ']' : 0; }

static int jvalue(jscan *j, const char *key, int depth);

/* one object member "k": value; its key path key.k names it while depth < 2 */
static int jmember(jscan *j, const char *key, int depth)
{
    char k[128] = "", sub[160];
    if (!jstr(j, k, sizeof k)) return 0;
    jws(j);
    if (j->i >= j->n || j->s[j->i] != ':') return 0;
    j->i++;
    jws(j);
    snprintf(sub, sizeof sub, "%s%s%s", key, key[0] ? "." : "", k);
    return jvalue(j, depth < 2 ? sub : "", depth + 1);
}

/* the text of an array's first 8 scalar values, and whether all its values are scalars */
typedef struct jlist {
    char text[200];
    size_t len;
    int all_scalar;
} jlist;

/* array element number count: a nested value (not listed), or a scalar listed in l */
static int jelement(jscan *j, int depth, int count, jlist *l)
{
    jws(j);
    if (j->i < j->n && jclose_of(j->s[j->i])) {
        l->all_scalar = 0;
        return jvalue(j, "", depth + 1);
    }
    char v[64];
    if (j->i < j->n && j->s[j->i] == '"') {
        char sv[60];
        if (!jstr(j, sv, sizeof sv)) return 0;
        snprintf(v, sizeof v, "\"%s\"", sv);
    } else if (!jscalar(j, v, sizeof v)) return 0;
    if (count < 8 && l->len + strlen(v) + 3 < sizeof l->text)
        l->len += (size_t)snprintf(l->text + l->len, sizeof l->text - l->len, "%s%s",
                                   count ? ", " : "", v);
    return 1;
}

/* an array's one row (its first values: list, or how many), in place of its elements' rows
 * (from saved on) */
static void jarray_row(jscan *j, const char *key, int saved, int count, int all_scalar,
                       const char *list)
{
    char v[240]; /* room for any count; the row keeps its first 199 characters (jadd) */
    if (all_scalar && count <= 8) snprintf(v, sizeof v, "[%s]", list);
    else if (all_scalar) snprintf(v, sizeof v, "[%s, ...] (%d values)", list, count);
    else snprintf(v, sizeof v, "[%d items]", count);
    j->nrows = saved;
    jadd(j, key, v);
}

/* an object or array at j->i; rows for the key paths down to depth 2 */
static int jcontainer(jscan *j, const char *key, int depth)
{
    char close = jclose_of(j->s[j->i]);
    int obj = close == '}';
    j->i++;
    int count = 0;
    jlist l = {.all_scalar = 1};
    int show = depth <= 2 && key[0];
    int saved = j->nrows;
    jws(j);
    if (j->i < j->n && j->s[j->i] == close) {
        j->i++;
        if (show) jadd(j, key, obj ? "{}" : "[]");
        return 1;
    }
    for (;;) {
        jws(j);
        if (!(obj ? jmember(j, key, depth) : jelement(j, depth, count, &l))) return 0;
        count++;
        jws(j);
        if (j->i >= j->n) return 0;
        if (j->s[j->i] == ',') {
            j->i++;
            continue;
        }
        if (j->s[j->i] == close) {
            j->i++;
            break;
        }
        return 0;
    }
    if (!obj && show) jarray_row(j, key, saved, count, l.all_scalar, l.text);
    return 1;
}

static int jvalue(jscan *j, const char *key, int depth)
{
    jws(j);
    if (j->i >= j->n || depth > 64) return 0;
    char c = j->s[j->i];
    if (jclose_of(c)) return jcontainer(j, key, depth);
    char v[200];
    if (c == '"') {
        char sv[190];
        if (!jstr(j, sv, sizeof sv)) return 0;
        snprintf(v, sizeof v, "%s", sv);
    } else if (!jscalar(j, v, sizeof v)) return 0;
    if (key[0] && depth <= 2) jadd(j, key, v);
    return 1;
}

static void json_section(FILE *f, const char *root, const rfile *r, const char *prefix)
{
    char full[PATH_MAX + 1100];
    snprintf(full, sizeof full, "%s/%s", root, r->rel);
    fprintf(f, "<section class=\"json\"><h3><a href=\"");
    put_url(f, prefix, r->rel);
    fprintf(f, "\">");
    esc(f, r->rel);
    fprintf(f, "</a></h3>\n");
    FILE *in = fopen(full, "rb");
    char *buf = malloc(REPORT_PRE_MAX + 1);
    size_t n = 0;
    if (in && buf) n = fread(buf, 1, REPORT_PRE_MAX, in);
    if (in) fclose(in);
    if (!buf || !in) {
        fprintf(f, "<p class=\"note\">cannot read this file</p></section>\n");
        free(buf);
        return;
    }
    buf[n] = '\0';
    jrow *rows = calloc(REPORT_ROWS_MAX, sizeof *rows);
    jscan j = {.s = buf, .n = n, .rows = rows};
    int ok = rows && memchr(buf, '\0', n) == NULL && jvalue(&j, "", 0);
    if (ok) {
        jws(&j);
        ok = j.i == j.n;
    }
    if (ok && j.nrows) {
        fprintf(f, "<table>\n");
        for (int i = 0; i < j.nrows; i++) {
            fprintf(f, "<tr><th>");
            esc(f, rows[i].key);
            fprintf(f, "</th><td>");
            esc(f, rows[i].val);
            fprintf(f, "</td></tr>\n");
        }
        if (j.nrows >= REPORT_ROWS_MAX) fprintf(f, "<tr><th>...</th><td>(more in the file)</td></tr>\n");
        fprintf(f, "</table>\n");
    } else if (!ok) {
        fprintf(f, "<p class=\"note\">%s</p>\n",
                (long long)n < r->size ? "large file: shown truncated" : "not valid JSON; shown as text");
    }
    fprintf(f, "<details%s><summary>file (%lld bytes)</summary><pre>", ok && j.nrows ? "" : " open",
            r->size);
    put_esc(f, buf, n);
    if ((long long)n < r->size) fprintf(f, "\n... (truncated)");
    fprintf(f, "</pre></details></section>\n");
    free(rows);
    free(buf);
}

static void human_size(long long b, char *out, size_t n)
{
    if (b < 1024) snprintf(out, n, "%lld B", b);
    else if (b < 1024 * 1024) snprintf(out, n, "%.1f KB", b / 1024.0);
    else snprintf(out, n, "%.1f MB", b / (1024.0 * 1024.0));
}

static const char *CSS =
    "body{font-family:sans-serif;background:#f7f6f2;color:#26262b;margin:24px;max-width:1400px}"
    "h1{font-size:22px;margin:0 0 4px}h2{font-size:17px;margin:28px 0 10px;border-bottom:1px solid #d4d2cc}"
    "h3{font-size:14px;margin:14px 0 6px}p.meta{color:#6b6b70;margin:0 0 16px;font-size:13px}"
    ".grid{display:flex;flex-wrap:wrap;gap:16px}"
    "figure{margin:0;background:#fff;border:1px solid #ddd;padding:8px;max-width:100%}"
    "figure img,figure video{max-width:100%;height:auto;display:block}"
    "figcaption{font-size:12px;color:#55555a;margin-top:6px}"
    "table{border-collapse:collapse;font-size:13px;background:#fff}"
    "th,td{border:1px solid #e0ded8;padding:3px 8px;text-align:left;vertical-align:top}"
    "th{font-weight:normal;color:#55555a}td{font-family:monospace}"
    "pre{background:#fff;border:1px solid #e0ded8;padding:8px;font-size:12px;overflow:auto;max-height:420px}"
    "p.note{color:#8a5a00;font-size:12px}ul{font-size:13px}a{color:#2f5f8f}";

/* out_path's folder, canonical (odir, for relative links), and the page's absolute path */
static int page_place(const char *out_path, char odir[PATH_MAX], char *oabs, size_t oabs_sz,
                      gpdm_err *err)
{
    char dir[PATH_MAX];
    const char *sl = strrchr(out_path, '/'), *bname = sl ? sl + 1 : out_path;
    if (!sl) snprintf(dir, sizeof dir, ".");
    else if (sl == out_path) snprintf(dir, sizeof dir, "/");
    else snprintf(dir, sizeof dir, "%.*s", (int)(sl - out_path), out_path);
    if (!realpath(dir, odir))
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot write into its folder: %s", out_path,
                            strerror(errno));
    if (snprintf(oabs, oabs_sz, "%s/%s", strcmp(odir, "/") ? odir : "", bname) >= (int)oabs_sz)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: path too long", out_path);
    return GPDM_OK;
}

static int is_picture(const char *rel) { return ext_is(rel, "png") || ext_is(rel, "svg"); }

/* how many files of each kind the page shows */
typedef struct rcount {
    int pic, vid, json, other;
} rcount;

static rcount count_kinds(const rlist *L)
{
    rcount k = {0, 0, 0, 0};
    for (int i = 0; i < L->n; i++) {
        const char *r = L->v[i].rel;
        if (is_picture(r)) k.pic++;
        else if (ext_is(r, "mp4")) k.vid++;
        else if (ext_is(r, "json")) k.json++;
        else k.other++;
    }
    return k;
}

/* the page's head and its title line, then the line about the folder (made now) */
static void put_head(FILE *f, const char *ttl, const char *root, rcount k)
{
    fprintf(f, "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>");
    esc(f, ttl);
    fprintf(f, "</title>\n<style>%s</style></head><body>\n<h1>", CSS);
    esc(f, ttl);
    time_t now = time(NULL);
    char when[64] = "";
    struct tm tmv;
    if (localtime_r(&now, &tmv)) strftime(when, sizeof when, "%Y-%m-%d %H:%M", &tmv);
    fprintf(f, "</h1>\n<p class=\"meta\">run folder ");
    esc(f, root);
    fprintf(f,
            " &middot; %d pictures, %d animations, %d JSON files, %d other files &middot; made "
            "%s</p>\n",
            k.pic, k.vid, k.json, k.other, when);
}

static void put_pictures(FILE *f, const rlist *L, const char *prefix)
{
    fprintf(f, "<h2>Pictures</h2>\n<div class=\"grid\">\n");
    for (int i = 0; i < L->n; i++) {
        const char *r = L->v[i].rel;
        if (!is_picture(r)) continue;
        fprintf(f, "<figure><a href=\"");
        put_url(f, prefix, r);
        fprintf(f, "\"><img src=\"");
        put_url(f, prefix, r);
        fprintf(f, "\" alt=\"");
        esc(f, r);
        fprintf(f, "\" loading=\"lazy\"></a><figcaption>");
        esc(f, r);
        fprintf(f, "</figcaption></figure>\n");
    }
    fprintf(f, "</div>\n");
}

static void put_animations(FILE *f, const rlist *L, const char *prefix)
{
    fprintf(f, "<h2>Animations</h2>\n<div class=\"grid\">\n");
    for (int i = 0; i < L->n; i++) {
        const char *r = L->v[i].rel;
        if (!ext_is(r, "mp4")) continue;
        fprintf(f, "<figure><video controls loop preload=\"metadata\" src=\"");
        put_url(f, prefix, r);
        fprintf(f, "\"></video><figcaption><a href=\"");
        put_url(f, prefix, r);
        fprintf(f, "\">");
        esc(f, r);
        fprintf(f, "</a></figcaption></figure>\n");
    }
    fprintf(f, "</div>\n");
}

static void put_jsons(FILE *f, const char *root, const rlist *L, const char *prefix)
{
    fprintf(f, "<h2>Figures and numbers</h2>\n");
    for (int i = 0; i < L->n; i++)
        if (ext_is(L->v[i].rel, "json")) json_section(f, root, &L->v[i], prefix);
}

static void put_others(FILE *f, const rlist *L, const char *prefix)
{
    fprintf(f, "<h2>Other files</h2>\n<ul>\n");
    for (int i = 0; i < L->n; i++) {
        const char *r = L->v[i].rel;
        if (is_picture(r) || ext_is(r, "mp4") || ext_is(r, "json")) continue;
        char hs[32];
        human_size(L->v[i].size, hs, sizeof hs);
        fprintf(f, "<li><a href=\"");
        put_url(f, prefix, r);
        fprintf(f, "\">");
        esc(f, r);
        fprintf(f, "</a> (%s)</li>\n", hs);
    }
    fprintf(f, "</ul>\n");
}

/* the page at out_path (in folder odir) over the files L of the run folder root; a crowd's
 * 3-D view with its assets in assets_abs (viz_report3d.h) */
static int write_page(const char *out_path, const char *odir, const char *root, const rlist *L,
                      const char *title, const char *assets_abs, gpdm_err *err)
{
    char prefix[PATH_MAX];
    rel_dir(odir, root, prefix, sizeof prefix);
    gpdm_afile af;
    int rc = gpdm_afile_open(&af, out_path, err);
    if (rc) return rc;
    FILE *f = af.fp;
    const char *base = strrchr(root, '/');
    base = base && base[1] ? base + 1 : root;
    char ttl[512];
    snprintf(ttl, sizeof ttl, "%.500s", title ? title : base);
    rcount k = count_kinds(L);
    put_head(f, ttl, root, k);
    char crowd[PATH_MAX];
    if (gpdm_viz_report3d_find(root, crowd, sizeof crowd) &&
        (rc = gpdm_viz_report3d_put(f, crowd, assets_abs, strrchr(assets_abs, '/') + 1, err))) {
        gpdm_afile_abort(&af);
        return rc;
    }
    if (k.pic) put_pictures(f, L, prefix);
    if (k.vid) put_animations(f, L, prefix);
    if (k.json) put_jsons(f, root, L, prefix);
    if (k.other) put_others(f, L, prefix);
    if (!L->n) fprintf(f, "<p class=\"note\">This folder holds no files yet.</p>\n");
    fprintf(f, "</body></html>\n");
    return gpdm_afile_commit(&af, err);
}

int gpdm_viz_report_write(const char *run_dir, const char *out_path, const char *title,
                          gpdm_err *err)
{
    char root[PATH_MAX], outbuf[PATH_MAX + 16];
    if (!run_dir || !realpath(run_dir, root))
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot open folder: %s",
                            run_dir ? run_dir : "(null)", strerror(errno));
    struct stat sb;
    if (stat(root, &sb) || !S_ISDIR(sb.st_mode))
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: not a folder", run_dir);
    if (!out_path) {
        snprintf(outbuf, sizeof outbuf, "%s/index.html", run_dir);
        out_path = outbuf;
    }
    if (!(ext_is(out_path, "html") || ext_is(out_path, "htm")))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: the report is an .html file", out_path);
    char odir[PATH_MAX], oabs[PATH_MAX + 300], assets[PATH_MAX + 320];
    int rc = page_place(out_path, odir, oabs, sizeof oabs, err);
    if (rc) return rc;
    gpdm_viz_report3d_assets_dir(oabs, assets, sizeof assets);
    rlist L = {0};
    rc = list_dir(root, "", 0, oabs, &L, err);
    if (!rc) {
        qsort(L.v, (size_t)L.n, sizeof *L.v, cmp_rel);
        rc = write_page(out_path, odir, root, &L, title, assets, err);
    }
    free(L.v);
    return rc;
}
