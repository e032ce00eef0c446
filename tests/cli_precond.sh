#!/usr/bin/env bash
# Command-line tests of the Laplace preconditioner (gen/precond.h; `--precond` of gpdm sample
# and gpdm crowd), on a small model learned here (07_01, subsample 4):
# - `gpdm sample --precond laplace` on both backends writes every chain, records "precond":
#   "laplace" in sample.json, and accepts (mean acceptance > 0.3); laplace is gpdm sample's
#   default and off gpdm crowd's (each recorded);
# - DETERMINISM holds with it: chain 2 of a 3-chain and of a 6-chain run with random start
#   frames is the same file byte for byte (each start's factor is built in blocks of its own);
# - `gpdm crowd --precond laplace` makes a crowd and records it in crowd.json, at its
#   temperature rule tau = (variety / 0.25)^2;
# - bad values exit 2 with one line naming the flag.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
need_cmd python3
tmpdir precond
json() { python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(eval(sys.argv[2]))' "$1" "$2"; }
MODEL="$T/m.gpdm"
"$GPDM" learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 4 --iters 60 -o "$MODEL" -q ||
  { echo "FAIL: learn"; exit 1; }
S=(-T 40 --leapfrog 6 --warmup 20 --iters 10 --mode markov --seed 5 -q)
has_cl=0
"$GPDM" devices >/dev/null 2>&1 && has_cl=1

for be in ref cl; do
  [ $be = cl ] && [ $has_cl = 0 ] && { echo "note: no OpenCL device, cl runs left out"; continue; }
  out="$T/s_$be"
  if "$GPDM" sample "$MODEL" -n 4 "${S[@]}" --backend $be --precond laplace -o "$out"; then
    n=$(ls "$out"/chain_*.bvh 2>/dev/null | wc -l)
    [ "$n" = 4 ] && ok || bad "$be: $n chain files, want 4"
    [ "$(json "$out/sample.json" 'd["settings"]["precond"]' 2>/dev/null)" = laplace ] && ok ||
      bad "$be: sample.json precond"
    acc=$(json "$out/sample.json" 'd["hmc"]["mean_accept"]' 2>/dev/null || echo 0)
    python3 -c "import sys; sys.exit(0 if float('$acc') > 0.3 else 1)" && ok || bad "$be: acceptance $acc"
  else
    bad "$be: sample --precond laplace failed"
  fi
done
"$GPDM" sample "$MODEL" -n 2 "${S[@]}" -o "$T/def" && [ "$(json "$T/def/sample.json" 'd["settings"]["precond"]')" = laplace ] &&
  ok || bad "gpdm sample's default precond is not laplace"
"$GPDM" sample "$MODEL" -n 2 "${S[@]}" --precond off -o "$T/off" && [ "$(json "$T/off/sample.json" 'd["settings"]["precond"]')" = off ] &&
  ok || bad "--precond off not recorded"
"$GPDM" crowd "$MODEL" -n 2 -T 40 --leapfrog 6 --seed 3 --no-previews -o "$T/coff" -q &&
  [ "$(json "$T/coff/crowd.json" 'd["sampling"]["precond"]')" = off ] && ok || bad "gpdm crowd's default precond is not off"

# determinism: chain 2 of 3 and of 6 chains, random starts
"$GPDM" sample "$MODEL" -n 3 "${S[@]}" --start-frame random --precond laplace -o "$T/d3" &&
  "$GPDM" sample "$MODEL" -n 6 "${S[@]}" --start-frame random --precond laplace -o "$T/d6" &&
  cmp -s "$T/d3/chain_002.bvh" "$T/d6/chain_002.bvh" && ok || bad "chain 2 depends on the number of chains"

# crowd
if "$GPDM" crowd "$MODEL" -n 4 -T 40 --leapfrog 6 --seed 3 --no-previews --precond laplace -o "$T/c" -q; then
  [ "$(json "$T/c/crowd.json" 'd["sampling"]["precond"]')" = laplace ] && ok || bad "crowd.json precond"
  # its temperature rule: (variety / 0.25)^2, 1 at the default variety
  [ "$(json "$T/c/crowd.json" 'd["sampling"]["tau"]')" = 1 ] && ok || bad "crowd tau with laplace"
  "$GPDM" crowd "$MODEL" -n 2 -T 40 --leapfrog 6 --seed 3 --no-previews --precond laplace --variety 0.5 -o "$T/c2" -q &&
    [ "$(json "$T/c2/crowd.json" 'd["sampling"]["tau"]')" = 4 ] && ok || bad "crowd tau with laplace at variety 0.5"
  [ "$(ls "$T/c/agents"/*.bvh 2>/dev/null | wc -l)" = 4 ] && ok || bad "crowd: agents"
else
  bad "crowd --precond laplace failed"
fi

# bad values
for cmd in sample crowd; do
  for v in yes Laplace ""; do
    "$GPDM" $cmd "$MODEL" -n 2 -o "$T/x" --precond "$v" >"$T/o" 2>"$T/e"
    rc=$?
    [ $rc = 2 ] && [ "$(wc -l <"$T/e")" = 1 ] && grep -q -- "--precond" "$T/e" && ok ||
      bad "$cmd --precond '$v': rc $rc, $(cat "$T/e")"
  done
done
finish cli_precond
