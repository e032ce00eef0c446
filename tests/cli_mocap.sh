#!/usr/bin/env bash
# Command-line tests of `gpdm info` and `gpdm convert`: real files work; every bad input
# gives exactly one line "gpdm: FILE:LINE: ..." (or "gpdm: FILE: ...") on stderr, exit 1,
# and leaves no output file (and an existing output untouched).
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
tmpdir mocap

# --- good paths ---
"$GPDM" info "$D/cmu/07.asf" >"$T/o" 2>"$T/e" && grep -q "channels    62" "$T/o" && ok || bad "info asf"
"$GPDM" info "$D/cmu/07_01.amc" >"$T/o" 2>"$T/e" && grep -q "frames      316" "$T/o" && ok || bad "info amc (guessed asf)"
"$GPDM" info --json -a "$D/cmu/07.asf" "$D/cmu/07_01.amc" >"$T/j" && python3 -m json.tool "$T/j" >/dev/null && ok || bad "info --json"
python3 - "$T/j" <<'PY' && ok || bad "info --json fields"
import json,sys
j=json.load(open(sys.argv[1]))
assert j["frames"]==316 and j["channels"]==62, j
assert abs(j["fps"]-120)<1e-9
assert 3.0 < j["root_travel_m"] < 4.2, j["root_travel_m"]
assert 1.4 < j["height_m"] < 2.0, j["height_m"]
PY
"$GPDM" convert -q -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -o "$T/w.bvh" 2>"$T/e" && [ -s "$T/w.bvh" ] && [ ! -s "$T/e" ] && ok || bad "convert -q to bvh"
"$GPDM" info "$T/w.bvh" >"$T/o" && grep -q "frames      316" "$T/o" && ok || bad "info on converted bvh"
"$GPDM" convert -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -o "$T/w.amc" 2>"$T/e" && grep -q "wrote" "$T/e" && ok || bad "convert to amc"
"$GPDM" info -a "$D/cmu/07.asf" "$T/w.amc" | grep -q "frames      316" && ok || bad "re-read amc"
"$GPDM" convert -q -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -o "$T/m.bvh" --units m && ok || bad "convert --units m"
# a BVH states no unit: info guesses it as preview does (metres here, cm for the data's BVH)
"$GPDM" info --json "$T/m.bvh" >"$T/jm" && python3 - "$T/jm" <<'PY' && ok || bad "info guesses a BVH's unit (m)"
import json,sys
j=json.load(open(sys.argv[1]))
assert j["unit_guessed"] == "m" and j["unit_m"] == 1 and 1.4 < j["height_m"] < 2.0, j
PY
if [ -f "$D/bvh/10_01.bvh" ]; then
  "$GPDM" info --json "$D/bvh/10_01.bvh" >"$T/jb" && python3 - "$T/jb" <<'PY' && ok || bad "info guesses a BVH's unit (cm)"
import json,sys
j=json.load(open(sys.argv[1]))
assert j["unit_guessed"] == "cm" and abs(j["unit_m"] - 0.01) < 1e-12 and 1.4 < j["height_m"] < 1.8, j
assert 1.0 < j["root_travel_m"] < 2.5, j
PY
  "$GPDM" info "$D/bvh/10_01.bvh" | grep -q "cm guessed from the figure's size" && ok || bad "info text names the guessed unit"
fi
"$GPDM" info --json -a "$D/cmu/07.asf" "$D/cmu/07_01.amc" | python3 -c 'import json,sys; j=json.load(sys.stdin); assert "unit_guessed" not in j' && ok || bad "an ASF's unit is not guessed"
"$GPDM" --help | grep -q convert && ok || bad "--help"
# commands that need no OpenCL work without any OpenCL platform
mkdir -p "$T/novendors"
OCL_ICD_VENDORS="$T/novendors" "$GPDM" info "$D/cmu/07.asf" >/dev/null 2>"$T/e" && ok || bad "info without an OpenCL platform: $(cat "$T/e")"
for c in info convert devices; do "$GPDM" $c --help | grep -q usage && ok || bad "$c --help"; done

# --- bad inputs: one line, exit 1, no output ---
expect_fail() { # description, expected regex on the one stderr line, output path, command...
  local what=$1 re=$2 outp=$3; shift 3
  "$@" >"$T/o" 2>"$T/e"; local rc=$?
  local lines; lines=$(wc -l <"$T/e")
  if [ $rc -ne 1 ]; then bad "$what: exit $rc, want 1"; cat "$T/e"; return; fi
  if [ "$lines" -ne 1 ]; then bad "$what: $lines stderr lines, want 1"; cat "$T/e"; return; fi
  if ! grep -Eq "^gpdm: $re" "$T/e"; then bad "$what: message '$(cat "$T/e")' does not match '$re'"; return; fi
  if [ -n "$outp" ] && [ -e "$outp" ]; then bad "$what: left output $outp"; return; fi
  if ls "$T"/*.tmp.* >/dev/null 2>&1; then bad "$what: left a temporary file"; return; fi
  ok
}
printf '' >"$T/empty.amc"
expect_fail "empty amc" "$T/empty.amc:1: " "$T/x.bvh" "$GPDM" convert -a "$D/cmu/07.asf" -m "$T/empty.amc" -o "$T/x.bvh"
head -c 3000 "$D/cmu/07_01.amc" >"$T/trunc.amc"
expect_fail "truncated amc" "$T/trunc.amc:[0-9]+: " "$T/x.bvh" "$GPDM" convert -a "$D/cmu/07.asf" -m "$T/trunc.amc" -o "$T/x.bvh"
sed '5s/.*/root 8.87208 nan -31.7081 5.5217 4.9122 3.70117/' "$D/cmu/07_01.amc" >"$T/nan.amc"
expect_fail "nan in amc" "$T/nan.amc:5: " "$T/x.bvh" "$GPDM" convert -a "$D/cmu/07.asf" -m "$T/nan.amc" -o "$T/x.bvh"
sed '4s/.*/one/' "$D/cmu/07_01.amc" >"$T/frame.amc"
expect_fail "non-numeric frame" "$T/frame.amc:4: " "$T/x.bvh" "$GPDM" convert -a "$D/cmu/07.asf" -m "$T/frame.amc" -o "$T/x.bvh"
sed 's/lfemur/lfemurX/' "$D/cmu/07.asf" >"$T/wrong.asf"
expect_fail "amc vs wrong skeleton" "[^ ]*(wrong.asf|07_01.amc):[0-9]+: .*skeleton" "$T/x.bvh" "$GPDM" convert -a "$T/wrong.asf" -m "$D/cmu/07_01.amc" -o "$T/x.bvh"
head -c 1500 "$D/cmu/07.asf" >"$T/trunc.asf"
expect_fail "truncated asf" "$T/trunc.asf:[0-9]+: " "" "$GPDM" info "$T/trunc.asf"
head -c 4096 /dev/urandom >"$T/junk.bvh"; printf '\0' >>"$T/junk.bvh"
expect_fail "binary junk bvh" "$T/junk.bvh:[0-9]+: " "$T/x.bvh" "$GPDM" convert -m "$T/junk.bvh" -o "$T/x.bvh"
expect_fail "missing file" "$T/nope.amc: " "$T/x.bvh" "$GPDM" convert -a "$D/cmu/07.asf" -m "$T/nope.amc" -o "$T/x.bvh"
expect_fail "unknown type" "$T/e: " "" "$GPDM" info "$T/e"
# an existing output is left untouched by a failing run
echo keep >"$T/keep.bvh"
"$GPDM" convert -a "$D/cmu/07.asf" -m "$T/nan.amc" -o "$T/keep.bvh" 2>/dev/null
[ "$(cat "$T/keep.bvh")" = keep ] && ok || bad "failing convert changed an existing output"
# usage errors exit 2
"$GPDM" convert -m x.amc 2>/dev/null; [ $? -eq 2 ] && ok || bad "missing -o is a usage error"
"$GPDM" convert --bogus 2>/dev/null; [ $? -eq 2 ] && ok || bad "unknown flag is a usage error"
"$GPDM" frobnicate 2>/dev/null; [ $? -eq 2 ] && ok || bad "unknown command"

finish
