#!/usr/bin/env bash
# Command-line tests of `gpdm learn --inducing M --inducing-placement even|spread` (docs/sparse.md
# section 12) on 07_01 + 10_03 subsampled by 4 (a walk and a kick, S 2):
# - a spread run exits 0, lowers L, records learn.inducing_placement spread, says so with -v,
#   and learns another model than an even run; spread is the default, an exact model records even;
# - gpdm sample -n 2 -T 30 from it works on its sparse predictor (sample.json names the
#   placement), the same seed twice gives the same files, gpdm info reads it;
# - an interrupted spread run resumes with the placement and the checkpoint's sets;
# - usage errors exit 2 with one line: an unknown placement, the flag without --inducing or with
#   --resume;
# - a model file without the key loads as even; a bad value is refused naming its line.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/10_03.amc
tmpdir place
L=(learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -a "$D/cmu/10.asf" -m "$D/cmu/10_03.amc"
  --subsample 4 --iters 30 --inducing 20)

# --- spread against even ---
"$GPDM" "${L[@]}" --inducing-placement spread -v -o "$T/s.gpdm" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ "$(key learn.inducing_placement "$T/s.gpdm")" = spread ] && ok \
  || { bad "spread learn (rc $rc)"; tail -3 "$T/e"; }
grep -q "^gpdm: sparse objective dtc, M = 20 inducing points per GP, placed spread$" "$T/e" && ok \
  || bad "-v names the placement"
python3 -c "import sys; sys.exit(0 if float('$(key objective "$T/s.gpdm")') < float('$(key objective_init "$T/s.gpdm")') else 1)" \
  && ok || bad "L fell"
"$GPDM" "${L[@]}" -q --inducing-placement even -o "$T/e.gpdm" 2>"$T/e" \
  && [ "$(key learn.inducing_placement "$T/e.gpdm")" = even ] && ok || { bad "even learn"; cat "$T/e"; }
"$GPDM" "${L[@]}" -q -o "$T/d.gpdm" 2>"$T/e" && cmp -s "$T/d.gpdm" "$T/s.gpdm" && ok \
  || bad "the default placement is not spread"
"$GPDM" learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 4 --iters 5 -q -o "$T/x.gpdm" 2>"$T/e" \
  && [ "$(key learn.inducing_placement "$T/x.gpdm")" = even ] && ok || bad "an exact model records even"
[ "$(key objective_init "$T/s.gpdm")" != "$(key objective_init "$T/e.gpdm")" ] && ok \
  || bad "spread and even start from the same sparse L"

# --- sampling from the spread model ---
S=(-n 2 -T 30 --warmup 5 --iters 3 --leapfrog 3 --seed 4)
"$GPDM" sample "$T/s.gpdm" "${S[@]}" -o "$T/a" -q 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && head -1 "$T/a/chain_001.bvh" | grep -qx HIERARCHY && grep -q "^Frames: 30$" "$T/a/chain_001.bvh" \
  && ok || { bad "sample (rc $rc)"; cat "$T/e"; }
python3 - "$T/a/sample.json" <<'PY' && ok || bad "sample.json predictor"
import json, sys
p = json.load(open(sys.argv[1]))["settings"]["predictor"]
assert p["form"] == "sparse" and p["inducing"] == 20 and p["placement"] == "spread", p
PY
"$GPDM" sample "$T/s.gpdm" "${S[@]}" -o "$T/a2" -q 2>"$T/e" && cmp -s "$T/a/chain_001.bvh" "$T/a2/chain_001.bvh" \
  && ok || bad "same seed, same motion"
"$GPDM" info "$T/s.gpdm" >"$T/i" 2>&1 && ok || { bad "gpdm info"; cat "$T/i"; }

# The sets rebuilt from a file are the learning's: gpdm info's sparse L (now) is the L the
# learning recorded (for the model and the checkpoint; read as even, key removed, it is not).
same_L() { # FILE: gpdm info's total equals the file's objective to 1e-9
  local t
  t=$("$GPDM" info "$1" 2>/dev/null | awk '$1 == "total" {print $2}')
  python3 -c "import sys; a, b = float('$t'), float('$(key objective "$1")'); sys.exit(0 if abs(a - b) <= 1e-9 * abs(b) else 1)" 2>/dev/null
}
same_L "$T/s.gpdm" && ok || bad "gpdm info's sparse L is not the recorded one"

# --- interrupted and resumed: the placement and the sets carry over ---
GPDM_TEST_INTERRUPT_AT=12 "$GPDM" "${L[@]}" --inducing-placement spread -q -o "$T/r.gpdm" 2>"$T/e"
rc=$?
[ $rc -eq 130 ] && [ "$(key learn.inducing_placement "$T/r.gpdm.ckpt")" = spread ] && ok \
  || { bad "interrupt (rc $rc)"; cat "$T/e"; }
same_L "$T/r.gpdm.ckpt" && ok || bad "checkpoint: gpdm info's sparse L is not the recorded one"
"$GPDM" learn --resume -o "$T/r.gpdm" -q 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ "$(key learn.inducing_placement "$T/r.gpdm")" = spread ] \
  && [ "$(key iterations "$T/r.gpdm")" = 30 ] && ok || { bad "resume (rc $rc)"; cat "$T/e"; }
same_L "$T/r.gpdm" && ok || bad "resumed model: gpdm info's sparse L is not the recorded one"

# --- usage errors ---
usage() { # ARGS... ; expects exit 2, one stderr line matching $NEEDLE
  "$GPDM" "$@" -o "$T/u.gpdm" >"$T/o" 2>"$T/e"
  local rc=$?
  [ $rc -eq 2 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q -- "$NEEDLE" "$T/e" && [ ! -e "$T/u.gpdm" ] && ok \
    || { bad "usage error for '$*' (rc $rc)"; cat "$T/e"; }
}
NEEDLE="--inducing-placement must be even or spread, got 'time'" usage "${L[@]}" --inducing-placement time
NEEDLE="--inducing-placement spread needs --inducing M" \
  usage learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --inducing-placement spread
NEEDLE="cannot be given with --resume" usage learn --resume="$T/s.gpdm" --inducing-placement even

# --- model files ---
grep -v '^learn\.inducing_placement ' "$T/s.gpdm" >"$T/old.gpdm"
"$GPDM" info "$T/old.gpdm" >"$T/o" 2>"$T/e" && ok || { bad "a model without the key"; cat "$T/e"; }
same_L "$T/old.gpdm" && bad "read as even, the spread model's L is unchanged" || ok
sed 's/^learn\.inducing_placement spread$/learn.inducing_placement clock/' "$T/s.gpdm" >"$T/bad.gpdm"
"$GPDM" info "$T/bad.gpdm" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] \
  && grep -Eq "bad.gpdm:[0-9]+: 'learn.inducing_placement' must be even or spread" "$T/e" && ok \
  || { bad "bad learn.inducing_placement (rc $rc)"; cat "$T/e"; }

finish
