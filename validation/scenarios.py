"""The paper's experiments as named scenarios: each a set of closed-loop cases, a CSV time
series per case and a JSON summary."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import multiprocessing as mp
import os
import signal
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from modeling.assembly import task_path
from modeling.model import UVMSModel
from modeling.summary import VEHICLE_COORDS

from .closed_loop import ClosedLoop, ClosedLoopCase, ClosedLoopResult
from .result_files import atomic_open, atomic_write_text, file_sha256
from .scenario_names import SCENARIO_NAMES

REPO_ROOT = Path(__file__).resolve().parent.parent


def display_path(source: str) -> str:
    """A parameter path as recorded in outputs: relative to the repository when inside it, so
    results do not depend on where the checkout lives."""
    p = Path(source).resolve()
    try:
        return p.relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return str(p)
VEHICLE_AXES = ("X", "Y", "Z", "K", "M", "N")  # body force and moment components


# The disturbance cases of the paper (measured f_d); the observer cases follow them.
PAPER_DISTURBANCE_CASES = ("no-compensation", "vehicle-compensation",
                           "cooperative-compensation")
OBSERVER_CASES = ("observer-compensation", "resisting-no-compensation",
                  "resisting-observer-compensation")
ESTIMATE_TOLERANCE = 0.1  # relative force error that counts as "estimated" (issue 12)


def resisting_wrench(model: UVMSModel) -> np.ndarray:
    """A horizontal body force of the parameter file's size in the direction whose static
    effect on the valve, J_f K_P^-1 J_b^T f (the valve displacement the P loop lets it cause),
    most resists the turn, averaged over the task: f = -|f| c / |c| with c the task mean of
    J_f K_P^-1 B^T (B: the X, Y rows of J_b); exact, no search over angles."""
    p = model.params
    c = np.zeros(2)
    path = task_path(model).q_all
    for q in path:
        J_f = np.atleast_2d(model.eval("J_f", q))
        B = model.eval("J_b", q)[:2]
        c += (J_f @ (B.T / p.controller.kp[:, None])).ravel()
    c *= np.sign(p.task.valve_turn) / len(path)  # displacement along the turn per newton
    f = np.zeros(6)
    f[:2] = -p.disturbance.force * c / np.linalg.norm(c)
    return f


def scenario_cases(model: UVMSModel, name: str) -> list[ClosedLoopCase]:
    if name == "valve-turn":
        return [ClosedLoopCase("non-cooperative", mode="non-cooperative"),
                ClosedLoopCase("cooperative", mode="cooperative")]
    if name == "disturbance":
        f = model.params.disturbance.wrench
        res = resisting_wrench(model)
        return [ClosedLoopCase("no-compensation", mode="cooperative", disturbance=f),
                ClosedLoopCase("vehicle-compensation", mode="vehicle-compensation",
                               disturbance=f, compensate=True),
                ClosedLoopCase("cooperative-compensation", mode="cooperative", disturbance=f,
                               compensate=True),
                # Beyond the paper: the estimate of the disturbance observer instead of the
                # measured f_d (modeling/observer.py), and the direction that resists the turn.
                ClosedLoopCase("observer-compensation", mode="cooperative", disturbance=f,
                               compensate=True, observer=True),
                ClosedLoopCase("resisting-no-compensation", mode="cooperative",
                               disturbance=res),
                ClosedLoopCase("resisting-observer-compensation", mode="cooperative",
                               disturbance=res, compensate=True, observer=True)]
    raise ValueError(f"unknown scenario {name!r} (known: {', '.join(SCENARIO_NAMES)})")


def actuator_names(model: UVMSModel) -> list[str]:
    p = model.params
    return [*VEHICLE_AXES, *(j.name for j in p.working.joints),
            *(j.name for j in p.clamping.joints)]


def onset(case: ClosedLoopCase) -> float:
    """When the disturbance starts acting (s)."""
    return 0.0 if case.profile == "constant" else case.profile_start


def estimate_error(r: ClosedLoopResult) -> np.ndarray:
    """|f_xy_hat(t_k) - f_xy(t_k)| / |f_xy amplitude| at every tick: the estimate the
    controller is given against the disturbance acting over the period it is used in."""
    if r.f_d_hat is None or r.f_d is None:
        raise ValueError(f"case {r.case.name} ran without the observer")
    ref = float(np.linalg.norm(np.asarray(r.case.disturbance, float)[:2]))
    if ref == 0.0:
        raise ValueError(f"case {r.case.name}: no horizontal disturbance to compare with")
    return np.linalg.norm(r.f_d_hat[:, :2] - r.f_d[:, :2], axis=1) / ref


def settling_time(r: ClosedLoopResult, tol: float = ESTIMATE_TOLERANCE) -> float:
    """Time from the onset after which the relative estimate error stays <= tol (inf if it
    never settles)."""
    t0 = onset(r.case)
    err = estimate_error(r)
    after = r.t >= t0
    bad = np.nonzero(after & (err > tol))[0]
    if len(bad) == 0:
        return 0.0
    if bad[-1] == len(r.t) - 1:
        return float("inf")
    return float(r.t[bad[-1] + 1] - t0)


def sine_fit(r: ClosedLoopResult, skip: float) -> tuple[float, float]:
    """(gain, lag in s) of the estimate along the disturbance direction against the sine
    profile, least squares on sin/cos over t >= profile_start + skip."""
    c = r.case
    if c.profile != "sine" or r.f_d_hat is None:
        raise ValueError(f"case {c.name} is not a sine profile with the observer")
    f = np.asarray(c.disturbance, float)[:2]
    amp = float(np.linalg.norm(f))
    tt = r.t - c.profile_start
    sel = tt >= skip
    w = 2.0 * np.pi * c.profile_frequency
    y = r.f_d_hat[sel, :2] @ (f / amp)
    A = np.column_stack([np.sin(w * tt[sel]), np.cos(w * tt[sel])])
    (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(np.hypot(a, b) / amp), float(np.arctan2(-b, a) / w)


def observer_summary(r: ClosedLoopResult, bandwidth: float) -> dict[str, object]:
    c = r.case
    assert r.r_unexplained is not None
    out: dict[str, object] = {
        "max_abs_r_unexplained": float(np.max(np.abs(r.r_unexplained))),
        "final_f_d_hat": [float(x) for x in r.f_d_hat[-1]] if r.f_d_hat is not None else [],
    }
    if np.linalg.norm(np.asarray(c.disturbance, float)[:2]) == 0.0:
        return out
    err = estimate_error(r)
    t0 = onset(c)
    out["final_relative_error"] = float(err[-1])
    if c.profile in ("constant", "step"):
        settle = settling_time(r)
        out["settling_time_s"] = settle if np.isfinite(settle) else None  # None: never
        late = r.t >= t0 + 2.0
        if late.any():
            out["max_relative_error_after_2s"] = float(np.max(err[late]))
    elif c.profile == "sine" and r.t[-1] - t0 > 20.0 / bandwidth:
        gain, lag = sine_fit(r, skip=10.0 / bandwidth)  # after ten time constants
        out["sine_gain"], out["sine_lag_s"] = gain, lag
    return out


def summarize_case(model: UVMSModel, r: ClosedLoopResult) -> dict[str, object]:
    names = actuator_names(model)
    p = model.params
    caps = np.concatenate([p.actuators.vehicle_capacity,
                           np.full(p.n_w + p.n_c, p.actuators.joint_capacity)])
    dt = r.t[1] - r.t[0]
    peak = np.max(np.abs(r.tau_r), axis=0)
    e = r.valve_error
    joints = names[6:]
    return {
        "mode": r.case.mode,
        "compensate": r.case.compensate,
        "disturbance": [float(x) for x in r.case.disturbance],
        "peak_joint_torque": {n: float(v) for n, v in zip(joints, peak[6:], strict=True)},
        "peak_vehicle_effort": {n: float(v) for n, v in zip(names[:6], peak[:6], strict=True)},
        "valve_error_rms_deg": float(np.rad2deg(np.sqrt(np.mean(e**2)))),
        "valve_error_max_deg": float(np.rad2deg(np.max(np.abs(e)))),
        "valve_final_deg": float(np.rad2deg(r.q_v[-1])),
        # Sum over actuators of the time integral of (effort / capacity)^2 (s): the quantity
        # the weighted pseudoinverse trades off, on a common scale.
        "effort_integral": float(np.sum((r.tau_r[:-1] / caps) ** 2) * dt),
        "effort_integral_per_actuator": {
            n: float(v) for n, v in zip(names, np.sum(np.abs(r.tau_r[:-1]), axis=0) * dt,
                                        strict=True)},
        "max_constraint_residual": float(np.max(r.residual)),
        "duration_s": float(r.t[-1]),
        **_extra_summary(model, r),
    }


def _extra_summary(model: UVMSModel, r: ClosedLoopResult) -> dict[str, object]:
    """Fields only cases with a time profile or the observer have (the paper's cases keep
    their summaries as they were)."""
    c = r.case
    out: dict[str, object] = {}
    if c.profile != "constant":
        out["disturbance_profile"] = {"profile": c.profile, "start_s": c.profile_start,
                                      "frequency_hz": c.profile_frequency}
    if c.observer:
        bw = model.params.observer.bandwidth if c.observer_bandwidth is None \
            else c.observer_bandwidth
        out["observer"] = {"bandwidth": float(bw), **observer_summary(r, float(bw))}
    return out


def write_case_csv(path: Path, model: UVMSModel, r: ClosedLoopResult) -> None:
    names = actuator_names(model)
    lay = model.layout
    coord = [*VEHICLE_COORDS, *names[6:]]
    indep = names[6:6 + lay.n_w]
    header = (["t", "q_v", "q_v_d", "valve_error"] + [f"tau_{n}" for n in names]
              + [f"q_{n}" for n in coord] + [f"q_d_{n}" for n in indep]
              + ["constraint_residual"])
    # Cases with a time profile or the observer also carry the disturbance and the estimate.
    extra = [(f"f_d_{a}", r.f_d, i) for i, a in enumerate(VEHICLE_AXES)] if r.f_d is not None \
        else []
    for key, arr, labels in (("f_d_hat", r.f_d_hat, VEHICLE_AXES), ("r_hat", r.r_hat, indep),
                             ("r_unexplained", r.r_unexplained, indep)):
        if arr is not None:
            extra += [(f"{key}_{a}", arr, i) for i, a in enumerate(labels)]
    header += [h for h, _, _ in extra]
    with atomic_open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k in range(len(r.t)):
            row = [r.t[k], r.q_v[k], r.q_v_d[k], r.valve_error[k], *r.tau_r[k],
                   *r.q_all[k, :lay.n_r], *r.q_all_d[k, lay.q_w], r.residual[k],
                   *(arr[k, i] for _, arr, i in extra)]
            w.writerow([f"{x:.12g}" for x in row])


@dataclass
class ScenarioResult:
    name: str
    results: dict[str, ClosedLoopResult]
    summary: dict[str, object]


# The loop the worker processes of run_cases run (inherited through fork, never pickled).
_FORKED_LOOP: ClosedLoop | None = None


def _run_forked(case: ClosedLoopCase) -> ClosedLoopResult:
    assert _FORKED_LOOP is not None
    return _FORKED_LOOP.run(case)


def _ignore_interrupts() -> None:
    """Worker start-up: Ctrl-C reaches the whole process group; the parent alone handles it
    (it stops the workers), so that a worker never dies half-way with a traceback of its own."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def default_workers() -> int:
    """Processes for the cases of a scenario: one per core (the runs are independent and
    single-threaded)."""
    return max(1, min(os.cpu_count() or 1, 4))


def run_cases(loop: ClosedLoop, cases: list[ClosedLoopCase], label: str,
              progress: Callable[[str], Callable[[float], None]] | None = None,
              workers: int = 1) -> dict[str, ClosedLoopResult]:
    """Run ``cases``, with ``workers`` > 1 in that many forked processes at once (each run is
    the same deterministic computation as in this process: the results are bit-identical,
    tests/test_cli.py checks it); progress then reports each case when it is done."""
    global _FORKED_LOOP
    if workers <= 1 or len(cases) < 2 or "fork" not in mp.get_all_start_methods():
        return {c.name: loop.run(c, progress(f"{label}/{c.name}") if progress else None)
                for c in cases}
    _FORKED_LOOP = loop
    pool = ProcessPoolExecutor(max_workers=min(workers, len(cases)),
                               mp_context=mp.get_context("fork"), initializer=_ignore_interrupts)
    try:
        # A process-directed SIGINT goes to any thread that does not block it. When CPython
        # takes it on one of the pool's helper threads while the main thread waits on a lock,
        # the main thread is not told (its eval breaker stays unset) and Ctrl-C can wait
        # for the next event or be lost. The helper threads and the workers are created
        # inside submit(): with SIGINT blocked there they inherit the block, and the signal
        # can only reach the main thread. A Ctrl-C in between stays pending and is raised
        # on the unblock.
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            futures = {pool.submit(_run_forked, c): c.name for c in cases}
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        done: dict[str, ClosedLoopResult] = {}
        for f in as_completed(futures):
            done[futures[f]] = f.result()
            if progress:
                progress(f"{label}/{futures[f]}")(1.0)
    except BaseException:
        # Ctrl-C or a failed case: stop the other runs now instead of waiting for them.
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        pool.shutdown(wait=True)
    finally:
        _FORKED_LOOP = None
    return {c.name: done[c.name] for c in cases}


def run_scenario(model: UVMSModel, name: str, loop: ClosedLoop | None = None,
                 progress: Callable[[str], Callable[[float], None]] | None = None,
                 duration: float | None = None, workers: int = 1) -> ScenarioResult:
    """Run every case of a scenario; ``duration`` shortens each case (tests, quick looks);
    ``workers`` > 1 runs the cases in parallel processes (run_cases)."""
    loop = loop or ClosedLoop(model)
    cases = [c if duration is None else dataclasses.replace(c, duration=duration)
             for c in scenario_cases(model, name)]
    results = run_cases(loop, cases, name, progress, workers)
    summary = {
        "scenario": name,
        "params": display_path(model.params.source),
        "parameter_hash": model.params.digest,
        "controller_rate_hz": model.params.controller.rate_hz,
        "cases": {n: summarize_case(model, r) for n, r in results.items()},
    }
    return ScenarioResult(name=name, results=results, summary=summary)


# What a stored run depends on besides the parameters and the case: the model and the
# closed-loop code (a changed source file makes every stored run stale).
_RUN_SOURCES = ("modeling/*.py", "validation/closed_loop.py", "validation/scenarios.py")
RESULT_ARRAYS = ("t", "q_all", "q_u_dot", "q_all_d", "q_v_d", "tau_r", "residual")
OPTIONAL_ARRAYS = ("f_d", "f_d_hat", "r_hat", "r_unexplained")  # None unless recorded


def run_key(model: UVMSModel, case: ClosedLoopCase) -> str:
    """sha256 naming one closed-loop run exactly: the parameter hash, the case (duration
    included) and the sources of the model and the loop."""
    h = hashlib.sha256(f"{model.params.digest}|{case!r}".encode())
    for pattern in _RUN_SOURCES:
        for f in sorted(REPO_ROOT.glob(pattern)):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def write_case_result(path: Path, model: UVMSModel, r: ClosedLoopResult) -> None:
    """The run in full precision (.npz) with its ``run_key``: `uvms cosim` takes it as its
    Python reference instead of simulating the case again."""
    with atomic_open(path, "wb") as fh:
        np.savez(fh, key=np.array(run_key(model, r.case)),
                 **{k: getattr(r, k) for k in RESULT_ARRAYS},
                 **{k: getattr(r, k) for k in OPTIONAL_ARRAYS if getattr(r, k) is not None})


def load_case_result(path: Path, model: UVMSModel, case: ClosedLoopCase
                     ) -> ClosedLoopResult | None:
    """The stored run of ``case`` (write_case_result), or None when there is none or it was
    made with other parameters, another duration or other code."""
    try:
        with np.load(path) as z:
            if str(z["key"]) != run_key(model, case):
                return None
            arrays = {k: np.array(z[k]) for k in RESULT_ARRAYS}
            arrays.update({k: np.array(z[k]) for k in OPTIONAL_ARRAYS if k in z.files})
    except (OSError, ValueError, KeyError):
        return None
    return ClosedLoopResult(case=case, **arrays)


def write_scenario(out_dir: Path, model: UVMSModel, s: ScenarioResult) -> list[Path]:
    """The cases' CSV and .npz files, then summary.json with the sha256 of each (``files``):
    every file is whole or absent (validation/result_files.py), and the summary, written
    last, names exactly the files of its run (report --from checks them)."""
    d = out_dir / s.name
    d.mkdir(parents=True, exist_ok=True)
    written = []
    for case, r in s.results.items():
        p = d / f"{case}.csv"
        write_case_csv(p, model, r)
        write_case_result(d / f"{case}.npz", model, r)
        written += [p, d / f"{case}.npz"]
    summary = dict(s.summary, files={p.name: file_sha256(p) for p in written})
    p = d / "summary.json"
    atomic_write_text(p, json.dumps(summary, indent=2, sort_keys=True) + "\n")
    written.append(p)
    return written
