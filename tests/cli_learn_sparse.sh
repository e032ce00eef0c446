#!/usr/bin/env bash
# Command-line tests of `gpdm learn --inducing M [--sparse dtc|fitc]` (the sparse objective,
# docs/sparse.md) on 07_01 + 07_02 subsampled by 4 (N 162, S 2):
# - a sparse run exits 0, lowers L, says it used the sparse objective and records
#   learn.inducing / learn.sparse in the model; FITC and the closed-form W mode run too;
# - M >= N falls back to the exact objective with a note (learn.inducing 0), and gives the
#   exact run's model byte for byte;
# - an interrupted sparse run resumes sparse (the checkpoint carries the keys);
# - usage errors exit 2 with one line: M < 2q + 1, a negative or non-numeric M, an unknown
#   form, --sparse without --inducing, --inducing with --resume;
# - a model file without the keys (written before they existed) still loads; a bad
#   learn.sparse value is refused naming its line.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
tmpdir sparse
L=(learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -m "$D/cmu/07_02.amc" --subsample 4)

# --- a sparse run ---
"$GPDM" "${L[@]}" --iters 40 --inducing 20 -o "$T/s.gpdm" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ -s "$T/s.gpdm" ] && ok || { bad "sparse learn (rc $rc)"; cat "$T/e"; }
grep -q "^gpdm: note: sparse objective (dtc, M = 20 inducing points per GP, N 162)" "$T/e" && ok \
  || { bad "sparse note"; cat "$T/e"; }
[ "$(key learn.inducing "$T/s.gpdm")" = 20 ] && [ "$(key learn.sparse "$T/s.gpdm")" = dtc ] \
  && [ "$(key N "$T/s.gpdm")" = 162 ] && [ "$(key S "$T/s.gpdm")" = 2 ] && ok || bad "keys recorded"
fi_=$(key objective_init "$T/s.gpdm")
ff=$(key objective "$T/s.gpdm")
python3 -c "import sys; a, b = float('$fi_'), float('$ff'); sys.exit(0 if b < a - 1000 else 1)" \
  && ok || bad "L fell: $fi_ -> $ff"
"$GPDM" info "$T/s.gpdm" >"$T/i" 2>&1 && ok || { bad "gpdm info of a sparse model"; cat "$T/i"; }

# FITC, and the closed-form W update on the sparse objective
"$GPDM" "${L[@]}" --iters 20 --inducing 20 --sparse fitc -o "$T/f.gpdm" -q 2>"$T/e" \
  && [ "$(key learn.sparse "$T/f.gpdm")" = fitc ] && ok || { bad "fitc"; cat "$T/e"; }
"$GPDM" "${L[@]}" --iters 20 --inducing 20 --w-every 5 -o "$T/w.gpdm" -q 2>"$T/e" \
  && [ "$(key w_mode "$T/w.gpdm")" = closed-form ] && ok || { bad "sparse closed-form W"; cat "$T/e"; }
# 2q + 1 itself is allowed (q 2: M 5)
"$GPDM" "${L[@]}" --iters 5 --inducing 5 -d 2 -o "$T/q2.gpdm" -q 2>"$T/e" && ok \
  || { bad "M = 2q + 1"; cat "$T/e"; }

# --- M >= N: the exact objective, with a note ---
"$GPDM" "${L[@]}" --iters 10 --inducing 5000 -o "$T/x.gpdm" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && grep -q "^gpdm: note: --inducing 5000 >= N = 162 frames: learned with the exact objective$" "$T/e" \
  && [ "$(key learn.inducing "$T/x.gpdm")" = 0 ] && ok || { bad "M >= N fallback (rc $rc)"; cat "$T/e"; }
"$GPDM" "${L[@]}" --iters 10 -o "$T/ex.gpdm" -q 2>"$T/e"
cmp -s "$T/x.gpdm" "$T/ex.gpdm" && ok || bad "M >= N model differs from the exact run's"

# --- interrupted and resumed: stays sparse ---
GPDM_TEST_INTERRUPT_AT=7 "$GPDM" "${L[@]}" --iters 15 --inducing 20 -o "$T/r.gpdm" -q 2>"$T/e"
rc=$?
[ $rc -eq 130 ] && [ "$(key learn.inducing "$T/r.gpdm.ckpt")" = 20 ] && ok || { bad "interrupt (rc $rc)"; cat "$T/e"; }
"$GPDM" learn --resume -o "$T/r.gpdm" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ "$(key learn.inducing "$T/r.gpdm")" = 20 ] && [ "$(key iterations "$T/r.gpdm")" = 15 ] \
  && grep -q "sparse objective (dtc, M = 20" "$T/e" && ok || { bad "resume sparse (rc $rc)"; cat "$T/e"; }

# --- usage errors: exit 2, one line ---
usage() { # ARGS... ; expects exit 2, one stderr line matching $NEEDLE
  "$GPDM" "$@" -o "$T/u.gpdm" >"$T/o" 2>"$T/e"
  local rc=$?
  [ $rc -eq 2 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q -- "$NEEDLE" "$T/e" && [ ! -e "$T/u.gpdm" ] && ok \
    || { bad "usage error for '$*' (rc $rc)"; cat "$T/e"; }
}
NEEDLE="at least 2q + 1 = 7" usage "${L[@]}" --inducing 6
NEEDLE="--inducing needs an integer" usage "${L[@]}" --inducing -1
NEEDLE="--inducing needs an integer" usage "${L[@]}" --inducing many
NEEDLE="--sparse must be dtc or fitc" usage "${L[@]}" --inducing 20 --sparse vfe
NEEDLE="--sparse fitc needs --inducing" usage "${L[@]}" --sparse fitc
NEEDLE="cannot be given with --resume" usage learn --resume="$T/s.gpdm" --inducing 20

# --- model files: old ones load, bad values are refused ---
grep -v '^learn\.inducing \|^learn\.sparse ' "$T/s.gpdm" >"$T/old.gpdm"
"$GPDM" info "$T/old.gpdm" >"$T/o" 2>"$T/e" && ok || { bad "a model without the keys"; cat "$T/e"; }
sed 's/^learn\.sparse dtc$/learn.sparse vfe/' "$T/s.gpdm" >"$T/bad.gpdm"
"$GPDM" info "$T/bad.gpdm" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 1 ] && grep -Eq "bad.gpdm:[0-9]+: 'learn.sparse' must be dtc or fitc" "$T/e" && ok \
  || { bad "bad learn.sparse (rc $rc)"; cat "$T/e"; }
sed 's/^learn\.inducing 20$/learn.inducing -4/' "$T/s.gpdm" >"$T/bad2.gpdm"
"$GPDM" info "$T/bad2.gpdm" >"$T/o" 2>"$T/e"
[ $? -eq 1 ] && grep -q "bad2.gpdm:" "$T/e" && ok || { bad "negative learn.inducing"; cat "$T/e"; }

finish
