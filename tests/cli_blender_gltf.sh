#!/usr/bin/env bash
# Blender imports the crowd's scene.gltf as it should: a small crowd (3 agents of the CMU
# walk 07_01, a model learned here at subsample 4, few HMC iterations) is imported headless
# by Blender (`blender -b --factory-startup`) with tests/blender/check_gltf_import.py, which
# checks 3 armatures, 3 skinned meshes (Armature modifier, one vertex group per bone), one
# active action per armature, fps and frame range = crowd.json's, and one agent's bone heads,
# rest pose and deformed mesh at the first, middle and last frame = forward kinematics of its
# BVH file within 1e-5 m (see the script's header). Agent 2 is checked: placed away from
# the origin, with a heading. Skipped (77) only when blender is not installed or the data
# folder lacks the clip. Takes a few seconds (Blender starts in about 2 s).
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf cmu/07_01.amc
need_cmd blender "blender is not installed"
tmpdir blender

"$GPDM" learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 4 --iters 60 -o "$T/m.gpdm" -q ||
  { echo "FAIL: learn"; exit 1; }
"$GPDM" crowd "$T/m.gpdm" -n 3 --warmup 10 --iters 5 --seed 3 --no-previews -o "$T/c" -q ||
  { echo "FAIL: crowd"; exit 1; }
blender -b --factory-startup --python-exit-code 1 \
  --python "$SRC/tests/blender/check_gltf_import.py" -- "$T/c" --agent 2 >"$T/log" 2>&1
rc=$?
grep -E "^(ok|FAIL|blender):" "$T/log"
# the script's own summary must be there: a Blender that stopped early is a failure too
if [ $rc -ne 0 ] || ! grep -Eq "^[1-9][0-9]* passed, 0 failed$" "$T/log"; then
  echo "FAIL: Blender import checks (rc $rc)"
  tail -n 30 "$T/log"
  exit 1
fi
grep -E "passed, 0 failed$" "$T/log"
