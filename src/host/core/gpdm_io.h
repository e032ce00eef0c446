/* gpdm_io: reading text files line by line with line numbers, and atomic file writes.
 *
 * Reader: the whole file is read into memory (mocap and model files are a few MB), then
 * handed out one line at a time with the trailing LF / CRLF / CR removed and the 1-based
 * line number kept, so every parser can report "FILE:LINE: what". A NUL byte anywhere
 * makes the file "binary" (reported by gpdm_text_open).
 *
 * Writer: gpdm_afile_open creates "PATH.tmp.PID" beside the target; gpdm_afile_commit
 * flushes, fsyncs, closes and renames it over PATH; gpdm_afile_abort closes and removes it.
 * Nothing is ever left half-written at PATH. */
#ifndef GPDM_IO_H
#define GPDM_IO_H

#include <stdio.h>

#include "core/gpdm_status.h"

typedef struct gpdm_text {
    char *buf;          /* whole file, NUL-terminated; lines are cut in place */
    size_t len;
    size_t pos;         /* next unread byte */
    int line;           /* number of the line last returned by gpdm_text_next (1-based) */
    char *last;         /* the line last returned, for unget */
    int again;          /* 1: next call returns `last` again */
    const char *path;   /* not owned: for messages */
} gpdm_text;

/* Reads path. Fails with GPDM_ERR_IO (cannot open/read) or GPDM_ERR_PARSE (empty file
 * when allow_empty is 0, or NUL bytes). */
int gpdm_text_open(gpdm_text *t, const char *path, int allow_empty, gpdm_err *err);
/* Next line (without its end-of-line), or NULL at end of file. The returned string lives
 * until gpdm_text_close. */
char *gpdm_text_next(gpdm_text *t);
/* Puts the last line back so the next gpdm_text_next returns it again (one level). */
void gpdm_text_unget(gpdm_text *t);
void gpdm_text_close(gpdm_text *t);

/* Whitespace tokenizer over one line: returns the next token and advances *p, or NULL. */
char *gpdm_tok(char **p);
/* Strict number parsing: the whole token must be a finite number. Returns 1 if ok. */
int gpdm_parse_double(const char *tok, double *out);
int gpdm_parse_int(const char *tok, long *out);

typedef struct gpdm_afile {
    FILE *fp;
    char tmp[4096];
    char path[4096];
} gpdm_afile;

int gpdm_afile_open(gpdm_afile *f, const char *path, gpdm_err *err);
int gpdm_afile_commit(gpdm_afile *f, gpdm_err *err);
void gpdm_afile_abort(gpdm_afile *f);

/* Creates folder dir and its missing parents (mkdir -p; an existing folder is fine).
 * GPDM_ERR_INVALID "WHO: bad output folder" for an empty or too long name (who names the
 * caller, e.g. "crowd"), GPDM_ERR_IO "PATH: cannot create folder: why" / "PATH: not a
 * folder". */
int gpdm_mkdir_p(const char *dir, const char *who, gpdm_err *err);

#endif
