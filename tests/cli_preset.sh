#!/usr/bin/env bash
# Command-line tests of the sampler presets and the time budget (sample.h PRESETS, TIME
# BUDGET; crowd.h THE PRESETS AND THE TIME BUDGET), on a small model learned here (07_01,
# subsample 4):
# - `gpdm crowd --preset fast|balanced|best` and `gpdm sample --preset ...` run and record
#   the preset and the counts their --help states in crowd.json / sample.json, fast <
#   balanced < best in iterations, fast with fewer pilots; balanced is the defaults (the
#   same files byte for byte); --warmup / --iters / --pool given as well override the preset
#   wherever they stand on the line;
# - --time-budget: a tiny budget takes the floor (warm-up 10, 1 iteration; --draws K keeps K)
#   and says so on stderr (also with -q), with the predicted and actual seconds recorded and
#   the temperature following the counts (tau K held); a generous budget on a tiny crowd keeps
#   the settings' counts and gives the files of the run without a budget. Only recorded
#   settings are asserted, never a wall-clock comparison;
# - bad values (negative, zero, NaN, inf, not a number, an unknown preset) exit 2 with one line.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
need_cmd python3
tmpdir preset
MODEL="$T/m.gpdm"
"$GPDM" learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 4 --iters 60 -o "$MODEL" -q ||
  { echo "FAIL: learn"; exit 1; }
# small and quick: 30 frames, 4 leapfrog steps (the presets set warm-up, iterations, pool)
C=(-n 4 -T 30 --leapfrog 4 --seed 3 --no-previews --max-drift 1)
SM=(-n 2 -T 30 --leapfrog 4 --seed 3)

# json FILE EXPR: prints the python expression EXPR over the parsed FILE (as d)
json() { python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(eval(sys.argv[2]))' "$1" "$2"; }

# --- the presets' counts, as --help states them ---
"$GPDM" crowd --help >"$T/ch" && "$GPDM" sample --help >"$T/sh" && ok || bad "--help"
# help_counts FILE PRESET: "WARMUP ITERS [PER]" from the help's preset table
help_counts() {
  awk -v p="$2" '$1 == p && $2 == "--warmup" { w = $3; i = $5; sub(",", "", i);
    per = ""; for (k = 6; k <= NF; k++) if ($k == "per") per = $(k + 1); print w, i, per; exit }' "$1"
}
declare -A CW CI CP SW SI
for p in fast balanced best; do
  read -r CW[$p] CI[$p] CP[$p] < <(help_counts "$T/ch" $p)
  read -r SW[$p] SI[$p] _ < <(help_counts "$T/sh" $p)
  [ -n "${CW[$p]}" ] && [ -n "${CI[$p]}" ] && [ -n "${CP[$p]}" ] && [ -n "${SW[$p]}" ] &&
    [ -n "${SI[$p]}" ] && ok || bad "the --help tables name preset $p"
done
[ $((CW[fast] + CI[fast])) -lt $((CW[balanced] + CI[balanced])) ] &&
  [ $((CW[balanced] + CI[balanced])) -lt $((CW[best] + CI[best])) ] && ok ||
  bad "crowd help: fast < balanced < best in iterations"
[ $((SW[fast] + SI[fast])) -lt $((SW[balanced] + SI[balanced])) ] &&
  [ $((SW[balanced] + SI[balanced])) -lt $((SW[best] + SI[best])) ] && ok ||
  bad "sample help: fast < balanced < best in iterations"
[ "${CW[best]}" -ge 40 ] && [ "${SW[best]}" -ge 40 ] && ok || bad "best warms up >= 40 (mass matrix)"
grep -q -- "--warmup W .*default ${CW[balanced]}," "$T/ch" && grep -q -- "--iters I .*default ${CI[balanced]})" "$T/ch" &&
  ok || bad "crowd: balanced = the documented defaults"

# --- gpdm crowd: each preset runs and records itself ---
for p in fast balanced best; do
  "$GPDM" crowd "$MODEL" -o "$T/c_$p" "${C[@]}" --preset $p -q 2>"$T/e" && ok ||
    { bad "crowd --preset $p"; cat "$T/e"; continue; }
  got=$(json "$T/c_$p/crowd.json" '"%s %d %d %s" % (d["sampling"]["preset"], d["sampling"]["warmup"], d["sampling"]["iters"], d["sampling"]["pool_rule"])')
  [ "$got" = "$p ${CW[$p]} ${CI[$p]} max(8, ceil(agents / ${CP[$p]})) (crowd.h THE SAMPLER)" ] && ok ||
    bad "crowd.json of --preset $p: '$got'"
done
# balanced is the defaults: the same agents, byte for byte
"$GPDM" crowd "$MODEL" -o "$T/c_default" "${C[@]}" -q && ok || bad "crowd without --preset"
cmp -s "$T/c_default/agents/agent_002.bvh" "$T/c_balanced/agents/agent_002.bvh" &&
  cmp -s "$T/c_default/scene.bin" "$T/c_balanced/scene.bin" && ok ||
  bad "--preset balanced differs from the defaults"
cmp -s "$T/c_fast/agents/agent_002.bvh" "$T/c_balanced/agents/agent_002.bvh" &&
  bad "--preset fast made the same agent as balanced" || ok
# the pools, where the agents are enough to tell them apart (200 agents, 30 frames; for
# best warm-up and iterations given: they override the preset, the pool stays the preset's)
pool_of() { local k=$(( ($1 + $2 - 1) / $2 )); [ $k -lt 8 ] && k=8; echo $k; }
P=(-n 200 -T 30 --leapfrog 4 --no-previews --max-drift 0 --spacing 2)
"$GPDM" crowd "$MODEL" -o "$T/c_pool" "${P[@]}" --warmup 10 --preset best --iters 1 -q && ok ||
  bad "crowd -n 200 --preset best"
got=$(json "$T/c_pool/crowd.json" '"%d %d %d" % (d["sampling"]["warmup"], d["sampling"]["iters"], d["sampling"]["pool"])')
[ "$got" = "10 1 $(pool_of 200 "${CP[best]}")" ] && ok ||
  bad "explicit --warmup/--iters over --preset best: '$got' (want 10 1 $(pool_of 200 "${CP[best]}"))"
"$GPDM" crowd "$MODEL" -o "$T/c_poolf" "${P[@]}" --preset fast -q && ok || bad "crowd -n 200 --preset fast"
got=$(json "$T/c_poolf/crowd.json" 'd["sampling"]["pool"]')
[ "$got" = "$(pool_of 200 "${CP[fast]}")" ] && [ "$got" -lt "$(pool_of 200 "${CP[balanced]}")" ] && ok ||
  bad "fast's pool at 200 agents: $got (balanced's $(pool_of 200 "${CP[balanced]}"))"
[ "$(pool_of 200 "${CP[best]}")" -ge "$(pool_of 200 "${CP[balanced]}")" ] && ok ||
  bad "best's pool is smaller than balanced's"
"$GPDM" crowd "$MODEL" -o "$T/c_pool2" "${C[@]}" --pool 3 --preset best --iters 2 -q && ok || bad "crowd --pool 3 --preset best"
got=$(json "$T/c_pool2/crowd.json" '"%d %d %d %s" % (d["sampling"]["warmup"], d["sampling"]["iters"], d["sampling"]["pool"], d["sampling"]["preset"])')
[ "$got" = "${CW[best]} 2 3 best" ] && ok || bad "--pool/--iters before --preset override it: '$got'"

# --- gpdm sample: each preset runs and records itself (best with fewer iterations given) ---
for p in fast balanced best; do
  extra=(); want_i=${SI[$p]}
  [ $p = best ] && { extra=(--iters 3); want_i=3; }
  "$GPDM" sample "$MODEL" -o "$T/s_$p" "${SM[@]}" --preset $p "${extra[@]}" -q 2>"$T/e" && ok ||
    { bad "sample --preset $p"; cat "$T/e"; continue; }
  got=$(json "$T/s_$p/sample.json" '"%s %d %d" % (d["settings"]["preset"], d["settings"]["warmup"], d["settings"]["iters"])')
  [ "$got" = "$p ${SW[$p]} $want_i" ] && ok || bad "sample.json of --preset $p: '$got'"
done

# --- the time budget: a tiny one takes the floor and says so ---
"$GPDM" crowd "$MODEL" -o "$T/b_tiny" "${C[@]}" --time-budget 0.001 -q >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && ok || { bad "crowd --time-budget 0.001 (rc $rc)"; cat "$T/e"; }
[ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "^gpdm: crowd: warning: --time-budget 0.001 s is too short: even the floor (warm-up 10, 1 iteration(s))" "$T/e" &&
  ok || { bad "tiny budget: one warning line, also with -q"; cat "$T/e"; }
python3 - "$T/b_tiny/crowd.json" "$T/c_default/crowd.json" <<'PY' && ok || bad "tiny budget: crowd.json"
import json, sys
d = json.load(open(sys.argv[1]))["sampling"]; ref = json.load(open(sys.argv[2]))["sampling"]
b = d["time_budget"]
assert (d["warmup"], d["iters"]) == (10, 1), (d["warmup"], d["iters"])
assert (b["warmup"], b["iters"], b["wanted_warmup"], b["wanted_iters"]) == (10, 1, 20, 3), b
assert b["fits"] is False and b["trimmed"] is True and b["budget_s"] == 0.001, b
for k in ("predicted_s", "actual_s", "eval_all_chains_s", "eval_warmup_chains_s", "spent_before_hmc_s"):
    assert isinstance(b[k], float) and b[k] > 0, (k, b[k])
assert b["predicted_s"] > b["budget_s"], b
assert b["evals_per_iteration"] == 5, b   # round(4 x 1.2): the longest jittered trajectory
# the temperature follows the counts (tau K held: 23 iterations -> 11)
assert ref["tau"] > 1.01, ref["tau"]
assert abs(d["tau"] / ref["tau"] - 23.0 / 11.0) < 1e-9, (d["tau"], ref["tau"])
assert "time_budget" not in ref
PY
# the same for gpdm sample, with --draws 3: the floor keeps 3 iterations
"$GPDM" sample "$MODEL" -o "$T/sb_tiny" "${SM[@]}" --draws 3 --time-budget 1e-4 -q >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "^gpdm: sample: warning: --time-budget 0.0001 s is too short: even the floor (warm-up 10, 3 iteration(s))" "$T/e" &&
  ok || { bad "sample tiny budget (rc $rc)"; cat "$T/e"; }
python3 - "$T/sb_tiny/sample.json" <<'PY' && ok || bad "sample tiny budget: sample.json"
import json, sys
d = json.load(open(sys.argv[1])); s = d["settings"]; b = d["time_budget"]
assert (s["warmup"], s["iters"], s["time_budget_s"]) == (10, 3, 1e-4), s
assert (b["wanted_warmup"], b["wanted_iters"], b["fits"]) == (100, 100, False), b
assert b["predicted_s"] > 0 and b["actual_s"] > 0, b
assert len(d["motions"]) == 6, len(d["motions"])
PY

# --- a generous budget on a tiny crowd: the settings' counts, the same files ---
"$GPDM" crowd "$MODEL" -o "$T/b_big" "${C[@]}" --time-budget 3600 >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && ok || { bad "crowd --time-budget 3600 (rc $rc)"; cat "$T/e"; }
grep -q "^budget 3600 s: warm-up 20, 3 sampling iteration(s), the settings': they fit (probe: .* predicted [0-9.]* s to the end of HMC)$" "$T/e" &&
  ok || { bad "the budget's choice on stderr"; grep budget "$T/e"; }
grep -q "warning" "$T/e" && bad "a warning with a generous budget" || ok
grep -q "  time budget 3600 s: warm-up 20, 3 iteration(s) (tau .*); sampler to the end of HMC predicted .* s, took .* s" "$T/o" &&
  ok || { bad "summary: predicted and actual"; cat "$T/o"; }
python3 - "$T/b_big/crowd.json" <<'PY' && ok || bad "generous budget: crowd.json"
import json, sys
d = json.load(open(sys.argv[1]))["sampling"]; b = d["time_budget"]
assert (d["warmup"], d["iters"], b["warmup"], b["iters"]) == (20, 3, 20, 3), b
assert b["fits"] is True and b["trimmed"] is False and b["budget_s"] == 3600, b
assert 0 < b["predicted_s"] <= 3600 and b["actual_s"] > 0, b
PY
cmp -s "$T/c_default/agents/agent_001.bvh" "$T/b_big/agents/agent_001.bvh" && ok ||
  bad "a budget that keeps the counts changed the agents"
"$GPDM" sample "$MODEL" -o "$T/sb_big" "${SM[@]}" --preset fast --time-budget 3600 -q 2>"$T/e" && [ ! -s "$T/e" ] && ok ||
  { bad "sample --time-budget 3600"; cat "$T/e"; }
cmp -s "$T/s_fast/chain_001.bvh" "$T/sb_big/chain_001.bvh" && cmp -s "$T/s_fast/latent.csv" "$T/sb_big/latent.csv" &&
  ok || bad "sample: a budget that keeps the counts changed the motions"
got=$(json "$T/sb_big/sample.json" '"%d %d %s" % (d["time_budget"]["warmup"], d["time_budget"]["iters"], d["time_budget"]["fits"])')
[ "$got" = "${SW[fast]} ${SI[fast]} True" ] && ok || bad "sample generous budget: '$got'"

# --- bad values: usage error, exit 2, one line, nothing written ---
for cmd in crowd sample; do
  for arg in "--time-budget -1" "--time-budget 0" "--time-budget nan" "--time-budget inf" \
             "--time-budget 2e6" "--time-budget abc" "--time-budget" "--preset quick" "--preset"; do
    # shellcheck disable=SC2086
    "$GPDM" $cmd "$MODEL" -o "$T/bad" -n 2 $arg >"$T/o" 2>"$T/e"
    rc=$?
    [ $rc -eq 2 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && [ ! -s "$T/o" ] && [ ! -e "$T/bad" ] && ok ||
      { bad "$cmd $arg: rc $rc"; cat "$T/e"; }
  done
  "$GPDM" $cmd "$MODEL" -o "$T/bad" -n 2 --time-budget -1 2>&1 | grep -q "time-budget needs seconds in (0, 1e+06], got '-1'" &&
    ok || bad "$cmd: the budget's error names it"
  "$GPDM" $cmd "$MODEL" -o "$T/bad" -n 2 --preset quick 2>&1 | grep -q "preset must be fast, balanced or best, got 'quick'" &&
    ok || bad "$cmd: the preset's error names it"
done

finish
