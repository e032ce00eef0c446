#!/usr/bin/env bash
# The Blender add-on (addons/gpdm_crowd) end to end, headless: scripts/blender-addon-zip builds
# the zip (twice: byte-identical), then `blender -b --factory-startup` runs
# tests/blender/check_addon.py, which installs the add-on from the zip into a temporary user
# folder (BLENDER_USER_SCRIPTS / BLENDER_USER_CONFIG here, never ~), points its gpdm path
# preference at $GPDM and makes crowds of 3 agents from a BVH clip and from an armature's
# action with small learn/HMC settings, checks the imported scenes, the progress, cancel and
# the error reports (the script's header lists every check). The clip: GPDM_DATA_DIR/bvh/10_01.bvh,
# else the CMU kick 10_01 converted to BVH by `gpdm convert`. Skipped (77) only when blender
# is not installed or the data folder has neither. About 15 s (40 s with the ASan build).
. "$(dirname "$0")/cli_lib.sh"
need_cmd blender "blender is not installed"
tmpdir blender-addon

if [ -f "$D/bvh/10_01.bvh" ]; then
  bvh=$D/bvh/10_01.bvh
elif [ -f "$D/cmu/10.asf" ] && [ -f "$D/cmu/10_01.amc" ]; then
  bvh=$T/10_01.bvh
  "$GPDM" convert -a "$D/cmu/10.asf" -m "$D/cmu/10_01.amc" -o "$bvh" -q || { echo "FAIL: convert"; exit 1; }
else
  skip "no 10_01 clip (BVH or ASF/AMC) in $D"
fi

bash "$SRC/scripts/blender-addon-zip" "$T/a.zip" >/dev/null && bash "$SRC/scripts/blender-addon-zip" "$T/b.zip" >/dev/null ||
  { echo "FAIL: scripts/blender-addon-zip"; exit 1; }
if cmp -s "$T/a.zip" "$T/b.zip"; then echo "ok: the zip is byte-identical when built twice"; else
  echo "FAIL: two builds of the zip differ"; fail=1; fi
list=$(python3 -c 'import sys, zipfile; print(" ".join(zipfile.ZipFile(sys.argv[1]).namelist()))' "$T/a.zip")
case " $list " in
  *" gpdm_crowd/__init__.py "*) echo "ok: the zip has gpdm_crowd/__init__.py ($list)" ;;
  *) echo "FAIL: the zip lacks gpdm_crowd/__init__.py ($list)"; fail=1 ;;
esac
version=$(sed -n 's/^project([a-z_]* VERSION \([0-9.]*\).*/\1/p' "$SRC/CMakeLists.txt")

mkdir -p "$T/user/scripts" "$T/user/config" "$T/user/datafiles" "$T/work"
BLENDER_USER_SCRIPTS=$T/user/scripts BLENDER_USER_CONFIG=$T/user/config \
BLENDER_USER_DATAFILES=$T/user/datafiles TMPDIR=$T \
  blender -b --factory-startup --python-exit-code 1 --python "$SRC/tests/blender/check_addon.py" -- \
  --zip "$T/a.zip" --gpdm "$GPDM" --bvh "$bvh" --work "$T/work" --version "$version" >"$T/log" 2>&1
rc=$?
grep -E "^(ok|FAIL|blender):" "$T/log"
# the script's own summary must be there: a Blender that stopped early is a failure too
if [ $rc -ne 0 ] || ! grep -Eq "^[1-9][0-9]* passed, 0 failed$" "$T/log"; then
  echo "FAIL: Blender add-on checks (rc $rc)"
  tail -n 40 "$T/log"
  exit 1
fi
grep -E "passed, 0 failed$" "$T/log"
exit $fail
