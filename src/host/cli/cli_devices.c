/* cli_devices: `gpdm devices [--json] [--device SPEC] [-h]`: every OpenCL platform and
 * device, and which one gpdm would use (the default rule, or --device / GPDM_DEVICE). */
#include <stdio.h>
#include <string.h>

#include "cl/cl_util.h"
#include "cli/cli.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: gpdm devices [--json] [--device SPEC] [-h]\n"
            "\n"
            "Lists every OpenCL platform and device: index (flat N and P:D), platform name and\n"
            "version, device name, type, OpenCL version, fp64, global memory, max allocation,\n"
            "compute units, max work-group size. '*' marks the device gpdm selects.\n"
            "\n"
            "  --json         print one JSON object instead of the table\n"
            "  --device SPEC  mark the device SPEC selects (default: env GPDM_DEVICE, else the\n"
            "                 first GPU with fp64, else the first CPU with fp64, else the first\n"
            "                 GPU/CPU). SPEC: N (flat index), P:D, cpu, gpu, accelerator, or a\n"
            "                 case-insensitive part of the device or platform name/vendor\n"
            "  -h, --help     this text\n");
}

static void json_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        if (*p == '"' || *p == '\\')
            fprintf(f, "\\%c", *p);
        else if (*p < 0x20 || *p == 0x7f)
            fprintf(f, "\\u%04x", *p);
        else
            fputc(*p, f);
    }
    fputc('"', f);
}

static const char *human(cl_ulong bytes, char *buf, size_t cap)
{
    const double b = (double)bytes;
    if (b >= 1024.0 * 1024 * 1024)
        snprintf(buf, cap, "%.1f GiB", b / (1024.0 * 1024 * 1024));
    else if (b >= 1024.0 * 1024)
        snprintf(buf, cap, "%.1f MiB", b / (1024.0 * 1024));
    else
        snprintf(buf, cap, "%.0f KiB", b / 1024.0);
    return buf;
}

static void print_json(FILE *f, const gpdm_cl_devices *l, int sel, const char *rule)
{
    fprintf(f, "{\n  \"selected\": %d,\n  \"selected_by\": ", sel);
    json_str(f, rule);
    fprintf(f, ",\n  \"platforms\": [");
    for (int p = 0; p < l->nplat; p++) {
        const gpdm_cl_platform_info *pi = &l->plat[p];
        fprintf(f, "%s\n    {\"index\": %d, \"name\": ", p ? "," : "", p);
        json_str(f, pi->name);
        fprintf(f, ", \"vendor\": ");
        json_str(f, pi->vendor);
        fprintf(f, ", \"version\": ");
        json_str(f, pi->version);
        fprintf(f, ",\n     \"devices\": [");
        for (int d = 0; d < pi->ndevices; d++) {
            const gpdm_cl_device_info *di = &l->dev[pi->first_device + d];
            fprintf(f, "%s\n       {\"index\": %d, \"spec\": \"%d:%d\", \"device_index\": %d, ",
                    d ? "," : "", di->flat_index, p, d, d);
            fprintf(f, "\"name\": ");
            json_str(f, di->name);
            fprintf(f, ", \"type\": ");
            json_str(f, gpdm_cl_device_type_name(di->type));
            fprintf(f, ", \"version\": ");
            json_str(f, di->version);
            fprintf(f, ", \"opencl_c_version\": ");
            json_str(f, di->c_version);
            fprintf(f, ", \"driver_version\": ");
            json_str(f, di->driver);
            fprintf(f,
                    ", \"fp64\": %s, \"global_mem_bytes\": %llu, \"max_alloc_bytes\": %llu, "
                    "\"local_mem_bytes\": %llu, \"compute_units\": %u, "
                    "\"max_work_group_size\": %zu, \"selected\": %s}",
                    di->fp64 ? "true" : "false", (unsigned long long)di->global_mem,
                    (unsigned long long)di->max_alloc, (unsigned long long)di->local_mem,
                    (unsigned)di->compute_units, di->max_wg_size,
                    di->flat_index == sel ? "true" : "false");
        }
        fprintf(f, "%s]}", pi->ndevices ? "\n     " : "");
    }
    fprintf(f, "\n  ]\n}\n");
}

static void print_table(FILE *f, const gpdm_cl_devices *l, int sel, const char *rule)
{
    char g[32], a[32];
    fprintf(f, "OpenCL: %d platform(s), %d device(s)\n", l->nplat, l->ndev);
    for (int p = 0; p < l->nplat; p++) {
        const gpdm_cl_platform_info *pi = &l->plat[p];
        fprintf(f, "platform %d: %s (%s)%s\n", p, pi->name, pi->version,
                pi->ndevices ? "" : ": no devices");
        if (pi->ndevices) fprintf(f, "   N  P:D  type name\n");
        for (int d = 0; d < pi->ndevices; d++) {
            const gpdm_cl_device_info *di = &l->dev[pi->first_device + d];
            fprintf(f, "%c %2d  %d:%d  %-4s %s\n", di->flat_index == sel ? '*' : ' ',
                    di->flat_index, p, d, gpdm_cl_device_type_name(di->type), di->name);
            fprintf(f,
                    "          %s, fp64 %s, global memory %s, max alloc %s, %u compute units, "
                    "max work-group %zu\n",
                    di->version, di->fp64 ? "yes" : "no",
                    human(di->global_mem, g, sizeof g), human(di->max_alloc, a, sizeof a),
                    (unsigned)di->compute_units, di->max_wg_size);
        }
    }
    if (sel >= 0)
        fprintf(f, "* = selected (%s): %d %s\n", rule, sel, l->dev[sel].name);
}

int gpdm_cli_devices(int argc, char **argv)
{
    int json = 0;
    const char *spec = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "-h") || !strcmp(argv[i], "--help")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(argv[i], "--json")) {
            json = 1;
        } else if (!strcmp(argv[i], "--device")) {
            if (i + 1 >= argc) return gpdm_cli_usage_error("devices", "--device needs a SPEC");
            spec = argv[++i];
        } else if (!strncmp(argv[i], "--device=", 9)) {
            spec = argv[i] + 9;
        } else {
            return gpdm_cli_usage_error("devices", "unknown option '%s'", argv[i]);
        }
    }
    gpdm_err err = {0};
    gpdm_cl_devices l = {0};
    if (gpdm_cl_devices_list(&l, &err) != GPDM_OK) return gpdm_cli_fail(&err);
    int sel = -1;
    const char *rule = "default";
    int st = GPDM_OK;
    if (l.ndev > 0) st = gpdm_cl_device_select(&l, spec, &sel, &rule, &err);
    if (st != GPDM_OK) sel = -1;
    char rulebuf[512];
    if (strcmp(rule, "default") != 0) {
        const char *s = spec && *spec ? spec : getenv("GPDM_DEVICE");
        snprintf(rulebuf, sizeof rulebuf, "%s '%s'", rule, s ? s : "");
        rule = rulebuf;
    }
    if (json)
        print_json(stdout, &l, sel, rule);
    else
        print_table(stdout, &l, sel, rule);
    gpdm_cl_devices_free(&l);
    if (fflush(stdout) != 0) {
        fprintf(stderr, "gpdm: devices: write to standard output failed\n");
        return 1;
    }
    if (st != GPDM_OK) return gpdm_cli_fail(&err); /* the list was printed; SPEC matched none */
    return 0;
}
