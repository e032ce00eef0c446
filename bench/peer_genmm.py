#!/usr/bin/python3
"""peer_genmm.py: runs GenMM (Li et al., SIGGRAPH 2023; ../shared/peers/genmm) as the peer of
the quality benchmark (scripts/quality-bench, bench/README.md) and turns its BVH output into
files `gpdm quality` accepts. GenMM's code is imported from its own folder, never copied.
Run it with Debian's /usr/bin/python3 (torch, unfoldNd); the BVH helpers (parse, write, FK,
halve) need only numpy and are also used by bench/quality_report.py.

  peer_genmm.py halve IN.bvh OUT.bvh [--step 2]
      keep every STEP-th frame (Frame Time x STEP): our 120 fps conversion -> 60 fps
  peer_genmm.py generate --genmm DIR --input IN.bvh --out OUTDIR [--seeds 1-8]
                         [--frames 60] [--threads 1] [--json SUMMARY.json]
      one GenMM motion per seed from IN.bvh (default config, configs/default.yaml), in one
      process: GenMM imported once, then per motion: load the BVH (GenMM halves >59 fps
      inputs), build the loss, generate, write - that whole loop body timed (wall, no
      interpreter start-up or imports; the generation alone too). Raw outputs go to
      OUTDIR/raw/, fixed-up ones (OUTDIR/genmm_SS.bvh) are measurable with gpdm quality.
      Also writes OUTDIR/check/roundtrip.bvh: the input itself passed through GenMM's own
      loader and writer (no generation) and fixed up, and checks the fix-up (below).
  peer_genmm.py fixup RAW.bvh REF.bvh OUT.bvh [--frame-time T]

THE FIX-UP. GenMM's writer emits XYZ rotation channels for every joint, zero End Site offsets
and Frame Time 1. fixup keeps REF's header (hierarchy, offsets, end sites, channel order)
and re-expresses each joint's rotation R = Rx(a) Ry(b) Rz(c) (the raw XYZ channels,
intrinsic, BVH convention) in REF's channel order with scipy.spatial.transform.Rotation;
root positions are copied; frame time = REF's x 2 (GenMM halved the rate).
THE CHECKS (in SUMMARY.json "check"): (1) FK of the first raw motion with its own header vs
FK of its fixed-up file, every joint that is not an end site, all frames: max difference;
(2) the round trip of the input: FK of roundtrip.bvh vs the input's every 2nd frame, all
joints incl. end sites: max difference (GenMM's reader+writer+our fix-up lose nothing).
Both are in the input's length units (CMU: 1/0.45 in = 5.644 cm).
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np

# ---------------------------------------------------------------------------------------
# BVH: parse, write, forward kinematics

AXES = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}


class Bvh:
    """joints: list of dicts name, parent (index, -1 root), offset (3,), channels (list of
    channel names), end (bool: an End Site, no channels); header: the text up to and
    including the 'MOTION' line; frames: (T, C) float array; frame_time."""

    def __init__(self):
        self.joints = []
        self.header = ""
        self.frames = None
        self.frame_time = 0.0


def read_bvh(path):
    b = Bvh()
    with open(path) as f:
        lines = f.read().split("\n")
    stack, last, i = [], -1, 0
    head = []
    while i < len(lines):
        ln = lines[i]
        head.append(ln)
        t = ln.split()
        i += 1
        if not t:
            continue
        if t[0] in ("ROOT", "JOINT"):
            b.joints.append(dict(name=t[1], parent=stack[-1] if stack else -1,
                                 offset=np.zeros(3), channels=[], end=False))
            last = len(b.joints) - 1
        elif t[0] == "End":
            parent = stack[-1]
            b.joints.append(dict(name=b.joints[parent]["name"] + "_end", parent=parent,
                                 offset=np.zeros(3), channels=[], end=True))
            last = len(b.joints) - 1
        elif t[0] == "{":
            stack.append(last)
        elif t[0] == "}":
            stack.pop()
        elif t[0] == "OFFSET":
            b.joints[last]["offset"] = np.array([float(x) for x in t[1:4]])
        elif t[0] == "CHANNELS":
            b.joints[last]["channels"] = t[2:2 + int(t[1])]
        elif t[0] == "MOTION":
            break
    b.header = "\n".join(head) + "\n"
    nframes = int(lines[i].split(":")[1])
    b.frame_time = float(lines[i + 1].split(":")[1])
    rows = [[float(x) for x in ln.split()] for ln in lines[i + 2:i + 2 + nframes]]
    b.frames = np.array(rows, dtype=float).reshape(nframes, -1)
    nchan = sum(len(j["channels"]) for j in b.joints)
    if b.frames.shape[1] != nchan:
        raise ValueError("%s: %d values per frame, the hierarchy has %d channels"
                         % (path, b.frames.shape[1], nchan))
    return b


def fmt(v):
    s = repr(float(v))
    return "0" if s in ("0.0", "-0.0") else (s[:-2] if s.endswith(".0") else s)


def write_bvh(path, header, frames, frame_time):
    """header: text ending with the 'MOTION' line (a read_bvh header)."""
    tmp = path + ".tmp.%d" % os.getpid()
    with open(tmp, "w") as f:
        f.write(header)
        f.write("Frames: %d\nFrame Time: %s\n" % (len(frames), fmt(frame_time)))
        for row in frames:
            f.write(" ".join(fmt(v) for v in row) + "\n")
    os.replace(tmp, path)


def _rot(axis, deg):
    a = math.radians(deg)
    c, s = np.cos(a), np.sin(a)
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def fk(b, frames=None):
    """World positions (T, J, 3) and world rotations (T, J, 3, 3): the BVH convention,
    local = translate(offset + position channels) * R_c1 * R_c2 * R_c3 in channel order."""
    F = b.frames if frames is None else frames
    T, J = len(F), len(b.joints)
    pos = np.zeros((T, J, 3))
    rot = np.zeros((T, J, 3, 3))
    col = []
    c = 0
    for j in b.joints:
        col.append(c)
        c += len(j["channels"])
    for t in range(T):
        row = F[t]
        for k, j in enumerate(b.joints):
            trans = j["offset"].copy()
            R = np.eye(3)
            for m, ch in enumerate(j["channels"]):
                v = row[col[k] + m]
                if ch in AXES:
                    R = R @ _rot(AXES[ch], v)
                else:
                    trans["XYZ".index(ch[0])] += v
            p = j["parent"]
            if p < 0:
                pos[t, k] = trans
                rot[t, k] = R
            else:
                pos[t, k] = pos[t, p] + rot[t, p] @ trans
                rot[t, k] = rot[t, p] @ R
    return pos, rot


def halve(src, dst, step=2):
    b = read_bvh(src)
    write_bvh(dst, b.header, b.frames[::step], b.frame_time * step)


# ---------------------------------------------------------------------------------------
# GenMM output -> the reference's header and channel order

def fixup(raw_path, ref, out_path, frame_time):
    from scipy.spatial.transform import Rotation
    raw = read_bvh(raw_path)
    rj = {j["name"].lower(): k for k, j in enumerate(raw.joints) if not j["end"]}
    rcol, c = [], 0
    for j in raw.joints:
        rcol.append(c)
        c += len(j["channels"])
    T = len(raw.frames)
    out = np.zeros((T, sum(len(j["channels"]) for j in ref.joints)))
    c = 0
    for j in ref.joints:
        if j["end"]:
            continue
        k = rj.get(j["name"].lower())
        if k is None:
            raise ValueError("%s: no joint %s" % (raw_path, j["name"]))
        rch = raw.joints[k]["channels"]
        rax = "".join(AXES[x] for x in rch if x in AXES)
        rv = raw.frames[:, [rcol[k] + m for m, x in enumerate(rch) if x in AXES]]
        order = "".join(AXES[x] for x in j["channels"] if x in AXES)
        ang = None
        if order:
            # uppercase = intrinsic: R = R_1(v1) R_2(v2) R_3(v3), the BVH convention
            ang = Rotation.from_euler(rax, rv, degrees=True).as_euler(order, degrees=True)
        ai = 0
        for m, ch in enumerate(j["channels"]):
            if ch in AXES:
                out[:, c + m] = ang[:, ai]
                ai += 1
            else:
                pm = rch.index(ch)  # position channel: same name in the raw file
                out[:, c + m] = raw.frames[:, rcol[k] + pm]
        c += len(j["channels"])
    write_bvh(out_path, ref.header, out, frame_time)
    return raw


def fk_diff_raw_vs_fixed(raw_path, fixed_path):
    """max |FK(raw) - FK(fixed)| over every joint that is not an end site, all frames."""
    raw, fx = read_bvh(raw_path), read_bvh(fixed_path)
    pr, _ = fk(raw)
    pf, _ = fk(fx)
    names = {j["name"].lower(): k for k, j in enumerate(fx.joints) if not j["end"]}
    diffs = [np.abs(pr[:, k] - pf[:, names[j["name"].lower()]]).max()
             for k, j in enumerate(raw.joints) if not j["end"]]
    return float(max(diffs))


# ---------------------------------------------------------------------------------------
# generation

def parse_seeds(s):
    out = []
    for part in s.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def generate(a):
    genmm = os.path.abspath(a.genmm)
    sys.dont_write_bytecode = True
    sys.path.insert(0, genmm)
    t_imp = time.perf_counter()
    import random
    import torch
    import yaml
    from GenMM import GenMM
    from nearest_neighbor.losses import PatchCoherentLoss
    from dataset.bvh_motion import BVHMotion
    import_s = time.perf_counter() - t_imp
    torch.set_num_threads(a.threads)
    with open(os.path.join(genmm, "configs", "default.yaml")) as f:
        cfg = yaml.safe_load(f)

    inp = os.path.abspath(a.input)
    ref = read_bvh(inp)
    out_ft = ref.frame_time * 2 if ref.frame_time < 0.017 else ref.frame_time
    os.makedirs(os.path.join(a.out, "raw"), exist_ok=True)
    os.makedirs(os.path.join(a.out, "check"), exist_ok=True)

    def load():
        return BVHMotion(inp, skeleton_name=cfg["skeleton_name"], repr=cfg["repr"],
                         use_velo=cfg["use_velo"], keep_up_pos=cfg["keep_up_pos"],
                         up_axis=cfg["up_axis"], padding_last=cfg["padding_last"],
                         requires_contact=cfg["requires_contact"],
                         joint_reduction=cfg["joint_reduction"])

    devnull = open(os.devnull, "w")
    motions = []
    for seed in parse_seeds(a.seeds):
        random.seed(seed)
        np.random.seed(seed)
        torch.manual_seed(seed)
        raw = os.path.join(a.out, "raw", "genmm_%02d.bvh" % seed)
        so, se = sys.stdout, sys.stderr
        sys.stdout = sys.stderr = devnull  # GenMM prints its rescale factor, tqdm its bars
        try:
            t0 = time.perf_counter()
            data = [load()]
            model = GenMM(device="cpu", silent=True)
            crit = PatchCoherentLoss(patch_size=cfg["patch_size"], alpha=cfg["alpha"],
                                     loop=cfg["loop"], cache=True)
            t1 = time.perf_counter()
            syn = model.run(data, crit, num_frames=str(a.frames), num_steps=cfg["num_steps"],
                            noise_sigma=cfg["noise_sigma"], patch_size=cfg["patch_size"],
                            coarse_ratio=cfg["coarse_ratio"], pyr_factor=cfg["pyr_factor"])
            t2 = time.perf_counter()
            data[0].write(raw, syn)
            t3 = time.perf_counter()
        finally:
            sys.stdout, sys.stderr = so, se
        fixed = os.path.join(a.out, "genmm_%02d.bvh" % seed)
        fixup(raw, ref, fixed, out_ft)
        motions.append(dict(seed=seed, file=fixed, frames=int(syn.shape[-1]),
                            total_s=t3 - t0, generate_s=t2 - t1))

    # checks: (1) raw vs fixed-up FK; (2) the input through GenMM's reader + writer
    check = {}
    if motions:
        check["raw_vs_fixed_max_diff"] = fk_diff_raw_vs_fixed(
            os.path.join(a.out, "raw", "genmm_%02d.bvh" % motions[0]["seed"]), motions[0]["file"])
    so = sys.stdout
    sys.stdout = devnull
    try:
        m = load()
        rt_raw = os.path.join(a.out, "check", "roundtrip_raw.bvh")
        m.write(rt_raw, m.sample())
    finally:
        sys.stdout = so
    rt = os.path.join(a.out, "check", "roundtrip.bvh")
    fixup(rt_raw, ref, rt, out_ft)
    p_rt, _ = fk(read_bvh(rt))
    p_in, _ = fk(ref, ref.frames[::2] if ref.frame_time < 0.017 else ref.frames)
    n = min(len(p_rt), len(p_in))
    check["roundtrip_frames"] = n
    check["roundtrip_max_diff"] = float(np.abs(p_rt[:n] - p_in[:n]).max())
    check["units"] = "the input's length units"
    summ = dict(peer="GenMM", source=genmm, config=cfg, torch=torch.__version__,
                threads=torch.get_num_threads(), device="cpu", import_s=import_s,
                input=inp, input_frame_time=ref.frame_time, output_frame_time=out_ft,
                num_frames=a.frames, motions=motions, check=check,
                seconds_per_motion=float(np.mean([x["total_s"] for x in motions])),
                generate_s_per_motion=float(np.mean([x["generate_s"] for x in motions])))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(summ, f, indent=1)
    print("genmm: %d motions of %d frames, %.3f s per motion (generation %.3f s); fix-up "
          "check raw vs fixed %.2g, round trip %.2g (input units)"
          % (len(motions), a.frames, summ["seconds_per_motion"], summ["generate_s_per_motion"],
             check.get("raw_vs_fixed_max_diff", float("nan")), check["roundtrip_max_diff"]),
          file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    h = sub.add_parser("halve")
    h.add_argument("src")
    h.add_argument("dst")
    h.add_argument("--step", type=int, default=2)
    g = sub.add_parser("generate")
    g.add_argument("--genmm", required=True)
    g.add_argument("--input", required=True)
    g.add_argument("--out", required=True)
    g.add_argument("--seeds", default="1-8")
    g.add_argument("--frames", type=int, default=60)
    g.add_argument("--threads", type=int, default=1)
    g.add_argument("--json")
    x = sub.add_parser("fixup")
    x.add_argument("raw")
    x.add_argument("ref")
    x.add_argument("out")
    x.add_argument("--frame-time", type=float)
    a = ap.parse_args()
    if a.cmd == "halve":
        halve(a.src, a.dst, a.step)
    elif a.cmd == "generate":
        generate(a)
    else:
        ref = read_bvh(a.ref)
        fixup(a.raw, ref, a.out, a.frame_time or ref.frame_time * 2)


if __name__ == "__main__":
    main()
