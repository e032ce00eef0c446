#!/usr/bin/env bash
# Command-line tests of `gpdm quality`: 07_01 converted to BVH and measured against itself
# gives ratio 1, nearest 0 and coverage 100 % in the JSON (training as AMC + ASF, and as the
# BVH with the ASF for its units; an agent in metres alike; AMC agents in a folder); two
# agents give one pair; usage errors exit 2; bad inputs (another subject's skeleton, a
# broken file, a missing or empty folder) exit 1 with one line "gpdm: ..." and leave no
# JSON behind.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf cmu/07_01.amc cmu/07_02.amc
tmpdir quality

mkdir -p "$T/self" "$T/two" "$T/amc" "$T/m" "$T/empty"
"$GPDM" convert -q -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -o "$T/self/07_01.bvh" && ok || bad "convert 07_01"
"$GPDM" convert -q -a "$D/cmu/07.asf" -m "$D/cmu/07_02.amc" -o "$T/two/07_02.bvh" && ok || bad "convert 07_02"
"$GPDM" convert -q -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -o "$T/m/07_01m.bvh" --units m && ok || bad "convert --units m"
cp "$T/self/07_01.bvh" "$T/two/"
cp "$D/cmu/07_01.amc" "$T/amc/"
echo "not a motion" >"$T/self/README.txt" # other files in DIR are ignored

# --- 07_01 against itself ---
self_check() { # json file, expected fps, expected subsample
  python3 - "$@" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
fps, sub = float(sys.argv[2]), int(sys.argv[3])
assert j["agents"] == 1 and len(j["per_agent"]) == 1, j["agents"]
assert abs(j["fps"] - fps) < 1e-9 and j["subsample"] == sub and not j["resampled"], (j["fps"], j["subsample"])
assert j["train_frames"] == 316 and j["joints"] == 31 and len(j["feet"]) == 4, j
assert abs(j["jitter"]["ratio"] - 1) < 1e-9, j["jitter"]
assert abs(j["skate"]["ratio"] - 1) < 1e-9, j["skate"]
assert j["nearest"]["mean_cm"] < 1e-6 and j["nearest"]["max_cm"] < 1e-6, j["nearest"]
assert j["coverage"]["percent"] == 100 and j["coverage"]["windows"] > 0, j["coverage"]
assert j["pairwise"]["pairs"] == 0 and j["pairwise"]["mean_cm"] is None
p = j["parameters"]
assert p["contact_m"] == 0.03 and p["shift_s"] == 0.6 and p["cover_m"] == 0.05 and p["hop"] == 0.25
assert abs(p["window_s"] - 1 / 3) < 1e-12 and p["window_frames"] == round(fps / 3)
a = j["per_agent"][0]
assert a["file"].endswith(".bvh") or a["file"].endswith(".amc"), a
assert abs(a["unit_m"] * 0.45 / 0.0254 - 1) < 1e-9 or abs(a["unit_m"] - 1) < 1e-12, a["unit_m"]
assert a["nearest_max_cm"] < 1e-6 and a["closest"] == -1
PY
}
"$GPDM" quality "$T/self" -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 2 --json "$T/self.json" -q >"$T/o" 2>"$T/e" \
  && ok || bad "quality 07_01 vs itself: $(cat "$T/e")"
self_check "$T/self.json" 60 2 && ok || bad "self JSON"
[ ! -s "$T/e" ] && ok || bad "-q printed on stderr: $(cat "$T/e")"
[ "$(wc -l <"$T/o")" -eq 7 ] && grep -q '^quality: jitter x1,' "$T/o" && grep -q 'coverage 100.0 %$' "$T/o" \
  && ok || bad "table + summary: $(cat "$T/o")"
for m in jitter "foot skate" "nearest pose" pairwise coverage; do
  grep -q "^  $m " "$T/o" && ok || bad "table line for $m"
done
ls "$T"/*.tmp.* >/dev/null 2>&1 && bad "left a temporary file" || ok
# the BVH as the training clip, its units from the ASF; default rate = 120 fps
"$GPDM" quality --agent "$T/self/07_01.bvh" -m "$T/self/07_01.bvh" -a "$D/cmu/07.asf" --json "$T/bvh.json" >"$T/o" 2>"$T/e" \
  && self_check "$T/bvh.json" 120 1 && ok || bad "BVH training: $(cat "$T/e")"
grep -q "wrote $T/bvh.json" "$T/e" && ok || bad "progress line without -q"
# an agent written in metres, AMC agents in a folder, --fps
"$GPDM" quality --agent "$T/m/07_01m.bvh" -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --fps 60 --json "$T/m.json" -q >/dev/null \
  && self_check "$T/m.json" 60 2 && ok || bad "agent in metres"
"$GPDM" quality "$T/amc" -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 4 --json "$T/amc.json" -q >/dev/null \
  && self_check "$T/amc.json" 30 4 && ok || bad "AMC agents in a folder"

# --- two agents (07_01, 07_02): one pair, per-agent figures ---
"$GPDM" quality "$T/two" -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 2 --json "$T/two.json" -q >"$T/o" \
  && ok || bad "two agents"
python3 - "$T/two.json" <<'PY' && ok || bad "two agents JSON"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["agents"] == 2 and j["pairwise"]["pairs"] == 1 and j["pairwise"]["min_pair"] == [0, 1]
a, b = j["per_agent"]
assert a["file"].endswith("07_01.bvh") and b["file"].endswith("07_02.bvh"), (a["file"], b["file"])
assert a["closest"] == 1 and b["closest"] == 0 and a["closest_shift"] == -b["closest_shift"]
assert 0.5 < a["closest_cm"] == b["closest_cm"] == j["pairwise"]["min_cm"] < 20, a["closest_cm"]
assert a["nearest_max_cm"] < 1e-6 and 0.5 < b["nearest_mean_cm"] < 20, b
assert 0.5 < b["jitter"] / j["jitter"]["training"] < 2, b["jitter"]
PY
# resampled: 07_02 at 50 fps
"$GPDM" quality --agent "$T/two/07_02.bvh" -m "$T/self/07_01.bvh" -a "$D/cmu/07.asf" --fps 50 --json "$T/r.json" -q >/dev/null \
  && python3 -c "import json,sys; j=json.load(open(sys.argv[1])); assert j['resampled'] and j['subsample']==0 and j['fps']==50" "$T/r.json" \
  && ok || bad "--fps 50 resampled"

# --- help and usage errors (exit 2) ---
"$GPDM" quality --help >"$T/h" && ok || bad "--help"
for f in DIR --agent --motion --skeleton --subsample --fps --unit-m --json --quiet --help default; do
  grep -q -- "$f" "$T/h" && ok || bad "--help does not mention $f"
done
"$GPDM" --help | grep -q "quality" && ok || bad "gpdm --help lists quality"
usage() { # description, args...
  local what=$1; shift
  "$GPDM" quality "$@" >"$T/o" 2>"$T/e"; local rc=$?
  [ $rc -eq 2 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "^gpdm: quality: " "$T/e" && ok \
    || bad "$what: exit $rc, stderr '$(cat "$T/e")'"
}
usage "no -m" "$T/self"
usage "no agents" -m "$D/cmu/07_01.amc"
usage "--subsample 0" "$T/self" -m "$D/cmu/07_01.amc" --subsample 0
usage "--subsample x" "$T/self" -m "$D/cmu/07_01.amc" --subsample 2x
usage "--fps -1" "$T/self" -m "$D/cmu/07_01.amc" --fps -1
usage "--fps and --subsample" "$T/self" -m "$D/cmu/07_01.amc" --fps 30 --subsample 2
usage "--unit-m 0" "$T/self" -m "$D/cmu/07_01.amc" --unit-m 0
usage "unknown flag" "$T/self" -m "$D/cmu/07_01.amc" --bogus
usage "missing value" "$T/self" -m
usage "two folders" "$T/self" "$T/two" -m "$D/cmu/07_01.amc"

# --- bad inputs (exit 1, one line, no JSON written, an existing one untouched) ---
expect_fail() { # description, regex for the one stderr line, args...
  local what=$1 re=$2; shift 2
  echo keep >"$T/keep.json"
  "$GPDM" quality "$@" --json "$T/keep.json" >"$T/o" 2>"$T/e"; local rc=$?
  if [ $rc -ne 1 ]; then bad "$what: exit $rc, want 1: $(cat "$T/e")"; return; fi
  if [ "$(wc -l <"$T/e")" -ne 1 ]; then bad "$what: $(wc -l <"$T/e") stderr lines"; cat "$T/e"; return; fi
  if ! grep -Eq "^gpdm( quality)?: $re" "$T/e"; then bad "$what: '$(cat "$T/e")' does not match '$re'"; return; fi
  [ "$(cat "$T/keep.json")" = keep ] || { bad "$what: changed the JSON"; return; }
  ls "$T"/*.tmp.* >/dev/null 2>&1 && { bad "$what: left a temporary file"; return; }
  ok
}
if [ -f "$D/bvh/10_01.bvh" ]; then
  expect_fail "another subject's BVH" "$D/bvh/10_01.bvh: skeleton does not match the training skeleton" \
    --agent "$D/bvh/10_01.bvh" -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc"
  mkdir -p "$T/mixed"; cp "$T/self/07_01.bvh" "$D/bvh/10_01.bvh" "$T/mixed/"
  expect_fail "another subject's BVH in the folder" "$T/mixed/10_01.bvh: skeleton does not match" \
    "$T/mixed" -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc"
else
  echo "note: no $D/bvh/10_01.bvh, other-skeleton check skipped"
fi
sed 's/lfemur/lfemurX/' "$T/self/07_01.bvh" >"$T/renamed.bvh"
expect_fail "renamed joint" "$T/renamed.bvh: skeleton does not match .*'lfemur'" \
  --agent "$T/renamed.bvh" -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc"
head -c 20000 "$T/self/07_01.bvh" >"$T/trunc.bvh"
expect_fail "truncated BVH" "$T/trunc.bvh:[0-9]+: " --agent "$T/trunc.bvh" -m "$D/cmu/07_01.amc"
awk 'NR==300{$5="nan"}1' "$T/self/07_01.bvh" >"$T/nan.bvh"
expect_fail "NaN in a BVH" "$T/nan.bvh:300: " --agent "$T/nan.bvh" -m "$D/cmu/07_01.amc"
expect_fail "missing folder" "cannot read folder '$T/nope'" "$T/nope" -m "$D/cmu/07_01.amc"
expect_fail "empty folder" "no \*.bvh or \*.amc files in '$T/empty'" "$T/empty" -m "$D/cmu/07_01.amc"
expect_fail "missing training clip" "$T/nope.amc" "$T/self" -a "$D/cmu/07.asf" -m "$T/nope.amc"
expect_fail "too few frames at --fps 0.5" "$D/cmu/07_01.amc: .*fewer than 3" --agent "$T/self/07_01.bvh" -m "$D/cmu/07_01.amc" --fps 0.5
"$GPDM" quality "$T/self" -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --json "$T/nodir/x.json" >/dev/null 2>"$T/e"
[ $? -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && [ ! -e "$T/nodir" ] && ok || bad "JSON into a missing folder: $(cat "$T/e")"

finish
