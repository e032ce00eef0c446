#!/usr/bin/env bash
# Command-line tests of `gpdm crowd`: on a small model learned here (07_01, subsample 4), a
# quiet run exits 0 silently; a normal run prints where the files are; the folder holds one
# BVH per agent, scene.gltf + scene.bin, crowd.json, previews/ and index.html. Checked with
# python3: the manifest agrees with the files; the glTF is valid JSON and structurally
# valid glTF 2.0 (indices in range, one parent per node, no cycles, accessor counts, byte
# lengths, 4-byte alignment, min/max equal to the stored values, sampler input/output
# counts, increasing times, unit quaternions; per agent one skin whose joints follow its
# group node parents first, one skinned body mesh with JOINTS_0/WEIGHTS_0 of one weight-1
# influence; fps and frame count in the scene's extras) and its root translations equal the
# BVH root positions at every frame, its joints the BVH's forward kinematics, its inverse
# bind matrices the inverses of the BVH's bind pose (rotations 0, frame 0's root) and its
# limbs sit on their joints in that pose; the roots of the written BVHs keep the minimum
# distance for every pair at every frame; every link and picture of index.html exists (no broken links,
# nothing remote); MP4s are MP4s. Bad options exit 2 with one line; an impossible placement
# and a missing model exit 1 with one line "gpdm: ...". GPDM_TEST_QUICK=1: no videos.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
need_cmd python3
tmpdir crowd
quick=${GPDM_TEST_QUICK:-0}
MODEL="$T/m.gpdm"
"$GPDM" learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 4 --iters 60 -o "$MODEL" -q ||
  { echo "FAIL: learn"; exit 1; }
# (--max-drift 1: this small 30 fps model drifts up to ~0.6 length scales, past the default
# guard; the guard's own checks are below)
S=(-n 6 -T 30 --warmup 10 --iters 3 --leapfrog 4 --phase-jitter --phase-max 6 --spacing 1.2
   --min-distance 0.8 --heading-jitter 20 --seed 7 --max-drift 1)
VID=()
[ "$quick" != 0 ] && VID=(--no-videos)

# --- a quiet run ---
"$GPDM" crowd "$MODEL" -o "$T/q" "${S[@]}" --no-previews -q >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ ! -s "$T/o" ] && [ ! -s "$T/e" ] && ok || { bad "quiet crowd (rc $rc)"; cat "$T/e"; }
[ -s "$T/q/scene.gltf" ] && [ ! -e "$T/q/previews" ] && [ ! -e "$T/q/index.html" ] && ok ||
  bad "--no-previews wrote previews"

# --- the full run ---
OUT="$T/run/crowd"
"$GPDM" crowd "$MODEL" -o "$OUT" "${S[@]}" "${VID[@]}" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && ok || { bad "crowd (rc $rc)"; cat "$T/e"; }
grep -q "scene (glTF 2.0):  $OUT/scene.gltf" "$T/o" && grep -q "report: .*$OUT/index.html" "$T/o" &&
  grep -q "closest pair" "$T/o" && ok || { bad "summary names the files"; cat "$T/o"; }
find "$OUT" -name '*.tmp.*' | grep -q . && bad "temporary left" || ok
for i in 000 001 002 003 004 005; do [ -s "$OUT/agents/agent_$i.bvh" ] && ok || bad "agent_$i.bvh"; done
[ ! -e "$OUT/agents/agent_006.bvh" ] && ok || bad "a seventh agent"
"$GPDM" info "$OUT/agents/agent_003.bvh" >"$T/i" 2>&1 && ok || { bad "gpdm info on an agent BVH"; cat "$T/i"; }
cmp -s "$T/q/agents/agent_004.bvh" "$OUT/agents/agent_004.bvh" && cmp -s "$T/q/scene.bin" "$OUT/scene.bin" &&
  ok || bad "same seed, different files"

python3 - "$OUT" "$quick" <<'PY' && ok || bad "manifest / glTF / BVH distance / report checks"
import json, math, os, re, struct, sys
d, quick = sys.argv[1], sys.argv[2] != "0"
j = json.load(open(os.path.join(d, "crowd.json")))
assert j["type"] == "crowd" and j["units"] == "m" and j["agent_count"] == 6 and j["frames"] == 30, j
pl = j["placement"]
dmin = pl["min_distance_m"]
assert dmin == 0.8 and pl["layout"] == "grid" and pl["max_offset_frames"] == 6, pl
assert pl["closest_m"] >= dmin, pl
ag = j["agents"]
assert [a["id"] for a in ag] == list(range(6))
assert all(0 <= a["offset_frames"] <= 6 for a in ag) and len({a["offset_frames"] for a in ag}) > 1
for a in ag:
    assert os.path.exists(os.path.join(d, a["file"])), a["file"]
    assert (a["seed"] == "7" and a["chain"] == a["id"]) or a["redraws"] > 0, a
    assert "accept_rate" in a["chain_diagnostics"], a
    assert a["chain_diagnostics"]["nearest_max_deg"] >= a["chain_diagnostics"]["nearest_mean_deg"]
    v = a["variety"]
    assert 0 <= v["most_similar_agent"] < 6 and v["most_similar_agent"] != a["id"], v
    assert v["most_similar_deg"] > 0 and abs(v["most_similar_shift_frames"]) <= j["variety"]["max_shift_frames"], v
    assert v["latent_drift"] > 0 and v["latent_drift_ls"] > 0 and v["sigma2_max"] > 0, v
# the crowd's variety: the mean over the 15 pairs, the most similar pair's distance is its minimum
cv = j["variety"]
assert cv["pairs"] == 15 and cv["angle_columns"] > 10 and cv["max_shift_frames"] == round(0.5 * j["fps"]), cv
assert cv["spread_min_deg"] == min(a["variety"]["most_similar_deg"] for a in ag), cv
assert cv["spread_min_deg"] <= cv["spread_mean_deg"], cv
assert abs(cv["latent_drift_ls_max"] - max(a["variety"]["latent_drift_ls"] for a in ag)) < 1e-12
assert cv["max_drift_ls"] == 1 and cv["redraw_rounds"] == 3, cv
assert cv["agents_redrawn"] == sum(a["redraws"] > 0 for a in ag), cv

# --- BVH root paths (root OFFSET + first three channels = X Y Z position) ---
def bvh_roots(path):
    txt = open(path).read().split("\n")
    off = None
    for ln in txt:
        t = ln.split()
        if t and t[0] == "OFFSET" and off is None: off = list(map(float, t[1:4]))
        if t and t[0] == "CHANNELS":
            assert t[2:5] == ["Xposition", "Yposition", "Zposition"], t
            break
    k = txt.index("MOTION")
    nf = int(txt[k + 1].split()[1])
    rows = [list(map(float, l.split()[:3])) for l in txt[k + 3:k + 3 + nf]]
    return [[off[i] + r[i] for i in range(3)] for r in rows]
roots = [bvh_roots(os.path.join(d, a["file"])) for a in ag]
T = j["frames"]
assert all(len(r) == T for r in roots)
worst = min(math.hypot(roots[a][t][0] - roots[b][t][0], roots[a][t][2] - roots[b][t][2])
            for a in range(6) for b in range(a + 1, 6) for t in range(T))
assert worst >= dmin, "BVH roots %g m apart < %g" % (worst, dmin)
assert abs(worst - pl["closest_m"]) < 1e-6, (worst, pl["closest_m"])
for a, r in zip(ag, roots):
    assert abs(r[0][0] - a["position_m"][0]) < 1e-9 and abs(r[0][2] - a["position_m"][1]) < 1e-9
    assert 0.6 < r[0][1] < 1.2, "hip height %g m" % r[0][1]

# --- glTF 2.0 structure ---
g = json.load(open(os.path.join(d, "scene.gltf")))
assert g["asset"]["version"] == "2.0"
binp = os.path.join(d, g["buffers"][0]["uri"])
assert g["buffers"][0]["uri"] == "scene.bin" and len(g["buffers"]) == 1
data = open(binp, "rb").read()
assert len(data) == g["buffers"][0]["byteLength"]
ncomp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
csize = {5126: 4, 5121: 1, 5123: 2, 5125: 4}
views, accs, nodes = g["bufferViews"], g["accessors"], g["nodes"]
for v in views:
    assert v["buffer"] == 0 and v["byteOffset"] % 4 == 0
    assert v["byteOffset"] + v["byteLength"] <= len(data)
def acc_values(i):
    a = accs[i]; v = views[a["bufferView"]]
    n = a["count"] * ncomp[a["type"]]
    assert n * csize[a["componentType"]] == v["byteLength"], (i, a, v)
    fmt = {5126: "f", 5121: "B", 5123: "H", 5125: "I"}[a["componentType"]]
    vals = struct.unpack_from("<%d%s" % (n, fmt), data, v["byteOffset"] + a.get("byteOffset", 0))
    k = ncomp[a["type"]]
    return [vals[r * k:(r + 1) * k] for r in range(a["count"])]
f32 = lambda x: struct.unpack("f", struct.pack("f", x))[0]
for i, a in enumerate(accs):
    rows = acc_values(i)
    k = ncomp[a["type"]]
    assert len(a["min"]) == k and len(a["max"]) == k
    for c in range(k):
        col = [r[c] for r in rows]
        mn, mx = a["min"][c], a["max"][c]
        if a["componentType"] == 5126: mn, mx = f32(mn), f32(mx)
        assert mn == min(col) and mx == max(col), (i, c, mn, min(col), mx, max(col))
parent = {}
for i, nd in enumerate(nodes):
    for ch in nd.get("children", []):
        assert 0 <= ch < len(nodes) and ch not in parent, (i, ch)
        parent[ch] = i
    if "rotation" in nd: assert abs(math.sqrt(sum(x * x for x in nd["rotation"])) - 1) < 1e-6
    if "mesh" in nd: assert 0 <= nd["mesh"] < len(g["meshes"]) and 0 <= nd["skin"] < len(g["skins"])
scene_roots = g["scenes"][g["scene"]]["nodes"]
assert sorted(scene_roots) == sorted(i for i in range(len(nodes)) if i not in parent)
seen = set()
def walk(i):
    assert i not in seen, "cycle or shared node %d" % i
    seen.add(i)
    for ch in nodes[i].get("children", []): walk(ch)
for r in scene_roots: walk(r)
assert len(seen) == len(nodes)
names = {nd.get("name"): i for i, nd in enumerate(nodes)}
assert all(a["node"] in names for a in ag)
ex = g["scenes"][g["scene"]]["extras"]
assert ex["frames"] == T and abs(ex["fps"] - j["fps"]) < 1e-6 and abs(ex["frame_time"] - j["frame_time"]) < 1e-12, ex
# --- skins: per agent one, its joints = the nodes after its group node, parents first; one
# skinned body mesh per agent (scene root), <= 4 influences per vertex summing to 1 ---
skins = g["skins"]
assert len(skins) == len(g["meshes"]) == len(g["materials"]) == 6
body = {nd["skin"]: i for i, nd in enumerate(nodes) if "mesh" in nd}
assert len(body) == 6 and all(b in scene_roots and nodes[b]["mesh"] == s for s, b in body.items())
for si, sk in enumerate(skins):
    grp = names[sk["name"]]
    J = len(sk["joints"])
    assert sk["joints"] == list(range(grp + 1, grp + 1 + J)) and sk["skeleton"] == grp + 1
    assert parent[grp + 1] == grp and nodes[grp]["children"] == [grp + 1]
    assert all(sk["joints"].index(parent[jn]) < k for k, jn in enumerate(sk["joints"]) if k), "parents first"
    assert body[si] == grp + J + 1 and nodes[body[si]]["name"] == sk["name"] + ":body"
    assert accs[sk["inverseBindMatrices"]]["type"] == "MAT4" and accs[sk["inverseBindMatrices"]]["count"] == J
    p = g["meshes"][si]["primitives"][0]
    at = p["attributes"]
    nv = accs[at["POSITION"]]["count"]
    assert accs[at["JOINTS_0"]]["componentType"] in (5121, 5123) and accs[at["JOINTS_0"]]["type"] == "VEC4"
    assert accs[at["WEIGHTS_0"]]["componentType"] == 5126 and accs[at["WEIGHTS_0"]]["type"] == "VEC4"
    assert accs[at["JOINTS_0"]]["count"] == accs[at["WEIGHTS_0"]]["count"] == nv and p["mode"] == 4
    for jr, wr in zip(acc_values(at["JOINTS_0"]), acc_values(at["WEIGHTS_0"])):
        assert abs(sum(wr) - 1) < 1e-6 and all(x < J for x in jr) and min(wr) >= 0
    assert 0 <= p["material"] < len(g["materials"])
    ix = [x for r in acc_values(p["indices"]) for x in r]
    assert len(ix) % 3 == 0 and max(ix) < nv
anim = g["animations"][0]
for ch in anim["channels"]:
    s = anim["samplers"][ch["sampler"]]
    assert ch["target"]["path"] in ("translation", "rotation") and 0 <= ch["target"]["node"] < len(nodes)
    ti, to = accs[s["input"]], accs[s["output"]]
    assert s["interpolation"] == "LINEAR" and ti["type"] == "SCALAR" and ti["count"] == to["count"] == T
    times = [r[0] for r in acc_values(s["input"])]
    assert all(b > a for a, b in zip(times, times[1:])) and times[0] == 0
    if ch["target"]["path"] == "rotation":
        assert to["type"] == "VEC4"
        assert all(abs(math.sqrt(sum(x * x for x in q)) - 1) < 1e-5 for q in acc_values(s["output"]))
    else:
        # the root translation of that agent = its BVH root path
        node = ch["target"]["node"]
        grp = parent[node]
        i = [a["node"] for a in ag].index(nodes[grp]["name"])
        for t, p in enumerate(acc_values(s["output"])):
            assert all(abs(p[c] - roots[i][t][c]) < 1e-5 for c in range(3)), (i, t, p, roots[i][t])
assert sum(c["target"]["path"] == "translation" for c in anim["channels"]) == 6

# --- every joint: glTF node transforms (animated) = forward kinematics of the BVH ---
def rot(axis, deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return {"X": [[1, 0, 0], [0, c, -s], [0, s, c]], "Y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
            "Z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[axis]
mul = lambda A, B: [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
app = lambda A, v: [sum(A[i][k] * v[k] for k in range(3)) for i in range(3)]
def bvh_fk(path, frames, rest=False, rots=None):
    # rest: every rotation channel read as 0 (the glTF bind pose); rots: gets Q per frame
    tok = open(path).read().split()
    joints, stack, k = [], [], 1
    while tok[k] != "MOTION":
        t = tok[k]
        if t in ("ROOT", "JOINT"):
            joints.append({"parent": stack[-1] if stack else -1, "ch": []}); k += 2
        elif t == "End":
            joints.append({"parent": stack[-1], "ch": []}); k += 2
        elif t == "{": stack.append(len(joints) - 1); k += 1
        elif t == "}": stack.pop(); k += 1
        elif t == "OFFSET": joints[-1]["off"] = list(map(float, tok[k + 1:k + 4])); k += 4
        elif t == "CHANNELS":
            n = int(tok[k + 1]); joints[-1]["ch"] = tok[k + 2:k + 2 + n]; k += 2 + n
        else: raise AssertionError("token " + t)
    nch = sum(len(j["ch"]) for j in joints)
    vals = list(map(float, tok[k + 6:]))
    out = []
    for f in frames:
        row, c, P, Q = vals[f * nch:(f + 1) * nch], 0, [], []
        for j in joints:
            R, tr = [[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0, 0, 0]
            for ch in j["ch"]:
                if ch.endswith("position"): tr["XYZ".index(ch[0])] = row[c]
                elif not rest: R = mul(R, rot(ch[0], row[c]))
                c += 1
            if j["parent"] < 0:
                P.append([j["off"][i] + tr[i] for i in range(3)]); Q.append(R)
            else:
                pp, pq = P[j["parent"]], Q[j["parent"]]
                o = app(pq, j["off"])
                P.append([pp[i] + o[i] for i in range(3)]); Q.append(mul(pq, R))
        out.append(P)
        if rots is not None: rots.append(Q)
    return out
def qmat(q):
    x, y, z, w = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
anim_val = {}
for ch in anim["channels"]:
    anim_val[(ch["target"]["node"], ch["target"]["path"])] = acc_values(anim["samplers"][ch["sampler"]]["output"])
worst_fk = 0
for ai in (0, 5):
    grp = names[ag[ai]["node"]]
    frames = [0, 13, T - 1]
    ref = bvh_fk(os.path.join(d, ag[ai]["file"]), frames)
    J = len(ref[0])
    for fi, f in enumerate(frames):
        P, Q = {}, {}
        for jj in range(J):
            nd = grp + 1 + jj
            t = anim_val.get((nd, "translation"), [nodes[nd].get("translation", [0, 0, 0])] * T)[f]
            q = anim_val.get((nd, "rotation"), [nodes[nd].get("rotation", [0, 0, 0, 1])] * T)[f]
            par = parent[nd]
            if par == grp: P[nd], Q[nd] = list(t), qmat(q)
            else:
                o = app(Q[par], t)
                P[nd] = [P[par][i] + o[i] for i in range(3)]; Q[nd] = mul(Q[par], qmat(q))
            worst_fk = max(worst_fk, max(abs(P[nd][i] - ref[fi][jj][i]) for i in range(3)))
assert worst_fk < 1e-4, "glTF joints differ from the BVH's FK by %g m" % worst_fk
# --- the bind pose: inverse bind matrices = inverses of the BVH's FK with every rotation 0
# and frame 0's root; each limb's base / tip vertex on its joint / a child joint there ---
worst_ibm = worst_limb = 0
for si, sk in enumerate(skins):
    ai = [a["node"] for a in ag].index(sk["name"])
    Qb = []
    Pb = bvh_fk(os.path.join(d, ag[ai]["file"]), [0], rest=True, rots=Qb)[0]
    for k, M in enumerate(acc_values(sk["inverseBindMatrices"])):
        W = [[Qb[0][k][r][c] if c < 3 else Pb[k][r] for c in range(4)] for r in range(3)] + [[0, 0, 0, 1]]
        for r in range(4):
            for c in range(4):  # (M W)[r][c], M column-major
                v = sum(M[4 * i + r] * W[i][c] for i in range(4))
                worst_ibm = max(worst_ibm, abs(v - (r == c)))
    at = g["meshes"][nodes[body[si]]["mesh"]]["primitives"][0]["attributes"]
    pos, jnt = acc_values(at["POSITION"]), acc_values(at["JOINTS_0"])
    kids = {}
    for k, jn in enumerate(sk["joints"]): kids.setdefault(sk["joints"].index(parent[jn]) if k else -1, []).append(k)
    assert len(pos) % 6 == 0
    for l in range(0, len(pos), 6):
        pj = jnt[l][0]
        assert all(jnt[l + v][0] == pj for v in range(6))
        worst_limb = max(worst_limb, max(abs(pos[l][i] - Pb[pj][i]) for i in range(3)),
                         min(max(abs(pos[l + 5][i] - Pb[c][i]) for i in range(3)) for c in kids[pj]))
assert worst_ibm < 1e-5, "inverse bind matrices off by %g" % worst_ibm
assert worst_limb < 1e-5, "limbs off their joints by %g m" % worst_limb

# --- previews and the report page ---
pv = os.path.join(d, "previews")
want = ["latent_init_learned.png", "latent_init_learned.svg", "latent_samples.png",
        "latent_samples.svg", "motions.png", "crowd_top.png", "crowd_three_quarter.png",
        "hmc_warmup.png", "sigma2.png", "learning_curve.png", "learning_curve.svg"]
if not quick: want += ["motions.mp4", "crowd_top.mp4", "crowd_three_quarter.mp4"]
for f in want:
    p = os.path.join(pv, f)
    assert os.path.getsize(p) > 5000, f
    head = open(p, "rb").read(16)
    if f.endswith(".png"): assert head[:8] == b"\x89PNG\r\n\x1a\n", f
    if f.endswith(".mp4"): assert head[4:8] == b"ftyp", f
html = open(os.path.join(d, "index.html")).read()
links = re.findall(r'(?:href|src)\s*=\s*"([^"]*)"', html)
assert len(links) > 10, links
for l in links:
    assert not re.match(r"^[a-z]+:", l) or l.startswith("#"), "remote or absolute link " + l
    if l.startswith("#"): continue
    p = os.path.join(d, l.split("#")[0].split("?")[0])
    assert os.path.exists(p), "broken link " + l
for f in want: assert ("previews/" + f) in links, "report lacks " + f
PY

# --- the drift guard: a limit below every agent's drift, no redraws: one warning line ---
"$GPDM" crowd "$MODEL" -o "$T/dr" "${S[@]}" --no-previews -q --max-drift 1e-6 --redraw 0 >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ "$(wc -l <"$T/e")" -eq 1 ] &&
  grep -q "^gpdm: warning: 6 agent(s) drift out of the training region .* limit 1e-06, after 0 redraw round(s)): 0, 1, 2, 3, 4, 5$" "$T/e" &&
  ok || { bad "drift warning (rc $rc)"; cat "$T/e"; }
python3 -c "
import json, sys; v = json.load(open(sys.argv[1]))['variety']
assert v['agents_drifted'] == 6 and v['agents_redrawn'] == 0, v" "$T/dr/crowd.json" && ok || bad "manifest: 6 drifted"
"$GPDM" crowd "$MODEL" -o "$T/dr2" "${S[@]}" --no-previews -q --max-drift 1e-6 --redraw 1 >"$T/o" 2>"$T/e"
python3 -c "
import json, sys; j = json.load(open(sys.argv[1])); v = j['variety']
r = [a for a in j['agents'] if a['redraws']]
assert v['agents_redrawn'] == len(r) and all(a['redraws'] == 1 and a['seed'] != '7' for a in r), v" \
  "$T/dr2/crowd.json" && ok || bad "redraw round recorded in the manifest"
"$GPDM" crowd "$MODEL" -o "$T/x" -n 2 --max-drift -1 2>/dev/null; [ $? -eq 2 ] && ok || bad "--max-drift -1 is a usage error"
"$GPDM" crowd "$MODEL" -o "$T/x" -n 2 --redraw x 2>/dev/null; [ $? -eq 2 ] && ok || bad "--redraw x is a usage error"

# --- --help, bad options, failures ---
"$GPDM" crowd --help >"$T/h" 2>&1 && grep -q -- "--phase-jitter" "$T/h" && grep -q -- "--layout" "$T/h" &&
  grep -q "default 1.5" "$T/h" && ok || bad "--help"
for args in "--layout hex" "--spacing 0" "--heading-jitter 500" "--min-distance -1" "-n 0" "--phase-max x"; do
  "$GPDM" crowd "$MODEL" -o "$T/x" $args >"$T/o" 2>"$T/e"
  rc=$?
  [ $rc -eq 2 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "^gpdm: crowd: " "$T/e" && ok ||
    { bad "bad option '$args' (rc $rc)"; cat "$T/e"; }
done
"$GPDM" crowd "$MODEL" "${S[@]}" >"$T/o" 2>"$T/e"; [ $? -eq 2 ] && ok || bad "no -o"
"$GPDM" crowd "$T/none.gpdm" -o "$T/x" -q >"$T/o" 2>"$T/e"
[ $? -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "^gpdm: " "$T/e" && ok || bad "missing model"
"$GPDM" crowd "$MODEL" -o "$T/imp" -n 4 -T 20 --warmup 4 --iters 2 --leapfrog 3 --spacing 0.2 \
  --min-distance 5 -q >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "cannot keep 4 agents 5 m apart" "$T/e" &&
  [ ! -e "$T/imp/crowd.json" ] && ok || { bad "impossible placement (rc $rc)"; cat "$T/e"; }

# --- THE LENGTH: 2 s of a cyclic clip, the whole clip otherwise; longer refused ---
KICK=$T/kick.gpdm
"$GPDM" learn -a "$D/cmu/10.asf" -m "$D/cmu/10_03.amc" --subsample 4 --iters 3 -o "$KICK" -q ||
  bad "learn the kick"
"$GPDM" info "$KICK" | grep -q "^cycle .*not cyclic" && ok || bad "info: the kick is not cyclic"
"$GPDM" info "$MODEL" | grep -q "^cycle .*: cyclic" && ok || bad "info: the walk is cyclic"
"$GPDM" info "$KICK" --json | python3 -c "
import json, sys; j = json.load(sys.stdin); s = j['sequences'][0]
assert s['cyclic'] is False and s['frames'] == j['N'] and s['loop_gap_steps'] > 2, s" && ok ||
  bad "info --json: sequences"
"$GPDM" crowd "$KICK" -o "$T/k" -n 2 --warmup 4 --iters 2 --leapfrog 3 --no-previews -q >"$T/o" 2>"$T/e" &&
  python3 -c "
import json, sys; j = json.load(open(sys.argv[1])); c = j['clip']
assert c['cyclic'] is False and j['frames'] == c['frames_from_start'] == int(sys.argv[2]), (j['frames'], c)
assert c['length_rule'] == \"the clip's length\", c" "$T/k/crowd.json" \
    "$(python3 -c "import json,sys; print(json.load(sys.stdin)['N'])" < <("$GPDM" info "$KICK" --json))" &&
  ok || { bad "kick: default length = the clip's"; cat "$T/e"; }
"$GPDM" crowd "$KICK" -o "$T/k2" -n 2 -T 500 --warmup 4 --iters 2 -q >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "not cyclic.*--extrapolate" "$T/e" &&
  [ ! -e "$T/k2/crowd.json" ] && ok || { bad "kick: -T past the clip refused (rc $rc)"; cat "$T/e"; }
"$GPDM" crowd "$KICK" -o "$T/k3" -n 2 -T 60 --extrapolate --warmup 4 --iters 2 --leapfrog 3 \
  --no-previews -q >"$T/o" 2>"$T/e" && ok || { bad "kick: --extrapolate runs"; cat "$T/e"; }
"$GPDM" crowd "$MODEL" -o "$T/w" -n 2 --warmup 4 --iters 2 --leapfrog 3 --no-previews -q >"$T/o" 2>"$T/e" &&
  python3 -c "
import json, sys; j = json.load(open(sys.argv[1])); c = j['clip']
assert c['cyclic'] is True and abs(j['frames'] * j['frame_time'] - 2.0) < 0.5 * j['frame_time'], (j['frames'], c)
assert j['sampling']['init'] == 'training' and j['sampling']['foot_lock'] is True, j['sampling']
assert all('foot_lock' in a for a in j['agents']), 'per-agent foot lock'
assert j['sampling']['leg_lock'] is True and all(a['foot_lock']['legs'] == 2 for a in j['agents']), 'legs'" "$T/w/crowd.json" &&
  ok || { bad "walk: default 2 s, training start, foot lock"; cat "$T/e"; }
# --no-leg-lock: the same run with the legs as sampled: only hip, knee and ankle channels differ
"$GPDM" crowd "$MODEL" -o "$T/wn" -n 2 --warmup 4 --iters 2 --leapfrog 3 --no-previews -q --no-leg-lock \
  >"$T/o" 2>"$T/e" && python3 -c "
import json, sys
j = json.load(open(sys.argv[1] + '/crowd.json')); assert j['sampling']['leg_lock'] is False, j['sampling']
assert 'legs' not in j['agents'][0]['foot_lock'], j['agents'][0]
def rows(p):
    L = open(p).read().split('\\n'); i = L.index('MOTION')
    names = [l.split()[1] for l in L[:i] if l.strip().startswith(('ROOT', 'JOINT'))]
    chans = [int(l.split()[1]) for l in L[:i] if l.strip().startswith('CHANNELS')]
    return names, chans, [list(map(float, l.split())) for l in L[i + 3:] if l.strip()]
names, chans, a = rows(sys.argv[2] + '/agents/agent_000.bvh')
_, _, b = rows(sys.argv[1] + '/agents/agent_000.bvh')
first = [sum(chans[:k]) for k in range(len(chans))]
changed = {names[k] for k in range(len(names)) for r, s in zip(a, b)
           for c in range(first[k], first[k] + chans[k]) if abs(r[c] - s[c]) > 1e-9}
assert changed and changed <= {'lfemur', 'ltibia', 'lfoot', 'rfemur', 'rtibia', 'rfoot'}, changed" "$T/wn" "$T/w" &&
  ok || { bad "--no-leg-lock: legs as sampled, nothing else changed"; cat "$T/e"; }
"$GPDM" crowd "$MODEL" -o "$T/qq" -n 3 --warmup 4 --iters 2 --leapfrog 3 --no-previews >"$T/o" 2>"$T/e" &&
  grep -q "^  quality (vs the clip at 30 fps" "$T/o" && python3 -c "
import json, sys; j = json.load(open(sys.argv[1])); q = j['quality']
assert q['agents'] == 3 and q['subsample'] == 4 and q['jitter']['ratio'] > 0 and 0 <= q['coverage']['share'] <= 1, q
assert all(a['quality']['nearest_mean_cm'] >= 0 for a in j['agents']), 'per agent'" "$T/qq/crowd.json" &&
  ok || { bad "quality in the summary and the manifest"; cat "$T/o" "$T/e"; }
# a model learned from a BVH (no unit stated) in centimetres: the scene takes its unit as the
# guess of its figure's size (cm), so the agents keep the clip's height (1.51 m), not 1.7 m
"$GPDM" convert -q -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -o "$T/cm.bvh" --units cm &&
  "$GPDM" learn -m "$T/cm.bvh" --fps 120 --subsample 8 --iters 2 -o "$T/cm.gpdm" -q &&
  "$GPDM" crowd "$T/cm.gpdm" -o "$T/cmc" -n 2 -T 20 --warmup 2 --iters 2 --leapfrog 3 --no-previews -q 2>/dev/null &&
  "$GPDM" info --json "$T/cmc/agents/agent_000.bvh" >"$T/cmi" && "$GPDM" info --json "$T/cm.bvh" >"$T/cmb" &&
  python3 -c "
import json, sys
c, a, b = (json.load(open(p)) for p in sys.argv[1:4])
assert abs(c['unit_m'] - 0.01) < 1e-12, c['unit_m']
assert b['unit_guessed'] == 'cm' and a['unit_guessed'] == 'm', (a, b)
assert abs(a['height_m'] / b['height_m'] - 1) < 0.01, (a['height_m'], b['height_m'])" \
    "$T/cmc/crowd.json" "$T/cmi" "$T/cmb" &&
  ok || bad "a centimetre BVH model's crowd is in metres at the clip's own height"
for args in "--smooth -1" "--init x" "--foot-contact 0" "--foot-lock-smooth -2"; do
  "$GPDM" crowd "$MODEL" -o "$T/x" $args >"$T/o" 2>"$T/e"
  [ $? -eq 2 ] && grep -q "^gpdm: crowd: " "$T/e" && ok || bad "bad option '$args'"
done

finish
