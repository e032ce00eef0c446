/* test_opencl_host: the host-only parts of the OpenCL layer, checked without any OpenCL
 * platform (label ref): device selection rules of cl_util.h (gpdm_cl_device_select) on a
 * synthetic device list, the error record of the checked-call macros, and the program
 * source assembly of cl_program.h (preamble, defines, common.clh, GPDM_CL_DIR). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "cl/gpdm_cl_sources.h"
#include "test_util.h"

/* platform 0 "Portable Computing Language": 0 CPU (fp64)
 * platform 1 "NVIDIA CUDA": 1 GPU "Tesla X" (no fp64), 2 GPU "NVIDIA H100" (fp64)
 * platform 2 "Empty": no devices
 * platform 3 "Intel(R) OpenCL": 3 CPU (fp64), 4 ACCELERATOR */
static void make_list(gpdm_cl_devices *l, gpdm_cl_platform_info *plat, gpdm_cl_device_info *dev)
{
    memset(plat, 0, 4 * sizeof *plat);
    memset(dev, 0, 5 * sizeof *dev);
    const char *pn[4] = {"Portable Computing Language", "NVIDIA CUDA", "Empty", "Intel(R) OpenCL"};
    const char *pv[4] = {"The pocl project", "NVIDIA Corporation", "Nobody", "Intel(R) Corporation"};
    const int first[4] = {0, 1, 3, 3}, nd[4] = {1, 2, 0, 2};
    for (int p = 0; p < 4; p++) {
        snprintf(plat[p].name, sizeof plat[p].name, "%s", pn[p]);
        snprintf(plat[p].vendor, sizeof plat[p].vendor, "%s", pv[p]);
        plat[p].first_device = first[p];
        plat[p].ndevices = nd[p];
    }
    const char *dn[5] = {"pthread-skylake", "Tesla X", "NVIDIA H100 80GB", "Intel Xeon", "FPGA thing"};
    const int dp[5] = {0, 1, 1, 3, 3}, di[5] = {0, 0, 1, 0, 1}, f64[5] = {1, 0, 1, 1, 0};
    const cl_device_type ty[5] = {CL_DEVICE_TYPE_CPU, CL_DEVICE_TYPE_GPU, CL_DEVICE_TYPE_GPU,
                                  CL_DEVICE_TYPE_CPU, CL_DEVICE_TYPE_ACCELERATOR};
    for (int d = 0; d < 5; d++) {
        snprintf(dev[d].name, sizeof dev[d].name, "%s", dn[d]);
        dev[d].platform_index = dp[d];
        dev[d].device_index = di[d];
        dev[d].flat_index = d;
        dev[d].fp64 = f64[d];
        dev[d].type = ty[d];
    }
    l->plat = plat;
    l->nplat = 4;
    l->dev = dev;
    l->ndev = 5;
}

static int sel(const gpdm_cl_devices *l, const char *spec, gpdm_err *err)
{
    int idx = -12345;
    gpdm_err_clear(err);
    int st = gpdm_cl_device_select(l, spec, &idx, NULL, err);
    return st == GPDM_OK ? idx : -st;
}

static void test_program_source(void)
{
    unsetenv("GPDM_CL_DIR");
    gpdm_err err = {0};
    char *src = NULL;
    size_t len = 0;
    int st = gpdm_cl_program_source("kern_rbf.cl", "WG_SIZE=128 GPDM_FOO", &src, &len, &err);
    if (!CHECK(st == GPDM_OK && src, "program source: %s", err.msg)) return;
    CHECK(strlen(src) == len, "length");
    const char *dbl = strstr(src, "#define GPDM_REAL_DOUBLE 1\n");
    const char *wg = strstr(src, "#define WG_SIZE 128\n"), *foo = strstr(src, "#define GPDM_FOO 1\n");
    const char *lc = strstr(src, "#line 1 \"common.clh\"\n"), *lk = strstr(src, "#line 1 \"kern_rbf.cl\"\n");
    CHECK(dbl && wg && foo && lc && lk && dbl < wg && wg < foo && foo < lc && lc < lk,
          "order: preamble defines, common.clh, kernel file");
    const char *common = NULL, *rbf = NULL;
    for (size_t i = 0; i < gpdm_cl_sources_count; i++) {
        if (!strcmp(gpdm_cl_sources[i].name, "common.clh")) common = gpdm_cl_sources[i].text;
        if (!strcmp(gpdm_cl_sources[i].name, "kern_rbf.cl")) rbf = gpdm_cl_sources[i].text;
    }
    CHECK(common && rbf && strstr(src, common) && strstr(src, rbf) && !strstr(src, "#include"),
          "both embedded texts concatenated verbatim, nothing #include'd");
    free(src);
    src = NULL;
    st = gpdm_cl_program_source("kern_rbf.cl", "GPDM_REAL_FLOAT", &src, NULL, &err);
    CHECK(st == GPDM_OK && src && !strstr(src, "GPDM_REAL_DOUBLE") &&
              strstr(src, "#define GPDM_REAL_FLOAT 1\n"),
          "GPDM_REAL_FLOAT replaces GPDM_REAL_DOUBLE");
    free(src);
    src = NULL;
    static const char *bad[] = {"1X=2", "A-B", "X=", "=3"};
    for (int i = 0; i < 4; i++) {
        gpdm_err_clear(&err);
        st = gpdm_cl_program_source("kern_rbf.cl", bad[i], &src, NULL, &err);
        CHECK(st == GPDM_ERR_INVALID && !src, "bad define '%s' rejected (%s)", bad[i], err.msg);
    }
    gpdm_err_clear(&err);
    st = gpdm_cl_program_source("no_such.cl", NULL, &src, NULL, &err);
    CHECK(st == GPDM_ERR_INVALID && strstr(err.msg, "no_such.cl"), "unknown file: %s", err.msg);
    gpdm_err_clear(&err);
    st = gpdm_cl_program_source("../kern_rbf.cl", NULL, &src, NULL, &err);
    CHECK(st == GPDM_ERR_INVALID, "a name with '/' is rejected");
    /* GPDM_CL_DIR: files come from the folder */
    char dir[256], path[512];
    snprintf(dir, sizeof dir, "%s", test_tmpdir());
    snprintf(path, sizeof path, "%s/common.clh", dir);
    test_write_file(path, "/* my common */", 15); /* no trailing newline: one is added */
    snprintf(path, sizeof path, "%s/kern_rbf.cl", dir);
    test_write_file(path, "/* my kernel */\n", 16);
    setenv("GPDM_CL_DIR", dir, 1);
    gpdm_err_clear(&err);
    st = gpdm_cl_program_source("kern_rbf.cl", NULL, &src, &len, &err);
    CHECK(st == GPDM_OK && src && strstr(src, "/* my common */\n#line 1 \"kern_rbf.cl\"\n/* my kernel */\n"),
          "GPDM_CL_DIR sources used: %s", src ? src : err.msg);
    free(src);
    src = NULL;
    gpdm_err_clear(&err);
    st = gpdm_cl_program_source("other.cl", NULL, &src, &len, &err);
    CHECK(st == GPDM_ERR_IO && strstr(err.msg, "other.cl") && strstr(err.msg, "GPDM_CL_DIR"),
          "missing file in GPDM_CL_DIR: %s", err.msg);
    unsetenv("GPDM_CL_DIR");
}

int main(void)
{
    gpdm_cl_platform_info plat[4];
    gpdm_cl_device_info dev[5];
    gpdm_cl_devices l;
    gpdm_err err;
    unsetenv("GPDM_DEVICE");
    make_list(&l, plat, dev);

    CHECK(sel(&l, NULL, &err) == 2, "default: first GPU with fp64 (H100), not the fp64-less one");
    CHECK(sel(&l, "", &err) == 2, "empty spec = default");
    CHECK(sel(&l, "0", &err) == 0 && sel(&l, "4", &err) == 4, "flat index N");
    CHECK(sel(&l, "5", &err) == -GPDM_ERR_NO_OPENCL && strstr(err.msg, "'5'"),
          "N out of range: %s", err.msg);
    CHECK(sel(&l, "1:1", &err) == 2 && sel(&l, "3:1", &err) == 4 && sel(&l, "0:0", &err) == 0,
          "P:D");
    CHECK(sel(&l, "2:0", &err) == -GPDM_ERR_NO_OPENCL, "P:D on a platform without devices");
    CHECK(sel(&l, "0:1", &err) == -GPDM_ERR_NO_OPENCL, "D out of range");
    CHECK(sel(&l, "cpu", &err) == 0 && sel(&l, "GPU", &err) == 1 &&
              sel(&l, "Accelerator", &err) == 4,
          "type keywords (first of the type, case-insensitive)");
    CHECK(sel(&l, "h100", &err) == 2, "device-name substring, case-insensitive");
    CHECK(sel(&l, "nvidia", &err) == 1, "platform-name substring: first device of NVIDIA CUDA");
    CHECK(sel(&l, "POCL", &err) == 0, "platform-vendor substring ('The pocl project')");
    CHECK(sel(&l, "intel", &err) == 3, "platform substring");
    CHECK(sel(&l, "no-such", &err) == -GPDM_ERR_NO_OPENCL && strstr(err.msg, "no-such") &&
              strstr(err.msg, "gpdm devices"),
          "no match: %s", err.msg);
    CHECK(sel(&l, "1:x", &err) == -GPDM_ERR_NO_OPENCL, "'1:x' is a (non-matching) name");
    CHECK(sel(&l, "-1", &err) == -GPDM_ERR_NO_OPENCL, "'-1' is not an index");

    setenv("GPDM_DEVICE", "intel", 1);
    const char *which = NULL;
    int idx = -1;
    CHECK(gpdm_cl_device_select(&l, NULL, &idx, &which, &err) == GPDM_OK && idx == 3 &&
              !strcmp(which, "GPDM_DEVICE"),
          "GPDM_DEVICE used when no spec");
    CHECK(gpdm_cl_device_select(&l, "0", &idx, &which, &err) == GPDM_OK && idx == 0 &&
              !strcmp(which, "--device"),
          "an explicit spec wins over GPDM_DEVICE");
    setenv("GPDM_DEVICE", "", 1);
    CHECK(sel(&l, NULL, &err) == 2, "empty GPDM_DEVICE = default");
    unsetenv("GPDM_DEVICE");

    /* default fallbacks */
    dev[2].fp64 = 0;
    CHECK(sel(&l, NULL, &err) == 0, "no fp64 GPU: first CPU with fp64");
    dev[0].fp64 = dev[3].fp64 = 0;
    CHECK(sel(&l, NULL, &err) == 1, "no fp64 anywhere: first GPU");
    l.ndev = 1;
    l.plat[1].ndevices = l.plat[3].ndevices = 0;
    CHECK(sel(&l, NULL, &err) == 0, "only a CPU");
    l.ndev = 0;
    l.plat[0].ndevices = 0;
    CHECK(sel(&l, NULL, &err) == -GPDM_ERR_NO_OPENCL && strstr(err.msg, "pocl-opencl-icd"),
          "no device at all: %s", err.msg);

    CHECK(!strcmp(gpdm_cl_device_type_name(CL_DEVICE_TYPE_GPU), "GPU") &&
              !strcmp(gpdm_cl_device_type_name(CL_DEVICE_TYPE_CPU | CL_DEVICE_TYPE_GPU), "CPU+GPU") &&
              !strcmp(gpdm_cl_device_type_name(0), "OTHER"),
          "device type names");
    gpdm_err_clear(&err);
    CHECK(gpdm_cl_record(&err, CL_INVALID_VALUE, "clFoo(a, b)", "/x/y/z.c", 12) == CL_INVALID_VALUE &&
              err.code == CL_INVALID_VALUE &&
              !strcmp(err.msg, "clFoo(a, b): CL_INVALID_VALUE (-30) [z.c:12]"),
          "gpdm_cl_record message: %s", err.msg);
    gpdm_cl_devices_free(NULL);
    test_program_source();
    return test_summary();
}
