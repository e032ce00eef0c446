# SPDX-License-Identifier: MIT
"""Runs `gpdm learn` and `gpdm crowd` as background processes and follows their progress.

No bpy here, so the same code runs under a modal operator's timer, in a blocking loop
(background mode, tests) or in plain Python. A GpdmRun is a list of steps, each one gpdm
command; start it, then call poll() until it returns False:

    run = GpdmRun([learn_step(...), crowd_step(...)], log_path)
    while run.poll():
        time.sleep(0.1)
    run.state      # 'DONE', 'FAILED' (run.error: gpdm's one-line message) or 'CANCELLED'

Progress comes from the lines gpdm prints on stderr (`gpdm learn`: "iter N  L ...  |g| ...",
`gpdm crowd`: "optimise i/n", "warmup i/W  accept a  eps e  div d", "sample i/I ...",
"gpdm: drawing previews ..."). run.fraction goes from 0 to 1 over all steps, never backwards
(the crowd's drift guard may sample again); run.status is one line for the UI. Both streams
of every step are copied, in arrival order, to the log file.
"""

import os
import queue
import re
import shlex
import shutil
import subprocess
import threading
import time

LEARN_ITER = re.compile(r"^iter\s+(\d+)\s+L\s+(\S+)\s+\|g\|\s+(\S+)")
CROWD_HEAD = re.compile(r"^gpdm: crowd of (\d+) agents .*\(warm-up (\d+), (\d+) iterations")
CROWD_OPT = re.compile(r"^optimise\s+(\d+)/(\d+)")
CROWD_HMC = re.compile(r"^(warmup|sample|pool)\s+(\d+)/(\d+)\s+accept\s+(\S+)\s+eps\s+(\S+)\s+div\s+(\d+)")

# How much of a crowd step each of its stages takes (fractions of the step).
CROWD_OPT_END = 0.05
CROWD_HMC_END = 0.90


def find_gpdm(preferred=""):
    """The gpdm executable: `preferred` (the add-on preference) when set, else $GPDM_BIN,
    else `gpdm` on PATH. Returns (path, None), or (None, one-line reason)."""
    for cand in (preferred, os.environ.get("GPDM_BIN", "")):
        if cand:
            return cand, None
    found = shutil.which("gpdm")
    if found:
        return found, None
    return None, ("no gpdm executable: set its path in the add-on preferences "
                  "(Edit > Preferences > Add-ons > gpdm crowd) or in GPDM_BIN, or put gpdm on PATH")


def gpdm_version(gpdm, timeout=20):
    """`gpdm --version`'s line, or raises RuntimeError with a one-line reason."""
    try:
        p = subprocess.run([gpdm, "--version"], capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.SubprocessError) as e:
        raise RuntimeError("cannot run gpdm at '%s': %s" % (gpdm, _os_reason(e))) from None
    line = (p.stdout.strip() or p.stderr.strip()).splitlines()
    if p.returncode != 0 or not line or not line[0].startswith("gpdm"):
        raise RuntimeError("'%s --version' did not answer like gpdm (exit %d)" % (gpdm, p.returncode))
    return line[0]


def bvh_frame_time(path):
    """The 'Frame Time:' of a BVH file, or None when it cannot be read (gpdm will say why)."""
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.strip().lower().startswith("frame time:"):
                    return float(line.split(":", 1)[1])
    except (OSError, ValueError):
        return None
    return None


def auto_subsample(frame_time, target_fps=60.0):
    """Every k-th frame so that the model sees about target_fps (the demo learns at 60 fps:
    at 30 the learned dynamics of a walk drift, README); 1 when the rate is unknown."""
    if not frame_time or frame_time <= 0:
        return 1
    return max(1, int(round((1.0 / frame_time) / target_fps)))


def _short(number):
    """gpdm's %.10g objective in 6 digits for a status line."""
    try:
        return "%.6g" % float(number)
    except ValueError:
        return number


def _os_reason(e):
    return e.strerror if getattr(e, "strerror", None) else str(e)


def split_extra(text):
    """Extra command-line flags typed by the user, split like a shell would."""
    try:
        return shlex.split(text or "")
    except ValueError as e:
        raise ValueError("extra flags '%s': %s" % (text, e)) from None


class Step:
    """One gpdm command: argv, a display name and a parser of its stderr lines."""

    def __init__(self, name, argv, parser):
        self.name = name
        self.argv = list(argv)
        self.parser = parser


def learn_step(gpdm, bvh, model, iters, subsample=1, backend="ref", extra=()):
    argv = [gpdm, "learn", "-m", bvh, "-o", model, "--iters", str(iters),
            "--subsample", str(subsample), "--backend", backend] + list(extra)
    return Step("learn", argv, LearnProgress(iters))


def crowd_step(gpdm, model, out_dir, agents, frames=0, variety=0.25, layout="grid",
               spacing=1.5, phase_jitter=False, seed=1, warmup=20, iters=3, pool=-1,
               backend="ref", previews=False, extrapolate=False, extra=()):
    argv = [gpdm, "crowd", model, "-o", out_dir, "-n", str(agents), "--variety", repr(float(variety)),
            "--layout", layout, "--spacing", repr(float(spacing)), "--seed", str(seed),
            "--warmup", str(warmup), "--iters", str(iters), "--backend", backend]
    if pool >= 0:
        argv += ["--pool", str(pool)]
    if frames > 0:
        argv += ["-T", str(frames)]
    if phase_jitter:
        argv.append("--phase-jitter")
    if extrapolate:
        argv.append("--extrapolate")
    if not previews:
        argv.append("--no-previews")
    return Step("crowd", argv + list(extra), CrowdProgress(warmup, iters))


class LearnProgress:
    """`gpdm learn`: one line per SCG/L-BFGS iteration; the cap is known from --iters
    (learning may stop sooner, at the gradient or objective tolerance)."""

    def __init__(self, iters):
        self.iters = max(1, int(iters))

    def feed(self, line):
        """(fraction of the step or None, status text or None) for one stderr line."""
        m = LEARN_ITER.match(line)
        if m:
            i = int(m.group(1))
            return (min(1.0, i / self.iters),
                    "learning %d/%d  L %s" % (i, self.iters, _short(m.group(2))))
        if line.startswith("gpdm: wrote "):
            return 1.0, "learning: model written"
        return None, None


class CrowdProgress:
    """`gpdm crowd`: trajectory optimisation, then HMC warm-up and sampling iterations
    (the totals are read from its first line, falling back to the flags given), then files
    and previews."""

    def __init__(self, warmup, iters):
        self.warmup = max(0, int(warmup))
        self.iters = max(1, int(iters))
        self.pool_total = 0  # the pooled warm-up's pilot iterations ("pool i/n" lines)

    def feed(self, line):
        m = CROWD_HEAD.match(line)
        if m:
            self.warmup, self.iters = int(m.group(2)), max(1, int(m.group(3)))
            return 0.0, "%s agents: optimising start paths" % m.group(1)
        m = CROWD_OPT.match(line)
        if m:
            i, n = int(m.group(1)), max(1, int(m.group(2)))
            return CROWD_OPT_END * min(1.0, i / n), "start paths %d/%d optimised" % (i, n)
        m = CROWD_HMC.match(line)
        if m:
            stage, i = m.group(1), int(m.group(2))
            if stage == "pool":
                self.pool_total = max(1, int(m.group(3)))
            before = self.pool_total if self.pool_total else self.warmup
            done = i if stage in ("warmup", "pool") else before + i
            frac = CROWD_OPT_END + (CROWD_HMC_END - CROWD_OPT_END) * min(1.0, done / (before + self.iters))
            what = ("pooled warm-up %d/%d" % (i, self.pool_total) if stage == "pool"
                    else "warm-up %d/%d" % (i, self.warmup) if stage == "warmup"
                    else "sampling %d/%d" % (i, self.iters))
            div = int(m.group(6))
            return frac, "%s  accept %s%s" % (what, m.group(4), "  div %d" % div if div else "")
        if line.startswith("gpdm: drawing previews"):
            return CROWD_HMC_END, "drawing previews"
        if line.startswith("crowd: "):
            return 1.0, "crowd written"
        return None, None


class GpdmRun:
    """Runs steps one after another, each as a subprocess; see the module comment."""

    def __init__(self, steps, log_path=None, kill_after=3.0):
        self.steps = list(steps)
        self.log_path = log_path
        self.kill_after = kill_after
        self.state = "RUNNING"
        self.fraction = 0.0
        self.status = "starting"
        self.error = None
        self.warnings = []
        self.step_index = -1
        self._proc = None
        self._queue = queue.Queue()
        self._readers = []
        self._stderr_tail = []
        self._cancel_at = None
        self._log = open(log_path, "a", encoding="utf-8") if log_path else None

    # -- public --------------------------------------------------------------------------
    @property
    def running(self):
        return self.state == "RUNNING"

    @property
    def step_name(self):
        return self.steps[self.step_index].name if 0 <= self.step_index < len(self.steps) else ""

    def poll(self):
        """Advances the run without blocking; True while it is still going."""
        if self.state == "RUNNING" and self._proc is None:
            self._start_next()
        if self._proc is not None:
            self._drain()
            if self._cancel_at is not None and self._proc.poll() is None \
                    and time.monotonic() - self._cancel_at > self.kill_after:
                self._proc.kill()
            if self._proc.poll() is not None and all(not t.is_alive() for t in self._readers):
                self._drain()
                self._step_ended(self._proc.returncode)
        return self.state == "RUNNING" or self._proc is not None

    def wait(self, interval=0.05, timeout=None, on_poll=None):
        """Blocks until the run ends (background mode, tests); on_poll(run) after each poll."""
        t0 = time.monotonic()
        while self.poll():
            if on_poll:
                on_poll(self)
            if timeout is not None and time.monotonic() - t0 > timeout:
                self.cancel()
                self.error = "gpdm took longer than %g s" % timeout
            time.sleep(interval)
        if on_poll:
            on_poll(self)
        return self.state

    def cancel(self):
        """Stops the current command (SIGTERM, then SIGKILL after kill_after seconds)."""
        if self.state != "RUNNING":
            return
        self.state = "CANCELLED"
        self.status = "cancelled"
        if self._proc is not None and self._proc.poll() is None:
            self._cancel_at = time.monotonic()
            self._proc.terminate()
        else:
            self._close()

    # -- internals -----------------------------------------------------------------------
    def _start_next(self):
        self.step_index += 1
        if self.step_index >= len(self.steps):
            self.state, self.fraction, self.status = "DONE", 1.0, "done"
            self._close()
            return
        step = self.steps[self.step_index]
        self._stderr_tail = []
        self._write_log("$ " + " ".join(shlex.quote(a) for a in step.argv))
        try:
            self._proc = subprocess.Popen(step.argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                          stderr=subprocess.PIPE, text=True, bufsize=1,
                                          encoding="utf-8", errors="replace")
        except OSError as e:
            self._fail("cannot run gpdm at '%s': %s" % (step.argv[0], _os_reason(e)))
            return
        self.status = "gpdm %s: started" % step.name
        self._readers = [threading.Thread(target=self._read, args=(self._proc.stdout, "out"), daemon=True),
                         threading.Thread(target=self._read, args=(self._proc.stderr, "err"), daemon=True)]
        for t in self._readers:
            t.start()

    def _read(self, stream, tag):
        for line in stream:
            self._queue.put((tag, line.rstrip("\r\n")))
        stream.close()

    def _drain(self):
        step = self.steps[self.step_index]
        while True:
            try:
                tag, line = self._queue.get_nowait()
            except queue.Empty:
                return
            self._write_log(line)
            if tag == "err":
                self._stderr_tail = (self._stderr_tail + [line])[-50:]
                if line.startswith("gpdm: warning:"):
                    self.warnings.append(line)
            if self.state != "RUNNING":
                continue
            frac, text = step.parser.feed(line)
            if frac is not None:
                self._set_fraction(self.step_index, frac)
            if text:
                self.status = text

    def _set_fraction(self, index, frac):
        overall = (index + min(1.0, max(0.0, frac))) / len(self.steps)
        self.fraction = max(self.fraction, overall)

    def _step_ended(self, rc):
        step = self.steps[self.step_index]
        self._proc = None
        self._readers = []
        self._write_log("[gpdm %s exit status %d]" % (step.name, rc))
        if self.state == "CANCELLED":
            self._close()
            return
        if rc == 0:
            self._set_fraction(self.step_index, 1.0)
            self._start_next()
            return
        self._fail(self._error_line(step, rc))

    def _error_line(self, step, rc):
        lines = [l.strip() for l in self._stderr_tail if l.strip()]
        ours = [l for l in lines if l.startswith("gpdm: ") and not l.startswith("gpdm: warning:")]
        if ours:
            return ours[-1]
        if rc < 0:
            return "gpdm %s was killed by signal %d" % (step.name, -rc)
        if lines:
            return "gpdm %s (exit %d): %s" % (step.name, rc, lines[-1])
        return "gpdm %s failed with exit status %d" % (step.name, rc)

    def _fail(self, message):
        self.state = "FAILED"
        self.error = message
        self.status = "failed: " + message
        self._write_log("[failed] " + message)
        self._close()

    def _write_log(self, line):
        if self._log:
            self._log.write(line + "\n")
            self._log.flush()

    def _close(self):
        if self._log:
            self._log.close()
            self._log = None
