"""The paper's experiments as named scenarios: each a set of closed-loop cases, a CSV time
series per case and a JSON summary."""

from __future__ import annotations

import csv
import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from modeling.model import UVMSModel
from modeling.summary import VEHICLE_COORDS

from .closed_loop import ClosedLoop, ClosedLoopCase, ClosedLoopResult

SCENARIO_NAMES = ("valve-turn", "disturbance")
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


def scenario_cases(model: UVMSModel, name: str) -> list[ClosedLoopCase]:
    if name == "valve-turn":
        return [ClosedLoopCase("non-cooperative", mode="non-cooperative"),
                ClosedLoopCase("cooperative", mode="cooperative")]
    if name == "disturbance":
        f = model.params.disturbance.wrench
        return [ClosedLoopCase("no-compensation", mode="cooperative", disturbance=f),
                ClosedLoopCase("vehicle-compensation", mode="vehicle-compensation",
                               disturbance=f, compensate=True),
                ClosedLoopCase("cooperative-compensation", mode="cooperative", disturbance=f,
                               compensate=True)]
    raise ValueError(f"unknown scenario {name!r} (known: {', '.join(SCENARIO_NAMES)})")


def actuator_names(model: UVMSModel) -> list[str]:
    p = model.params
    return [*VEHICLE_AXES, *(j.name for j in p.working.joints),
            *(j.name for j in p.clamping.joints)]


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
    }


def write_case_csv(path: Path, model: UVMSModel, r: ClosedLoopResult) -> None:
    names = actuator_names(model)
    lay = model.layout
    coord = [*VEHICLE_COORDS, *names[6:]]
    header = (["t", "q_v", "q_v_d", "valve_error"] + [f"tau_{n}" for n in names]
              + [f"q_{n}" for n in coord] + [f"q_d_{n}" for n in names[6:6 + lay.n_w]]
              + ["constraint_residual"])
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k in range(len(r.t)):
            row = [r.t[k], r.q_v[k], r.q_v_d[k], r.valve_error[k], *r.tau_r[k],
                   *r.q_all[k, :lay.n_r], *r.q_all_d[k, lay.q_w], r.residual[k]]
            w.writerow([f"{x:.12g}" for x in row])


@dataclass
class ScenarioResult:
    name: str
    results: dict[str, ClosedLoopResult]
    summary: dict[str, object]


def run_scenario(model: UVMSModel, name: str, loop: ClosedLoop | None = None,
                 progress: Callable[[str], Callable[[float], None]] | None = None,
                 duration: float | None = None) -> ScenarioResult:
    """Run every case of a scenario; ``duration`` shortens each case (tests, quick looks)."""
    loop = loop or ClosedLoop(model)
    results: dict[str, ClosedLoopResult] = {}
    for case in scenario_cases(model, name):
        if duration is not None:
            case = dataclasses.replace(case, duration=duration)
        results[case.name] = loop.run(case, progress(f"{name}/{case.name}") if progress
                                      else None)
    summary = {
        "scenario": name,
        "params": display_path(model.params.source),
        "parameter_hash": model.params.digest,
        "controller_rate_hz": model.params.controller.rate_hz,
        "cases": {n: summarize_case(model, r) for n, r in results.items()},
    }
    return ScenarioResult(name=name, results=results, summary=summary)


def write_scenario(out_dir: Path, model: UVMSModel, s: ScenarioResult) -> list[Path]:
    d = out_dir / s.name
    d.mkdir(parents=True, exist_ok=True)
    written = []
    for case, r in s.results.items():
        p = d / f"{case}.csv"
        write_case_csv(p, model, r)
        written.append(p)
    p = d / "summary.json"
    p.write_text(json.dumps(s.summary, indent=2, sort_keys=True) + "\n")
    written.append(p)
    return written
