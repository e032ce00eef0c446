#!/usr/bin/env bash
# Command-line tests of the sparse objective's OpenCL form (`gpdm learn --inducing M --backend
# cl`, backends sparse-cl / sparse-fitc-cl, docs/sparse.md "OpenCL form") on 07_01 subsampled
# by 2 (N 158) and whole (N 316):
# - --backend cl runs it (the last line says "backend sparse-cl"), the model loads with
#   `gpdm info`, and its L agrees with the --backend ref run's (same iterations from the same
#   start) to 1e-5 relative: the two objectives agree to roundoff, which SCG's 40 steps on
#   this stiff objective amplify (measured 2.8e-9 DTC, 1.9e-7 FITC);
# - the start L (objective_init) agrees to 1e-12: one evaluation, no optimisation between;
# - FITC the same way;
# - --backend auto keeps the exact path's rule: below 200 frames the reference, and from 200
#   on the reference on a CPU OpenCL device (PoCL) and sparse-cl on a GPU, saying which and
#   why in the last line;
# - with no OpenCL platform --backend cl fails in one line (exit 1, no model), auto falls back.
# Skipped (77) without the data or without any OpenCL device.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
need_device
tmpdir sparse-cl
# close A B TOL: |A - B| <= TOL |B|
close() { python3 -c "import sys; a, b = float('$1'), float('$2'); sys.exit(0 if abs(a - b) <= $3 * abs(b) else 1)"; }
L=(learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --iters 40 --inducing 20)

# --- DTC and FITC: cl against ref ---
for form in dtc fitc; do
  be=sparse; [ $form = fitc ] && be=sparse-fitc
  "$GPDM" "${L[@]}" --subsample 2 --sparse $form --backend ref -o "$T/r$form.gpdm" -v 2>"$T/er" \
    || { bad "$form ref run"; cat "$T/er"; }
  "$GPDM" "${L[@]}" --subsample 2 --sparse $form --backend cl -o "$T/c$form.gpdm" -v 2>"$T/ec"
  rc=$?
  [ $rc -eq 0 ] && [ -s "$T/c$form.gpdm" ] && ok || { bad "$form cl run (rc $rc)"; cat "$T/ec"; continue; }
  grep -q "backend $be-cl)$" "$T/ec" && ok || { bad "$form: last line names $be-cl"; cat "$T/ec"; }
  grep -q "backend $be)$" "$T/er" && ok || { bad "$form: ref run names $be"; cat "$T/er"; }
  [ "$(key learn.inducing "$T/c$form.gpdm")" = 20 ] && [ "$(key learn.sparse "$T/c$form.gpdm")" = $form ] \
    && ok || bad "$form: keys recorded"
  "$GPDM" info "$T/c$form.gpdm" >"$T/i" 2>&1 && grep -q "gpdm model" "$T/i" && ok \
    || { bad "$form: gpdm info of the cl model"; cat "$T/i"; }
  i_r=$(key objective_init "$T/r$form.gpdm") i_c=$(key objective_init "$T/c$form.gpdm")
  f_r=$(key objective "$T/r$form.gpdm") f_c=$(key objective "$T/c$form.gpdm")
  close "$i_c" "$i_r" 1e-12 && ok || bad "$form: start L cl $i_c ref $i_r"
  close "$f_c" "$f_r" 1e-5 && ok || bad "$form: learned L cl $f_c ref $f_r"
  python3 -c "import sys; sys.exit(0 if float('$f_c') < float('$i_c') - 1000 else 1)" && ok \
    || bad "$form: L fell: $i_c -> $f_c"
  echo "$form: L ref $i_r -> $f_r, cl $i_c -> $f_c"
done

# --- auto: the exact path's rule ---
"$GPDM" "${L[@]}" --iters 3 --subsample 2 -o "$T/a1.gpdm" -v 2>"$T/e" \
  && grep -q "backend sparse (auto: N 158 < 200)" "$T/e" && ok || { bad "auto below 200 frames"; cat "$T/e"; }
"$GPDM" devices --json >"$T/devs.json" 2>/dev/null
first=$(python3 -c "
import json; d = json.load(open('$T/devs.json'))
print([x for p in d['platforms'] for x in p['devices']][0]['type'].lower())")
"$GPDM" "${L[@]}" --iters 3 --sparse fitc -o "$T/a2.gpdm" -v 2>"$T/e"
rc=$?
if [ "$first" = cpu ]; then want="backend sparse-fitc (auto: the OpenCL device is a CPU)"
else want="backend sparse-fitc-cl (auto: N 316 >= 200, OpenCL GPU)"; fi
[ $rc -eq 0 ] && grep -qF "$want" "$T/e" && ok || { bad "auto at N 316 on a $first device: want '$want'"; cat "$T/e"; }

# --- no OpenCL platform: cl fails in one line, auto falls back ---
NOCL="OCL_ICD_VENDORS=$T/no-vendors"
env "$NOCL" "$GPDM" "${L[@]}" --subsample 2 --backend cl -o "$T/n.gpdm" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q OpenCL "$T/e" && [ ! -e "$T/n.gpdm" ] && ok \
  || { bad "--backend cl without a platform (rc $rc)"; cat "$T/e"; }
env "$NOCL" "$GPDM" "${L[@]}" --iters 3 -o "$T/n2.gpdm" -v 2>"$T/e" \
  && grep -q "backend sparse (auto: no usable OpenCL device)" "$T/e" && ok \
  || { bad "auto without a platform"; cat "$T/e"; }

finish
