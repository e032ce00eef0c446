#!/usr/bin/env bash
# cli_devices: `gpdm devices` lists the OpenCL platforms/devices that clinfo sees, --json is
# valid JSON with the same devices and one selected, and with no OpenCL platform at all the
# command fails with one "gpdm: ..." line naming OpenCL. Needs GPDM=<gpdm binary>.
. "$(dirname "$0")/cli_lib.sh"
tmpdir devices

# --- no OpenCL platform at all: runs whether or not this machine has a device -----------
mkdir -p "$T/no-vendors"
OCL_ICD_VENDORS="$T/no-vendors" "$GPDM" devices >"$T/none.out" 2>"$T/none.err"
rc=$?
[ $rc -eq 1 ] && ok || bad "no platform: exit $rc, want 1"
[ "$(wc -l <"$T/none.err")" -eq 1 ] && ok || bad "no platform: want one stderr line, got: $(cat "$T/none.err")"
grep -q '^gpdm: .*OpenCL' "$T/none.err" && ok || bad "no platform: stderr does not start 'gpdm:' or lacks 'OpenCL': $(cat "$T/none.err")"
grep -q 'pocl-opencl-icd' "$T/none.err" && ok || bad "no platform: message does not say what to install"
[ ! -s "$T/none.out" ] && ok || bad "no platform: unexpected stdout: $(cat "$T/none.out")"

# --- usage -------------------------------------------------------------------------------
"$GPDM" devices -h >"$T/help.out" 2>&1 && grep -q -- '--json' "$T/help.out" && ok || bad "devices -h"
"$GPDM" devices --no-such-flag >/dev/null 2>"$T/flag.err"
rc=$?
[ $rc -eq 2 ] && grep -q '^gpdm: devices:' "$T/flag.err" && ok || bad "unknown flag: exit $rc, $(cat "$T/flag.err")"

# --- with a device ------------------------------------------------------------------------
ndev=""
if command -v clinfo >/dev/null 2>&1; then
  clinfo -l >"$T/clinfo.txt" 2>/dev/null || true
  ndev=$(grep -c 'Device #' "$T/clinfo.txt" || true)
fi
if [ -z "$ndev" ] || [ "$ndev" -eq 0 ]; then
  skip_rest "clinfo shows no OpenCL device (or clinfo is not installed); listing checks skipped"
fi

"$GPDM" devices >"$T/list.out" 2>"$T/list.err"
rc=$?
[ $rc -eq 0 ] && ok || bad "devices: exit $rc: $(cat "$T/list.err")"
cat "$T/list.out"
# every platform clinfo names is listed
while IFS= read -r name; do
  grep -qF "$name" "$T/list.out" && ok || bad "platform '$name' (clinfo) not listed"
done < <(sed -n 's/^Platform #[0-9]*: //p' "$T/clinfo.txt")
if grep -q 'Portable Computing Language' "$T/clinfo.txt"; then
  grep -q 'Portable Computing Language' "$T/list.out" && ok || bad "PoCL not listed"
fi
nlisted=$(grep -cE '^[* ] +[0-9]+  [0-9]+:[0-9]+ ' "$T/list.out" || true)
[ "$nlisted" -eq "$ndev" ] && ok || bad "devices listed: $nlisted, clinfo: $ndev"
[ "$(grep -cE '^\* +[0-9]+ ' "$T/list.out")" -eq 1 ] && ok || bad "want exactly one device marked '*'"
grep -qE 'fp64 (yes|no), global memory [0-9.]+ [KMG]iB, max alloc [0-9.]+ [KMG]iB, [0-9]+ compute units, max work-group [0-9]+' \
  "$T/list.out" && ok || bad "device detail line missing fields"

"$GPDM" devices --json >"$T/list.json" 2>"$T/json.err"
rc=$?
[ $rc -eq 0 ] && ok || bad "devices --json: exit $rc: $(cat "$T/json.err")"
python3 -m json.tool "$T/list.json" >/dev/null && ok || bad "--json output is not JSON"
python3 - "$T/list.json" "$ndev" <<'PY' && ok || bad "--json content"
import json, sys
d = json.load(open(sys.argv[1]))
devs = [x for p in d["platforms"] for x in p["devices"]]
assert len(devs) == int(sys.argv[2]), (len(devs), sys.argv[2])
assert sorted(x["index"] for x in devs) == list(range(len(devs)))
sel = [x for x in devs if x["selected"]]
assert len(sel) == 1 and sel[0]["index"] == d["selected"], sel
for x in devs:
    assert isinstance(x["fp64"], bool) and x["type"] and x["name"] and x["version"]
    assert x["global_mem_bytes"] > 0 and 0 < x["max_alloc_bytes"] <= x["global_mem_bytes"]
    assert x["compute_units"] >= 1 and x["max_work_group_size"] >= 1
    p, dd = x["spec"].split(":")
    assert d["platforms"][int(p)]["devices"][int(dd)] is x
PY

# --device and GPDM_DEVICE choose the marked device; a spec that matches nothing fails
"$GPDM" devices --json --device "$((ndev - 1))" >"$T/last.json" &&
  python3 -c "import json,sys; d=json.load(open(sys.argv[1])); assert d['selected']==$((ndev - 1)) and d['selected_by'].startswith('--device')" "$T/last.json" &&
  ok || bad "--device N marks device N"
GPDM_DEVICE=0:0 "$GPDM" devices --json >"$T/env.json" &&
  python3 -c "import json,sys; d=json.load(open(sys.argv[1])); assert d['selected']==0 and d['selected_by'].startswith('GPDM_DEVICE')" "$T/env.json" &&
  ok || bad "GPDM_DEVICE=0:0 marks device 0"
"$GPDM" devices --device no-such-device-xyz >/dev/null 2>"$T/nomatch.err"
rc=$?
[ $rc -eq 1 ] && grep -q "^gpdm: .*no-such-device-xyz" "$T/nomatch.err" && ok || bad "unmatched --device: exit $rc, $(cat "$T/nomatch.err")"

finish
