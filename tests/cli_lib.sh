# cli_lib: the part every command-line test tests/cli_*.sh shares, sourced as its first
# command (`. "$(dirname "$0")/cli_lib.sh"`). Not a test itself: tests/CMakeLists.txt leaves
# it out of the cli_*.sh glob, and it has no #! line and no effect beyond definitions.
#
#   set -u; GPDM (required: the gpdm binary, CTest sets it), D (the data folder:
#   GPDM_DATA_DIR, else ../shared/data), SRC (the source root: GPDM_SRC, else this file's
#   folder's parent)
#   skip MSG             prints "SKIP: MSG", exits 77 (CTest: skipped)
#   need_data REL...     skip "no data in $D" unless every $D/REL is a file
#   need_cmd CMD [MSG]   skip MSG (default "no CMD") unless CMD is on PATH
#   need_device [MSG]    skip MSG (default "no OpenCL device") unless `gpdm devices` succeeds
#   tmpdir NAME          T = a fresh folder /tmp/gpdm-cli-NAME-XXXXXX, removed on exit
#   ok / bad MSG         count a passed / failed check (bad prints "FAIL: MSG")
#   key KEY FILE         the value of the first line "KEY value" of FILE (model files)
#   finish [PREFIX]      prints "[PREFIX: ]N passed, N failed"; exits 0 if none failed, else 1
#   skip_rest MSG        the checks so far as finish, then, if none failed, skip MSG (77):
#                        for the rest of a test that needs what this machine lacks
set -u
: "${GPDM:?GPDM must name the gpdm binary}"
D=${GPDM_DATA_DIR:-../shared/data}
SRC=${GPDM_SRC:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}
T=
pass=0 fail=0

skip() { echo "SKIP: $*"; exit 77; }
need_data() {
  local f
  for f in "$@"; do [ -f "$D/$f" ] || skip "no data in $D"; done
}
need_cmd() { command -v "$1" >/dev/null 2>&1 || skip "${2:-no $1}"; }
need_device() { "$GPDM" devices >/dev/null 2>&1 || skip "${1:-no OpenCL device}"; }
tmpdir() {
  T=$(mktemp -d "/tmp/gpdm-cli-$1-XXXXXX") || { echo "FAIL: mktemp"; exit 1; }
  trap 'rm -rf "$T"' EXIT
}
ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL: $*"; }
key() { grep -m1 "^$1 " "$2" | cut -d' ' -f2-; }
finish() {
  echo "${1:+$1: }$pass passed, $fail failed"
  [ "$fail" -eq 0 ] && exit 0
  exit 1
}
skip_rest() {
  echo "$pass passed, $fail failed"
  [ "$fail" -eq 0 ] || exit 1
  skip "$@"
}
