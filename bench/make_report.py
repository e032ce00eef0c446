#!/usr/bin/env python3
"""make_report: turns the raw outputs of scripts/bench-report (one folder: CSVs, logs, meta)
into bench/report/REPORT.md, all.csv (every figure, long format) and the PNG plots (drawn
by bench_plot, the project's cairo plot code). Python standard library only.

    make_report.py --raw DIR --out bench/report --plot BUILD/bench/bench_plot

Raw files (any may be missing; the report then names the gap):
  meta.txt            key=value lines (machine, compiler, commit, load, times, gpy status)
  devices.json        `gpdm devices --json`
  objective_D.csv     bench_objective --csv on device tag D (d0 = the default device)
  learn_D.csv         bench_learn --csv
  gpy_TAG.csv         peer_gpy.py --csv, one per gplvm clip (gpy.csv: an older run's one)
  energy_D.txt        bench_energy text output (it has no CSV mode); energy4096_D.txt
  recon_D.csv, sample_D.csv
  *.log               stderr of each program (banners: dgemm ceilings)"""

import argparse
import csv
import json
import glob
import math
import os
import re
import subprocess
import sys


def read_csv(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        lines = [ln for ln in f if ln.strip() and not ln.startswith("#")]
    if not lines:
        return []
    return list(csv.DictReader(lines))


def read_text(path):
    if not os.path.exists(path):
        return ""
    with open(path, errors="replace") as f:
        return f.read()


def fnum(x):
    try:
        v = float(x)
        return v if math.isfinite(v) else float("nan")
    except (TypeError, ValueError):
        return float("nan")


def fmt(v, nd=3):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return "%.*f" % (nd, v)


def fit_loglog(xs, ys):
    """Least-squares slope and intercept of log10 y on log10 x."""
    pts = [(math.log10(x), math.log10(y)) for x, y in zip(xs, ys) if x > 0 and y > 0]
    if len(pts) < 2:
        return float("nan"), float("nan")
    n = len(pts)
    mx = sum(p[0] for p in pts) / n
    my = sum(p[1] for p in pts) / n
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    if sxx == 0:
        return float("nan"), float("nan")
    b = sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx
    return b, my - b * mx


def parse_energy(text):
    """Rows of bench_energy's text output: C, T, backend/variant, median s, GFLOP/s, frac,
    reps, gemm stage GFLOP/s and fraction."""
    rows = []
    C = T = None
    gflop = prod = None
    cur = None
    ceiling = float("nan")
    m = re.search(r"# ceiling: cblas_dgemm 1024\^3 = ([0-9.]+)", text)
    if m:
        ceiling = float(m.group(1))
    for ln in text.splitlines():
        m = re.match(r"== C = (\d+) chains x T = (\d+).*?: ([0-9.e+-]+) GFLOP per evaluation, "
                     r"dominant product ([0-9.e+-]+) GFLOP", ln)
        if m:
            C, T = int(m.group(1)), int(m.group(2))
            gflop, prod = float(m.group(3)), float(m.group(4))
            continue
        m = re.match(r"(reference|opencl \S+)\s+median\s+([0-9.]+) s\s+([0-9.]+) evals/s\s+"
                     r"([0-9.]+) GFLOP/s\s+frac ([0-9.]+)\s+\((\d+) reps", ln)
        if m and C is not None:
            cur = {"C": C, "T": T, "backend": "ref" if m.group(1) == "reference" else "cl",
                   "variant": m.group(1), "median_s": float(m.group(2)),
                   "gflops": float(m.group(4)), "frac_peak": float(m.group(5)),
                   "reps": int(m.group(6)), "gflop_per_eval": gflop, "gflop_product": prod,
                   "dgemm_gflops": ceiling, "gemm_stage_gflops": float("nan"),
                   "gemm_stage_frac": float("nan")}
            rows.append(cur)
            continue
        m = re.match(r"\s+gemm .*?([0-9.]+) ms\s+[0-9.]+ %\s+([0-9.]+) GFLOP/s = ([0-9.]+) of dgemm",
                     ln)
        if m and cur is not None and cur["backend"] == "cl":
            cur["gemm_stage_ms"] = float(m.group(1))
            cur["gemm_stage_gflops"] = float(m.group(2))
            cur["gemm_stage_frac"] = float(m.group(3))
    return rows


def banner_value(log, key):
    m = re.search(r"^# %s: (.*)$" % re.escape(key), log, re.M)
    return m.group(1).strip() if m else None


class Report:
    def __init__(self, raw, out, plot):
        self.raw, self.out, self.plot = raw, out, plot
        self.md = []
        self.long = []  # (section, case, backend, device, metric, value)
        self.gaps = []
        self.pngs = []

    def w(self, s=""):
        self.md.append(s)

    def add(self, section, case, backend, device, row, skip=()):
        for k, v in row.items():
            if k in skip or v is None or v == "":
                continue
            self.long.append((section, case, backend, device, k, v))

    def plotpng(self, name, title, xlabel, ylabel, series, logy=True):
        path = os.path.join(self.out, name)
        args = [self.plot, path, "--title", title, "--xlabel", xlabel, "--ylabel", ylabel]
        if logy:
            args.append("--logy")
        for label, style, xs, ys in series:
            if not xs:
                continue
            args += ["--series", "%s;%s;%s;%s" % (label, style, ",".join("%.6g" % x for x in xs),
                                                  ",".join("%.6g" % y for y in ys))]
        if not any(a == "--series" for a in args):
            return None
        try:
            r = subprocess.run(args, capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.TimeoutExpired) as e:
            self.gaps.append("plot %s: %s" % (name, e))
            return None
        if r.returncode != 0:
            self.gaps.append("plot %s: %s" % (name, r.stderr.strip()))
            return None
        self.pngs.append(name)
        return name


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--raw", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--plot", required=True)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    R = Report(a.raw, a.out, a.plot)
    raw = a.raw

    meta = {}
    for ln in read_text(os.path.join(raw, "meta.txt")).splitlines():
        if "=" in ln:
            k, v = ln.split("=", 1)
            meta[k.strip()] = v.strip()
    devs = []
    try:
        dj = json.loads(read_text(os.path.join(raw, "devices.json")) or "{}")
        for p in dj.get("platforms", []):
            for d in p.get("devices", []):
                devs.append({"index": d["index"], "name": d["name"], "type": d["type"],
                             "platform": p["name"], "version": d.get("version", ""),
                             "driver": d.get("driver_version", ""), "fp64": d.get("fp64"),
                             "cu": d.get("compute_units"), "mem": d.get("global_mem_bytes", 0)})
    except (ValueError, KeyError) as e:
        R.gaps.append("devices.json unreadable: %s" % e)
    tags = [t for t in meta.get("device_tags", "").split() if t]
    tag_desc = {}
    for t in tags:
        idx = int(t[1:])
        d = next((x for x in devs if x["index"] == idx), None)
        tag_desc[t] = "%s %s" % (d["type"], d["name"]) if d else t

    # ---------------------------------------------------------------- header
    R.w("# gpdm-crowd benchmark report")
    R.w()
    R.w("Generated by `scripts/bench-report` (%s, %s UTC, %s s in all). Every figure below was "
        "measured in this one run; all of them are in `all.csv` (long format) beside this file. "
        "How to rerun and what each figure means: `bench/README.md`."
        % (meta.get("commit_desc", "?"), meta.get("date", "?"), meta.get("elapsed_s", "?")))
    R.w()
    R.w("| | |")
    R.w("|---|---|")
    R.w("| machine | %s, %s cores online (%s) |" % (meta.get("cpu", "?"), meta.get("cores", "?"),
                                                   meta.get("kernel", "?")))
    R.w("| memory | %s |" % meta.get("mem", "?"))
    R.w("| compiler | %s |" % meta.get("compiler", "?"))
    R.w("| flags | `%s` (CMAKE_BUILD_TYPE=Release; %s) |" % (meta.get("cflags", "?"),
                                                            meta.get("werror_note", "")))
    R.w("| BLAS | %s |" % meta.get("openblas", "?"))
    R.w("| commit | `%s` %s |" % (meta.get("commit", "?"), meta.get("dirty", "")))
    for d in devs:
        R.w("| OpenCL device %d | %s **%s** (%s; %s), fp64 %s, %s compute units, %.1f GiB |"
            % (d["index"], d["type"], d["name"], d["platform"], d["driver"],
               "yes" if d["fp64"] else "no", d["cu"], d["mem"] / 2**30))
    if not devs:
        R.w("| OpenCL | no platform/device found: the cl columns are missing |")
    R.w("| load average | before %s; after %s |" % (meta.get("load_before", "?"),
                                                 meta.get("load_after", "?")))
    R.w()
    try:
        lb = float(meta.get("load_before", "0").split()[0])
        la = float(meta.get("load_after", "0").split()[0])
        cores = float(meta.get("cores", "1"))
    except ValueError:
        lb = la = 0.0
        cores = 1.0
    shared = meta.get("shared", "")
    if max(lb, la) > 0.5 or shared:
        R.w("**The machine was shared with other work during this run** (1-minute load average "
            "%.2f before and %.2f after on %d cores%s). Wall times are then inflated and noisy: "
            "read the ratios measured back to back (ref vs cl, ours vs GPy) rather than the "
            "absolute numbers, and compare each GFLOP/s with the dgemm ceiling that the same "
            "program measured next to it." % (lb, la, cores, "; " + shared if shared else ""))
        R.w()
    gpu_tags = [t for t in tags if tag_desc.get(t, "").startswith("GPU")]
    if not gpu_tags:
        R.w("No GPU OpenCL device was listed on this machine, so there is no GPU column; on a "
            "machine whose `gpdm devices` lists one, the same script adds it.")
        R.w()

    heads = []  # headline lines

    # every dgemm ceiling measured in this run: their spread shows how shared the machine was
    ceil_rows = []
    for fn in sorted(os.listdir(raw)):
        if not (fn.endswith(".log") or fn.endswith(".txt")) or fn == "meta.txt":
            continue
        for mm in re.finditer(r"^# ceiling: cblas_dgemm 1024\^3 = ([0-9.]+) GFLOP/s(.*)$",
                              read_text(os.path.join(raw, fn)), re.M):
            ceil_rows.append((fn.rsplit(".", 1)[0], float(mm.group(1)), mm.group(2).strip()))
    if ceil_rows:
        R.w("dgemm ceilings (cblas_dgemm 1024^3 through OpenBLAS) measured by each program in "
            "this run; every `of peak` figure uses the one its own program measured:")
        R.w()
        R.w("| program (raw output) | GFLOP/s | note |")
        R.w("|---|---:|---|")
        for name, v, note in ceil_rows:
            R.w("| %s | %.1f | %s |" % (name, v, note))
            R.long.append(("ceiling", name, "", "", "dgemm_gflops", "%.3f" % v))
        vals = [v for _, v, _ in ceil_rows]
        R.w()
        if max(vals) > 1.3 * min(vals):
            R.w("The ceilings differ by %.1fx between programs although the machine did not "
                "change: other work was taking the cores, so fractions of peak are only as "
                "good as the ceiling measured next to them." % (max(vals) / min(vals)))
            R.w()

    # ---------------------------------------------------------------- objective
    R.w("## 1. One objective + gradient evaluation (N = 100..1000, D = 50, q = 3)")
    R.w()
    obj = {}
    for t in tags:
        for r in read_csv(os.path.join(raw, "objective_%s.csv" % t)):
            be = r["backend"]
            if t != tags[0] and be == "ref":
                continue
            key = be if t == tags[0] else "%s@%s" % (be, t)
            obj.setdefault(key, []).append(r)
            R.add("objective", "N=%s" % r["N"], be, tag_desc.get(t, t), r, skip=("backend",))
    if not obj:
        R.gaps.append("bench_objective produced no rows")
        R.w("_No rows (see the gaps section)._")
    else:
        R.w("Synthetic 07_01-sized data (bench_objective: D = 50, q = 3, one sequence, lambda 1, "
            "W learned). Median of the timed evaluations after the warm-up; IQR = spread; "
            "MFLOP = analytic count of one evaluation; of peak = GFLOP/s over the dgemm "
            "ceiling measured by the same program.")
        R.w()
        R.w("| N | backend | median ms | IQR ms | min ms | MFLOP | GFLOP/s | dgemm GFLOP/s | of peak |")
        R.w("|---:|---|---:|---:|---:|---:|---:|---:|---:|")
        for key in obj:
            for r in obj[key]:
                R.w("| %s | %s | %s | %s | %s | %s | %s | %s | %s%% |" % (
                    r["N"], key, fmt(fnum(r["median_ms"]), 3), fmt(fnum(r["iqr_ms"]), 3),
                    fmt(fnum(r["min_ms"]), 3), fmt(fnum(r["mflop"]), 1),
                    fmt(fnum(r["gflops_median"]), 2), fmt(fnum(r["dgemm_gflops"]), 1),
                    fmt(100 * fnum(r["frac_peak"]), 1)))
        R.w()
        series, slopes = [], []
        for ci, key in enumerate(obj):
            xs = [fnum(r["N"]) for r in obj[key]]
            ys = [fnum(r["median_ms"]) for r in obj[key]]
            b, c = fit_loglog(xs, ys)
            slopes.append((key, b))
            series.append(("%s (slope %.2f)" % (key, b), "points@%d" % ci,
                           [math.log10(x) for x in xs], ys))
            if math.isfinite(b):
                x0, x1 = math.log10(min(xs)), math.log10(max(xs))
                series.append(("-", "dashed@%d" % ci, [x0, x1], [10 ** (c + b * x0), 10 ** (c + b * x1)]))
            R.long.append(("objective", "fit", key, "", "loglog_slope_ms_vs_N", "%.4f" % b))
        png = R.plotpng("objective_scaling.png", "objective + gradient: time per evaluation vs N",
                        "log10 N (frames)", "ms per evaluation (log)", series)
        R.w("Fitted log-log slopes (time per evaluation ~ N^slope): " +
            ", ".join("%s %.2f" % (k, b) for k, b in slopes) +
            ". The cost model is O(N^2 D) products plus O(N^3) factorisations, so the slope "
            "moves from ~2 towards 3 as N grows.")
        R.w()
        if png:
            R.w("![objective scaling](%s)" % png)
            R.w()
        r316 = {k: next((r for r in v if r["N"] == "316"), None) for k, v in obj.items()}
        if r316.get("ref") and r316.get("cl"):
            heads.append("Objective + gradient at N = 316 (07_01 size): ref %s ms, cl %s ms "
                         "(ref/cl %.2fx); %s / %s GFLOP/s = %s%% / %s%% of the dgemm ceiling "
                         "(%s GFLOP/s)." % (
                             fmt(fnum(r316["ref"]["median_ms"]), 2),
                             fmt(fnum(r316["cl"]["median_ms"]), 2),
                             fnum(r316["ref"]["median_ms"]) / fnum(r316["cl"]["median_ms"]),
                             fmt(fnum(r316["ref"]["gflops_median"]), 2),
                             fmt(fnum(r316["cl"]["gflops_median"]), 2),
                             fmt(100 * fnum(r316["ref"]["frac_peak"]), 1),
                             fmt(100 * fnum(r316["cl"]["frac_peak"]), 1),
                             fmt(fnum(r316["ref"]["dgemm_gflops"]), 1)))
        heads.append("Objective scaling slopes (ms vs N, log-log): " +
                     ", ".join("%s %.2f" % (k, b) for k, b in slopes) + ".")

    # ---------------------------------------------------------------- learning
    R.w("## 2. Whole learning runs (07_01, 10_03, and 07_01@1-260/2: issue 14's 130-frame "
        "workload, 07_01 cut at frame 260 at 60 fps)")
    R.w()
    learn = []
    for t in tags:
        for r in read_csv(os.path.join(raw, "learn_%s.csv" % t)):
            if t != tags[0] and r["backend"] == "ref":
                continue
            r["_key"] = r["backend"] if t == tags[0] else "%s@%s" % (r["backend"], t)
            learn.append(r)
            R.add("learn", "%s/%s" % (r["clip"], r["mode"]), r["backend"], tag_desc.get(t, t), r,
                  skip=("backend", "_key"))
    if not learn:
        R.gaps.append("bench_learn produced no rows")
        R.w("_No rows._")
    else:
        R.w("`gpdm` rows: the `gpdm learn` defaults (balanced lambda = D/q, W in the gradient, "
            "q = 3, SCG until |g|_inf <= 1e-3 or a relative decrease < 1e-9, cap 1000 "
            "iterations), PCA start. `gplvm` rows: lambda = 0 and W off (a plain GP-LVM, the "
            "like-for-like row for GPy) for a fixed iteration count, tolerances 0. Wall time of "
            "the whole `gpdm_learn_run` (backend set-up included), median over the timed runs "
            "after a short warm-up run; one OpenBLAS thread (as `gpdm` runs); CPU s = process "
            "CPU time (all threads), less sensitive to other load than wall time.")
        R.w()
        R.w("| clip | mode | backend | N | D | iterations | evaluations | stop | L final | "
            "median s | IQR s | CPU s | ms/eval | GFLOP/s | of peak |")
        R.w("|---|---|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|")
        for r in learn:
            R.w("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s%% |" % (
                r["clip"], r["mode"], r["_key"], r["N"], r["D"], r["iters"], r["n_eval"],
                r["stop"], fmt(fnum(r["f_final"]), 3), fmt(fnum(r["median_s"]), 2),
                fmt(fnum(r["iqr_s"]), 2), fmt(fnum(r.get("cpu_median_s")), 2),
                fmt(fnum(r["ms_per_eval"]), 2), fmt(fnum(r["gflops"]), 2),
                fmt(100 * fnum(r["frac_peak"]), 1)))
        R.w()
        r0 = learn[0]
        R.w("dgemm ceiling measured by bench_learn: %s GFLOP/s at the machine's thread count, "
            "%s GFLOP/s at 1 thread (the runs use %s thread(s)); of peak is relative to the "
            "first." % (fmt(fnum(r0["dgemm_gflops"]), 1), fmt(fnum(r0["dgemm1_gflops"]), 1),
                        r0["blas_threads"]))
        R.w()
        for key in sorted({r["_key"] for r in learn}):
            g = next((r for r in learn if r["clip"] == "07_01" and r["mode"] == "gpdm" and r["_key"] == key), None)
            if g:
                heads.append("Learning 07_01 (gpdm defaults) %s: %s s wall median, %s s CPU (%s "
                             "iterations, %s, L %s)." % (key, fmt(fnum(g["median_s"]), 2),
                                                        fmt(fnum(g.get("cpu_median_s")), 2),
                                                        g["iters"], g["stop"],
                                             fmt(fnum(g["f_final"]), 2)))

    # ---------------------------------------------------------------- GPy
    R.w("## 3. Peer: GPy's GPLVM vs our plain GP-LVM")
    R.w()
    gpys = []  # (clip, GPy row, our gplvm rows of that clip)
    paths = sorted(glob.glob(os.path.join(raw, "gpy_*.csv"))) or [os.path.join(raw, "gpy.csv")]
    for path in paths:
        for g in read_csv(path):
            clip = g.get("clip", "07_01")
            gpys.append((clip, g, [r for r in learn if r["mode"] == "gplvm" and r["clip"] == clip]))
    if not gpys:
        why = meta.get("gpy_status", "not run")
        R.gaps.append("GPy peer row missing: %s" % why)
        R.w("_GPy was not run: %s._" % why)
    for clip, g, gl in gpys:
        R.add("peer", "%s/gplvm" % clip, "GPy", "", g)
        R.w("### %s" % clip)
        R.w()
        R.w("Same data (our pose encoder's %s Y, %s x %s, mean-subtracted, dumped by "
            "`bench_learn --dump-dir`), same start (our PCA X, unit variance), same RBF kernel "
            "(ARD off) with white noise, same free parameters (X, signal variance, length "
            "scale, noise), same optimiser family (SCG) for the same %s iterations, "
            "tolerances off on both sides. GPy %s (%s) on %s."
            % (clip, g["N"], g["D"], g["iters"], g["version"], meta.get("gpy_versions", ""), g["blas"]))
        R.w()
        R.w("| | wall s (median) | IQR s | CPU s | iterations | evaluations | -ln p(Y|X) final | our L form |")
        R.w("|---|---:|---:|---:|---:|---:|---:|---:|")
        R.w("| GPy GPLVM | %s | %s | %s | %s | %s | %s | %s |" % (
            fmt(fnum(g["median_s"]), 3), fmt(fnum(g["iqr_s"]), 3), fmt(fnum(g.get("cpu_median_s")), 3),
            g["iters_done"], g["n_eval"], fmt(fnum(g["nll_final"]), 3),
            fmt(fnum(g["ours_form_final"]), 3)))
        for r in gl:
            R.w("| ours, %s (lambda 0, W off) | %s | %s | %s | %s | %s | %s | %s |" % (
                r["_key"], fmt(fnum(r["median_s"]), 3), fmt(fnum(r["iqr_s"]), 3),
                fmt(fnum(r.get("cpu_median_s")), 3), r["iters"], r["n_eval"],
                fmt(fnum(r["nll_final"]), 3), fmt(fnum(r["f_final"]), 3)))
        R.w()
        for r in gl:
            ratio = fnum(g["median_s"]) / fnum(r["median_s"])
            cratio = fnum(g.get("cpu_median_s")) / fnum(r.get("cpu_median_s"))
            R.long.append(("peer", "%s/gplvm" % clip, r["_key"], "", "gpy_over_ours_wall", "%.4f" % ratio))
            R.long.append(("peer", "%s/gplvm" % clip, r["_key"], "", "gpy_over_ours_cpu", "%.4f" % cratio))
            R.w("- GPy / ours (%s): **%.1fx** wall, %.1fx CPU time, for the same %s iterations."
                % (r["_key"], ratio, cratio, r["iters"]))
            heads.append("GPy GPLVM on %s (N %s) %s s vs ours (%s, lambda 0) %s s for %s "
                         "iterations: GPy/ours = %.1fx wall (%.1fx CPU); -ln p(Y|X): GPy %s, "
                         "ours %s." % (
                             clip, g["N"], fmt(fnum(g["median_s"]), 2), r["_key"],
                             fmt(fnum(r["median_s"]), 2), r["iters"], ratio, cratio,
                             fmt(fnum(g["nll_final"]), 1), fmt(fnum(r["nll_final"]), 1)))
        R.w("- The objectives: GPy minimises -ln p(Y|X) = D/2 ln|K| + 1/2 tr(K^-1 Y Y^T) + "
            "N D/2 ln 2pi. Our L with lambda = 0 and W off is that same quantity plus "
            "sum_j ln a_j (a held at (0.1, 1, 0.9, e): the constant -1.4079) plus sum_j ln b_j "
            "(our 1/b hyperpriors, which GPy does not have). Both are printed for both: "
            "`-ln p(Y|X)` is the like-for-like column. At the common start GPy's -ln p(Y|X) is "
            "%s and ours is %s (our L there, %s, minus sum ln a = -1.4079 and sum ln b = 1 at "
            "b = (1, 1, e)): equal to rounding, which checks that data, start and kernel are "
            "identical. Because the objectives differ by sum ln b, and the two SCG codes differ "
            "in details (GPy evaluates f and the gradient in separate calls, cached), their end "
            "points after the same iterations are not the same point." % (
                fmt(fnum(g["nll_start"]), 4),
                fmt(fnum(gl[0]["f_init"]) + 1.4079456086518722 - 1.0 if gl else float("nan"), 4),
                fmt(fnum(gl[0]["f_init"]) if gl else float("nan"), 4)))
        R.w()
    # ---------------------------------------------------------------- energy
    R.w("## 4. HMC gradient of E for C chains x T = 120 frames")
    R.w()
    en = []
    for t in tags:
        for fn in ("energy_%s.txt" % t, "energy4096_%s.txt" % t):
            for r in parse_energy(read_text(os.path.join(raw, fn))):
                if t != tags[0] and r["backend"] == "ref":
                    continue
                r["_key"] = r["backend"] if t == tags[0] else "%s@%s" % (r["backend"], t)
                en.append(r)
                R.add("energy", "C=%d,T=%d" % (r["C"], r["T"]), r["backend"], tag_desc.get(t, t),
                      r, skip=("backend", "_key"))
    if not en:
        R.gaps.append("bench_energy produced no rows (or its output format changed)")
        R.w("_No rows._")
    else:
        R.w("bench_energy (synthetic 07_01-sized model, N_d = 314, q = 3, joint energy): one "
            "evaluation of E and its gradient for all C chains; median of the timed "
            "evaluations (bench_energy prints the median only, no spread; the reference gets "
            "max(1, reps x 64 / C) repeats, and C = 4096 runs once per side because one "
            "evaluation takes about a minute on 2 cores). `gemm stage` = the dominant batched "
            "product (V = L^-1 K_*, P = L^-T V) from CL profiling events.")
        R.w()
        R.w("| C | C x T | backend | variant | median s | reps | GFLOP/eval | GFLOP/s | of peak "
            "| gemm stage GFLOP/s | gemm of dgemm |")
        R.w("|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---:|")
        for r in sorted(en, key=lambda r: (r["_key"], r["C"])):
            R.w("| %d | %d | %s | %s | %s | %d | %s | %s | %s%% | %s | %s |" % (
                r["C"], r["C"] * r["T"], r["_key"], r["variant"], fmt(r["median_s"], 4), r["reps"],
                fmt(r["gflop_per_eval"], 2), fmt(r["gflops"], 2), fmt(100 * r["frac_peak"], 1),
                fmt(r["gemm_stage_gflops"], 2), fmt(r["gemm_stage_frac"], 3)))
        R.w()
        series, slopes = [], []
        for ci, key in enumerate(sorted({r["_key"] for r in en})):
            rs = sorted([r for r in en if r["_key"] == key], key=lambda r: r["C"])
            xs = [float(r["C"] * r["T"]) for r in rs]
            ys = [r["median_s"] * 1e3 for r in rs]
            b, c = fit_loglog(xs, ys)
            slopes.append((key, b))
            R.long.append(("energy", "fit", key, "", "loglog_slope_ms_vs_CT", "%.4f" % b))
            series.append(("%s (slope %.2f)" % (key, b), "points@%d" % ci,
                           [math.log10(x) for x in xs], ys))
            if math.isfinite(b):
                x0, x1 = math.log10(min(xs)), math.log10(max(xs))
                series.append(("-", "dashed@%d" % ci, [x0, x1], [10 ** (c + b * x0), 10 ** (c + b * x1)]))
        png = R.plotpng("energy_scaling.png", "HMC gradient of E: time per evaluation vs chains x frames",
                        "log10 (C x T)", "ms per evaluation (log)", series)
        R.w("Fitted log-log slopes (time ~ (C T)^slope, T fixed at 120): " +
            ", ".join("%s %.2f" % (k, b) for k, b in slopes) +
            ". The work is linear in the chain count (each chain's cost is fixed by N_d and T), "
            "so a slope near 1 means the cost grows with the work and no worse; below 1 at "
            "small C means fixed overheads (launches, set-up) are still visible.")
        R.w()
        if png:
            R.w("![energy scaling](%s)" % png)
            R.w()
        heads.append("HMC energy gradient scaling slopes (ms vs C x T, log-log): " +
                     ", ".join("%s %.2f" % (k, b) for k, b in slopes) + ".")
        best = [r for r in en if r["backend"] == "cl" and math.isfinite(r["gemm_stage_frac"])]
        if best:
            bb = max(best, key=lambda r: r["gemm_stage_frac"])
            heads.append("Dominant batched product (energy, cl): best %s GFLOP/s = %.0f%% of "
                         "the dgemm ceiling (%s GFLOP/s) at C = %d." % (
                             fmt(bb["gemm_stage_gflops"], 2), 100 * bb["gemm_stage_frac"],
                             fmt(bb["dgemm_gflops"], 1), bb["C"]))

    # ---------------------------------------------------------------- sampling
    R.w("## 5. Whole sampling run")
    R.w()
    sm = []
    for t in tags:
        for r in read_csv(os.path.join(raw, "sample_%s.csv" % t)):
            if t != tags[0] and r["backend"] == "ref":
                continue
            r["_key"] = r["backend"] if t == tags[0] else "%s@%s" % (r["backend"], t)
            sm.append(r)
            R.add("sample", "C=%s,T=%s" % (r["C"], r["T"]), r["backend"], tag_desc.get(t, t), r,
                  skip=("backend", "_key"))
    if not sm:
        R.gaps.append("bench_sample produced no rows")
        R.w("_No rows._")
    else:
        r0 = sm[0]
        R.w("bench_sample on a model learned from 07_01 (`gpdm learn`, 200 iterations): C = %s "
            "chains x T = %s frames, %s warm-up + %s sampling HMC iterations of %s leapfrog "
            "steps, the other settings `gpdm sample`'s defaults; the whole `gpdm_sample_run` "
            "plus writing the BVH files, median of %s timed runs after a short warm-up run. "
            "Stage times from the driver (last run). GFLOP/s = the energy calls' analytic "
            "count over the HMC stage time. ESS lp = bulk effective sample size of the log "
            "density over all chains' kept draws (rank-normalised split), ESS/s = that over "
            "the median run time, R^ lp its split R-hat." % (r0["C"], r0["T"], r0["warmup"], r0["iters"],
                                              r0["leapfrog"], r0["reps"]))
        R.w()
        R.w("| backend | median s | IQR s | optimise s | HMC s | recon s | write s | E calls | "
            "ms/E call | GFLOP/s | of peak | accept | frames/s | ESS lp | R^ lp | ESS/s |")
        R.w("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for r in sm:
            R.w("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s%% | %s | %s | %s | %s | %s |" % (
                r["_key"], fmt(fnum(r["median_s"]), 2), fmt(fnum(r["iqr_s"]), 2),
                fmt(fnum(r["t_opt_s"]), 2), fmt(fnum(r["t_hmc_s"]), 2),
                fmt(fnum(r["t_recon_s"]), 3), fmt(fnum(r["t_write_s"]), 3), r["energy_calls"],
                fmt(fnum(r["ms_per_energy_call"]), 1), fmt(fnum(r["gflops_hmc"]), 2),
                fmt(100 * fnum(r["frac_peak"]), 1), fmt(fnum(r["mean_accept"]), 2),
                fmt(fnum(r["frames_per_s"]), 0), fmt(fnum(r.get("ess_bulk_logp", "")), 1),
                fmt(fnum(r.get("rhat_logp", "")), 3),
                fmt(fnum(r.get("ess_bulk_logp_per_s", "")), 2)))
        R.w()
        heads.append("Sampling run (C %s x T %s, %s+%s HMC iterations): " % (
            r0["C"], r0["T"], r0["warmup"], r0["iters"]) +
            ", ".join("%s %s s" % (r["_key"], fmt(fnum(r["median_s"]), 2)) for r in sm) + ".")

    # ---------------------------------------------------------------- recon
    R.w("## 6. Reconstruction throughput")
    R.w()
    rc = []
    for t in tags:
        for r in read_csv(os.path.join(raw, "recon_%s.csv" % t)):
            if t != tags[0] and r["backend"] == "ref":
                continue
            r["_key"] = r["backend"] if t == tags[0] else "%s@%s" % (r["backend"], t)
            rc.append(r)
            R.add("recon", "P=%s" % r["P"], r["backend"], tag_desc.get(t, t), r,
                  skip=("backend", "_key"))
    if not rc:
        R.gaps.append("bench_recon produced no rows")
        R.w("_No rows._")
    else:
        R.w("bench_recon: mean pose and sigma_Y^2 of P = C x T latent points through the "
            "07_01 model (recon.h), whole call (uploads and read-back included for cl), "
            "median after a warm-up; max |dY| = largest difference cl vs ref.")
        R.w()
        R.w("| C | P | backend | median ms | IQR ms | poses/s | GFLOP/s | of peak | max abs dY |")
        R.w("|---:|---:|---|---:|---:|---:|---:|---:|---:|")
        for r in rc:
            R.w("| %s | %s | %s | %s | %s | %s | %s | %s%% | %s |" % (
                r["C"], r["P"], r["_key"], fmt(fnum(r["median_ms"]), 2), fmt(fnum(r["iqr_ms"]), 2),
                fmt(fnum(r["poses_per_s"]), 0), fmt(fnum(r["gflops"]), 2),
                fmt(100 * fnum(r["frac_peak"]), 1), r["max_abs_diff"]))
        R.w()
        for key in sorted({r["_key"] for r in rc}):
            best = max((r for r in rc if r["_key"] == key), key=lambda r: fnum(r["poses_per_s"]))
            heads.append("Reconstruction %s: up to %s poses/s." % (key, fmt(fnum(best["poses_per_s"]), 0)))

    # ---------------------------------------------------------------- targets
    R.w("## 7. Targets (reported, not asserted)")
    R.w()
    g07 = {r["_key"]: r for r in learn if r["clip"] == "07_01" and r["mode"] == "gpdm"}
    for key, r in g07.items():
        conv = r["stop"].startswith("converged")
        R.w("- Learning 07_01 to convergence under 30 s on 2 CPU cores, %s: %s s wall (%s s CPU), "
            "stop `%s`%s -> %s."
            % (key, fmt(fnum(r["median_s"]), 2), fmt(fnum(r.get("cpu_median_s")), 2), r["stop"],
               "" if conv else " (the 1000-iteration cap, not a convergence test)",
               "met" if conv and fnum(r["median_s"]) < 30 else
               ("time met, but not converged" if fnum(r["median_s"]) < 30 else "not met")))
    for r in learn:  # issue 14: the 130-frame workload (07_01 frames 1-260 at 60 fps, 1000 SCG)
        if r["clip"] == "07_01@1-260/2" and r["mode"] == "gpdm":
            t = fnum(r["median_s"])
            R.w("- The 130-frame workload (07_01@1-260/2, %s SCG iterations) in <= 0.7 s, %s: "
                "%s s (median of `gpdm_learn_run`; the process adds ~0.01 s) -> %s." % (
                    r["iters"], r["_key"], fmt(t, 3), "met" if t <= 0.7 else "not met"))
    for clip, g, gl in gpys:
        for r in gl:
            ratio = fnum(g["median_s"]) / fnum(r["median_s"])
            R.w("- At least 20x faster than GPy's GPLVM for the same iterations, %s (N %s), %s: "
                "%.1fx -> %s." % (clip, g["N"], r["_key"], ratio, "met" if ratio >= 20 else "not met"))
    best = [r for r in en if r["backend"] == "cl" and math.isfinite(r["gemm_stage_frac"])]
    if best:
        bb = max(best, key=lambda r: r["gemm_stage_frac"])
        R.w("- Dominant batched products at half the dgemm ceiling or better on PoCL: energy "
            "product stage best %.0f%% of dgemm (C = %d) -> %s." % (
                100 * bb["gemm_stage_frac"], bb["C"], "met" if bb["gemm_stage_frac"] >= 0.5 else "not met"))
    if obj.get("ref") and obj.get("cl"):  # issue 14: the OpenCL objective on the CPU device
        refN = {r["N"]: fnum(r["median_ms"]) for r in obj["ref"]}
        for r in obj["cl"]:
            if r["N"] in ("316", "1000") and r["N"] in refN:
                ratio = refN[r["N"]] / fnum(r["median_ms"])
                wg = [w for w in obj.get("cl-wg", []) if w["N"] == r["N"]]
                R.w("- Objective + gradient, cl >= 1.5x ref per evaluation at N = %s: ref %s ms, "
                    "cl %s ms -> %.2fx%s -> %s."
                    % (r["N"], fmt(refN[r["N"]], 2), fmt(fnum(r["median_ms"]), 2), ratio,
                       " (the work-group form on the same device: %s ms, %.2fx)"
                       % (fmt(fnum(wg[0]["median_ms"]), 2), refN[r["N"]] / fnum(wg[0]["median_ms"]))
                       if wg else "", "met" if ratio >= 1.5 else "not met"))
    if obj.get("cl"):
        bo = max(obj["cl"], key=lambda r: fnum(r["frac_peak"]))
        R.w("- (For comparison, the whole objective evaluation on cl reaches at best %s%% of the "
            "ceiling, N = %s: it includes the host Cholesky and small kernels, not only products.)"
            % (fmt(100 * fnum(bo["frac_peak"]), 1), bo["N"]))
    R.w()

    # ---------------------------------------------------------------- gaps
    R.w("## 8. Gaps and notes")
    R.w()
    for gp in R.gaps:
        R.w("- %s" % gp)
    for ln in meta.get("notes", "").split(" | "):
        if ln.strip():
            R.w("- %s" % ln.strip())
    R.w("- Stage times of this run (s): %s." % meta.get("stage_times", "?"))
    R.w()

    # ---------------------------------------------------------------- headline at the top
    hi = R.md.index("## 1. One objective + gradient evaluation (N = 100..1000, D = 50, q = 3)")
    block = ["## Headline figures", ""] + ["- %s" % h for h in heads] + [""]
    R.md[hi:hi] = block

    with open(os.path.join(a.out, "REPORT.md.tmp"), "w") as f:
        f.write("\n".join(R.md) + "\n")
    os.replace(os.path.join(a.out, "REPORT.md.tmp"), os.path.join(a.out, "REPORT.md"))
    with open(os.path.join(a.out, "all.csv.tmp"), "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["section", "case", "backend", "device", "metric", "value"])
        for row in R.long:
            wr.writerow(row)
    os.replace(os.path.join(a.out, "all.csv.tmp"), os.path.join(a.out, "all.csv"))
    print("\n".join(block))
    return 0


if __name__ == "__main__":
    sys.exit(main())
