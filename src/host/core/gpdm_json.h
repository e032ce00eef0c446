/* gpdm_json: a small streaming JSON writer for --json outputs, manifests and run summaries.
 * Keys are NULL inside arrays. Numbers print with %.17g (non-finite values print null,
 * since JSON has no NaN). Strings are escaped per RFC 8259. */
#ifndef GPDM_JSON_H
#define GPDM_JSON_H

#include <stdio.h>

typedef struct gpdm_json {
    FILE *f;
    int depth;
    int first[64]; /* 1 while the container at that depth has no member yet */
} gpdm_json;

void gpdm_json_init(gpdm_json *j, FILE *f);
void gpdm_json_obj_begin(gpdm_json *j, const char *key);
void gpdm_json_obj_end(gpdm_json *j);
void gpdm_json_arr_begin(gpdm_json *j, const char *key);
void gpdm_json_arr_end(gpdm_json *j);
void gpdm_json_str(gpdm_json *j, const char *key, const char *val);
void gpdm_json_num(gpdm_json *j, const char *key, double val);
void gpdm_json_int(gpdm_json *j, const char *key, long val);
void gpdm_json_bool(gpdm_json *j, const char *key, int val);

#endif
