#!/usr/bin/env bash
# Command-line tests of `gpdm learn` (and the model part of `gpdm info`): a quiet run exits 0
# silently and writes the model; progress lines appear without -q; the model's summary and
# terms of L print (gpdm info MODEL, or gpdm learn --info MODEL while info is not hooked);
# bad options exit 2 with one line; a bad motion exits 1 with one line naming FILE:LINE and
# leaves no model file (and an existing model untouched).
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
tmpdir learn
A="$D/cmu/07.asf"
M="$D/cmu/07_01.amc"

# --- good paths ---
"$GPDM" learn -a "$A" -m "$M" -o "$T/model.gpdm" --iters 20 -q >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ ! -s "$T/o" ] && [ ! -s "$T/e" ] && [ -s "$T/model.gpdm" ] && ok || { bad "quiet learn (rc $rc)"; cat "$T/e"; }
head -1 "$T/model.gpdm" | grep -qx "gpdm-model 1" && ok || bad "model magic"
grep -q "^iterations 20$" "$T/model.gpdm" && grep -q "^X 316 3$" "$T/model.gpdm" && ok || bad "model holds 20 iterations, X 316 x 3"
ls "$T"/*.tmp.* >/dev/null 2>&1 && bad "temporary left" || ok

"$GPDM" learn -a "$A" -m "$M" -m "$D/cmu/07_02.amc" -o "$T/two.gpdm" --iters 5 --subsample 4 \
  --q-dim 2 --lambda 1 --fix-b=-,2,- --seed 7 >"$T/o" 2>"$T/e"
rc=$?
n=$(grep -c '^iter ' "$T/e")
[ $rc -eq 0 ] && [ "$n" -eq 5 ] && ok || { bad "progress lines: rc $rc, $n iteration lines"; cat "$T/e"; }
grep -Eq '^iter +1  L [-0-9.e+]+  \|g\| [0-9.e+-]+  step [0-9.e+-]+' "$T/e" && ok || bad "progress line format"
grep -q "^gpdm: wrote $T/two.gpdm" "$T/e" && ok || bad "summary line"
grep -q "^S 2$" "$T/two.gpdm" && grep -q "^q 2$" "$T/two.gpdm" && grep -q "^lambda 1$" "$T/two.gpdm" \
  && grep -q "^learn.seed 7$" "$T/two.gpdm" && grep -q "^fix_b 1 1 0$" "$T/two.gpdm" && ok || bad "options recorded"

# optimizer and plateau rule: recorded, and the plateau stop is named
"$GPDM" learn -a "$A" -m "$M" -o "$T/pl.gpdm" --subsample 4 --iters 3000 --optimizer scg --plateau 20,1e-3 -q 2>"$T/e"
grep -q "^learn.optimizer scg$" "$T/pl.gpdm" && grep -q "^learn.plateau_k 20$" "$T/pl.gpdm" \
  && grep -q "^learn.plateau_tol 0.001$" "$T/pl.gpdm" && grep -q "^stop_reason converged-plateau$" "$T/pl.gpdm" \
  && ok || { bad "plateau run recorded"; cat "$T/e"; grep "^learn\.\|^stop" "$T/pl.gpdm"; }
"$GPDM" learn -a "$A" -m "$M" -o "$T/pl.gpdm" --subsample 4 --iters 30 --optimizer lbfgs --plateau off -q 2>"$T/e"
grep -q "^learn.optimizer lbfgs$" "$T/pl.gpdm" && grep -q "^learn.plateau_k 0$" "$T/pl.gpdm" \
  && grep -q "^iterations 30$" "$T/pl.gpdm" && ok || { bad "lbfgs, plateau off"; cat "$T/e"; }

# --- the objective backend: auto picks by size and device, and the last line says which ---
"$GPDM" learn -a "$A" -m "$M" --subsample 4 --iters 2 -o "$T/small.gpdm" 2>"$T/e" &&
  grep -Eq "backend ref \(auto: N 79 < 200\)(, 2 threads)?\)$" "$T/e" && ok || { bad "auto, N 79: ref"; tail -1 "$T/e"; }
OCL_ICD_VENDORS="$T/no-vendors" "$GPDM" learn -a "$A" -m "$M" --iters 2 -o "$T/nocl.gpdm" 2>"$T/e" &&
  grep -Eq "backend ref \(auto: no usable OpenCL device\)(, 2 threads)?\)$" "$T/e" && ok ||
  { bad "auto, N 316, no OpenCL platform: ref"; tail -1 "$T/e"; }
"$GPDM" learn -a "$A" -m "$M" --iters 2 --backend ref -o "$T/ref.gpdm" 2>"$T/e" &&
  grep -Eq "backend ref(, 2 threads)?\)$" "$T/e" && ok || { bad "--backend ref named"; tail -1 "$T/e"; }
# the selected device: a CPU one (PoCL) gets ref, a GPU cl
sel=$("$GPDM" devices --json 2>/dev/null | python3 -c 'import json, sys
d = json.load(sys.stdin)
for p in d["platforms"]:
    for v in p["devices"]:
        if v.get("selected") and v.get("fp64"): print(v["type"])' 2>/dev/null)
if [ -n "$sel" ]; then
  "$GPDM" learn -a "$A" -m "$M" --iters 2 -o "$T/big.gpdm" 2>"$T/e"
  if [ "$sel" = CPU ]; then
    grep -Eq "backend ref \(auto: the OpenCL device is a CPU\)(, 2 threads)?\)$" "$T/e" && ok ||
      { bad "auto, N 316 on a CPU device: ref"; tail -1 "$T/e"; }
  else
    grep -q "backend cl (auto: N 316 >= 200, OpenCL GPU))$" "$T/e" && ok ||
      { bad "auto, N 316 on a GPU: cl"; tail -1 "$T/e"; }
  fi
fi

# --- the model part of gpdm info ---
if "$GPDM" info "$T/model.gpdm" >"$T/i" 2>/dev/null && grep -q "terms of L" "$T/i"; then
  INFO=("$GPDM" info)
else
  echo "note: 'gpdm info MODEL' not hooked yet; checking 'gpdm learn --info MODEL'"
  INFO=("$GPDM" learn --info)
fi
"${INFO[@]}" "$T/model.gpdm" >"$T/i" 2>"$T/e" && ok || { bad "info on a model"; cat "$T/e"; }
for term in y_logdet y_trace w_logdet w_prior x_logdet x_trace x_start hyp_a hyp_b constant total; do
  grep -Eq "^  $term +-?[0-9]" "$T/i" && ok || bad "info lacks term $term"
done
grep -q "^latent dim  q 3" "$T/i" && grep -q "20 iterations" "$T/i" && ok || bad "info summary"
"${INFO[@]}" "$T/model.gpdm" --json >"$T/j" 2>"$T/e" && python3 - "$T/j" "$T/model.gpdm" <<'PY' && ok || bad "info --json"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["type"] == "model" and j["N"] == 316 and j["q"] == 3 and j["iterations"] == 20, j
t = j["terms"]
s = sum(t[k] for k in ["y_logdet","y_trace","w_logdet","w_prior","x_logdet","x_trace","x_start","hyp_a","hyp_b","constant"])
assert abs(s - t["total"]) <= 1e-9 * max(1, abs(t["total"])), (s, t["total"])
obj = float([l.split()[1] for l in open(sys.argv[2]) if l.startswith("objective ")][0])
assert abs(t["total"] - obj) <= 1e-9 * max(1, abs(obj)), (t["total"], obj)
PY

# --- help ---
"$GPDM" learn --help >"$T/h" && ok || bad "learn --help"
for f in --skeleton --motion --output --q-dim --dofs --subsample --lambda --no-w --w-every --fix-a --fix-b \
         --iters --gtol --ftol --optimizer --plateau --backend --device --seed --fps --quiet --verbose; do
  grep -q -- "$f" "$T/h" && ok || bad "--help lacks $f"
done
grep -c "default" "$T/h" | awk '$1 >= 12 {exit 0} {exit 1}' && ok || bad "--help gives defaults"
"$GPDM" --help | grep -q "learn" && ok || bad "learn in the command list"

# --- usage errors: exit 2, one line ---
expect_usage() { # description, args...
  local what=$1; shift
  "$GPDM" learn "$@" >"$T/o" 2>"$T/e"; local rc=$?
  local lines; lines=$(wc -l <"$T/e")
  if [ $rc -ne 2 ]; then bad "$what: exit $rc, want 2"; cat "$T/e"; return; fi
  if [ "$lines" -ne 1 ]; then bad "$what: $lines stderr lines"; cat "$T/e"; return; fi
  grep -q "^gpdm: learn: " "$T/e" && ok || bad "$what: message $(cat "$T/e")"
}
expect_usage "no motion" -a "$A" -o "$T/x.gpdm"
expect_usage "no output" -a "$A" -m "$M"
expect_usage "q 0" -a "$A" -m "$M" -o "$T/x.gpdm" --q-dim 0
expect_usage "q junk" -a "$A" -m "$M" -o "$T/x.gpdm" -d 3x
expect_usage "subsample 0" -a "$A" -m "$M" -o "$T/x.gpdm" --subsample 0
expect_usage "lambda < 0" -a "$A" -m "$M" -o "$T/x.gpdm" --lambda -1
expect_usage "lambda NaN" -a "$A" -m "$M" -o "$T/x.gpdm" --lambda nan
expect_usage "iters < 0" -a "$A" -m "$M" -o "$T/x.gpdm" --iters -3
expect_usage "bad backend" -a "$A" -m "$M" -o "$T/x.gpdm" --backend gpu
expect_usage "bad fix-a" -a "$A" -m "$M" -o "$T/x.gpdm" --fix-a=1,2
expect_usage "bad fps" -a "$A" -m "$M" -o "$T/x.gpdm" --fps 0
expect_usage "unknown flag" -a "$A" -m "$M" -o "$T/x.gpdm" --bogus
expect_usage "bad optimizer" -a "$A" -m "$M" -o "$T/x.gpdm" --optimizer newton
for p in 10 ,1e-3 10, 0,1e-3 10,0 10,-1 10,nan x,1e-3; do
  expect_usage "bad plateau '$p'" -a "$A" -m "$M" -o "$T/x.gpdm" --plateau "$p"
done
expect_usage "stray argument" -a "$A" -m "$M" -o "$T/x.gpdm" extra
[ ! -e "$T/x.gpdm" ] && ok || bad "usage error left a model"

# --- bad inputs: exit 1, one line, no model ---
expect_fail() { # description, regex, args...
  local what=$1 re=$2; shift 2
  "$GPDM" learn "$@" -o "$T/x.gpdm" -q >"$T/o" 2>"$T/e"; local rc=$?
  local lines; lines=$(wc -l <"$T/e")
  if [ $rc -ne 1 ]; then bad "$what: exit $rc, want 1"; cat "$T/e"; return; fi
  if [ "$lines" -ne 1 ]; then bad "$what: $lines stderr lines"; cat "$T/e"; return; fi
  if ! grep -Eq "^gpdm: $re" "$T/e"; then bad "$what: '$(cat "$T/e")' does not match '$re'"; return; fi
  if [ -e "$T/x.gpdm" ] || ls "$T"/*.tmp.* >/dev/null 2>&1; then bad "$what: left a file"; return; fi
  ok
}
head -c 3000 "$M" >"$T/trunc.amc"
expect_fail "truncated amc" "$T/trunc.amc:[0-9]+: " -a "$A" -m "$T/trunc.amc"
sed '5s/.*/root 8.87208 nan -31.7081 5.5217 4.9122 3.70117/' "$M" >"$T/nan.amc"
expect_fail "nan in amc (second motion)" "$T/nan.amc:5: " -a "$A" -m "$M" -m "$T/nan.amc"
expect_fail "missing motion" "$T/nope.amc: " -a "$A" -m "$T/nope.amc"
expect_fail "q > D" ".*larger than the pose dimension" -a "$A" -m "$M" --q-dim 60
expect_fail "bad dof set" ".*dof set" -a "$A" -m "$M" --dofs "default,-nosuchjoint"
expect_fail "amc and bvh mixed" ".*cannot mix" -a "$A" -m "$M" -m "$D/bvh/10_01.bvh"
sed 's/rShin/rShinX/' "$D/bvh/10_01.bvh" >"$T/other.bvh"
expect_fail "different skeletons" "$T/other.bvh: not the skeleton of" -m "$D/bvh/10_01.bvh" -m "$T/other.bvh"
# a failing run leaves an existing model untouched
cp "$T/model.gpdm" "$T/keep.gpdm"
"$GPDM" learn -a "$A" -m "$T/nan.amc" -o "$T/keep.gpdm" -q 2>/dev/null
cmp -s "$T/model.gpdm" "$T/keep.gpdm" && ok || bad "failing learn changed an existing model"
# a bad model file for info: FILE:LINE
sed '3s/.*/bogus 1/' "$T/model.gpdm" >"$T/badmodel.gpdm"
"${INFO[@]}" "$T/badmodel.gpdm" >"$T/o" 2>"$T/e"; rc=$?
[ $rc -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "^gpdm: $T/badmodel.gpdm:3: unknown key 'bogus'" "$T/e" && ok || { bad "info on a bad model"; cat "$T/e"; }

# a clip that begins with a rest pose (bvh/10_01.bvh: a T-pose and a 4-frame blend out of it,
# mocap.h LEAD REST): learn leaves those frames out and says so; --keep-first-frame keeps them;
# info reports them; quality measures against the clip without them
if [ -f "$D/bvh/10_01.bvh" ]; then
  "$GPDM" learn -m "$D/bvh/10_01.bvh" --subsample 8 --iters 1 -o "$T/lr.gpdm" 2>"$T/e" &&
    grep -q "^gpdm: note: left out 4 leading frame(s): a rest pose" "$T/e" && grep -qx "lead_rest 4" "$T/lr.gpdm" &&
    grep -qx "learn.keep_first 0" "$T/lr.gpdm" && grep -qx "N 100" "$T/lr.gpdm" && ok ||
    { bad "learn leaves a leading rest pose out"; cat "$T/e"; }
  "$GPDM" learn -m "$D/bvh/10_01.bvh" --subsample 8 --iters 1 --keep-first-frame -o "$T/lk.gpdm" 2>"$T/e" &&
    ! grep -q "leading frame" "$T/e" && grep -qx "lead_rest 0" "$T/lk.gpdm" && grep -qx "learn.keep_first 1" "$T/lk.gpdm" &&
    grep -qx "N 101" "$T/lk.gpdm" && ok || { bad "--keep-first-frame keeps it"; cat "$T/e"; }
  "$GPDM" learn -a "$A" -m "$M" --subsample 8 --iters 1 -o "$T/la.gpdm" 2>"$T/e" &&
    ! grep -q "leading frame" "$T/e" && grep -qx "lead_rest 0" "$T/la.gpdm" && ok || bad "a CMU clip loses no frame"
  "$GPDM" info "$D/bvh/10_01.bvh" | grep -q "^lead rest   frames 1-4" && ok || bad "info reports the rest pose"
  "$GPDM" crowd "$T/lr.gpdm" -n 2 -T 20 --warmup 2 --iters 2 --leapfrog 3 --no-previews -q -o "$T/lrc" 2>/dev/null &&
    python3 -c "import json, sys; q = json.load(open(sys.argv[1]))['quality']; assert q['train_frames'] == 798, q" \
      "$T/lrc/crowd.json" && ok || bad "the crowd is measured against the clip without its rest pose"
  "$GPDM" quality --agent "$D/bvh/10_01.bvh" -m "$D/bvh/10_01.bvh" --subsample 2 2>"$T/e" >"$T/o" &&
    grep -q "its first 4 frame(s) are left out" "$T/e" && grep -q "training 798 -> 399 frames" "$T/o" && ok ||
    { bad "quality leaves them out of the training clip"; cat "$T/e" "$T/o"; }
fi

finish
