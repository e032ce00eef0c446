/* gpdm_io: line reader with line numbers and atomic (temp + rename) file writes. */
#define _POSIX_C_SOURCE 200809L
#include "core/gpdm_io.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int gpdm_text_open(gpdm_text *t, const char *path, int allow_empty, gpdm_err *err)
{
    memset(t, 0, sizeof *t);
    t->path = path;
    FILE *fp = fopen(path, "rb");
    if (!fp) return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
    size_t cap = 1 << 16, len = 0;
    char *buf = malloc(cap);
    if (!buf) {
        fclose(fp);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
    }
    for (;;) {
        if (len + 1 >= cap) {
            if (cap > ((size_t)1 << 31)) {
                free(buf);
                fclose(fp);
                return gpdm_err_set(err, GPDM_ERR_IO, "%s: file too large", path);
            }
            char *nb = realloc(buf, cap * 2);
            if (!nb) {
                free(buf);
                fclose(fp);
                return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
            }
            buf = nb;
            cap *= 2;
        }
        size_t n = fread(buf + len, 1, cap - 1 - len, fp);
        len += n;
        if (n == 0) break;
    }
    int rerr = ferror(fp);
    fclose(fp);
    if (rerr) {
        free(buf);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: read error", path);
    }
    buf[len] = '\0';
    if (memchr(buf, '\0', len)) {
        /* line of the first NUL, for the message */
        size_t at = (size_t)((char *)memchr(buf, '\0', len) - buf);
        int line = 1;
        for (size_t i = 0; i < at; i++) line += buf[i] == '\n';
        free(buf);
        return gpdm_err_set(err, GPDM_ERR_PARSE, "%s:%d: binary data (NUL byte) in a text file",
                            path, line);
    }
    if (!allow_empty) {
        size_t i = 0;
        while (i < len && (buf[i] == ' ' || buf[i] == '\t' || buf[i] == '\r' || buf[i] == '\n')) i++;
        if (i == len) {
            free(buf);
            return gpdm_err_set(err, GPDM_ERR_PARSE, "%s:1: file is empty", path);
        }
    }
    t->buf = buf;
    t->len = len;
    return GPDM_OK;
}

char *gpdm_text_next(gpdm_text *t)
{
    if (!t->buf) return NULL;
    if (t->again) { /* unget left pos after this line: hand it out once more */
        t->again = 0;
        t->line++;
        return t->last;
    }
    if (t->pos >= t->len) return NULL;
    char *s = t->buf + t->pos;
    size_t i = t->pos;
    while (i < t->len && t->buf[i] != '\n' && t->buf[i] != '\r') i++;
    size_t end = i;
    if (i < t->len && t->buf[i] == '\r') i++;
    if (i < t->len && t->buf[i] == '\n') i++;
    t->buf[end] = '\0'; /* end <= len and buf[len] is the terminator */
    t->line++;
    t->last = s;
    t->pos = i;
    return s;
}

void gpdm_text_unget(gpdm_text *t)
{
    if (!t->buf || !t->last || t->again) return;
    t->again = 1;
    t->line--;
}

void gpdm_text_close(gpdm_text *t)
{
    if (!t) return;
    free(t->buf);
    t->buf = NULL;
    t->len = t->pos = 0;
}

char *gpdm_tok(char **p)
{
    char *s = *p;
    if (!s) return NULL;
    while (*s == ' ' || *s == '\t' || *s == '\r' || *s == '\n' || *s == '\v' || *s == '\f') s++;
    if (!*s) {
        *p = s;
        return NULL;
    }
    char *b = s;
    while (*s && !(*s == ' ' || *s == '\t' || *s == '\r' || *s == '\n' || *s == '\v' || *s == '\f')) s++;
    if (*s) *s++ = '\0';
    *p = s;
    return b;
}

int gpdm_parse_double(const char *tok, double *out)
{
    if (!tok || !*tok) return 0;
    char *end;
    errno = 0;
    double v = strtod(tok, &end);
    if (*end != '\0' || end == tok || !isfinite(v) || errno == ERANGE) return 0;
    *out = v;
    return 1;
}

int gpdm_parse_int(const char *tok, long *out)
{
    if (!tok || !*tok) return 0;
    char *end;
    errno = 0;
    long v = strtol(tok, &end, 10);
    if (*end != '\0' || end == tok || errno == ERANGE) return 0;
    *out = v;
    return 1;
}

int gpdm_afile_open(gpdm_afile *f, const char *path, gpdm_err *err)
{
    memset(f, 0, sizeof *f);
    if (strlen(path) + 32 >= sizeof f->tmp)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: path too long", path);
    snprintf(f->path, sizeof f->path, "%s", path);
    snprintf(f->tmp, sizeof f->tmp, "%s.tmp.%ld", path, (long)getpid());
    f->fp = fopen(f->tmp, "wb");
    if (!f->fp) return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot create: %s", path, strerror(errno));
    return GPDM_OK;
}

int gpdm_afile_commit(gpdm_afile *f, gpdm_err *err)
{
    if (!f->fp) return gpdm_err_set(err, GPDM_ERR_IO, "%s: not open", f->path);
    int bad = ferror(f->fp) != 0;
    bad |= fflush(f->fp) != 0;
    if (!bad) bad |= fsync(fileno(f->fp)) != 0 && errno != EINVAL;
    bad |= fclose(f->fp) != 0;
    f->fp = NULL;
    if (bad) {
        int e = errno;
        remove(f->tmp);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: write failed: %s", f->path, strerror(e));
    }
    if (rename(f->tmp, f->path) != 0) {
        int e = errno;
        remove(f->tmp);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot rename into place: %s", f->path, strerror(e));
    }
    return GPDM_OK;
}

void gpdm_afile_abort(gpdm_afile *f)
{
    if (f->fp) {
        fclose(f->fp);
        f->fp = NULL;
        remove(f->tmp);
    }
}

int gpdm_mkdir_p(const char *dir, const char *who, gpdm_err *err)
{
    char buf[4096];
    if (!dir || !*dir || strlen(dir) >= sizeof buf)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: bad output folder", who ? who : "gpdm");
    strcpy(buf, dir);
    for (char *p = buf + 1; *p; p++)
        if (*p == '/') {
            *p = '\0';
            if (mkdir(buf, 0777) != 0 && errno != EEXIST)
                return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot create folder: %s", buf,
                                    strerror(errno));
            *p = '/';
        }
    if (mkdir(buf, 0777) != 0 && errno != EEXIST)
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot create folder: %s", buf, strerror(errno));
    struct stat st;
    if (stat(buf, &st) != 0 || !S_ISDIR(st.st_mode))
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: not a folder", buf);
    return GPDM_OK;
}
