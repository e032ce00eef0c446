#!/usr/bin/env bash
# End-to-end determinism: the same command with the same seed gives byte-identical outputs,
# run after run, and the first chains of a run do not depend on how many chains it has.
#   gpdm learn twice (ref; and cl when an OpenCL device exists) -> identical model files;
#   gpdm sample -n 7 twice -> identical chain_NNN.bvh / .amc and latent.csv, and sample.json
#     identical but for its timings; --threads 1 vs 2 -> identical;
#   gpdm sample -n 3 vs -n 7, same seed -> chain_000..002 and their latent.csv rows identical
#     (also with --start-frame random and --mode markov);
#   gpdm convert twice (AMC -> BVH, AMC -> AMC, BVH -> BVH) -> identical;
#   --backend cl sample twice, and -n 3 vs -n 7 on cl -> identical (when a device exists);
#   no output holds a non-finite number.
# Short runs: 07_01 subsampled by 4, 30 iterations, -T 30, few HMC iterations.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
tmpdir determinism
A="$D/cmu/07.asf"
M="$D/cmu/07_01.amc"
LEARN=(learn -a "$A" -m "$M" --subsample 4 --iters 30)
S=(-T 30 --warmup 5 --iters 3 --leapfrog 3 --seed 11)

same() { # what, file1, file2
  if cmp -s "$2" "$3"; then ok; else bad "$1: $2 and $3 differ (cmp: $(cmp "$2" "$3" 2>&1 | head -1))"; fi
}
finite() { # what, files...: no token is a non-finite number (CSV split on commas too)
  local what=$1; shift
  python3 - "$@" <<'PY' && ok || bad "$what: a non-finite number in the output"
import sys
for p in sys.argv[1:]:
    for t in open(p).read().replace(",", " ").split():
        if t.lower().lstrip("+-") in ("nan", "inf", "infinity"):
            print(p, t); sys.exit(1)
PY
}
json_same_but_timings() { # what, a.json, b.json
  python3 - "$2" "$3" <<'PY' && ok || bad "$1: sample.json differs beyond its timings"
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
for j in (a, b):
    j.pop("timings", None)
    j.pop("output", None)
if a != b:
    for k in a:
        if a.get(k) != b.get(k): print("key", k, "differs")
    sys.exit(1)
PY
}
has_cl=0
"$GPDM" devices >/dev/null 2>&1 && has_cl=1

# --- learning ---
"$GPDM" "${LEARN[@]}" -o "$T/m1.gpdm" -q && "$GPDM" "${LEARN[@]}" -o "$T/m2.gpdm" -q && ok || bad "learn"
same "learn twice" "$T/m1.gpdm" "$T/m2.gpdm"
finite "learned model" "$T/m1.gpdm"
if [ $has_cl -eq 1 ]; then
  if "$GPDM" "${LEARN[@]}" --backend cl -o "$T/c1.gpdm" -q 2>"$T/e" && "$GPDM" "${LEARN[@]}" --backend cl -o "$T/c2.gpdm" -q 2>>"$T/e"; then
    ok; same "learn --backend cl twice" "$T/c1.gpdm" "$T/c2.gpdm"
  else
    bad "learn --backend cl: $(cat "$T/e")"
  fi
fi
MODEL="$T/m1.gpdm"

# --- sampling: twice, threads, chain count ---
"$GPDM" sample "$MODEL" -o "$T/a7" -n 7 "${S[@]}" --format both -q 2>"$T/e" || bad "sample a7: $(cat "$T/e")"
"$GPDM" sample "$MODEL" -o "$T/b7" -n 7 "${S[@]}" --format both -q 2>"$T/e" || bad "sample b7: $(cat "$T/e")"
for i in 0 1 2 3 4 5 6; do
  same "sample -n 7 twice, chain $i BVH" "$T/a7/chain_00$i.bvh" "$T/b7/chain_00$i.bvh"
  same "sample -n 7 twice, chain $i AMC" "$T/a7/chain_00$i.amc" "$T/b7/chain_00$i.amc"
done
same "sample -n 7 twice, latent.csv" "$T/a7/latent.csv" "$T/b7/latent.csv"
json_same_but_timings "sample -n 7 twice" "$T/a7/sample.json" "$T/b7/sample.json"
finite "sample outputs" "$T/a7"/chain_*.bvh "$T/a7"/chain_*.amc "$T/a7/latent.csv"
"$GPDM" sample "$MODEL" -o "$T/t1" -n 7 "${S[@]}" --threads 1 -q && "$GPDM" sample "$MODEL" -o "$T/t2" -n 7 "${S[@]}" --threads 2 -q && ok || bad "sample --threads"
for i in 0 3 6; do same "--threads 1 vs 2, chain $i" "$T/t1/chain_00$i.bvh" "$T/t2/chain_00$i.bvh"; done
same "--threads 1 vs 2, latent.csv" "$T/t1/latent.csv" "$T/t2/latent.csv"

prefix_same() { # what, dir3, dir7, ext
  for i in 0 1 2; do same "$1: chain $i" "$2/chain_00$i.$4" "$3/chain_00$i.$4"; done
  local n3; n3=$(wc -l <"$2/latent.csv")
  head -n "$n3" "$3/latent.csv" >"$T/head.csv"
  same "$1: latent.csv rows of chains 0..2" "$2/latent.csv" "$T/head.csv"
}
"$GPDM" sample "$MODEL" -o "$T/a3" -n 3 "${S[@]}" --format both -q || bad "sample -n 3"
prefix_same "-n 3 vs -n 7" "$T/a3" "$T/a7" bvh
for i in 0 1 2; do same "-n 3 vs -n 7: chain $i AMC" "$T/a3/chain_00$i.amc" "$T/a7/chain_00$i.amc"; done
X=(--start-frame random --mode markov --draws 2)
"$GPDM" sample "$MODEL" -o "$T/r3" -n 3 "${S[@]}" "${X[@]}" -q && "$GPDM" sample "$MODEL" -o "$T/r7" -n 7 "${S[@]}" "${X[@]}" -q && ok || bad "random-start runs"
for i in 0 1 2; do same "random start, markov: -n 3 vs -n 7, chain $i" "$T/r3/chain_00${i}_d01.bvh" "$T/r7/chain_00${i}_d01.bvh"; done

# --- convert ---
"$GPDM" convert -a "$A" -m "$M" -o "$T/v1.bvh" -q && "$GPDM" convert -a "$A" -m "$M" -o "$T/v2.bvh" -q && ok || bad "convert amc -> bvh"
same "convert AMC -> BVH twice" "$T/v1.bvh" "$T/v2.bvh"
"$GPDM" convert -a "$A" -m "$M" -o "$T/v1.amc" -q && "$GPDM" convert -a "$A" -m "$M" -o "$T/v2.amc" -q && ok || bad "convert amc -> amc"
same "convert AMC -> AMC twice" "$T/v1.amc" "$T/v2.amc"
"$GPDM" convert -m "$D/bvh/10_01.bvh" -o "$T/w1.bvh" --scale 0.5 -q && "$GPDM" convert -m "$D/bvh/10_01.bvh" -o "$T/w2.bvh" --scale 0.5 -q && ok || bad "convert bvh -> bvh"
same "convert BVH -> BVH twice" "$T/w1.bvh" "$T/w2.bvh"
finite "converted files" "$T/v1.bvh" "$T/v1.amc" "$T/w1.bvh"

# --- OpenCL sampling ---
if [ $has_cl -eq 1 ]; then
  C=(--backend cl "${S[@]}")
  if "$GPDM" sample "$MODEL" -o "$T/c7a" -n 7 "${C[@]}" -q 2>"$T/e" && "$GPDM" sample "$MODEL" -o "$T/c7b" -n 7 "${C[@]}" -q 2>>"$T/e" &&
     "$GPDM" sample "$MODEL" -o "$T/c3" -n 3 "${C[@]}" -q 2>>"$T/e"; then
    ok
    for i in 0 1 2 3 4 5 6; do same "cl sample twice, chain $i" "$T/c7a/chain_00$i.bvh" "$T/c7b/chain_00$i.bvh"; done
    same "cl sample twice, latent.csv" "$T/c7a/latent.csv" "$T/c7b/latent.csv"
    prefix_same "cl -n 3 vs -n 7" "$T/c3" "$T/c7a" bvh
    finite "cl sample outputs" "$T/c7a"/chain_*.bvh "$T/c7a/latent.csv"
  else
    bad "cl sample: $(cat "$T/e")"
  fi
else
  echo "note: no OpenCL device; the cl checks were skipped"
fi

finish
