#!/usr/bin/env bash
# Command-line tests of interrupting and resuming `gpdm learn` (07_01 subsampled by 4):
# - an interrupt (SIGINT raised at iteration K by the test hook GPDM_TEST_INTERRUPT_AT=K, so
#   it is deterministic) exits 130 with exactly one stderr line saying where the checkpoint
#   is and how to resume; the checkpoint is a model file (gpdm info reads it) with the resume
#   block; MODEL is not written; no temporary file is left;
# - --resume continues: the final model has the iteration count of an uninterrupted run,
#   the checkpoint is removed, only finite numbers; resuming twice from one checkpoint gives
#   byte-identical models; --resume without FILE takes MODEL.ckpt; an interrupted resumed
#   run can be resumed again; SIGTERM exits 143;
# - periodic checkpoints: killed (SIGKILL, no clean-up) at iteration 27 with
#   --checkpoint-every 10 --checkpoint-secs 0 leaves the checkpoint of iteration 20, which
#   resumes to the end; with the default --checkpoint-secs (10 s: more than this run takes)
#   none is written;
# - a real SIGINT sent from outside to a long run stops it the same way;
# - usage errors (exit 2, one line) and a missing checkpoint (exit 1, one line).
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
tmpdir resume
A="$D/cmu/07.asf"
M="$D/cmu/07_01.amc"
L=(learn -a "$A" -m "$M" --subsample 4 --gtol 0 --ftol 0 --iters 60)
no_tmp() { ! ls "$T" | grep -q '\.tmp\.'; }
finite() { # no token of the file is a non-finite number
  python3 - "$1" <<'PY'
import math, sys
bad = [t for t in open(sys.argv[1]).read().split()
       if t.lower().lstrip("+-") in ("nan", "inf", "infinity")]
sys.exit(1 if bad else 0)
PY
}

# --- uninterrupted reference ---
"$GPDM" "${L[@]}" -o "$T/full.gpdm" -q 2>"$T/e" && ok || { bad "uninterrupted run"; cat "$T/e"; }
[ "$(key iterations "$T/full.gpdm")" = 60 ] && ok || bad "uninterrupted: 60 iterations"
[ ! -e "$T/full.gpdm.ckpt" ] && ok || bad "a finished run leaves no checkpoint"

# --- interrupt at iteration 25 ---
GPDM_TEST_INTERRUPT_AT=25 "$GPDM" "${L[@]}" -o "$T/m.gpdm" -q >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 130 ] && ok || { bad "interrupt: exit $rc, want 130"; cat "$T/e"; }
[ "$(wc -l <"$T/e")" -eq 1 ] && [ ! -s "$T/o" ] && ok || { bad "interrupt: want one stderr line"; cat "$T/e"; }
grep -q "^gpdm: interrupted at iteration 25 .*checkpoint saved to $T/m.gpdm.ckpt.*--resume" "$T/e" && ok || bad "interrupt line: $(cat "$T/e")"
[ -s "$T/m.gpdm.ckpt" ] && [ ! -e "$T/m.gpdm" ] && ok || bad "checkpoint written, MODEL not"
no_tmp && ok || bad "temporary file left"
[ "$(key iterations "$T/m.gpdm.ckpt")" = 25 ] && [ "$(key stop_reason "$T/m.gpdm.ckpt")" = cancelled ] && ok || bad "checkpoint: iterations 25, cancelled"
grep -q "^# gpdm-checkpoint 1$" "$T/m.gpdm.ckpt" && grep -q "^# ckpt.iterations 25$" "$T/m.gpdm.ckpt" && grep -q "^# ckpt.output $T/m.gpdm$" "$T/m.gpdm.ckpt" && ok || bad "checkpoint block"
# (gpdm info picks model files by their .gpdm name; gpdm learn --info reads any model file)
"$GPDM" learn --info "$T/m.gpdm.ckpt" >"$T/i" 2>&1 && grep -q "25 iterations" "$T/i" && ok || { bad "a checkpoint reads as a model"; cat "$T/i"; }
finite "$T/m.gpdm.ckpt" && ok || bad "checkpoint holds non-finite numbers"
cp "$T/m.gpdm.ckpt" "$T/copy.ckpt"

# --- resume (the output comes from the checkpoint) ---
"$GPDM" learn --resume "$T/m.gpdm.ckpt" -q >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ ! -s "$T/e" ] && ok || { bad "resume: exit $rc"; cat "$T/e"; }
[ "$(key iterations "$T/m.gpdm")" = 60 ] && [ "$(key stop_reason "$T/m.gpdm")" = max-iter ] && ok || bad "resumed model: 60 iterations, max-iter ($(key iterations "$T/m.gpdm"))"
[ "$(key iterations "$T/m.gpdm")" = "$(key iterations "$T/full.gpdm")" ] && ok || bad "same iteration count as uninterrupted"
[ "$(key objective_init "$T/m.gpdm")" = "$(key objective_init "$T/full.gpdm")" ] && ok || bad "objective_init kept"
[ ! -e "$T/m.gpdm.ckpt" ] && ok || bad "checkpoint removed after the run ended"
! grep -q "gpdm-checkpoint" "$T/m.gpdm" && finite "$T/m.gpdm" && ok || bad "final model: plain, finite"
no_tmp && ok || bad "temporary file left"
echo "note: L uninterrupted $(key objective "$T/full.gpdm"), interrupted at 25 + resumed $(key objective "$T/m.gpdm")"
# the learning curve (optional 'curve' matrix): the checkpoint holds rows 0..25, the
# resumed model rows 0..60 with no gap, the checkpoint's rows unchanged, L never rising, the
# last row the saved objective; the uninterrupted model has 61 rows too
curve_ok() { # MODEL ROWS [CKPT]
  python3 - "$@" <<'PY'
import sys
def curve(p):
    lines = open(p).read().split("\n")
    i = next(k for k, l in enumerate(lines) if l.startswith("curve "))
    n = int(lines[i].split()[1])
    rows = [[float(v) for v in l.split()] for l in lines[i + 1:i + 1 + n]]
    obj = float(next(l.split()[1] for l in lines if l.startswith("objective ")))
    return rows, obj
rows, obj = curve(sys.argv[1])
ok = len(rows) == int(sys.argv[2]) and all(len(r) == 4 for r in rows)
ok = ok and [r[0] for r in rows] == list(range(len(rows)))
ok = ok and all(b[1] <= a[1] for a, b in zip(rows, rows[1:])) and rows[-1][1] == obj
if len(sys.argv) > 3:
    ck, _ = curve(sys.argv[3])
    ok = ok and rows[:len(ck) - 1] == ck[:-1]
sys.exit(0 if ok else 1)
PY
}
curve_ok "$T/full.gpdm" 61 && ok || bad "uninterrupted model: a curve of 61 rows"
curve_ok "$T/copy.ckpt" 26 && ok || bad "checkpoint: a curve of 26 rows"
curve_ok "$T/m.gpdm" 61 "$T/copy.ckpt" && ok || bad "resumed model: curve continuous from the checkpoint's"
# resuming from the same checkpoint again: byte-identical
"$GPDM" learn --resume="$T/copy.ckpt" -o "$T/again.gpdm" --checkpoint "$T/again.ckpt" -q 2>"$T/e" && cmp -s "$T/m.gpdm" "$T/again.gpdm" && ok || { bad "resume twice: models differ"; cat "$T/e"; }
# without -q: a summary that says it was resumed
cp "$T/copy.ckpt" "$T/v.ckpt"
"$GPDM" learn --resume "$T/v.ckpt" -o "$T/v.gpdm" >"$T/o" 2>"$T/e"
n=$(grep -c '^iter ' "$T/e")
[ "$n" -eq 35 ] && grep -q "^iter    26 " "$T/e" && grep -q "^gpdm: wrote $T/v.gpdm .*in 60 iterations, resumed at 25" "$T/e" && ok || { bad "resume progress: $n lines"; tail -2 "$T/e"; }

# --- --resume without FILE takes MODEL.ckpt; a resumed run interrupted again ---
GPDM_TEST_INTERRUPT_AT=10 "$GPDM" "${L[@]}" -o "$T/d.gpdm" -q 2>/dev/null
GPDM_TEST_INTERRUPT_AT=40 "$GPDM" learn -o "$T/d.gpdm" --resume -q 2>"$T/e"
rc=$?
[ $rc -eq 130 ] && [ "$(key iterations "$T/d.gpdm.ckpt")" = 40 ] && ok || { bad "resume interrupted again: exit $rc"; cat "$T/e"; }
"$GPDM" learn -o "$T/d.gpdm" --resume -q 2>"$T/e" && [ "$(key iterations "$T/d.gpdm")" = 60 ] && ok || { bad "second resume"; cat "$T/e"; }

# --- SIGTERM ---
GPDM_TEST_INTERRUPT_AT=5 GPDM_TEST_INTERRUPT_SIG=TERM "$GPDM" "${L[@]}" -o "$T/t.gpdm" -q 2>"$T/e"
rc=$?
[ $rc -eq 143 ] && [ "$(key iterations "$T/t.gpdm.ckpt")" = 5 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && ok || { bad "SIGTERM: exit $rc"; cat "$T/e"; }

# --- periodic checkpoints survive a kill ---
# (in a subshell whose stderr is dropped: bash reports the kill there)
(GPDM_TEST_INTERRUPT_AT=27 GPDM_TEST_INTERRUPT_SIG=KILL "$GPDM" "${L[@]}" -o "$T/k.gpdm" --checkpoint "$T/k.ck" --checkpoint-every 10 --checkpoint-secs 0 -q 2>"$T/e"; exit $?) 2>/dev/null
rc=$?
[ $rc -eq 137 ] && ok || bad "kill: exit $rc, want 137"
[ "$(key iterations "$T/k.ck")" = 20 ] && [ "$(key stop_reason "$T/k.ck")" = running ] && [ ! -e "$T/k.gpdm" ] && ok || bad "periodic checkpoint of iteration 20 ($(key iterations "$T/k.ck"))"
no_tmp && ok || bad "temporary file left after the kill"
"$GPDM" learn --resume "$T/k.ck" -q 2>"$T/e" && [ "$(key iterations "$T/k.gpdm")" = 60 ] && [ ! -e "$T/k.ck" ] && ok || { bad "resume after the kill"; cat "$T/e"; }
# --checkpoint-every 0: none until the interrupt
(GPDM_TEST_INTERRUPT_AT=27 GPDM_TEST_INTERRUPT_SIG=KILL "$GPDM" "${L[@]}" -o "$T/z.gpdm" --checkpoint-every 0 -q 2>/dev/null; exit $?) 2>/dev/null
[ ! -e "$T/z.gpdm.ckpt" ] && ok || bad "--checkpoint-every 0 wrote a periodic checkpoint"
# the time rule: the default --checkpoint-secs (10 s) is longer than these 27 iterations
(GPDM_TEST_INTERRUPT_AT=27 GPDM_TEST_INTERRUPT_SIG=KILL "$GPDM" "${L[@]}" -o "$T/y.gpdm" --checkpoint-every 10 -q 2>/dev/null; exit $?) 2>/dev/null
[ ! -e "$T/y.gpdm.ckpt" ] && ok || bad "--checkpoint-secs 10 (default) wrote a checkpoint within 27 fast iterations"

# --- a real SIGINT from outside (subsample 2: slow enough to be caught mid-run) ---
"$GPDM" learn -a "$A" -m "$M" --subsample 2 --gtol 0 --ftol 0 --iters 100000 -o "$T/s.gpdm" 2>"$T/se" &
pid=$!
for _ in $(seq 1 600); do grep -q '^iter     3 ' "$T/se" 2>/dev/null && break; sleep 0.05; done
kill -INT $pid
wait $pid
rc=$?
it=$(key iterations "$T/s.gpdm.ckpt" 2>/dev/null)
[ $rc -eq 130 ] && [ "${it:-0}" -ge 3 ] && [ ! -e "$T/s.gpdm" ] && ok || { bad "external SIGINT: exit $rc, checkpoint at '$it'"; tail -2 "$T/se"; }
[ "$(grep -c '^gpdm: interrupted' "$T/se")" -eq 1 ] && ok || bad "external SIGINT: the interrupt line"

# --- usage errors: exit 2, one line ---
expect_usage() { # description, args...
  local what=$1; shift
  "$GPDM" learn "$@" >"$T/o" 2>"$T/e"; local rc=$?
  if [ $rc -ne 2 ] || [ "$(wc -l <"$T/e")" -ne 1 ] || ! grep -q "^gpdm: learn: " "$T/e"; then
    bad "$what: exit $rc: $(cat "$T/e")"; return; fi
  ok
}
expect_usage "resume with -m" --resume "$T/copy.ckpt" -m "$M"
expect_usage "resume with --q-dim" --resume "$T/copy.ckpt" -d 2
expect_usage "resume with neither FILE nor -o" --resume
expect_usage "checkpoint = output" "${L[@]}" -o "$T/x.gpdm" --checkpoint "$T/x.gpdm"
expect_usage "checkpoint-every -1" "${L[@]}" -o "$T/x.gpdm" --checkpoint-every -1
expect_usage "checkpoint-secs -1" "${L[@]}" -o "$T/x.gpdm" --checkpoint-secs -1
expect_usage "checkpoint-secs x" "${L[@]}" -o "$T/x.gpdm" --checkpoint-secs x
expect_usage "resume with two files" --resume "$T/copy.ckpt" "$T/other"
"$GPDM" learn --resume "$T/nothere.ckpt" -o "$T/x.gpdm" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "nothere.ckpt" "$T/e" && [ ! -e "$T/x.gpdm" ] && ok || { bad "missing checkpoint: exit $rc"; cat "$T/e"; }
sed 's/^# ckpt.n_eval .*/# ckpt.n_eval x/' "$T/copy.ckpt" >"$T/bad.ckpt"
line=$(grep -n '^# ckpt.n_eval' "$T/bad.ckpt" | cut -d: -f1)
"$GPDM" learn --resume "$T/bad.ckpt" -o "$T/x.gpdm" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 1 ] && grep -q "^gpdm: $T/bad.ckpt:$line: " "$T/e" && ok || { bad "bad checkpoint: exit $rc"; cat "$T/e"; }
"$GPDM" learn --help | grep -q -- "--resume" && "$GPDM" learn --help | grep -q -- "--checkpoint-every" && "$GPDM" learn --help | grep -q -- "--checkpoint-secs" && ok || bad "--help lists the new options"

finish
