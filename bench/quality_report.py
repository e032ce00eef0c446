#!/usr/bin/python3
"""quality_report.py: the report of scripts/quality-bench (issue 12's motion-quality
benchmark): reads the work folder (meta.txt, runs.tsv, commands.log, every run's gpdm
quality JSON and crowd.json, GenMM's summaries) and writes OUT/QUALITY.md, OUT/quality.csv
(every figure) and OUT/quality_*.png (matplotlib when it imports, else the project's
bench_plot given by --bench-plot).

  quality_report.py --work /tmp/quality-bench --out bench/report [--bench-plot BUILD/bench/bench_plot]

It also computes each clip's CYCLE-TO-CYCLE distance (the pairwise goal's reference) from
the clip's 60 fps BVH (our converter, every 2nd frame) with the definitions of
crowd/quality.h: FK joint positions in metres, the measured joints (no joint that coincides
with its parent or an earlier sibling), root-relative, the root heading removed. For a lag
L, d1(L) = RMS distance between the first second (frames 0..59) and frames L..L+59;
L* = the lowest d1 after its first local maximum (one cycle later). The clip counts as
cyclic when d1(L*) <= 0.25 x that maximum and L* is not at the end of the range; its
cycle distance is then dw = the RMS distance between the clip and itself L frames later
over all their common frames (min over L* +-2; 2.19 cm on 07_01, the issue's 2.2 cm), and
d1(L*) is given too (1.86 cm on 07_01). Non-cyclic clips get "-".
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys

sys.dont_write_bytecode = True  # no bench/__pycache__ from importing peer_genmm
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

NAN = float("nan")
WALK_NEAREST_CM = 3.0
RATIO_MAX = 1.2
COVERAGE_MIN = 90.0
HALF_GENMM_CLIPS = ("07_01", "10_03")


def isnum(x):
    return isinstance(x, (int, float)) and not (isinstance(x, float) and math.isnan(x))


def f(x, nd=2):
    if not isnum(x):
        return "-"
    if abs(x) >= 100:
        return "%.0f" % x
    return ("%%.%df" % nd) % x


def load_json(p):
    try:
        with open(p) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def read_meta(work):
    m = {}
    try:
        with open(os.path.join(work, "meta.txt")) as fh:
            for ln in fh:
                if "=" in ln:
                    k, v = ln.rstrip("\n").split("=", 1)
                    m[k] = v
    except OSError:
        pass
    return m


# ---------------------------------------------------------------------------------------
# cycle-to-cycle distance

def cycle_distance(bvh_path, unit_m):
    try:
        import numpy as np
        from peer_genmm import read_bvh, fk
    except ImportError as e:
        return dict(note="numpy missing: %s" % e)
    if not os.path.exists(bvh_path):
        return dict(note="no %s" % bvh_path)
    b = read_bvh(bvh_path)
    pos, rot = fk(b)
    keep = []
    for k, j in enumerate(b.joints):
        if j["parent"] < 0:
            keep.append(k)
            continue
        if np.allclose(j["offset"], 0):
            continue
        if any(b.joints[i]["parent"] == j["parent"] and np.allclose(b.joints[i]["offset"], j["offset"])
               for i in keep):
            continue
        keep.append(k)
    fwd = rot[:, 0] @ np.array([0.0, 0.0, 1.0])
    h = np.arctan2(fwd[:, 0], fwd[:, 2])
    rel = pos[:, keep[1:]] - pos[:, [0]]
    c, s = np.cos(-h), np.sin(-h)
    R = np.zeros((len(h), 3, 3))
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1, -s, c
    r = np.einsum("tij,tkj->tki", R, rel) * unit_m * 100.0  # cm
    n = len(r)
    fps = 1.0 / b.frame_time
    W = int(round(fps))

    def dist(a, bb):
        return float(np.sqrt(np.mean(np.sum((a - bb) ** 2, -1))))

    if n < W + 3:
        return dict(cyclic=False, note="clip shorter than 1 s + 3 frames", joints=len(keep))
    d1 = [dist(r[:W], r[L:L + W]) for L in range(0, n - W + 1)]
    Lmax = next((L for L in range(1, len(d1) - 1) if d1[L] >= d1[L - 1] and d1[L] >= d1[L + 1]), None)
    out = dict(joints=len(keep), fps=fps, frames=n, window=W)
    if Lmax is None:
        out.update(cyclic=False, note="no local maximum of d1 within the clip")
        return out
    Ls = min(range(Lmax + 1, len(d1)), key=lambda L: d1[L]) if Lmax + 1 < len(d1) else None
    if Ls is None:
        out.update(cyclic=False, note="no lag after the first maximum")
        return out
    interior = Ls < len(d1) - 1
    cyclic = interior and d1[Ls] <= 0.25 * d1[Lmax]
    dw = min((dist(r[:n - L], r[L:]), L) for L in range(max(1, Ls - 2), min(n - W, Ls + 2) + 1))
    out.update(cyclic=bool(cyclic), lag=Ls, lag_s=Ls / fps, d1_cm=d1[Ls], dmax_cm=d1[Lmax],
               dwhole_cm=dw[0], dwhole_lag=dw[1])
    if not cyclic:
        out["note"] = "no return: d1 at its best later lag %.1f cm = %.2f x its first maximum" % (
            d1[Ls], d1[Ls] / d1[Lmax])
    return out


# ---------------------------------------------------------------------------------------
# figures of one run

def figures(q):
    """the quality JSON's overall figures (None -> all NaN)."""
    if not q:
        return dict(jitter=NAN, jitter_train=NAN, jitter_ratio=NAN, skate=NAN, skate_train=NAN,
                    skate_ratio=NAN, nearest=NAN, nearest_max=NAN, pair_mean=NAN, pair_min=NAN,
                    coverage=NAN, windows=NAN, frames=NAN)
    g = lambda d, k: d.get(k, NAN) if isinstance(d, dict) and d.get(k) is not None else NAN
    agents = q.get("per_agent") or []
    return dict(jitter=g(q["jitter"], "agents_mean"), jitter_train=g(q["jitter"], "training"),
                jitter_ratio=g(q["jitter"], "ratio"), skate=g(q["skate"], "agents_mean"),
                skate_train=g(q["skate"], "training"), skate_ratio=g(q["skate"], "ratio"),
                nearest=g(q["nearest"], "mean_cm"), nearest_max=g(q["nearest"], "max_cm"),
                pair_mean=g(q["pairwise"], "mean_cm"), pair_min=g(q["pairwise"], "min_cm"),
                coverage=g(q["coverage"], "percent"), windows=g(q["coverage"], "windows"),
                frames=agents[0]["frames"] if agents else NAN)


def collect(work):
    rows = []
    try:
        with open(os.path.join(work, "runs.tsv")) as fh:
            runs = list(csv.DictReader(fh, delimiter="\t"))
    except OSError:
        runs = []
    for r in runs:
        d, n = r["dir"], int(r["agents"])
        base = dict(system="gpdm-crowd" if r["kind"] == "ours" else "GenMM", config=r["config"],
                    clip=r["clip"], agents=n, flags=r["flags"], rc=int(r["rc"]),
                    wall_s=float(r["wall_s"]), dir=d)
        if r["kind"] == "ours":
            cj = load_json(os.path.join(d, "crowd", "crowd.json")) or {}
            var, smp, tim = cj.get("variety", {}), cj.get("sampling", {}), cj.get("timings", {})
            crowd_s = sum(v for v in tim.values() if isnum(v)) if tim else NAN
            base.update(drifted=var.get("agents_drifted", NAN), redrawn=var.get("agents_redrawn", NAN),
                        drift_max_ls=var.get("latent_drift_ls_max", NAN), tau=smp.get("tau", NAN),
                        crowd_s=crowd_s, sample_s=tim.get("sample_s", NAN),
                        s_per_motion=crowd_s / n if isnum(crowd_s) else NAN,
                        accept=smp.get("mean_accept", NAN))
            for fps in (60, 30):
                rows.append(dict(base, fps=fps, **figures(load_json(os.path.join(d, "q%d.json" % fps)))))
        else:
            gj = load_json(os.path.join(d, "genmm.json")) or {}
            rt = load_json(os.path.join(d, "roundtrip.json"))
            base.update(drifted=NAN, redrawn=NAN, drift_max_ls=NAN, tau=NAN, accept=NAN,
                        crowd_s=NAN, sample_s=NAN,
                        s_per_motion=gj.get("seconds_per_motion", NAN),
                        gen_s_per_motion=gj.get("generate_s_per_motion", NAN),
                        import_s=gj.get("import_s", NAN),
                        fix_raw_vs_fixed=(gj.get("check") or {}).get("raw_vs_fixed_max_diff", NAN),
                        fix_roundtrip=(gj.get("check") or {}).get("roundtrip_max_diff", NAN),
                        roundtrip_nearest_cm=(rt or {}).get("nearest", {}).get("mean_cm", NAN)
                        if rt else NAN, torch=gj.get("torch", ""))
            rows.append(dict(base, fps=30, **figures(load_json(os.path.join(d, "q30.json")))))
    return rows


# ---------------------------------------------------------------------------------------
# goals

def find(rows, system, config, clip, agents, fps):
    for r in rows:
        if (r["system"] == system and r["config"] == config and r["clip"] == clip and
                r["agents"] == agents and r["fps"] == fps):
            return r
    return None


def mark(ok):
    return "n/a" if ok is None else ("pass" if ok else "**FAIL**")


def goals(r, rows, cyc):
    """pass (True) / fail (False) / not applicable (None) per goal for row r."""
    clip = r["clip"]
    gen = find(rows, "GenMM", "GenMM", clip, 8, 30)
    ours30 = r if r["fps"] == 30 else find(rows, r["system"], r["config"], clip, r["agents"], 30)
    g = {}
    g["drift"] = None if not isnum(r.get("drifted")) else r["drifted"] == 0
    if clip.startswith("07_"):
        g["nearest"] = None if not isnum(r["nearest"]) else r["nearest"] <= WALK_NEAREST_CM
    elif r["system"] == "GenMM" or not gen or not ours30 or not isnum(gen["nearest"]):
        g["nearest"] = None
    else:
        g["nearest"] = ours30["nearest"] <= gen["nearest"]
    g["jitter"] = None if not isnum(r["jitter_ratio"]) else r["jitter_ratio"] <= RATIO_MAX
    g["skate"] = None if not isnum(r["skate_ratio"]) else r["skate_ratio"] <= RATIO_MAX
    parts, why = [], []
    c = cyc.get(clip, {})
    if c.get("cyclic") and isnum(r["pair_mean"]):
        parts.append(r["pair_mean"] >= c["dwhole_cm"])
        if not parts[-1]:
            why.append("< cycle %.2f" % c["dwhole_cm"])
    if (clip in HALF_GENMM_CLIPS and r["system"] != "GenMM" and gen and ours30 and
            isnum(gen["pair_mean"]) and isnum(ours30["pair_mean"])):
        parts.append(ours30["pair_mean"] >= 0.5 * gen["pair_mean"])
        if not parts[-1]:
            why.append("30 fps %.2f < GenMM/2 %.2f" % (ours30["pair_mean"], 0.5 * gen["pair_mean"]))
    g["pairwise"] = all(parts) if parts else None
    r["pair_goal_why"] = "; ".join(why)
    g["coverage"] = None if not isnum(r["coverage"]) else r["coverage"] >= COVERAGE_MIN
    return g


GOAL_KEYS = ("drift", "nearest", "jitter", "skate", "pairwise", "coverage")


# ---------------------------------------------------------------------------------------
# plots

def plots(out, rows, clips, configs, bench_plot, notes):
    colour = {}
    for i, c in enumerate(configs):
        colour[(c, 8)] = "C%d" % (2 * i)
        colour[(c, 100)] = "C%d" % (2 * i + 1)
    colour[("GenMM", 8)] = "C2" if len(configs) < 2 else "C4"
    series = []  # (label, system, config, agents)
    for c in configs:
        series.append(("gpdm-crowd %s (8)" % c, "gpdm-crowd", c, 8))
    series.append(("GenMM (8)", "GenMM", "GenMM", 8))
    specs = [
        ("drift", "drifted", "agents flagged by the drift guard (of 8 / 100)", "agents", False, 60,
         [("gpdm-crowd %s (%d)" % (c, n), "gpdm-crowd", c, n) for c in configs for n in (8, 100)]),
        ("nearest", "nearest", "nearest training pose, mean (cm, 30 fps)", "cm", False, 30, series),
        ("jitter", "jitter_ratio", "jitter / source jitter (30 fps; goal <= 1.2)", "ratio", False, 30, series),
        ("skate", "skate_ratio", "foot skate / source skate (30 fps; goal <= 1.2)", "ratio", False, 30, series),
        ("pairwise", "pair_mean", "pairwise distance between motions, mean (cm, 30 fps)", "cm", False, 30, series),
        ("coverage", "coverage", "coverage of the clip's 1/3 s windows (%, 30 fps; goal >= 90)", "%", False, 30, series),
        ("time", "s_per_motion", "seconds per motion (log)", "s", True, 30,
         [("gpdm-crowd %s (%d)" % (c, n), "gpdm-crowd", c, n) for c in configs for n in (8, 100)] +
         [("GenMM (8)", "GenMM", "GenMM", 8)]),
    ]
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        have_mpl = True
    except ImportError:
        have_mpl = False
        if not bench_plot:
            notes.append("no plots: matplotlib does not import and no bench_plot was given")
            return "none"
    made = []
    for name, key, title, ylabel, logy, fps, ser in specs:
        vals = []
        for label, system, config, n in ser:
            v = [(config, n)]
            for clip in clips:
                r = find(rows, system, config, clip, n, fps)
                v.append(r[key] if r and isnum(r.get(key)) else NAN)
            key_, v = v[0], v[1:]
            if any(isnum(x) for x in v):
                vals.append((label, v, key_))
        if not vals:
            continue
        path = os.path.join(out, "quality_%s.png" % name)
        if have_mpl:
            fig, ax = plt.subplots(figsize=(10, 4.2), dpi=100)
            w = 0.8 / len(vals)
            for i, (label, v, ck) in enumerate(vals):
                xs = [k + (i - (len(vals) - 1) / 2) * w for k in range(len(clips))]
                bars = ax.bar(xs, [x if isnum(x) else 0 for x in v], w, label=label,
                              color=colour.get(ck))
                ax.bar_label(bars, labels=[("%.2g" % x) if isnum(x) else "" for x in v],
                             fontsize=6, padding=1)
            if key in ("jitter_ratio", "skate_ratio"):
                ax.axhline(RATIO_MAX, color="k", ls="--", lw=1, label="goal 1.2")
            if key == "coverage":
                ax.axhline(COVERAGE_MIN, color="k", ls="--", lw=1, label="goal 90 %")
            if key == "nearest":
                walks = [k for k, c in enumerate(clips) if c.startswith("07_")]
                if walks:
                    ax.hlines(WALK_NEAREST_CM, min(walks) - 0.45, max(walks) + 0.45, colors="k",
                              linestyles="--", lw=1, label="goal 3 cm (walks)")
            if key == "pair_mean":
                cy = [(k, CYC[c]["dwhole_cm"]) for k, c in enumerate(clips) if CYC.get(c, {}).get("cyclic")]
                for i, (k, v) in enumerate(cy):
                    ax.hlines(v, k - 0.45, k + 0.45, colors="k", linestyles="--", lw=1, zorder=3,
                              label="clip's cycle-to-cycle distance" if i == 0 else None)
            if logy:
                ax.set_yscale("log")
            else:
                top = max([x for _, v, _ in vals for x in v if isnum(x)] + [0.0])
                top = max(top, {"jitter_ratio": RATIO_MAX, "skate_ratio": RATIO_MAX,
                                "coverage": COVERAGE_MIN, "nearest": WALK_NEAREST_CM}.get(key, 0.0))
                ax.set_ylim(0, max(1.0, top * 1.15))
            ax.set_xticks(range(len(clips)))
            ax.set_xticklabels(clips)
            ax.set_ylabel(ylabel)
            ax.set_title(title)
            ax.legend(fontsize=8)
            ax.grid(axis="y", alpha=0.3)
            fig.tight_layout()
            fig.savefig(path)
            plt.close(fig)
            made.append(path)
        else:
            args = [bench_plot, path, "--title", title + " (x: clip " + ", ".join(
                "%d %s" % (k + 1, c) for k, c in enumerate(clips)) + ")", "--xlabel", "clip",
                "--ylabel", ylabel]
            if logy:
                args.append("--logy")
            for i, (label, v, _) in enumerate(vals):
                xs = [k + 1 for k in range(len(clips)) if isnum(v[k])]
                ys = [v[k] for k in range(len(clips)) if isnum(v[k])]
                args += ["--series", "%s;points@%d;%s;%s" % (label, i, ",".join(map(str, xs)),
                                                             ",".join("%.6g" % y for y in ys))]
            rr = subprocess.run(args, capture_output=True, text=True)
            if rr.returncode != 0:
                notes.append("bench_plot %s: %s" % (name, rr.stderr.strip()))
            else:
                made.append(path)
    return ("matplotlib %s" % matplotlib.__version__) if have_mpl else "bench_plot (line/points, x = clip index)"


CYC = {}


# ---------------------------------------------------------------------------------------

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--bench-plot")
    a = ap.parse_args()
    work, out = a.work, a.out
    os.makedirs(out, exist_ok=True)
    meta = read_meta(work)
    rows = collect(work)
    notes = []
    clips = []
    for r in rows:
        if r["clip"] not in clips:
            clips.append(r["clip"])
    main_name = meta.get("main", "defaults|").split("|", 1)
    alt = meta.get("alt", "").split("|", 1) if meta.get("alt") else None
    configs = [main_name[0]] + ([alt[0]] if alt else [])
    flags = {main_name[0]: main_name[1] if len(main_name) > 1 else ""}
    if alt:
        flags[alt[0]] = alt[1]

    # training unit per clip (from the quality JSON) and the cycle distances
    for clip in clips:
        unit = None
        for r in rows:
            if r["clip"] == clip:
                q = load_json(os.path.join(r["dir"], "q60.json" if r["system"] != "GenMM" else "q30.json"))
                if q:
                    unit = q.get("train_unit_m")
                    break
        CYC[clip] = cycle_distance(os.path.join(work, "bvh", clip + "_60.bvh"), unit or 0.0254 / 0.45)

    for r in rows:
        c = CYC.get(r["clip"], {})
        r["cycle_cm"] = c.get("dwhole_cm", NAN) if c.get("cyclic") else NAN
        r["cycle_first_s_cm"] = c.get("d1_cm", NAN) if c.get("cyclic") else NAN
        for k, v in goals(r, rows, CYC).items():
            r["goal_" + k] = "" if v is None else ("pass" if v else "fail")

    # ---- CSV ----
    cols = ["system", "config", "flags", "clip", "agents", "fps", "frames", "rc", "drifted", "redrawn",
            "drift_max_ls", "tau", "accept", "nearest", "nearest_max", "jitter", "jitter_train",
            "jitter_ratio", "skate", "skate_train", "skate_ratio", "pair_mean", "pair_min",
            "cycle_cm", "cycle_first_s_cm", "coverage", "windows", "s_per_motion", "wall_s", "crowd_s",
            "sample_s", "gen_s_per_motion", "import_s", "fix_raw_vs_fixed", "fix_roundtrip",
            "roundtrip_nearest_cm"] + ["goal_" + k for k in GOAL_KEYS]
    units = {"nearest": "nearest_mean_cm", "nearest_max": "nearest_max_cm", "jitter": "jitter_m_s2",
             "jitter_train": "jitter_train_m_s2", "skate": "skate_m_s", "skate_train": "skate_train_m_s",
             "pair_mean": "pair_mean_cm", "pair_min": "pair_min_cm", "coverage": "coverage_pct"}
    tmp = os.path.join(out, "quality.csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([units.get(c, c) for c in cols])
        for r in rows:
            w.writerow(["" if (isinstance(r.get(c), float) and math.isnan(r.get(c))) else
                        ("%.6g" % r[c] if isinstance(r.get(c), float) else r.get(c, "")) for c in cols])
    os.replace(tmp, os.path.join(out, "quality.csv"))

    # ---- plots ----
    for p in os.listdir(out):
        if p.startswith("quality_") and p.endswith(".png"):
            os.remove(os.path.join(out, p))
    plotter = plots(out, rows, clips, configs, a.bench_plot, notes)

    # ---- QUALITY.md ----
    L = []
    P = L.append
    P("# Motion quality: gpdm crowd beside GenMM (issue 12)")
    P("")
    P("Generated by `scripts/quality-bench` (bench/README.md, \"Motion quality\"); measures: "
      "`gpdm quality` (src/host/crowd/quality.h). Every figure is in [`quality.csv`](quality.csv).")
    P("")
    P("- machine: %s, %s cores, %s; %s" % (meta.get("cpu", "?"), meta.get("cores", "?"),
                                        meta.get("mem", "?"), meta.get("kernel", "")))
    P("- commit %s%s; date %s" % (meta.get("commit", "?"),
                                  " (%s)" % meta["dirty"] if meta.get("dirty") else "", meta.get("date", "?")))
    P("- load average (1, 5, 15 min) before %s, after %s - the 2 cores were shared with other "
      "work, so times are indicative" % (meta.get("load_before", "?"), meta.get("load_after", "?")))
    el = meta.get("elapsed_s")
    if el:
        P("- the whole run took %s s (%.1f min)" % (el, float(el) / 60))
    P("- crowd frames: %s; measured at 60 fps (`--subsample 2` of the 120 fps clip) and 30 fps "
      "(`--fps 30`, GenMM's rate)" % meta.get("frames", "?"))
    P("- configurations: " + "; ".join("**%s** (`gpdm crowd` defaults%s)" % (
        c, (" + `%s`" % flags[c]) if flags.get(c) else "") for c in configs))
    P("- peer: %s" % meta.get("peer", "?"))
    P("- plots: %s" % plotter)
    P("")
    P("## Goals (issue 12)")
    P("")
    P("| measure | goal |")
    P("|---|---|")
    P("| drift | no agent flagged by the drift guard (`crowd.json` variety.agents_drifted = 0, after its redraws) |")
    P("| nearest pose | mean <= 3 cm on the walks (07_xx); on the others <= GenMM's (both at 30 fps) |")
    P("| jitter | <= 1.2 x the source clip's (ratio) |")
    P("| foot skate | <= 1.2 x the source clip's (ratio) |")
    P("| pairwise | mean >= the clip's own cycle-to-cycle distance (cyclic clips), and >= half of "
      "GenMM's on 07_01 and 10_03 (at 30 fps) |")
    P("| coverage | >= 90 % of the clip's 1/3 s windows |")
    P("")
    P("`pass` / `**FAIL**` per measure; `n/a` where the goal does not apply (no cycle, no peer "
      "figure). Ours are 8 agents with `--seed 1` unless the agents column says 100; GenMM 8 "
      "motions, seeds 1-8.")
    P("")

    # summary
    P("## Summary")
    P("")
    P("| configuration | agents | " + " | ".join(GOAL_KEYS) + " |")
    P("|---|---|" + "---|" * len(GOAL_KEYS))
    for c in configs:
        for n in (8, 100):
            rs = [r for r in rows if r["system"] == "gpdm-crowd" and r["config"] == c and r["agents"] == n
                  and r["fps"] == 60]
            if not rs:
                continue
            cells = []
            for k in GOAL_KEYS:
                app = [r for r in rs if r["goal_" + k]]
                ok = [r for r in app if r["goal_" + k] == "pass"]
                cells.append("%d / %d" % (len(ok), len(app)) if app else "n/a")
            P("| %s | %d | %s |" % (c, n, " | ".join(cells)))
    P("")
    P("(clips passing / clips where the goal applies, 60 fps figures; the GenMM-relative parts at 30 fps)")
    P("")

    def table60(c):
        P("| clip | agents | drift: flagged (redrawn) | | nearest cm | | jitter ratio | | skate ratio "
          "| | pairwise mean / min cm | cycle cm | | coverage % | | s / motion | tau |")
        P("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for clip in clips:
            for n in (8, 100):
                r = find(rows, "gpdm-crowd", c, clip, n, 60)
                if not r:
                    continue
                if r["rc"] != 0 and not isnum(r["nearest"]):
                    P("| %s | %d | run failed (rc %d) |%s" % (clip, n, r["rc"], " |" * 14))
                    continue
                P("| %s | %d | %s (%s) | %s | %s | %s | %s | %s | %s | %s | %s / %s | %s | %s | %s | %s | %s | %s |" % (
                    clip, n, f(r["drifted"], 0), f(r["redrawn"], 0), mark_s(r["goal_drift"]),
                    f(r["nearest"]), mark_s(r["goal_nearest"]), f(r["jitter_ratio"]),
                    mark_s(r["goal_jitter"]), f(r["skate_ratio"]), mark_s(r["goal_skate"]),
                    f(r["pair_mean"]), f(r["pair_min"]), f(r["cycle_cm"]), mark_why(r),
                    f(r["coverage"], 1), mark_s(r["goal_coverage"]), f(r["s_per_motion"]),
                    f(r["tau"], 0)))
        P("")

    for c in configs:
        P("## %s at 60 fps%s" % (c, (": `gpdm crowd` defaults + `%s`" % flags[c]) if flags.get(c)
                                 else ": `gpdm crowd` at its defaults"))
        P("")
        table60(c)
    P("Nearest on the non-walks and the GenMM half of the pairwise goal are judged on the 30 fps "
      "figures (next table). s / motion = the crowd's own wall time (crowd.json timings: sampling, "
      "placement, scene, writing) / agents.")
    P("")

    multi_section(P, out, work, rows, configs[0], meta, notes)

    P("## 30 fps: ours beside GenMM")
    P("")
    P("| clip | system | drift | | nearest cm | | jitter ratio | | skate ratio | | pairwise mean / min cm "
      "| | coverage % | | s / motion |")
    P("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for clip in clips:
        sel = [(c, find(rows, "gpdm-crowd", c, clip, 8, 30)) for c in configs]
        sel.append(("GenMM", find(rows, "GenMM", "GenMM", clip, 8, 30)))
        for name, r in sel:
            if not r:
                P("| %s | %s | - | | - | | - | | - | | - | | - | | - |" % (clip, name))
                continue
            P("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s / %s | %s | %s | %s | %s |" % (
                clip, name, f(r.get("drifted"), 0), mark_s(r["goal_drift"]), f(r["nearest"]),
                mark_s(r["goal_nearest"]), f(r["jitter_ratio"]), mark_s(r["goal_jitter"]),
                f(r["skate_ratio"]), mark_s(r["goal_skate"]), f(r["pair_mean"]), f(r["pair_min"]),
                mark_why(r), f(r["coverage"], 1), mark_s(r["goal_coverage"]),
                f(r["s_per_motion"], 3)))
    P("")
    P("GenMM rows are judged on the absolute goals only (its drift is not defined). GenMM's s / motion: "
      "load the BVH + build the loss + generate + write, one process, imports excluded, one torch "
      "thread (generation alone in quality.csv, gen_s_per_motion).")
    P("")

    P("## The clips")
    P("")
    P("| clip | frames (120 fps) | crowd frames (60 fps) | GenMM frames (30 fps) "
      "| source jitter m/s^2 (60 / 30 fps) | source skate m/s (60 / 30 fps) "
      "| cycle: lag s | cycle-to-cycle cm (whole overlap / first second) |")
    P("|---|---|---|---|---|---|---|---|")
    for clip in clips:
        r60 = next((r for r in rows if r["clip"] == clip and r["fps"] == 60), None)
        r30 = next((r for r in rows if r["clip"] == clip and r["fps"] == 30), None)
        c = CYC.get(clip, {})
        q = load_json(os.path.join(r60["dir"], "q60.json")) if r60 else None
        cyc = ("%.2f" % c["lag_s"]) if c.get("cyclic") else "-"
        cd = ("%.2f / %.2f" % (c["dwhole_cm"], c["d1_cm"])) if c.get("cyclic") else \
            "- (%s)" % c.get("note", "not cyclic")
        ours8 = find(rows, "gpdm-crowd", configs[0], clip, 8, 60)
        gen8 = find(rows, "GenMM", "GenMM", clip, 8, 30)
        P("| %s | %s | %s | %s | %s / %s | %s / %s | %s | %s |" % (
            clip, q.get("train_frames", "-") if q else "-",
            f(ours8["frames"], 0) if ours8 else "-", f(gen8["frames"], 0) if gen8 else "-",
            f(r60 and r60["jitter_train"], 1),
            f(r30 and r30["jitter_train"], 1), f(r60 and r60["skate_train"], 3),
            f(r30 and r30["skate_train"], 3), cyc, cd))
    P("")
    P("Cycle-to-cycle distance (bench/quality_report.py): the clip at 60 fps, root-relative poses "
      "of quality.h; the lag L* minimises the distance between the first second and the second "
      "L frames later, after its first maximum; cyclic when that minimum is <= 1/4 of the maximum. "
      "The goal uses the distance over the whole overlap at L* (+-2 frames), which reproduces the "
      "issue's 2.2 cm on 07_01; the first-second figure is given beside it.")
    P("")

    pngs = sorted(p for p in os.listdir(out) if p.startswith("quality_") and p.endswith(".png"))
    if pngs:
        P("## Plots")
        P("")
        for p in pngs:
            P("![%s](%s)" % (p, p))
        P("")

    gm = [r for r in rows if r["system"] == "GenMM"]
    if gm:
        P("## GenMM output fix-up check")
        P("")
        P("GenMM writes XYZ rotation channels, zero End Site offsets and Frame Time 1; "
          "bench/peer_genmm.py keeps the input's header and re-expresses every rotation in its "
          "channel order (scipy Rotation). Checks per clip: FK of the raw output vs the fixed file "
          "(non-end-site joints, all frames), the input itself passed through GenMM's reader and "
          "writer and fixed up vs the input (all joints), both as the max difference in file units "
          "(CMU: 5.6 cm), and `gpdm quality` of that round trip against the clip (nearest pose, cm).")
        P("")
        P("| clip | raw vs fixed | round trip | round trip nearest cm | torch |")
        P("|---|---|---|---|---|")
        for r in gm:
            P("| %s | %.2g | %.2g | %.2g | %s |" % (r["clip"], r.get("fix_raw_vs_fixed", NAN),
                                                   r.get("fix_roundtrip", NAN),
                                                   r.get("roundtrip_nearest_cm", NAN), r.get("torch", "")))
        P("")

    P("## Run times")
    P("")
    P("| run | clip | agents | wall s (process) | crowd s (crowd.json) | s / motion |")
    P("|---|---|---|---|---|---|")
    for r in rows:
        if r["fps"] != 30:
            continue
        P("| %s | %s | %d | %s | %s | %s |" % (r["config"], r["clip"], r["agents"], f(r["wall_s"], 1),
                                             f(r.get("crowd_s"), 1), f(r["s_per_motion"], 3)))
    P("")
    for k in sorted(meta):
        if k.startswith("learn_s_"):
            notes.append("learned %s in %s s" % (k[8:], meta[k]))
        if k.startswith("fail_") or k.startswith("skip_"):
            notes.append("%s: %s" % (k, meta[k]))
    for r in rows:
        if r["rc"] != 0:
            notes.append("%s %s %d agents: exit status %d (see %s)" % (r["config"], r["clip"], r["agents"],
                                                                     r["rc"], r["dir"]))
    if notes:
        P("## Notes")
        P("")
        for n in dict.fromkeys(notes):
            P("- " + n)
        P("")

    P("## Commands")
    P("")
    P("    %s" % "bash scripts/quality-bench   # with: " + " ".join(
        "%s=%s" % (k, json.dumps(v)) for k, v in (("QB_CROWD_FLAGS", flags.get(configs[0], "")),
                                                  ("QB_ALT_NAME", configs[1] if len(configs) > 1 else ""),
                                                  ("QB_ALT_FLAGS", flags.get(configs[1], "") if len(configs) > 1 else ""),
                                                  ("QB_MULTI", "1" if meta.get("multi") else ""),
                                                  ("QB_MULTI_SETS", meta.get("multi", "")))
        if v))
    P("")
    P("Every command the run executed, in order (`%s/commands.log`):" % work)
    P("")
    P("<details><summary>commands</summary>")
    P("")
    P("```")
    try:
        with open(os.path.join(work, "commands.log")) as fh:
            for ln in fh:
                P(ln.rstrip("\n"))
    except OSError:
        P("(no commands.log)")
    P("```")
    P("")
    P("</details>")
    P("")
    tmp = os.path.join(out, "QUALITY.md.tmp")
    with open(tmp, "w") as fh:
        fh.write("\n".join(L))
    os.replace(tmp, os.path.join(out, "QUALITY.md"))
    print("quality_report: wrote %s/QUALITY.md, quality.csv and %d plots" % (out, len(pngs)), file=sys.stderr)


# ---------------------------------------------------------------------------------------
# the multi-clip configuration (QB_MULTI=1, issue 14)

def collect_multi(work):
    """one dict per (set, sequence) and one per set ("all"), from multi.tsv and the runs' JSON."""
    try:
        with open(os.path.join(work, "multi.tsv")) as fh:
            runs = list(csv.DictReader(fh, delimiter="\t"))
    except OSError:
        return []
    out = []
    for r in runs:
        d = r["dir"]
        cj = load_json(os.path.join(d, "crowd", "crowd.json")) or {}
        var, smp, tim = cj.get("variety", {}), cj.get("sampling", {}), cj.get("timings", {})
        crowd_s = sum(v for v in tim.values() if isnum(v)) if tim else NAN
        seqs = (cj.get("clip") or {}).get("sequences") or []
        used = [a.get("sequence") for a in cj.get("agents", [])]
        base = dict(set=r["set"], clips=r["clips"], flags=r["flags"], rc=int(r["rc"]),
                    learn=r.get("learn") or "mapped onto the first clip's skeleton",
                    wall_s=float(r["wall_s"]), dir=d, frames=cj.get("frames", NAN),
                    drifted=var.get("agents_drifted", NAN), redrawn=var.get("agents_redrawn", NAN),
                    tau=smp.get("tau", NAN), crowd_s=crowd_s,
                    s_per_motion=crowd_s / int(r["agents"]) if isnum(crowd_s) else NAN)
        q = figures(load_json(os.path.join(d, "q60_all.json")))
        out.append(dict(base, sequence="all", clip="all", agents=int(r["agents"]),
                        pair_mean=q["pair_mean"], pair_min=q["pair_min"]))
        for k, clip in enumerate(r["clips"].split()):
            qk = figures(load_json(os.path.join(d, "q60_seq%d.json" % k)))
            cyc = seqs[k].get("cyclic") if k < len(seqs) else None
            out.append(dict(base, sequence=k, clip=clip, agents=used.count(k), cyclic=cyc, **qk))
    return out


def multi_section(P, out, work, rows, config, meta, notes):
    mr = collect_multi(work)
    if not mr:
        return
    cols = ["set", "clips", "learn", "sequence", "clip", "agents", "frames", "rc", "drifted", "redrawn",
            "tau", "nearest", "nearest_max", "jitter_ratio", "skate_ratio", "pair_mean", "pair_min",
            "coverage", "one_nearest", "one_jitter_ratio", "one_skate_ratio", "one_pair_mean",
            "one_coverage", "s_per_motion", "wall_s"]
    for r in mr:
        one = find(rows, "gpdm-crowd", config, r["clip"], 8, 60) if r["clip"] != "all" else None
        for k in ("nearest", "jitter_ratio", "skate_ratio", "pair_mean", "coverage"):
            r["one_" + k] = one[k] if one else NAN
    tmp = os.path.join(out, "quality_multi.csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in mr:
            w.writerow(["" if (isinstance(r.get(c), float) and math.isnan(r.get(c))) else
                        ("%.6g" % r[c] if isinstance(r.get(c), float) else r.get(c, "")) for c in cols])
    os.replace(tmp, os.path.join(out, "quality_multi.csv"))
    scales = []
    try:
        with open(os.path.join(work, "multi_scales.tsv")) as fh:
            for ln in fh:
                p = ln.rstrip("\n").split("\t")
                if len(p) == 4 and "%s x%s" % (p[2], p[3]) not in scales:
                    scales.append("%s x%s" % (p[2], p[3]))
    except OSError:
        pass
    scales = ", ".join(scales)
    P("## Several clips in one model (issue 14)")
    P("")
    P("`QB_MULTI=1`: one model of several clips per set (`gpdm learn -a SUBJ.asf -m CLIP.amc ... "
      "--subsample 2`: every clip mapped onto the first clip's skeleton - joint angles as "
      "recorded, root translation times the ratio of the hip heights, mocap/mocap_retarget.h; "
      "`@SUBJ` sets read every clip onto SUBJ.asf as it is, without that scale), a crowd of 8 "
      "agents (`gpdm crowd` with the **%s** configuration's flags: the agents spread over the "
      "sequences in proportion to their lengths), measured at 60 fps. Per sequence: the agents "
      "that started from that clip (crowd.json `sequence`) against the clip as the model's "
      "skeleton carries it - a clip of another subject is its AMC with the root translation "
      "times the mapping's scale (%s), read onto the model's ASF, for the `@SUBJ` sets too, so "
      "that `cross` and `cross_unscaled` share one reference -; pairwise = between those agents. Row `all`: the pairwise "
      "distances between all 8 agents, across the sequences. Beside them, in the right-hand "
      "columns, the one-clip model's 8-agent crowd of the same clip (table above). Every "
      "figure is in [`quality_multi.csv`](quality_multi.csv)." % (config, scales or "none"))
    P("")
    P("| set | sequence: clip | agents | crowd frames | drift: flagged (redrawn) | nearest cm | jitter ratio "
      "| skate ratio | pairwise mean / min cm | coverage % | | one clip: nearest cm | jitter | skate "
      "| pairwise mean cm | coverage % |")
    P("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in mr:
        if r["clip"] == "all":
            fail = " (run failed, rc %d)" % r["rc"] if r["rc"] != 0 else ""
            P("| %s%s | all | %d | %s | %s (%s) | | | | %s / %s | | | | | | | |" % (
                r["set"], fail, r["agents"], f(r["frames"], 0), f(r["drifted"], 0),
                f(r["redrawn"], 0), f(r["pair_mean"]), f(r["pair_min"])))
            continue
        P("| | %d: %s%s | %d | | | %s | %s | %s | %s / %s | %s | | %s | %s | %s | %s | %s |" % (
            r["sequence"], r["clip"], "" if r.get("cyclic") is not False else " (not cyclic)",
            r["agents"], f(r["nearest"]), f(r["jitter_ratio"]), f(r["skate_ratio"]), f(r["pair_mean"]),
            f(r["pair_min"]), f(r["coverage"], 1), f(r["one_nearest"]), f(r["one_jitter_ratio"]),
            f(r["one_skate_ratio"]), f(r["one_pair_mean"]), f(r["one_coverage"], 1)))
    P("")
    P("A crowd of clips that are not all cyclic is as long as its shortest non-cyclic clip "
      "allows (crowd.h THE LENGTH; cyclic ones loop from their first frame); a longer "
      "non-cyclic clip (10_01 beside 10_03) shows its most active stretch of that length, so "
      "its coverage can only reach the share of the clip that length spans (181 of 10_01's "
      "401 frames: 45 %). One agent per sequence has no pairwise figure.")
    P("")
    for k in sorted(meta):
        if k.startswith("learn_s_multi_"):
            notes.append("learned the multi-clip model %s in %s s" % (k[14:], meta[k]))
    for r in mr:
        if r["clip"] == "all" and r["rc"] != 0:
            notes.append("multi %s: exit status %d (see %s)" % (r["set"], r["rc"], r["dir"]))


def mark_why(r):
    m = mark_s(r["goal_pairwise"])
    return m + (" (%s)" % r["pair_goal_why"] if r["goal_pairwise"] == "fail" and r.get("pair_goal_why") else "")


def mark_s(s):
    return {"pass": "pass", "fail": "**FAIL**", "": "n/a"}.get(s, "n/a")


if __name__ == "__main__":
    main()
