/* test_unit_guess: the length unit of a BVH, which states none, guessed from its figure's size
 * (mocap.h UNIT GUESS), as `gpdm preview` uses it to draw every motion in metres. On the
 * real files: each CMU ASF's own unit is what the guess gives too; the third-party BVH
 * bvh/10_01.bvh (Daz-friendly CMU conversion) reads as centimetres and its figure's height in
 * metres agrees with the same subject's 10.asf within 20 %. On gpdm's own BVH writer
 * (gpdm_convert_to_bvh, as `gpdm crowd` (metres), `gpdm sample` (file units) and `gpdm
 * convert --units` write, through a file and back): every unit comes back exactly, so the
 * height in metres is the ASF's. The bands: a figure of 1.15-2.5 m in each candidate unit,
 * a z-up file, an empty skeleton; and gpdm_unit_parse. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap.h"
#include "mocap/mocap_bvh.h"
#include "mocap/mocap_convert.h"
#include "test_util.h"

static const double CMU_U = 0.0254 / 0.45;

/* the guess on s is want_m (name want_name) */
static void check_guess(const gpdm_skel *s, double want_m, const char *want_name, const char *what)
{
    const char *name = NULL;
    double u = gpdm_skel_guess_unit_m(s, &name);
    CHECK(u == want_m && name && !strcmp(name, want_name),
          "%s: guessed %g m per unit (%s), want %g (%s); size %g units", what, u, name ? name : "?",
          want_m, want_name, gpdm_skel_size(s));
}

/* copy of s with every offset times f (and, when zup, turned so that y becomes z) */
static int scaled(const gpdm_skel *s, double f, int zup, gpdm_skel *out)
{
    *out = *s;
    out->joints = malloc(sizeof(gpdm_joint) * (size_t)s->njoints);
    if (!out->joints) return 0;
    for (int j = 0; j < s->njoints; j++) {
        gpdm_joint J = s->joints[j];
        double o[3] = {J.offset[0] * f, J.offset[1] * f, J.offset[2] * f};
        J.offset[0] = o[0];
        J.offset[1] = zup ? -o[2] : o[1];
        J.offset[2] = zup ? o[1] : o[2];
        out->joints[j] = J;
    }
    return 1;
}

static void test_cmu_files(void)
{
    static const char *subj[][2] = {
        {"07", "07_01"}, {"10", "10_01"}, {"16", "16_01"}, {"124", "124_01"}};
    double h10 = 0;
    for (int i = 0; i < 4; i++) {
        char asf[64], amc[64];
        snprintf(asf, sizeof asf, "cmu/%s.asf", subj[i][0]);
        snprintf(amc, sizeof amc, "cmu/%s.amc", subj[i][1]);
        const char *pa = test_data(asf), *pm = test_data(amc);
        gpdm_skel s;
        gpdm_motion m;
        gpdm_err err;
        gpdm_err_clear(&err);
        if (!CHECK(gpdm_mocap_load(pa, pm, &s, &m, &err) == GPDM_OK, "load %s: %s", amc, err.msg))
            continue;
        CHECK_CLOSE(gpdm_skel_unit_m(&s), CMU_U, 1e-12, 0, "CMU ASF unit");
        check_guess(&s, CMU_U, "cmu", asf);
        double hm = gpdm_skel_height(&s) * CMU_U;
        CHECK(hm > 1.4 && hm < 1.8, "%s: rest height %.3f m", asf, hm);
        if (i == 1) h10 = hm;
        gpdm_motion_free(&m);
        gpdm_skel_free(&s);
    }
    /* third-party BVH of the same subject 10 (another skeleton: Daz/Poser joints) */
    gpdm_skel b;
    gpdm_motion bm;
    gpdm_err err;
    gpdm_err_clear(&err);
    const char *pb = test_data("bvh/10_01.bvh");
    if (CHECK(gpdm_mocap_load(NULL, pb, &b, &bm, &err) == GPDM_OK, "load bvh/10_01.bvh: %s",
              err.msg)) {
        CHECK(gpdm_skel_unit_m(&b) == 0, "a BVH states no unit");
        check_guess(&b, 0.01, "cm", "bvh/10_01.bvh");
        double hb = gpdm_skel_height(&b) * gpdm_skel_guess_unit_m(&b, NULL);
        CHECK(h10 > 0 && fabs(hb / h10 - 1) < 0.2,
              "bvh/10_01.bvh is %.3f m tall, 10.asf %.3f m: want within 20 %%", hb, h10);
        printf("subject 10: ASF %.3f m, third-party BVH %.3f m (as cm)\n", h10, hb);
        gpdm_motion_free(&bm);
        gpdm_skel_free(&b);
    }
}

/* 07_01 through gpdm's BVH writer in every unit it writes, to a file and back */
static void test_gpdm_writer(void)
{
    gpdm_skel s;
    gpdm_motion m;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_mocap_load(test_data("cmu/07.asf"), test_data("cmu/07_01.amc"), &s, &m,
                               &err) == GPDM_OK,
               "load 07_01: %s", err.msg))
        return;
    const double h_m = gpdm_skel_height(&s) * CMU_U;
    static const struct {
        const char *name, *who;
        double unit_m;
    } units[] = {{"m", "gpdm crowd, convert --units m", 1.0},
                 {"cmu", "gpdm sample, convert (native)", 0.0254 / 0.45},
                 {"in", "convert --units in", 0.0254},
                 {"cm", "convert --units cm", 0.01},
                 {"mm", "a millimetre file", 0.001}};
    const char *dir = test_tmpdir();
    for (int i = 0; i < 5; i++) {
        gpdm_skel bs, rs;
        gpdm_motion bmo, rm;
        char path[512];
        snprintf(path, sizeof path, "%s/07_01_%s.bvh", dir, units[i].name);
        int rc = gpdm_convert_to_bvh(&s, &m, CMU_U / units[i].unit_m, &bs, &bmo, &err);
        if (!rc) rc = gpdm_bvh_write(path, &bs, &bmo, &err);
        gpdm_skel_free(&bs);
        gpdm_motion_free(&bmo);
        if (!rc) rc = gpdm_bvh_read(path, &rs, &rm, &err);
        if (!CHECK(rc == GPDM_OK, "%s: %s", units[i].name, err.msg)) continue;
        check_guess(&rs, units[i].unit_m, units[i].name, units[i].who);
        CHECK_CLOSE(gpdm_skel_height(&rs) * gpdm_skel_guess_unit_m(&rs, NULL), h_m, 1e-6, 0,
                    "height in metres as the ASF's");
        /* the bands: 1.15 m to 2.5 m tall figures (size: the longest side), z up too */
        const double size_m = gpdm_skel_size(&rs) * units[i].unit_m;
        for (int k = 0; k < 4; k++) {
            double target = (const double[]){1.15, 1.7, 2.5, 1.6}[k];
            gpdm_skel t;
            if (!CHECK(scaled(&rs, target / size_m, k == 3, &t), "out of memory")) break;
            char what[96];
            snprintf(what, sizeof what, "%s, a %.2f m figure%s", units[i].name, target,
                     k == 3 ? ", z up" : "");
            check_guess(&t, units[i].unit_m, units[i].name, what);
            free(t.joints);
        }
        gpdm_motion_free(&rm);
        gpdm_skel_free(&rs);
        remove(path);
    }
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

static void test_edges(void)
{
    gpdm_skel empty;
    memset(&empty, 0, sizeof empty);
    empty.kind = GPDM_SKEL_BVH;
    CHECK(gpdm_skel_size(&empty) == 0, "empty skeleton has size 0");
    check_guess(&empty, 1.0, "m", "empty skeleton");
    CHECK(gpdm_unit_parse("m") == 1.0 && gpdm_unit_parse("cm") == 0.01 &&
              gpdm_unit_parse("mm") == 0.001 && gpdm_unit_parse("in") == 0.0254 &&
              gpdm_unit_parse("CMU") == CMU_U && gpdm_unit_parse("0.5") == 0.5,
          "unit names and numbers");
    const char *bad[] = {"", "0", "-1", "x", "1cm", "inf", "nan", "1e9", "auto"};
    for (int i = 0; i < 9; i++)
        CHECK(gpdm_unit_parse(bad[i]) == 0, "'%s' is not a unit", bad[i]);
    CHECK(gpdm_unit_parse(NULL) == 0, "NULL is not a unit");
}

int main(void)
{
    test_require_data();
    test_cmu_files();
    test_gpdm_writer();
    test_edges();
    return test_summary();
}
