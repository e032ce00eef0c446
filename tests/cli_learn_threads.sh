#!/usr/bin/env bash
# `gpdm learn --threads`: the ref backend on 1 and 2 threads writes byte-identical models
# (one sequence and two, GPDM and GP-LVM, W learned and closed-form), the summary names the
# 2 threads, bad values are usage errors (exit 2, one line), and --resume takes --threads.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf cmu/07_02.amc
tmpdir threads
A="$D/cmu/07.asf"
M="$D/cmu/07_01.amc"

# name, then the options of one learning run: 1 thread vs 2 threads, byte for byte
same() {
  local name=$1
  shift
  "$GPDM" learn -a "$A" "$@" --backend ref --threads 1 -o "$T/$name.1.gpdm" -q 2>"$T/e1"
  local r1=$?
  "$GPDM" learn -a "$A" "$@" --backend ref --threads 2 -o "$T/$name.2.gpdm" -v 2>"$T/e2"
  local r2=$?
  if [ $r1 -ne 0 ] || [ $r2 -ne 0 ]; then
    bad "$name: exit $r1 / $r2"
    cat "$T/e1" "$T/e2"
    return
  fi
  cmp -s "$T/$name.1.gpdm" "$T/$name.2.gpdm" && ok || bad "$name: models differ between 1 and 2 threads"
  grep -q "^gpdm: wrote .*backend ref, 2 threads)" "$T/e2" && ok || { bad "$name: summary does not name 2 threads"; tail -3 "$T/e2"; }
}
same gpdm -m "$M" --subsample 4 --iters 40
same two -m "$M" -m "$D/cmu/07_02.amc" --subsample 5 --iters 25 --q-dim 2
same lbfgs -m "$M" --subsample 4 --iters 30 --optimizer lbfgs --lambda 1
same wevery -m "$M" --subsample 4 --iters 30 --w-every 10
same gplvm -m "$M" --subsample 4 --iters 30 --lambda 0

# the default (auto) is the same model too; 1 thread does not name threads
"$GPDM" learn -a "$A" -m "$M" --subsample 4 --iters 40 --backend ref -o "$T/auto.gpdm" -q
cmp -s "$T/auto.gpdm" "$T/gpdm.1.gpdm" && ok || bad "--threads auto: another model"
"$GPDM" learn -a "$A" -m "$M" --subsample 4 --iters 5 --backend ref --threads 1 -o "$T/one.gpdm" -v 2>"$T/e"
grep -q "^gpdm: wrote .*backend ref)" "$T/e" && ok || { bad "1 thread: summary"; tail -2 "$T/e"; }

# --resume accepts --threads and goes on identically
"$GPDM" learn --resume="$T/gpdm.1.gpdm" -o "$T/r1.gpdm" --iters 60 --threads 1 -q 2>"$T/e1"
r1=$?
"$GPDM" learn --resume="$T/gpdm.1.gpdm" -o "$T/r2.gpdm" --iters 60 --threads 2 -q 2>"$T/e2"
r2=$?
[ $r1 -eq 0 ] && [ $r2 -eq 0 ] && cmp -s "$T/r1.gpdm" "$T/r2.gpdm" && grep -q "^iterations 60$" "$T/r2.gpdm" \
  && ok || { bad "resume with --threads: exit $r1 / $r2"; cat "$T/e1" "$T/e2"; }

# usage errors
for v in 0 -1 two 1.5 ""; do
  "$GPDM" learn -a "$A" -m "$M" -o "$T/x.gpdm" --threads "$v" >"$T/o" 2>"$T/e"
  rc=$?
  [ $rc -eq 2 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q -- "--threads" "$T/e" && [ ! -e "$T/x.gpdm" ] \
    && ok || { bad "--threads '$v': exit $rc"; cat "$T/e"; }
done
"$GPDM" learn --help | grep -q -- "--threads N" && ok || bad "--help lists --threads"

finish
