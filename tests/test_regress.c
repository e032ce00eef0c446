/* test_regress: every file in tests/regress/ (inputs that crashed a fuzz target, see
 * scripts/fuzz) is fed to every parser - gpdm_asf_read, gpdm_amc_read (against the small
 * fuzzing skeleton fuzz/fuzz_skel.h and, when the data folder is there, CMU 07.asf),
 * gpdm_bvh_read, gpdm_model_io_load and gpdm_pose_codec_read. Each must either parse or
 * fail cleanly: one of our status codes, a non-empty one-line message, the OUT structs
 * left zeroed (and a motion that parses holds only finite values); under ASan/UBSan (GPDM_SANITIZE=ON) any memory error or leak fails the
 * test. The hand-written fuzz seeds (fuzz/seeds/TARGET/) go through the same checks, and
 * each must parse with its own parser (they are valid files by construction). */
#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "../fuzz/fuzz_skel.h"
#include "core/gpdm_io.h"
#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_bvh.h"
#include "model/model_io.h"
#include "mocap/pose.h"
#include "test_util.h"

enum { P_ASF, P_AMC, P_AMC_CMU, P_BVH, P_MODEL, P_CODEC, P_COUNT };
static const char *pname[P_COUNT] = {"asf", "amc", "amc(07.asf)", "bvh", "model", "codec"};

static gpdm_skel small_skel, cmu_skel;
static int have_cmu;

/* Folder of this source file + "/" + rel (CMake passes absolute paths to the compiler). */
static const char *src_rel(const char *rel, char *buf, size_t n)
{
    const char *f = __FILE__, *slash = strrchr(f, '/');
    if (!slash) snprintf(buf, n, "%s", rel);
    else snprintf(buf, n, "%.*s/%s", (int)(slash - f), f, rel);
    return buf;
}

/* A clean failure: our code, a message of one line. Returns 1 if clean. */
static int clean_fail(int st, const gpdm_err *err)
{
    return st >= GPDM_ERR_IO && st <= GPDM_ERR_CANCELLED && err->msg[0] &&
           !strchr(err->msg, '\n');
}

/* The readers promise finite values (radians converted to degrees included). */
static int all_finite(const gpdm_motion *m)
{
    for (size_t i = 0; i < (size_t)m->nframes * (size_t)m->nchan; i++)
        if (!isfinite(m->data[i])) return 0;
    return 1;
}

/* Runs parser p on path. Returns its status (after checking the failure is clean). */
static int run_parser(int p, const char *path)
{
    gpdm_err err = {0};
    int st = GPDM_OK, zeroed = 1;
    switch (p) {
    case P_ASF: {
        gpdm_skel s;
        memset(&s, 0x5A, sizeof s);
        st = gpdm_asf_read(path, &s, &err);
        if (st != GPDM_OK) zeroed = s.joints == NULL && s.njoints == 0;
        gpdm_skel_free(&s);
        break;
    }
    case P_AMC:
    case P_AMC_CMU: {
        gpdm_motion m = {0};
        st = gpdm_amc_read(path, p == P_AMC ? &small_skel : &cmu_skel, &m, &err);
        if (st != GPDM_OK) zeroed = m.data == NULL && m.nframes == 0;
        else CHECK(all_finite(&m), "%s on %s: a value read is not finite", pname[p], path);
        gpdm_motion_free(&m);
        break;
    }
    case P_BVH: {
        gpdm_skel s;
        gpdm_motion m;
        memset(&s, 0x5A, sizeof s);
        memset(&m, 0x5A, sizeof m);
        st = gpdm_bvh_read(path, &s, &m, &err);
        if (st != GPDM_OK) zeroed = s.joints == NULL && m.data == NULL;
        else CHECK(all_finite(&m), "%s on %s: a value read is not finite", pname[p], path);
        gpdm_skel_free(&s);
        gpdm_motion_free(&m);
        break;
    }
    case P_MODEL: {
        gpdm_model m;
        gpdm_model_init(&m);
        st = gpdm_model_io_load(path, &m, &err);
        gpdm_model_free(&m);
        break;
    }
    case P_CODEC: {
        gpdm_pose_codec c;
        gpdm_pose_codec_init(&c);
        gpdm_text t;
        st = gpdm_text_open(&t, path, 0, &err);
        if (st == GPDM_OK) {
            st = gpdm_pose_codec_read(&t, &c, &err);
            gpdm_text_close(&t);
        }
        if (st != GPDM_OK) zeroed = c.col_chan == NULL && c.chan_name == NULL;
        gpdm_pose_codec_free(&c);
        break;
    }
    }
    if (st != GPDM_OK) {
        CHECK(clean_fail(st, &err), "%s on %s: failure %d is not clean: '%s'", pname[p], path, st,
              err.msg);
        CHECK(zeroed, "%s on %s: failed read left its OUT struct filled", pname[p], path);
    }
    return st;
}

/* Every regular file of dir (sorted); returns the count, names in *out (malloc'd). */
static int list_dir(const char *dir, char ***out)
{
    *out = NULL;
    struct dirent **ents = NULL;
    int n = scandir(dir, &ents, NULL, alphasort), k = 0;
    if (n < 0) return -1;
    char **names = calloc((size_t)n + 1, sizeof *names);
    for (int i = 0; i < n; i++) {
        char path[4096];
        struct stat st;
        snprintf(path, sizeof path, "%s/%s", dir, ents[i]->d_name);
        if (ents[i]->d_name[0] != '.' && stat(path, &st) == 0 && S_ISREG(st.st_mode) && names)
            names[k++] = strdup(path);
        free(ents[i]);
    }
    free(ents);
    *out = names;
    return k;
}

static void free_list(char **names, int n)
{
    for (int i = 0; i < n; i++) free(names[i]);
    free(names);
}

int main(void)
{
    char buf[4096], skel_path[4096];
    gpdm_err err = {0};
    snprintf(skel_path, sizeof skel_path, "%s/fuzz.asf", test_tmpdir());
    CHECK(test_write_file(skel_path, fuzz_skel_asf, strlen(fuzz_skel_asf)) == 0, "write %s",
          skel_path);
    if (!CHECK(gpdm_asf_read(skel_path, &small_skel, &err) == GPDM_OK,
               "the fuzzing skeleton reads: %s", err.msg))
        return test_summary();
    have_cmu = gpdm_asf_read(test_data("cmu/07.asf"), &cmu_skel, &err) == GPDM_OK;
    if (!have_cmu) printf("note: no CMU 07.asf (%s): AMC files read against the small skeleton only\n",
                          err.msg);

    /* tests/regress: every file, every parser */
    char **files = NULL;
    int n = list_dir(src_rel("regress", buf, sizeof buf), &files);
    CHECK(n >= 0, "tests/regress exists (%s)", buf);
    int parsed[P_COUNT] = {0};
    for (int i = 0; i < n; i++)
        for (int p = 0; p < P_COUNT; p++) {
            if (p == P_AMC_CMU && !have_cmu) continue;
            parsed[p] += run_parser(p, files[i]) == GPDM_OK;
        }
    printf("tests/regress: %d file(s) x %d parsers; parsed:", n < 0 ? 0 : n, P_COUNT);
    for (int p = 0; p < P_COUNT; p++) printf(" %s %d", pname[p], parsed[p]);
    printf("\n");
    free_list(files, n);

    /* fuzz/seeds/TARGET: valid for their own parser, clean for the others */
    static const struct { const char *dir; int parser; } seeds[] = {
        {"../fuzz/seeds/asf", P_ASF},     {"../fuzz/seeds/amc", P_AMC},
        {"../fuzz/seeds/bvh", P_BVH},     {"../fuzz/seeds/model", P_MODEL},
        {"../fuzz/seeds/codec", P_CODEC},
    };
    int nseeds = 0;
    for (size_t d = 0; d < sizeof seeds / sizeof seeds[0]; d++) {
        int m = list_dir(src_rel(seeds[d].dir, buf, sizeof buf), &files);
        CHECK(m > 0, "%s holds seeds", seeds[d].dir);
        for (int i = 0; i < m; i++) {
            nseeds++;
            for (int p = 0; p < P_COUNT; p++) {
                if (p == P_AMC_CMU && !have_cmu) continue;
                int st = run_parser(p, files[i]);
                if (p == seeds[d].parser)
                    CHECK(st == GPDM_OK, "seed %s parses with %s (status %d)", files[i], pname[p],
                          st);
            }
        }
        free_list(files, m);
    }
    printf("fuzz/seeds: %d file(s) checked\n", nseeds);
    gpdm_skel_free(&small_skel);
    gpdm_skel_free(&cmu_skel);
    return test_summary();
}
