#!/usr/bin/env bash
# Command-line tests of sampling with the sparse predictors (gen/gen_pred.h; docs/sparse.md,
# "Sampling from a sparse model"), on 07_01 subsampled by 4 (N 79, N_d 77, q 3):
# - a model learned with --inducing 20 samples (gpdm sample, gpdm crowd) with its sparse
#   predictor by default: files written and valid, sample.json / crowd.json record
#   "predictor" {form sparse, kind, inducing, pairs, frames}, the summary line names it; the
#   same seed twice gives identical files; --predictor exact on it runs the exact predictor;
# - an exact model with N_d >= 200 (07_01 at full rate) samples with the sparse dtc predictor
#   over N_d / 2 spread points by default (gen_pred.h AUTO RULE, rule "auto", named in the
#   summary), --predictor exact and --inducing M override it;
# - an exact model samples exactly by default, and with --predictor sparse --inducing M,
#   --inducing M alone, or --sparse fitc --inducing M sparsely (crowd too);
# - gpdm info of the sparse model prints the sparse L's terms (no N x N matrix);
# - usage errors exit 2 with one line (an exact predictor with --inducing or --sparse, bad
#   values); a sparse predictor on an exact model without M, and M < 2q + 1, exit 1 with one
#   line and write nothing; --help lists the three flags in both commands;
# - with an OpenCL device, --backend cl on the sparse model runs too.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
tmpdir sample-sparse
L=(learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 4 --iters 60 -q)
"$GPDM" "${L[@]}" --inducing 20 -o "$T/s.gpdm" || { echo "FAIL: sparse learn"; exit 1; }
"$GPDM" "${L[@]}" -o "$T/x.gpdm" || { echo "FAIL: exact learn"; exit 1; }
S=(-n 3 -T 30 --warmup 5 --iters 3 --leapfrog 3)

# pred FILE.json KEY exact [PAIRS FRAMES] | pred FILE.json KEY sparse KIND M PAIRS FRAMES [RULE]:
# the "predictor" member under KEY (exact: 77 pairs and 79 frames unless given; RULE: how the
# sparse one was chosen, auto = gen_pred.h's AUTO RULE, whose points are spread)
pred() {
  python3 - "$@" <<'PY'
import json, sys
path, key, form = sys.argv[1:4]
p = json.load(open(path))[key]["predictor"]
assert p["form"] == form, p
if form == "sparse":
    kind, m, pairs, frames = sys.argv[4], int(sys.argv[5]), int(sys.argv[6]), int(sys.argv[7])
    assert p["kind"] == kind and p["inducing"] == m and p["pairs"] == pairs and p["frames"] == frames, p
    if len(sys.argv) > 8:
        assert p["rule"] == sys.argv[8], p
        assert sys.argv[8] != "auto" or p["placement"] == "spread", p
    if len(sys.argv) > 9:
        assert p["placement"] == sys.argv[9], p
else:
    pairs, frames = (int(sys.argv[4]), int(sys.argv[5])) if len(sys.argv) > 5 else (77, 79)
    assert "inducing" not in p and "rule" not in p and p["pairs"] == pairs and p["frames"] == frames, p
PY
}
# valid DIR N: N chain BVH files of 30 frames, no temporaries
valid() {
  local d=$1 n=$2 i
  for ((i = 0; i < n; i++)); do
    f=$(printf "%s/chain_%03d.bvh" "$d" "$i")
    head -1 "$f" 2>/dev/null | grep -qx HIERARCHY && grep -q "^Frames: 30$" "$f" || return 1
  done
  ! ls "$d" | grep -q '\.tmp\.'
}

# --- a sparse model: its sparse predictor by default ---
"$GPDM" sample "$T/s.gpdm" -o "$T/a" "${S[@]}" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && valid "$T/a" 3 && [ -s "$T/a/latent.csv" ] && ok || { bad "sample a sparse model (rc $rc)"; tail -3 "$T/e"; }
pred "$T/a/sample.json" settings sparse dtc 20 20 20 && ok || bad "sample.json: the model's sparse predictor"
grep -q "^gpdm: wrote 3 motion(s) to $T/a (.*; predictor sparse dtc, M 20 (20 pairs, 20 frames);" "$T/e" && ok \
  || { bad "summary names the predictor"; tail -1 "$T/e"; }
"$GPDM" info "$T/a/chain_001.bvh" >"$T/i" 2>&1 && ok || { bad "gpdm info on a written BVH"; cat "$T/i"; }
"$GPDM" sample "$T/s.gpdm" -o "$T/a2" "${S[@]}" -q 2>"$T/e" && cmp -s "$T/a/chain_002.bvh" "$T/a2/chain_002.bvh" \
  && cmp -s "$T/a/latent.csv" "$T/a2/latent.csv" && ok || bad "same seed, different files (sparse)"
"$GPDM" sample "$T/s.gpdm" -o "$T/b" "${S[@]}" --predictor exact -q 2>"$T/e" && valid "$T/b" 3 \
  && pred "$T/b/sample.json" settings exact && ok || { bad "--predictor exact on a sparse model"; cat "$T/e"; }
"$GPDM" sample "$T/s.gpdm" -o "$T/c" "${S[@]}" --sparse fitc --inducing 30 --mode markov -q 2>"$T/e" \
  && valid "$T/c" 3 && pred "$T/c/sample.json" settings sparse fitc 30 30 30 && ok \
  || { bad "--sparse fitc --inducing 30 over the model's"; cat "$T/e"; }

# --- an exact model: exact by default, sparse on request ---
"$GPDM" sample "$T/x.gpdm" -o "$T/d" "${S[@]}" -q 2>"$T/e" && pred "$T/d/sample.json" settings exact \
  && ok || { bad "exact model: exact by default"; cat "$T/e"; }
"$GPDM" sample "$T/x.gpdm" -o "$T/f" "${S[@]}" --predictor sparse --inducing 25 -q 2>"$T/e" && valid "$T/f" 3 \
  && pred "$T/f/sample.json" settings sparse dtc 25 25 25 && ok || { bad "--predictor sparse --inducing 25"; cat "$T/e"; }
"$GPDM" sample "$T/x.gpdm" -o "$T/g" "${S[@]}" --inducing 100 -q 2>"$T/e" \
  && pred "$T/g/sample.json" settings sparse dtc 100 77 79 && ok || { bad "--inducing 100 alone (capped)"; cat "$T/e"; }

# --- the AUTO RULE (gen_pred.h): an exact model with >= 200 dynamics pairs samples sparsely ---
# (07_01 at full rate: N 316, N_d 314; a few iterations are enough for the rule)
"$GPDM" learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --iters 3 -q -o "$T/big.gpdm" \
  || { echo "FAIL: full-rate learn"; exit 1; }
"$GPDM" sample "$T/big.gpdm" -o "$T/ba" "${S[@]}" 2>"$T/e" && valid "$T/ba" 3 \
  && pred "$T/ba/sample.json" settings sparse dtc 157 157 157 auto && ok \
  || { bad "N_d 314 exact model: sparse M 157 by the AUTO RULE"; cat "$T/e"; }
grep -q "predictor sparse dtc, M 157 (157 pairs, 157 frames; auto: 314 pairs >= 200, M = N_d / 2);" "$T/e" && ok \
  || { bad "summary names the AUTO RULE"; tail -1 "$T/e"; }
"$GPDM" sample "$T/big.gpdm" -o "$T/bx" "${S[@]}" --predictor exact -q 2>"$T/e" \
  && pred "$T/bx/sample.json" settings exact 314 316 && ok || { bad "--predictor exact overrides the AUTO RULE"; cat "$T/e"; }
"$GPDM" sample "$T/big.gpdm" -o "$T/bm" "${S[@]}" --inducing 60 -q 2>"$T/e" \
  && pred "$T/bm/sample.json" settings sparse dtc 60 60 60 asked spread && ok ||
  { bad "--inducing 60 beats the rule's M, placed by the poses on an exact model"; cat "$T/e"; }
cmp -s "$T/ba/chain_001.bvh" "$T/bx/chain_001.bvh" && bad "the AUTO RULE's motions equal the exact predictor's" || ok
pred "$T/a/sample.json" settings sparse dtc 20 20 20 model && ok || bad "a sparse model's own predictor: rule model"

# --- crowds ---
C=(-n 4 -T 30 --preset fast --no-previews -q)
"$GPDM" crowd "$T/s.gpdm" -o "$T/cr" "${C[@]}" 2>"$T/e" && [ -s "$T/cr/scene.gltf" ] \
  && [ "$(ls "$T/cr/agents/"*.bvh | wc -l)" -eq 4 ] && pred "$T/cr/crowd.json" sampling sparse dtc 20 20 20 && ok \
  || { bad "crowd from a sparse model"; cat "$T/e"; }
"$GPDM" crowd "$T/x.gpdm" -o "$T/cx" "${C[@]}" --predictor sparse --inducing 30 2>"$T/e" \
  && [ "$(ls "$T/cx/agents/"*.bvh | wc -l)" -eq 4 ] && pred "$T/cx/crowd.json" sampling sparse dtc 30 30 30 && ok \
  || { bad "crowd --predictor sparse --inducing 30 on an exact model"; cat "$T/e"; }

# --- gpdm info: the sparse L's terms ---
"$GPDM" info "$T/s.gpdm" >"$T/i" 2>&1 && grep -q "^objective   sparse (dtc, M = 20 inducing points per GP)" "$T/i" \
  && grep -q "D/2 ln|Sigma_Y|" "$T/i" && ok || { bad "info of a sparse model"; cat "$T/i"; }
"$GPDM" info "$T/s.gpdm" --json | python3 -c "
import json, sys
j = json.load(sys.stdin)
assert j['terms_form'] == 'sparse' and j['inducing'] == 20 and j['sparse'] == 'dtc', j
assert abs(j['terms']['total'] - j['objective']) <= 1e-6 * abs(j['objective']), (j['terms']['total'], j['objective'])
" && ok || bad "info --json of a sparse model: the sparse L is the model's objective"
"$GPDM" info "$T/x.gpdm" --json | python3 -c "import json, sys; assert json.load(sys.stdin)['terms_form'] == 'exact'" \
  && ok || bad "info --json of an exact model"

# --- errors ---
refused() { # RC CMD NEEDLE ARGS...: exit RC, one line "gpdm: ..." with NEEDLE, no files (no
  # folder either after a usage error)
  local want=$1 cmd=$2 needle=$3; shift 3
  rm -rf "$T/u"
  "$GPDM" "$cmd" "$@" -o "$T/u" >"$T/o" 2>"$T/e"
  local rc=$?
  [ $rc -eq "$want" ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "^gpdm: .*$needle" "$T/e" \
    && [ ! -e "$T/u/chain_000.bvh" ] && [ ! -e "$T/u/crowd.json" ] && { [ "$want" -ne 2 ] || [ ! -e "$T/u" ]; } \
    && ok || { bad "'$cmd $*' (rc $rc, want $want)"; cat "$T/e"; }
}
usage() { refused 2 "$1" "$1: .*$2" "${@:3}"; }   # usage errors name the command
failing() { refused 1 "$@"; }
usage sample "takes no inducing points" "$T/s.gpdm" "${S[@]}" --predictor exact --inducing 20
usage sample "takes no inducing points" "$T/x.gpdm" "${S[@]}" --predictor exact --sparse fitc
usage sample "--predictor must be auto, exact or sparse" "$T/x.gpdm" "${S[@]}" --predictor dense
usage sample "--inducing needs an integer >= 1" "$T/x.gpdm" "${S[@]}" --inducing 0
usage sample "--inducing needs an integer >= 1" "$T/x.gpdm" "${S[@]}" --inducing many
usage sample "--sparse must be dtc or fitc" "$T/x.gpdm" "${S[@]}" --sparse vfe
usage crowd "takes no inducing points" "$T/x.gpdm" -n 2 --predictor exact --inducing 20
usage crowd "--inducing needs an integer >= 1" "$T/x.gpdm" -n 2 --inducing -3
failing sample "a sparse predictor needs a number of inducing points (--inducing M)" "$T/x.gpdm" "${S[@]}" --predictor sparse
failing sample "at least 2q + 1 = 7" "$T/x.gpdm" "${S[@]}" --inducing 6
failing crowd "a sparse predictor needs a number of inducing points" "$T/x.gpdm" -n 2 --sparse fitc --no-previews
for cmd in sample crowd; do
  h=$("$GPDM" "$cmd" --help)
  for f in --predictor --inducing --sparse; do
    grep -q -- "^      $f " <<<"$h" && ok || bad "$cmd --help lacks $f"
  done
done

# --- cl backend on the sparse predictor (when a device exists) ---
if "$GPDM" devices >/dev/null 2>&1; then
  "$GPDM" sample "$T/s.gpdm" -o "$T/cl" "${S[@]}" --backend cl -q 2>"$T/e" && valid "$T/cl" 3 \
    && grep -q '"backend": "cl"' "$T/cl/sample.json" && pred "$T/cl/sample.json" settings sparse dtc 20 20 20 \
    && ok || { bad "--backend cl on a sparse model"; cat "$T/e"; }
else
  echo "no OpenCL device: --backend cl not tried"
fi

finish
