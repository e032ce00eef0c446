#!/usr/bin/env bash
# cli_device_faults: the gpdm command under device faults. Each failure exits 1 with a
# "gpdm: " message naming the cause, writes no model file, leaves no temporary behind and
# leaves an existing model untouched:
#   - no OpenCL platform (OCL_ICD_VENDORS = an empty folder): `gpdm devices` and
#     `gpdm learn --backend cl` print one line naming OpenCL; `gpdm info` (ASF, model) and
#     `gpdm learn --backend ref` still work;
#   - --device of a kind this machine lacks (gpu / accelerator), an index out of range, a
#     name matching nothing: one line naming the spec (and the devices, or how to list them);
#   - a kernel that does not compile (GPDM_CL_DIR = a copy of src/cl with objective.cl
#     broken): the first line names clBuildProgram and objective.cl, the build log follows
#     with an objective.cl:LINE error;
#   - `gpdm sample MODEL -o DIR -n 100000000` (when the sample command exists): refused at
#     once with one line naming the number, nothing written to DIR.
# Needs GPDM (binary), GPDM_DATA_DIR (CMU 07.asf / 07_01.amc) and GPDM_SRC (for src/cl).
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
tmpdir devfaults
A="$D/cmu/07.asf"
M="$D/cmu/07_01.amc"
LEARN=(learn -a "$A" -m "$M" --subsample 8 --iters 2 -q)

# a reference model to protect: failures must leave it byte-identical
"$GPDM" "${LEARN[@]}" -o "$T/keep.gpdm" 2>"$T/e" && [ -s "$T/keep.gpdm" ] && ok || { bad "ref learn for the kept model: $(cat "$T/e")"; }
cp "$T/keep.gpdm" "$T/keep.orig"

# expect_fail NAME OUT [ENV...] -- ARGS : exit 1, stderr starts 'gpdm: ', OUT not created,
# keep.gpdm unchanged, no temporary left. Leaves stderr in $T/NAME.err.
expect_fail() {
  local name=$1 out=$2; shift 2
  local envs=()
  while [ "$1" != "--" ]; do envs+=("$1"); shift; done
  shift
  env "${envs[@]}" "$GPDM" "$@" >"$T/$name.out" 2>"$T/$name.err"
  local rc=$?
  [ $rc -eq 1 ] && ok || bad "$name: exit $rc, want 1: $(head -c 600 "$T/$name.err")"
  grep -q '^gpdm: ' "$T/$name.err" && ok || bad "$name: no 'gpdm: ' line: $(head -c 300 "$T/$name.err")"
  [ -z "$out" ] || { [ ! -e "$out" ] && ok || bad "$name: $out was written"; }
  cmp -s "$T/keep.gpdm" "$T/keep.orig" && ok || bad "$name: existing model changed"
  ls "$T"/*.tmp.* >/dev/null 2>&1 && bad "$name: temporary file left: $(ls "$T"/*.tmp.*)" || ok
}
one_line() { [ "$(grep -cv '^$' "$1")" -eq 1 ] && ok || bad "$2: want one stderr line, got: $(cat "$1")"; }

# --- no OpenCL platform -------------------------------------------------------------------
mkdir -p "$T/no-vendors"
NOCL="OCL_ICD_VENDORS=$T/no-vendors"
expect_fail devices "" "$NOCL" -- devices
one_line "$T/devices.err" "devices, no platform"
grep -q 'OpenCL' "$T/devices.err" && ok || bad "devices, no platform: message lacks 'OpenCL'"
expect_fail learn_nocl "$T/nocl.gpdm" "$NOCL" -- "${LEARN[@]}" --backend cl -o "$T/nocl.gpdm"
one_line "$T/learn_nocl.err" "learn --backend cl, no platform"
grep -q 'OpenCL' "$T/learn_nocl.err" && ok || bad "learn, no platform: message lacks 'OpenCL': $(cat "$T/learn_nocl.err")"
expect_fail learn_nocl_over "" "$NOCL" -- "${LEARN[@]}" --backend cl -o "$T/keep.gpdm"
env "$NOCL" "$GPDM" info "$A" >"$T/info.out" 2>"$T/info.err" && grep -q 'ASF' "$T/info.out" && ok ||
  bad "info ASF with no platform: $(cat "$T/info.err")"
env "$NOCL" "$GPDM" info "$T/keep.gpdm" >"$T/infom.out" 2>"$T/infom.err" && grep -q 'gpdm model' "$T/infom.out" && ok ||
  bad "info MODEL with no platform: $(cat "$T/infom.err")"
env "$NOCL" "$GPDM" "${LEARN[@]}" --backend ref -o "$T/ref_nocl.gpdm" 2>"$T/e" && [ -s "$T/ref_nocl.gpdm" ] && ok ||
  bad "learn --backend ref with no platform: $(cat "$T/e")"

# --- the rest needs an OpenCL device ------------------------------------------------------
if ! "$GPDM" devices --json >"$T/devs.json" 2>"$T/devs.err"; then
  skip_rest "no OpenCL device ($(cat "$T/devs.err")): device checks skipped"
fi
read -r ndev types first_name < <(python3 - "$T/devs.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
devs = [x for p in d["platforms"] for x in p["devices"]]
types = ",".join(sorted({x["type"].lower() for x in devs}))
print(len(devs), types, devs[0]["name"].split()[0] if devs else "-")
PY
)

# --- a device kind this machine lacks ------------------------------------------------------
nkinds=0
for kind in gpu accelerator; do
  case ",$types," in *",$kind,"* | *"$kind"*) continue ;; esac
  nkinds=$((nkinds + 1))
  expect_fail "dev_$kind" "$T/$kind.gpdm" -- "${LEARN[@]}" --backend cl --device "$kind" -o "$T/$kind.gpdm"
  one_line "$T/dev_$kind.err" "--device $kind"
  grep -q "'$kind'" "$T/dev_$kind.err" && ok || bad "--device $kind: message does not name the spec"
  { grep -qF "$first_name" "$T/dev_$kind.err" || grep -q "gpdm devices" "$T/dev_$kind.err"; } && ok ||
    bad "--device $kind: message neither lists the devices nor says how: $(cat "$T/dev_$kind.err")"
  expect_fail "devices_$kind" "" -- devices --device "$kind"
done
echo "(device kinds absent here and tested: $nkinds; present: $types)"
expect_fail dev_index "$T/idx.gpdm" -- "${LEARN[@]}" --backend cl --device "$ndev" -o "$T/idx.gpdm"
grep -q "'$ndev'" "$T/dev_index.err" && ok || bad "--device $ndev: spec not named: $(cat "$T/dev_index.err")"
expect_fail dev_pd "$T/pd.gpdm" -- "${LEARN[@]}" --backend cl --device 0:99 -o "$T/pd.gpdm"
expect_fail dev_env "$T/env.gpdm" GPDM_DEVICE=no-such-device-xyz -- "${LEARN[@]}" --backend cl -o "$T/env.gpdm"
grep -q 'GPDM_DEVICE' "$T/dev_env.err" && ok || bad "bad GPDM_DEVICE not named: $(cat "$T/dev_env.err")"

# --- a kernel that does not compile --------------------------------------------------------
if [ -d "$SRC/src/cl" ]; then
  mkdir -p "$T/cl"
  cp "$SRC"/src/cl/*.cl "$SRC"/src/cl/*.clh "$T/cl/"
  printf '\n__kernel void gpdm_broken(__global double *x) { x[0] = 1.0 +* ; }\n' >>"$T/cl/objective.cl"
  expect_fail build "$T/build.gpdm" "GPDM_CL_DIR=$T/cl" -- "${LEARN[@]}" --backend cl -o "$T/build.gpdm"
  grep -m1 '^gpdm: ' "$T/build.err" | grep -q 'clBuildProgram (objective.cl' && ok ||
    bad "build failure: first gpdm line does not name clBuildProgram (objective.cl: $(head -c 400 "$T/build.err")"
  grep -q 'build log' "$T/build.err" && grep -qE 'objective\.cl:[0-9]+' "$T/build.err" && ok ||
    bad "build failure: no build log with objective.cl:LINE: $(head -c 600 "$T/build.err")"
  expect_fail build_over "" "GPDM_CL_DIR=$T/cl" -- "${LEARN[@]}" --backend cl -o "$T/keep.gpdm"
  # the same run with the embedded sources works (the fault was the kernel)
  "$GPDM" "${LEARN[@]}" --backend cl -o "$T/cl_ok.gpdm" 2>"$T/e" && [ -s "$T/cl_ok.gpdm" ] && ok ||
    bad "learn --backend cl with the embedded kernels: $(head -c 600 "$T/e")"
else
  echo "note: no $SRC/src/cl: kernel-build check skipped"
fi

# --- too many chains (gpdm sample) ---------------------------------------------------------
# Must refuse before any work: exit 1 or 2, one line naming the number, nothing written.
# Whether the line also says what fits / that it is too big is reported as a note for now.
if "$GPDM" sample --help >"$T/sample.help" 2>&1 && grep -q -- '--chains' "$T/sample.help"; then
  timeout 60 "$GPDM" sample "$T/keep.gpdm" -o "$T/crowd" -n 100000000 >"$T/sample.out" 2>"$T/sample.err"
  rc=$?
  { [ $rc -eq 1 ] || [ $rc -eq 2 ]; } && ok || bad "sample -n 100000000: exit $rc, want 1 or 2: $(head -c 300 "$T/sample.err")"
  one_line "$T/sample.err" "sample -n 100000000"
  grep -q '^gpdm: .*100000000' "$T/sample.err" && ok || bad "sample -n 100000000: message does not name the number: $(cat "$T/sample.err")"
  [ -z "$(ls -A "$T/crowd" 2>/dev/null)" ] && ok || bad "sample -n 100000000: wrote $(ls "$T/crowd" | head -3)"
  grep -qiE 'too (big|large|many)|at most|[0-9] *\.\. *[0-9]|fit|max' "$T/sample.err" ||
    echo "note: sample -n 100000000 message says neither the limit nor 'too big': $(cat "$T/sample.err")"
else
  echo "note: no 'gpdm sample' command: too-many-chains check not run"
fi

finish
