#!/usr/bin/env bash
# cli_quiet_build: OpenCL kernel builds print nothing unless -v is given or a build fails
# (cl/cl_program.h). A short `gpdm learn --backend cl` in the objective's CPU form, the one
# PoCL gets by default, pinned (GPDM_CL_OBJ_FORM=cpu) so the same four programs build on any
# device (objective_cpu.cl, gemm.cl, objective.cl, kern_linrbf.cl; PoCL 3.1 prints "15
# warnings generated." for gemm.cl when the build is not silenced) is run
#   - with the embedded kernels, uncached (POCL_KERNEL_CACHE=0: PoCL compiles every time);
#   - with a copy of src/cl (GPDM_CL_DIR) whose objective_cpu.cl carries a #warning on purpose,
#     so a warning is there whatever the driver or CPU, through a fresh PoCL kernel cache
#     (the first run fills it, the second is served from it);
# and checks: with -q, stderr is empty (no compiler chatter between or instead of gpdm's
# lines); without -q, no compiler line among the progress lines; with -v, a header line
# "gpdm: kernel build log of FILE (...)" per program and the build log, the #warning in it
# (also from PoCL's cache); a kernel that does not compile fails with exit 1 and one
# message carrying the whole build log, the #warning included, without -v.
# Skipped (77) only when there is no data or no OpenCL device.
. "$(dirname "$0")/cli_lib.sh"
: "${GPDM_SRC:?GPDM_SRC must name the source root}"
need_data cmu/07.asf
need_device "no OpenCL device (gpdm devices fails)"
tmpdir quiet-build
pocl=0
# the selected device's line and the version line under it ("OpenCL 3.0 PoCL ...")
"$GPDM" devices | grep -A1 '^\*' | grep -q 'PoCL' && pocl=1
unset GPDM_CL_DIR GPDM_CL_DUMP
export POCL_CACHE_DIR="$T/pocl-cache" # PoCL's cache here, never the user's

# what a compiler prints: clang's summary line, PoCL's log lines, file:line diagnostics
CHATTER='warnings? generated|errors? generated|^(warning|error|note): |\.clh?:[0-9]+(:[0-9]+)?:? (warning|error|note)'
PURPOSE='cli_quiet_build: a warning on purpose'
mkdir -p "$T/cl"
cp "$GPDM_SRC"/src/cl/*.cl "$GPDM_SRC"/src/cl/*.clh "$T/cl/" || { echo "FAIL: copy src/cl"; exit 1; }
printf '#warning "%s"\n' "$PURPOSE" >>"$T/cl/objective_cpu.cl"

# learn NAME [args...]: a 1-iteration OpenCL learning run, stderr in $T/NAME.err
learn() {
  local name=$1
  shift
  GPDM_CL_OBJ_FORM=cpu "$GPDM" learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 4 \
    --iters 1 --backend cl -o "$T/$name.gpdm" "$@" >"$T/$name.out" 2>"$T/$name.err"
  echo $? >"$T/$name.rc"
}
rc_of() { cat "$T/$1.rc"; }
# quiet NAME: exit 0 and an empty stderr (-q)
quiet() {
  [ "$(rc_of "$1")" -eq 0 ] && [ ! -s "$T/$1.err" ] && ok ||
    { bad "$1: want exit 0 and an empty stderr (exit $(rc_of "$1")):"; head -20 "$T/$1.err"; }
}
# verbose NAME: exit 0, a log header per program, the #warning when WANT_PURPOSE=1
verbose() {
  local name=$1 want=$2 n
  [ "$(rc_of "$name")" -eq 0 ] && ok || { bad "$name: exit $(rc_of "$name")"; head -20 "$T/$name.err"; }
  for f in objective_cpu.cl gemm.cl objective.cl kern_linrbf.cl; do
    grep -q "^gpdm: kernel build log of $f (defines '.*', options '-cl-std=CL1.2', .*):$" \
      "$T/$name.err" && ok || { bad "$name: no build-log header for $f"; head -20 "$T/$name.err"; }
  done
  n=$(grep -c '^gpdm: kernel build log of ' "$T/$name.err")
  [ "$n" -eq 4 ] && ok || bad "$name: $n build-log headers, want 4 (one per program)"
  if [ "$want" = 1 ]; then
    # the #warning in the log printed after objective_cpu.cl's header, before the next header
    awk -v p="$PURPOSE" '/^gpdm: kernel build log of objective_cpu.cl /{s=1; next}
      /^gpdm: kernel build log of /{s=0} s && index($0, p){f=1} END{exit !f}' "$T/$name.err" &&
      ok || { bad "$name: objective_cpu.cl's log lacks the #warning"; head -20 "$T/$name.err"; }
  fi
}

# --- embedded kernels, uncached -----------------------------------------------------------
POCL_KERNEL_CACHE=0 learn emb-q -q
quiet emb-q
POCL_KERNEL_CACHE=0 learn emb-progress
[ "$(rc_of emb-progress)" -eq 0 ] && grep -q '^gpdm: wrote ' "$T/emb-progress.err" && ok ||
  { bad "emb-progress: exit $(rc_of emb-progress), no 'gpdm: wrote' line"; head -20 "$T/emb-progress.err"; }
grep -Eq "$CHATTER" "$T/emb-progress.err" &&
  { bad "emb-progress: compiler output among the progress lines:"; grep -E "$CHATTER" "$T/emb-progress.err" | head -5; } || ok
POCL_KERNEL_CACHE=0 learn emb-v -v
verbose emb-v 0
# PoCL on a CPU without AVX-512 warns about gemm.cl's double8 arguments (-Wpsabi): then -v
# shows them (and clang's summary line), which the quiet runs above did not print
if grep -q 'warning: ' "$T/emb-v.err"; then
  grep -q 'gemm.cl' "$T/emb-v.err" && ok || bad "emb-v: warnings but none of gemm.cl"
fi

# --- a #warning on purpose (GPDM_CL_DIR), through PoCL's kernel cache (fresh) ------------
# PoCL keeps one entry per program and options: the first quiet run compiles and fills the
# cache, the second is served from it; the first -v run (no -w) compiles again and adds its
# own entries, the second is served from them.
entries() { find "$POCL_CACHE_DIR" -name program.bc 2>/dev/null | wc -l; }
rm -rf "$POCL_CACHE_DIR"
GPDM_CL_DIR="$T/cl" learn cache-q1 -q
quiet cache-q1
n1=$(entries)
GPDM_CL_DIR="$T/cl" learn cache-q2 -q
quiet cache-q2
n2=$(entries)
GPDM_CL_DIR="$T/cl" learn cache-v1 -v
verbose cache-v1 1
n3=$(entries)
GPDM_CL_DIR="$T/cl" learn cache-v2 -v
verbose cache-v2 "$pocl" # PoCL keeps the log with the cached binary; other drivers may not
n4=$(entries)
if [ "$pocl" = 1 ]; then
  [ "$n1" -eq 4 ] && [ "$n2" -eq 4 ] && [ "$n3" -eq 8 ] && [ "$n4" -eq 8 ] && ok ||
    bad "PoCL's kernel cache: $n1, $n2, $n3, $n4 entries after the four runs, want 4, 4, 8, 8 (filled, hit, filled, hit)"
fi

# --- a kernel that does not compile: the whole log, warnings included, without -v ---------
cp "$T/cl/objective_cpu.cl" "$T/objective_cpu.good"
printf '__kernel void cli_quiet_build_broken(__global double *K) { K[0] = 1.0 +* ; }\n' >>"$T/cl/objective_cpu.cl"
GPDM_CL_DIR="$T/cl" POCL_KERNEL_CACHE=0 learn broken -q
[ "$(rc_of broken)" -eq 1 ] && ok || bad "broken kernel: exit $(rc_of broken), want 1"
grep -q "^gpdm: clBuildProgram (objective_cpu.cl, options '-cl-std=CL1.2'): CL_BUILD_PROGRAM_FAILURE (-11)$" \
  "$T/broken.err" && ok || { bad "broken kernel: no 'gpdm: clBuildProgram (...)' line"; head -20 "$T/broken.err"; }
grep -q 'build log' "$T/broken.err" && grep -q 'error' "$T/broken.err" && ok ||
  { bad "broken kernel: message without the build log's error"; head -20 "$T/broken.err"; }
grep -q "$PURPOSE" "$T/broken.err" && ok ||
  { bad "broken kernel: the log lacks the #warning (a silent build's log, not the whole one)"; head -20 "$T/broken.err"; }
[ ! -e "$T/broken.gpdm" ] && ok || bad "broken kernel: a model was written"

finish
