#!/usr/bin/env bash
# Command-line tests of `gpdm sample`: on a small model learned here (07_01, subsample 4),
# a quiet run exits 0 silently and writes chain_NNN.bvh, latent.csv and sample.json into a
# folder it creates (parents too); sample.json parses and agrees with the files; progress
# lines (one per HMC iteration) appear without -q; --format both/amc write AMC files; the
# same seed twice gives identical files; --help lists every flag with defaults; bad options
# exit 2 with one line "gpdm: sample: ..."; a bad model exits 1 with one line naming
# MODEL:LINE and writes nothing; --backend cl runs when a device exists.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
tmpdir sample
A="$D/cmu/07.asf"
M="$D/cmu/07_01.amc"
MODEL="$T/m.gpdm"
"$GPDM" learn -a "$A" -m "$M" --subsample 4 --iters 100 -o "$MODEL" -q || { echo "FAIL: learn"; exit 1; }
S=(-n 3 -T 30 --warmup 5 --iters 3 --leapfrog 3)

# --- good paths ---
"$GPDM" sample "$MODEL" -o "$T/a/b/out" "${S[@]}" -q >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ ! -s "$T/o" ] && [ ! -s "$T/e" ] && ok || { bad "quiet sample (rc $rc)"; cat "$T/e"; }
for f in chain_000.bvh chain_001.bvh chain_002.bvh latent.csv sample.json; do
  [ -s "$T/a/b/out/$f" ] && ok || bad "missing $f"
done
[ ! -e "$T/a/b/out/chain_003.bvh" ] && ok || bad "a fourth chain was written"
ls "$T/a/b/out" | grep -q '\.tmp\.' && bad "temporary left" || ok
head -1 "$T/a/b/out/chain_000.bvh" | grep -qx "HIERARCHY" && ok || bad "BVH header"
grep -q "^Frames: 30$" "$T/a/b/out/chain_001.bvh" && ok || bad "BVH has 30 frames"
"$GPDM" info "$T/a/b/out/chain_002.bvh" >"$T/i" 2>&1 && ok || { bad "gpdm info on a written BVH"; cat "$T/i"; }
python3 - "$T/a/b/out" "$MODEL" <<'PY' && ok || bad "sample.json content"
import json, os, sys, math
d, model = sys.argv[1], sys.argv[2]
j = json.load(open(os.path.join(d, "sample.json")))
assert j["type"] == "sample" and j["model"] == model, j["model"]
s = j["settings"]
assert s["chains"] == 3 and s["frames"] == 30 and s["warmup"] == 5 and s["iters"] == 3, s
assert s["leapfrog"] == 3 and s["tau"] == 1 and s["seed"] == "1" and s["mode"] == "joint", s
assert s["backend"] == "ref" and s["format"] == "bvh" and s["start_frame"] == 0, s
assert len(j["chains"]) == 3 and len(j["motions"]) == 3
for i, mo in enumerate(j["motions"]):
    assert mo["chain"] == i and mo["files"] == ["chain_%03d.bvh" % i], mo
    assert os.path.exists(os.path.join(d, mo["files"][0]))
    assert mo["fallback"] == "none"
    assert math.isfinite(mo["E"]) and mo["sigma2_mean"] > 0 and mo["nearest_mean_deg"] >= 0
h = j["hmc"]
assert 0 <= h["mean_accept"] <= 1 and 0 <= h["hmean_accept"] <= h["mean_accept"] + 1e-12, h
assert h["eps_final"] > 0 and h["divergences"] >= 0
diag = j["diagnostics"]
assert diag["kept_draws_per_chain"] == 3 and "rhat" in diag["log_density"]
c = j["confidence_sigma2"]["frames"]
assert 0 < c["min"] <= c["mean"] <= c["max"], c
n = j["nearest_training_pose_deg"]["frames"]
assert 0 <= n["min"] <= n["mean"] <= n["max"] < 90, n
t = j["timings"]
assert all(t[k] >= 0 for k in t) and t["total_s"] >= t["hmc_s"], t
assert list(j.keys())[-1] == "timings"
rows = open(os.path.join(d, "latent.csv")).read().splitlines()
assert rows[0] == "chain,draw,frame,x1,x2,x3,sigma2_y,nearest_deg", rows[0]
assert len(rows) == 1 + 3 * 30, len(rows)
vals = [list(map(float, r.split(","))) for r in rows[1:]]
assert all(math.isfinite(v) for r in vals for v in r)
assert [int(r[0]) for r in vals[::30]] == [0, 1, 2] and int(vals[29][2]) == 30
PY

# progress without -q: one line per HMC iteration, then a summary
"$GPDM" sample "$MODEL" -o "$T/p" "${S[@]}" >"$T/o" 2>"$T/e"
rc=$?
nw=$(grep -c '^warmup ' "$T/e"); ns=$(grep -c '^sample ' "$T/e")
[ $rc -eq 0 ] && [ "$nw" -eq 5 ] && [ "$ns" -eq 3 ] && ok || { bad "progress: rc $rc, $nw warm-up and $ns sampling lines"; cat "$T/e"; }
grep -Eq '^warmup +1/5  accept [0-9.]+  eps [0-9.e+-]+  div [0-9]+ \(total [0-9]+\)$' "$T/e" && ok || bad "progress line format: $(grep -m1 '^warmup' "$T/e")"
grep -q "^gpdm: wrote 3 motion(s) to $T/p" "$T/e" && ok || bad "summary line"
[ ! -s "$T/o" ] && ok || bad "stdout not empty"

# same seed -> identical files (and the quiet run above used the same settings)
for f in chain_000.bvh chain_001.bvh chain_002.bvh latent.csv; do
  cmp -s "$T/a/b/out/$f" "$T/p/$f" && ok || bad "same seed: $f differs"
done
"$GPDM" sample "$MODEL" -o "$T/s2" "${S[@]}" --seed 2 -q && ! cmp -s "$T/p/chain_000.bvh" "$T/s2/chain_000.bvh" && ok || bad "another seed gives another motion"

# formats, random start, markov, tau, placement, draws
"$GPDM" sample "$MODEL" -o "$T/both" "${S[@]}" --format both --start-frame random --mode markov \
  --tau 2 --placement line --draws 2 -q 2>"$T/e" && ok || { bad "format both etc."; cat "$T/e"; }
for f in chain_000_d00.bvh chain_000_d01.amc chain_002_d01.bvh chain_002_d00.amc; do
  [ -s "$T/both/$f" ] && ok || bad "missing $f"
done
head -3 "$T/both/chain_001_d00.amc" | grep -q ":FULLY-SPECIFIED" && ok || bad "AMC header"
"$GPDM" convert -a "$A" -m "$T/both/chain_001_d01.amc" -o "$T/conv.bvh" -q 2>"$T/e" && ok || { bad "AMC re-opens (convert)"; cat "$T/e"; }
python3 - "$T/both/sample.json" <<'PY' && ok || bad "settings of the second run recorded"
import json, sys
j = json.load(open(sys.argv[1]))
s = j["settings"]
assert s["start_frame"] == "random" and s["mode"] == "markov" and s["tau"] == 2, s
assert s["format"] == "both" and s["placement"] == "line" and s["draws_out"] == 2, s
assert len(j["motions"]) == 6 and j["diagnostics"]["same_target"] is False
xs = [m["start_x"] for m in j["motions"][::2]]
assert xs[0] < xs[1] < xs[2], xs
PY
"$GPDM" sample "$MODEL" -o "$T/amc" "${S[@]}" --format amc -q && [ -s "$T/amc/chain_000.amc" ] && [ ! -e "$T/amc/chain_000.bvh" ] && ok || bad "--format amc"

# --- help ---
"$GPDM" sample --help >"$T/h" && ok || bad "sample --help"
for f in --output --chains --frames --tau --seed --start-frame --warmup --iters --leapfrog --mode \
         --format --backend --device --skeleton --placement --spacing --draws --perturb --opt-iters \
         --no-mass --shared-step --no-draws --threads --quiet --verbose; do
  grep -q -- "$f" "$T/h" && ok || bad "--help lacks $f"
done
grep -c "default" "$T/h" | awk '$1 >= 18 {exit 0} {exit 1}' && ok || bad "--help gives defaults"
"$GPDM" --help | grep -q "sample" && ok || bad "sample in the command list"

# --- usage errors: exit 2, one line ---
expect_usage() { # description, args...
  local what=$1; shift
  "$GPDM" sample "$@" >"$T/o" 2>"$T/e"; local rc=$?
  local lines; lines=$(wc -l <"$T/e")
  if [ $rc -ne 2 ]; then bad "$what: exit $rc, want 2"; cat "$T/e"; return; fi
  if [ "$lines" -ne 1 ]; then bad "$what: $lines stderr lines"; cat "$T/e"; return; fi
  grep -q "^gpdm: sample: " "$T/e" && ok || bad "$what: message $(cat "$T/e")"
}
expect_usage "no model" -o "$T/x"
expect_usage "no output" "$MODEL"
expect_usage "chains 0" "$MODEL" -o "$T/x" -n 0
expect_usage "chains junk" "$MODEL" -o "$T/x" -n 3x
expect_usage "chains huge" "$MODEL" -o "$T/x" -n 100000000
expect_usage "frames 2" "$MODEL" -o "$T/x" -T 2
expect_usage "tau 0" "$MODEL" -o "$T/x" --tau 0
expect_usage "tau nan" "$MODEL" -o "$T/x" --tau nan
expect_usage "seed negative" "$MODEL" -o "$T/x" --seed -1
expect_usage "start frame" "$MODEL" -o "$T/x" --start-frame first
expect_usage "warmup -1" "$MODEL" -o "$T/x" --warmup -1
expect_usage "iters 0" "$MODEL" -o "$T/x" --iters 0
expect_usage "leapfrog 0" "$MODEL" -o "$T/x" --leapfrog 0
expect_usage "mode" "$MODEL" -o "$T/x" --mode fast
expect_usage "format" "$MODEL" -o "$T/x" --format fbx
expect_usage "backend" "$MODEL" -o "$T/x" --backend gpu
expect_usage "placement" "$MODEL" -o "$T/x" --placement circle
expect_usage "draws > iters" "$MODEL" -o "$T/x" --iters 3 --draws 4
expect_usage "draws without kept draws" "$MODEL" -o "$T/x" --draws 2 --no-draws
expect_usage "threads" "$MODEL" -o "$T/x" --threads 99
expect_usage "unknown option" "$MODEL" -o "$T/x" --bogus
expect_usage "missing value" "$MODEL" -o
expect_usage "extra argument" "$MODEL" other.gpdm -o "$T/x"
[ ! -e "$T/x" ] && ok || bad "a usage error created the output folder"

# --- bad model: exit 1, one line MODEL:LINE, nothing written ---
expect_fail() { # description, pattern, args...
  local what=$1 pat=$2; shift 2
  "$GPDM" sample "$@" >"$T/o" 2>"$T/e"; local rc=$?
  local lines; lines=$(wc -l <"$T/e")
  if [ $rc -ne 1 ]; then bad "$what: exit $rc, want 1"; cat "$T/e"; return; fi
  if [ "$lines" -ne 1 ]; then bad "$what: $lines stderr lines"; cat "$T/e"; return; fi
  grep -Eq "$pat" "$T/e" && ok || bad "$what: message $(cat "$T/e")"
}
sed 's/^a .*/a 1 2 x 4/' "$MODEL" >"$T/bad.gpdm"
line=$(grep -n '^a ' "$T/bad.gpdm" | cut -d: -f1)
expect_fail "corrupt model" "^gpdm: $T/bad.gpdm:$line: " "$T/bad.gpdm" -o "$T/y" "${S[@]}"
head -c 2000 "$MODEL" >"$T/trunc.gpdm"
expect_fail "truncated model" "^gpdm: $T/trunc.gpdm:[0-9]+: " "$T/trunc.gpdm" -o "$T/y" "${S[@]}"
expect_fail "missing model" "^gpdm: .*nothere.gpdm" "$T/nothere.gpdm" -o "$T/y" "${S[@]}"
printf 'HIERARCHY\n' >"$T/notamodel.gpdm"
expect_fail "not a model" "^gpdm: $T/notamodel.gpdm:1: " "$T/notamodel.gpdm" -o "$T/y" "${S[@]}"
[ ! -e "$T/y" ] && ok || bad "a bad model created the output folder"
expect_fail "start frame past the sequence" "start frame" "$MODEL" -o "$T/y2" "${S[@]}" --start-frame 78
expect_fail "skeleton mismatch" "channel" "$MODEL" -o "$T/y3" "${S[@]}" --skeleton "$D/bvh/10_01.bvh"
sed "s|^skeleton .*|skeleton $T/gone.asf|; s|^skeleton_abs .*|skeleton_abs $T/gone.asf|" "$MODEL" >"$T/noskel.gpdm"
expect_fail "skeleton not found" "skeleton" "$T/noskel.gpdm" -o "$T/y4" "${S[@]}"
"$GPDM" sample "$T/noskel.gpdm" -o "$T/y5" "${S[@]}" --skeleton "$A" -q && [ -s "$T/y5/chain_000.bvh" ] && ok || bad "--skeleton overrides the model's"

# --- cl backend (when a device exists) ---
if "$GPDM" devices >/dev/null 2>&1; then
  "$GPDM" sample "$MODEL" -o "$T/cl" "${S[@]}" --backend cl -q 2>"$T/e"
  rc=$?
  if [ $rc -eq 0 ]; then
    [ -s "$T/cl/chain_002.bvh" ] && grep -q '"backend": "cl"' "$T/cl/sample.json" && ok || bad "cl run output"
  else
    bad "cl run: exit $rc: $(cat "$T/e")"
  fi
else
  "$GPDM" sample "$MODEL" -o "$T/cl" "${S[@]}" --backend cl -q 2>"$T/e"
  rc=$?
  [ $rc -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && ok || bad "cl without a device: exit $rc: $(cat "$T/e")"
fi

finish
