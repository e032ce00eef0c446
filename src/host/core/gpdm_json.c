/* gpdm_json: streaming JSON writer. */
#include "core/gpdm_json.h"

#include <math.h>

void gpdm_json_init(gpdm_json *j, FILE *f)
{
    j->f = f;
    j->depth = 0;
    j->first[0] = 1;
}

static void put_escaped(FILE *f, const char *s)
{
    fputc('"', f);
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        switch (*p) {
        case '"': fputs("\\\"", f); break;
        case '\\': fputs("\\\\", f); break;
        case '\n': fputs("\\n", f); break;
        case '\r': fputs("\\r", f); break;
        case '\t': fputs("\\t", f); break;
        default:
            if (*p < 0x20) fprintf(f, "\\u%04x", *p);
            else fputc(*p, f);
        }
    }
    fputc('"', f);
}

static void member(gpdm_json *j, const char *key)
{
    if (!j->first[j->depth]) fputc(',', j->f);
    j->first[j->depth] = 0;
    if (j->depth > 0) {
        fputc('\n', j->f);
        for (int i = 0; i < j->depth; i++) fputs("  ", j->f);
    }
    if (key) {
        put_escaped(j->f, key);
        fputs(": ", j->f);
    }
}

static void open_c(gpdm_json *j, const char *key, char c)
{
    member(j, key);
    fputc(c, j->f);
    if (j->depth < 63) j->depth++;
    j->first[j->depth] = 1;
}

static void close_c(gpdm_json *j, char c)
{
    int empty = j->first[j->depth];
    if (j->depth > 0) j->depth--;
    if (!empty) {
        fputc('\n', j->f);
        for (int i = 0; i < j->depth; i++) fputs("  ", j->f);
    }
    fputc(c, j->f);
}

void gpdm_json_obj_begin(gpdm_json *j, const char *key) { open_c(j, key, '{'); }
void gpdm_json_obj_end(gpdm_json *j) { close_c(j, '}'); }
void gpdm_json_arr_begin(gpdm_json *j, const char *key) { open_c(j, key, '['); }
void gpdm_json_arr_end(gpdm_json *j) { close_c(j, ']'); }

void gpdm_json_str(gpdm_json *j, const char *key, const char *val)
{
    member(j, key);
    put_escaped(j->f, val ? val : "");
}

void gpdm_json_num(gpdm_json *j, const char *key, double val)
{
    member(j, key);
    if (isfinite(val)) fprintf(j->f, "%.17g", val);
    else fputs("null", j->f);
}

void gpdm_json_int(gpdm_json *j, const char *key, long val)
{
    member(j, key);
    fprintf(j->f, "%ld", val);
}

void gpdm_json_bool(gpdm_json *j, const char *key, int val)
{
    member(j, key);
    fputs(val ? "true" : "false", j->f);
}
