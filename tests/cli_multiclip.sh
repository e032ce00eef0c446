#!/usr/bin/env bash
# Command-line tests of models of several clips on several skeletons (gpdm learn, issue 14):
# a tiny two-subject model (07_01 on 07.asf, 10_03 on 10.asf, subsample 8) has S = 2, names
# both motions, notes the mapping of 10_03 onto 07.asf (its root translation x0.94, the
# ratio of the hip heights), and is the same model whether the skeletons are given (-a
# before each -m) or found beside the AMC files; one -a for both (10_03 read onto 07.asf
# unmapped) gives another model. `gpdm crowd` on it spreads the agents over both sequences
# and crowd.json names each agent's sequence, its clip and start frame; --start-frame 0
# keeps them on the first; of two non-cyclic clips (10_01, 124_01) the crowd is as long as
# the shorter and the longer starts at its most active stretch, past 10_01's standing. Refused in one line, exit 1, no model written: an ASF whose
# DOFs differ from the first's (a temporary copy of 10.asf with ltibia's DOF changed), the
# BVH 10_01 beside an AMC clip, two BVH files of different frame rates (until --fps); an -a
# that no -m follows is a usage error (exit 2).
. "$(dirname "$0")/cli_lib.sh"
for f in cmu/07.asf cmu/07_01.amc cmu/10.asf cmu/10_03.amc bvh/10_01.bvh; do
  [ -f "$D/$f" ] || skip "no $D/$f"
done
need_cmd python3
tmpdir multiclip
C="$D/cmu"
L=(--subsample 8 --iters 20)

# --- learning: two subjects, one model ---
"$GPDM" learn -a "$C/07.asf" -m "$C/07_01.amc" -a "$C/10.asf" -m "$C/10_03.amc" "${L[@]}" \
  -o "$T/two.gpdm" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ -s "$T/two.gpdm" ] && ok || { bad "learn two subjects (rc $rc)"; cat "$T/e"; }
grep -q "^S 2$" "$T/two.gpdm" && grep -q "^motions 2$" "$T/two.gpdm" &&
  grep -qx "motion $C/07_01.amc" "$T/two.gpdm" && grep -qx "motion $C/10_03.amc" "$T/two.gpdm" &&
  grep -qx "skeleton $C/07.asf" "$T/two.gpdm" && ok || bad "model: S 2, both motions, 07.asf"
grep -Eq "^gpdm: note: $C/10_03.amc mapped onto the skeleton of $C/07_01.amc: .*root translation x0\.94[0-9]* \(ratio of the hip heights\)$" "$T/e" &&
  ok || { bad "mapping note"; cat "$T/e"; }
grep -q "in 2 sequence(s)" "$T/e" && ok || bad "summary: 2 sequences"
# the same with each SUBJECT.asf found beside its SUBJECT_TRIAL.amc
"$GPDM" learn -m "$C/07_01.amc" -m "$C/10_03.amc" "${L[@]}" -o "$T/guess.gpdm" -q 2>"$T/e"
cmp -s "$T/two.gpdm" "$T/guess.gpdm" && ok || { bad "guessed skeletons give another model"; cat "$T/e"; }
# one -a for both: 10_03's angles read onto 07.asf as they are, its root not scaled
"$GPDM" learn -a "$C/07.asf" -m "$C/07_01.amc" -m "$C/10_03.amc" "${L[@]}" -o "$T/one.gpdm" -q 2>"$T/e"
[ $? -eq 0 ] && ! cmp -s "$T/two.gpdm" "$T/one.gpdm" && ok || bad "one -a for both: not mapped"
"$GPDM" learn --help >"$T/h" 2>&1
grep -q "mapped onto the FIRST motion's skeleton" "$T/h" && grep -q -- "-a A.asf -m A_01.amc -a B.asf" "$T/h" &&
  ok || bad "--help describes several skeletons"

# --- the crowd: agents over both sequences ---
S=(-n 6 --warmup 10 --iters 3 --leapfrog 4 --seed 3 --max-drift 0 --no-previews -q)
"$GPDM" crowd "$T/two.gpdm" -o "$T/c" "${S[@]}" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ ! -s "$T/e" ] && ok || { bad "crowd of the two-subject model (rc $rc)"; cat "$T/e"; }
python3 - "$T/c/crowd.json" "$C/07_01.amc" "$C/10_03.amc" <<'PY' && ok || bad "crowd.json: agents' sequences"
import json, sys
d = json.load(open(sys.argv[1]))
motions = sys.argv[2:]
seqs = d["clip"]["sequences"]
assert [s["motion"] for s in seqs] == motions, seqs
assert seqs[0]["first_frame"] == 0 and seqs[1]["first_frame"] == seqs[0]["frames"], seqs
assert d["sampling"]["start_frame"] == "sequences", d["sampling"]["start_frame"]
used = [a["sequence"] for a in d["agents"]]
assert len(used) == 6 and set(used) == {0, 1}, used
for a in d["agents"]:
    s = seqs[a["sequence"]]
    assert a["sequence_motion"] == s["motion"], a
    k = a["chain_diagnostics"]["start_frame"]
    assert k == s["start_frame"] and s["first_frame"] <= k < s["first_frame"] + s["frames"], (a, s)
assert [s["agents"] for s in seqs] == [used.count(0), used.count(1)], seqs
# in proportion to the lengths (40 and 46 frames at 15 fps): 3 and 3
assert used.count(0) == 3 and used.count(1) == 3, used
# the crowd is as long as the shorter non-cyclic clip allows
assert d["frames"] <= max(s["frames"] for s in seqs), d["frames"]
PY
[ "$(ls "$T/c/agents" | grep -c '\.bvh$')" -eq 6 ] && ok || bad "6 agent files"
"$GPDM" crowd "$T/two.gpdm" -o "$T/c0" "${S[@]}" --start-frame 0 2>"$T/e"
python3 -c 'import json, sys
d = json.load(open(sys.argv[1]))
assert d["sampling"]["start_frame"] == 0 and all(a["sequence"] == 0 for a in d["agents"]), d["sampling"]' \
  "$T/c0/crowd.json" && ok || { bad "--start-frame 0: the first sequence only"; cat "$T/e"; }
# two clips that are not cyclic (10_01 stands 4 s, then kicks; 124_01 pitches): the crowd is
# as long as the shorter, 124_01 from its first frame, 10_01 from its most active stretch
"$GPDM" learn -m "$C/10_01.amc" -m "$C/124_01.amc" "${L[@]}" -o "$T/k.gpdm" -q 2>"$T/e" &&
  "$GPDM" crowd "$T/k.gpdm" -o "$T/ck" "${S[@]}" 2>>"$T/e"
python3 -c 'import json, sys
d = json.load(open(sys.argv[1]))
s = d["clip"]["sequences"]
assert not d["clip"]["cyclic"] and d["frames"] == s[1]["frames"] < s[0]["frames"], (d["frames"], s)
assert s[1]["start_frame"] == s[1]["first_frame"], s
assert s[0]["first_frame"] < s[0]["start_frame"] <= s[0]["first_frame"] + s[0]["frames"] - d["frames"], s
assert s[0]["agents"] == 3 and s[1]["agents"] == 3, s' "$T/ck/crowd.json" && ok ||
  { bad "two non-cyclic clips: the longer one's active stretch"; cat "$T/e"; }
"$GPDM" crowd "$T/two.gpdm" -o "$T/cx" "${S[@]}" --start-frame first >"$T/o" 2>"$T/e"
[ $? -eq 2 ] && grep -q "'random' or 'sequences'" "$T/e" && ok || bad "--start-frame first: usage error"

# --- refusals: one line, exit 1, no model ---
expect_fail() { # what regex args...
  local what=$1 re=$2; shift 2
  rm -f "$T/x.gpdm"
  "$GPDM" learn "$@" -o "$T/x.gpdm" -q >"$T/o" 2>"$T/e"
  local rc=$? lines; lines=$(wc -l <"$T/e")
  if [ $rc -ne 1 ]; then bad "$what: exit $rc, want 1"; cat "$T/e"; return; fi
  if [ "$lines" -ne 1 ]; then bad "$what: $lines stderr lines"; cat "$T/e"; return; fi
  if ! grep -Eq "^gpdm: $re" "$T/e"; then bad "$what: '$(cat "$T/e")' does not match '$re'"; return; fi
  if [ -e "$T/x.gpdm" ] || ls "$T"/*.tmp.* >/dev/null 2>&1; then bad "$what: left a file"; return; fi
  ok
}
sed '/name ltibia/,/dof/ s/dof rx/dof ry/' "$C/10.asf" >"$T/10x.asf"
grep -q "dof ry" "$T/10x.asf" && ok || bad "test set-up: 10x.asf"
expect_fail "changed DOFs" \
  "$C/10_03.amc on $T/10x.asf: not the skeleton of $C/07_01.amc on $C/07.asf \(joint 'ltibia' has channels ry, not rx\); the motions of one model must share one pose vector" \
  -a "$C/07.asf" -m "$C/07_01.amc" -a "$T/10x.asf" -m "$C/10_03.amc" "${L[@]}"
expect_fail "BVH beside an AMC" \
  "$D/bvh/10_01.bvh: cannot mix AMC and BVH motions in one model \($C/07_01.amc is AMC\): an ASF skeleton and a BVH hierarchy never share one pose vector" \
  -a "$C/07.asf" -m "$C/07_01.amc" -m "$D/bvh/10_01.bvh" "${L[@]}"
# the BVH at half its frame rate (Frame Time doubled)
sed 's/^Frame Time:.*/Frame Time: 0.0166666667\r/' "$D/bvh/10_01.bvh" >"$T/slow.bvh"
expect_fail "frame rates differ" \
  "$T/slow.bvh: 60 fps, not the 120 fps of $D/bvh/10_01.bvh; the motions of one model need one frame rate \(--fps F sets it for every motion\)" \
  -m "$D/bvh/10_01.bvh" -m "$T/slow.bvh" "${L[@]}"
"$GPDM" learn -m "$D/bvh/10_01.bvh" -m "$T/slow.bvh" --fps 120 --subsample 8 --iters 2 -o "$T/f.gpdm" -q 2>"$T/e" &&
  grep -q "^S 2$" "$T/f.gpdm" && ok || { bad "--fps gives both one rate"; cat "$T/e"; }
"$GPDM" learn -m "$C/07_01.amc" -a "$C/07.asf" -m "$C/10_03.amc" -a "$C/10.asf" "${L[@]}" -o "$T/x.gpdm" -q 2>"$T/e"
[ $? -eq 2 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "^gpdm: learn: -a $C/10.asf is followed by no -m motion" "$T/e" &&
  [ ! -e "$T/x.gpdm" ] && ok || { bad "-a with no motion after it"; cat "$T/e"; }

finish
