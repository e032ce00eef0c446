/* fuzz_codec: libFuzzer harness for gpdm_pose_codec_read (pose.h, "Codec text"). Owner:
 * fuzz. The input is codec text ("pose_codec 1" ... "pose.end"), read through a gpdm_text
 * of the input file; after a successful read the reader must stand after "pose.end" (the
 * rest of the input is the caller's), the tables must be consistent, and write -> read ->
 * write must be byte-identical. On failure: a status and a one-line message. */
#include "fuzz_common.h"
#include "mocap/pose.h"

static char *write_mem(const gpdm_pose_codec *c, size_t *len)
{
    char *buf = NULL;
    FILE *fp = open_memstream(&buf, len);
    FUZZ_CHECK(fp != NULL, "open_memstream");
    gpdm_err err = {0};
    int st = gpdm_pose_codec_write(fp, c, &err);
    fclose(fp);
    FUZZ_CHECK(st == GPDM_OK, "a codec just read does not write: %s", err.msg);
    return buf;
}

static int read_file(const char *path, gpdm_pose_codec *c, gpdm_err *err)
{
    gpdm_text t;
    int st = gpdm_text_open(&t, path, 0, err);
    if (st != GPDM_OK) return st;
    st = gpdm_pose_codec_read(&t, c, err);
    gpdm_text_close(&t);
    return st;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_write("input.txt", data, size);
    gpdm_pose_codec c;
    gpdm_pose_codec_init(&c);
    gpdm_err err = {0};
    int st = read_file(path, &c, &err);
    if (st != GPDM_OK) {
        fuzz_check_failure(st, &err);
        FUZZ_CHECK(c.col_chan == NULL && c.chan_name == NULL, "failed read left arrays");
        gpdm_pose_codec_free(&c);
        return 0;
    }
    FUZZ_CHECK(c.nchan >= 1 && c.D >= 0 && c.D <= c.nchan, "nchan %d D %d", c.nchan, c.D);
    for (int j = 0; j < c.D; j++) {
        FUZZ_CHECK(c.col_chan[j] >= 0 && c.col_chan[j] < c.nchan, "col %d chan %d", j,
                   c.col_chan[j]);
        FUZZ_CHECK(c.chan_col[c.col_chan[j]] == j, "col %d <-> chan table", j);
    }
    for (int k = 0; k < c.nchan; k++)
        FUZZ_CHECK(c.chan_col[k] >= -1 && c.chan_col[k] < c.D, "chan %d col %d", k, c.chan_col[k]);
    size_t len1 = 0, len2 = 0;
    char *a = write_mem(&c, &len1);
    const char *copy = fuzz_write("copy.txt", (const uint8_t *)a, len1);
    gpdm_pose_codec c2;
    gpdm_pose_codec_init(&c2);
    st = read_file(copy, &c2, &err);
    FUZZ_CHECK(st == GPDM_OK, "a written codec does not read back: %s", err.msg);
    char *b = write_mem(&c2, &len2);
    FUZZ_CHECK(len1 == len2 && !memcmp(a, b, len1), "write -> read -> write differs");
    free(a), free(b);
    gpdm_pose_codec_free(&c2);
    gpdm_pose_codec_free(&c);
    return 0;
}
