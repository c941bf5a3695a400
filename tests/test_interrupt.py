"""Ctrl-C (issue 16): one SIGINT stops `uvms simulate` (its cases run in forked workers) with
one line and exit status 130, no traceback, no result file and no worker left behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
UVMS = Path(sys.executable).parent / "uvms"
# Generous for a loaded 2-core CI machine: the run it interrupts lasts minutes.
STOP_WITHIN_S = 10.0


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _children(pid: int) -> list[int]:
    """Live child processes of ``pid``, from /proc (no procps on a minimal Debian)."""
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            kids.append(int(stat.parent.name))
    return kids


def test_one_ctrl_c_stops_simulate(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen([str(UVMS), "simulate", "--scenario", "disturbance", "--out",
                             str(out)], stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            start_new_session=True, preexec_fn=_as_foreground_job)
    try:
        _interrupt_and_check(proc, out)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


def _as_foreground_job() -> None:
    """The signal state of a command started at a terminal: SIGINT at its default and not
    blocked. A suite started in the background by a non-interactive shell (`pytest ... &`)
    runs with SIGINT ignored, which every child inherits, and Python then installs no
    KeyboardInterrupt handler: Ctrl-C could not reach uvms at all."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _interrupt_and_check(proc: subprocess.Popen, out: Path) -> None:
    assert proc.stderr is not None
    lines = []
    for line in proc.stderr:  # wait until the cases are running
        lines.append(line)
        if line.startswith("simulating scenario"):
            break
    workers: list[int] = []
    deadline = time.monotonic() + 120.0  # the loop is set up, then the workers fork
    while not workers and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.5)
        workers = _children(proc.pid)
    if not workers:
        os.killpg(proc.pid, signal.SIGKILL)
    assert workers, "the cases run in worker processes"
    time.sleep(1.0)
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
    rest = proc.stderr.read()
    status = proc.wait(timeout=120)
    elapsed = time.monotonic() - t0
    assert status == 130, "".join(lines) + rest
    assert rest.strip().splitlines()[-1] == "uvms: interrupted", rest
    assert "Traceback" not in rest, rest
    assert elapsed < STOP_WITHIN_S, elapsed
    assert not list(out.rglob("*.csv")) and not list(out.rglob("*.json"))
    time.sleep(0.5)
    assert not [w for w in workers if _alive(w)]  # no worker left running


class _SleepyLoop:
    """Stands in for ClosedLoop in run_cases: each case sleeps and returns its name."""

    def run(self, case, progress=None):
        time.sleep(0.5)
        return case.name


def _sigint_blocked(tid: int) -> bool:
    text = Path(f"/proc/self/task/{tid}/status").read_text()
    mask = int(next(line.split()[1] for line in text.splitlines()
                    if line.startswith("SigBlk:")), 16)
    return bool(mask & (1 << (signal.SIGINT - 1)))


def test_only_the_main_thread_can_take_sigint_while_cases_run():
    """One way a Ctrl-C can be lost: the kernel may hand a process-directed SIGINT to a helper
    thread of the process pool, and CPython does not tell the main thread blocked in its wait.
    While run_cases waits, every thread but the main one blocks SIGINT (checked from /proc),
    and the main thread does not."""
    import threading

    from validation.closed_loop import ClosedLoopCase
    from validation.scenarios import run_cases

    seen: list[tuple[bool, list[bool]]] = []
    main = threading.main_thread().native_id

    def progress(label):  # called in the main thread after each case
        tids = [int(t.name) for t in Path("/proc/self/task").iterdir()]
        seen.append((_sigint_blocked(main), [_sigint_blocked(t) for t in tids if t != main]))
        return lambda frac: None

    cases = [ClosedLoopCase(f"c{i}") for i in range(3)]
    done = run_cases(_SleepyLoop(), cases, "test", progress=progress, workers=2)
    assert done == {c.name: c.name for c in cases}
    assert seen and all(not main_blocked and others and all(others)
                        for main_blocked, others in seen), seen
