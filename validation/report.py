"""``uvms report``: paper-style figures and an HTML page for the valve-turning experiments.

Runs both scenarios (or loads the CSV/JSON that ``uvms simulate`` wrote), runs the linear
analysis (``validation.linear_analysis``) and writes, into the output directory:

* ``figures/*.png``: the figures described in docs/report.md;
* ``report.html``: the figures and the summary tables;
* ``summary.md``: the same tables as Markdown (also printed on stdout);
* ``linear_analysis.json``: the eigenvalue margins and the K_D sweep;
* ``valve-turn/``, ``disturbance/``: the scenario CSV/JSON when the scenarios were simulated
  here (the layout of ``uvms simulate``), so ``--from DIR`` can reuse them.

The output is deterministic: no timestamps in the HTML, no date or software tag in the PNGs.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import html
import json
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from modeling.model import UVMSModel
from modeling.params import DEFAULT_PARAMS_PATH, UVMSParams, load_params

from .closed_loop import ClosedLoop, ClosedLoopResult, stderr_progress
from .linear_analysis import (
    KD_SWEEP,
    TASK_POINTS,
    ClosedLoopLinearisation,
    LinearAnalysis,
    analysis_summary,
    friction_slope,
    friction_vector,
    run_linear_analysis,
)
from .pil_report import pil_section_html
from .result_files import atomic_write_text, mismatched_files
from .scenarios import (
    ESTIMATE_TOLERANCE,
    PAPER_DISTURBANCE_CASES,
    SCENARIO_NAMES,
    VEHICLE_AXES,
    ScenarioResult,
    actuator_names,
    default_workers,
    display_path,
    run_scenario,
    scenario_cases,
    write_scenario,
)
from .sweep_report import sweep_section_html

FIGURE_DPI = 110
PNG_METADATA: dict[str, str | None] = {"Software": None}  # no version tag: byte-stable PNGs
UNDISTURBED = "undisturbed"  # the valve-turn cooperative run, shown as the disturbance reference

# Coinciding curves stay visible: wide translucent lines underneath, thin dashed on top.
CASE_STYLE: dict[str, dict[str, object]] = {
    "non-cooperative": {"color": "tab:red", "ls": "-", "lw": 3.5, "alpha": 0.5,
                        "label": "non-cooperative"},
    "cooperative": {"color": "tab:blue", "ls": "-", "lw": 1.4, "label": "cooperative"},
    "no-compensation": {"color": "tab:gray", "ls": "-", "lw": 1.4, "label": "no compensation"},
    "vehicle-compensation": {"color": "tab:orange", "ls": "-", "lw": 3.5, "alpha": 0.5,
                             "label": "vehicle-only compensation"},
    "cooperative-compensation": {"color": "tab:blue", "ls": "-", "lw": 1.4,
                                 "label": "cooperative compensation"},
    UNDISTURBED: {"color": "black", "ls": "--", "lw": 1.0, "label": "undisturbed (cooperative)"},
    "observer-compensation": {"color": "tab:green", "ls": "--", "lw": 1.4,
                              "label": "cooperative compensation with the observer"},
    "resisting-no-compensation": {"color": "tab:red", "ls": "-", "lw": 1.4,
                                  "label": "resisting direction, no compensation"},
    "resisting-observer-compensation": {"color": "tab:purple", "ls": "--", "lw": 1.4,
                                        "label": "resisting direction, observer compensation"},
}
ZERO_EFFORT = 1e-9  # N, N m: below this an actuator's effort is numerically zero
FRICTION_STYLE = {"stick": ("tab:purple", "valve friction at rest (stick)"),
                  "slide": ("tab:green", "valve friction while turning (slide)"),
                  "off": ("tab:gray", "no valve friction")}

FIGURES = {  # file stem -> caption (also the alt text)
    "valve_turn_joint_torques": "Valve turn: joint torques, non-cooperative vs cooperative",
    "valve_turn_valve_error": "Valve turn: valve angle and valve-angle error",
    "valve_turn_vehicle_effort": "Valve turn: vehicle forces and moments",
    "peak_torque_bars": "Peak |torque| per joint across modes",
    "disturbance_joint_torques": "Disturbance: joint torques for the three compensation modes",
    "disturbance_valve_error": "Disturbance: valve-angle error for the three compensation modes",
    "disturbance_vehicle_effort": "Disturbance: vehicle forces and moments",
    "disturbance_observer": "Disturbance observer: force estimate, its error, and the valve "
                            "error when it replaces the measured disturbance",
    "kd_margin": "Eigenvalue margin versus K_D (continuous, and sampled at the controller rate "
                 "with zero-order hold)",
    "task_eigenvalues": "Closed-loop eigenvalues along the valve task for the default gains",
}


class ReportError(RuntimeError):
    """Bad report input (missing or inconsistent results); the message says what to do."""


# --------------------------------------------------------------------------------------------
# Data: one time series per case, from a simulation or from the CSV of ``uvms simulate``.
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CaseSeries:
    name: str
    t: np.ndarray  # (N,) s
    tau: np.ndarray  # (N, n_r) actuator efforts [X Y Z K M N, W.., C..]
    q_v: np.ndarray  # (N,) rad
    q_v_d: np.ndarray  # (N,) rad
    f_d: np.ndarray | None = None  # (N, 6) acting disturbance (observer / time-profile cases)
    f_d_hat: np.ndarray | None = None  # (N, 6) observer estimate

    @property
    def valve_error(self) -> np.ndarray:
        return self.q_v_d - self.q_v

    @classmethod
    def from_result(cls, name: str, r: ClosedLoopResult) -> CaseSeries:
        return cls(name=name, t=r.t, tau=r.tau_r, q_v=r.q_v, q_v_d=r.q_v_d, f_d=r.f_d,
                   f_d_hat=r.f_d_hat)

    @classmethod
    def from_csv(cls, name: str, path: Path, actuators: Sequence[str]) -> CaseSeries:
        try:
            with path.open(newline="") as fh:
                header = next(csv.reader(fh))
        except (OSError, StopIteration) as exc:
            raise ReportError(f"{path}: cannot read the case CSV ({exc or 'empty file'})"
                              ) from None
        need = ["t", "q_v", "q_v_d", *(f"tau_{a}" for a in actuators)]
        missing = [c for c in need if c not in header]
        if missing:
            raise ReportError(f"{path}: not a `uvms simulate` case CSV for this model "
                              f"(missing columns {', '.join(missing)})")
        try:
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        except ValueError as exc:
            raise ReportError(f"{path}: unreadable numbers ({exc})") from None
        if data.shape[0] < 2 or data.shape[1] != len(header):
            raise ReportError(f"{path}: expected at least 2 rows of {len(header)} columns, "
                              f"got shape {data.shape}")
        col = {c: i for i, c in enumerate(header)}

        def block(prefix: str) -> np.ndarray | None:
            cols = [f"{prefix}_{a}" for a in VEHICLE_AXES]
            return data[:, [col[c] for c in cols]] if all(c in col for c in cols) else None

        return cls(name=name, t=data[:, col["t"]],
                   tau=data[:, [col[f"tau_{a}"] for a in actuators]],
                   q_v=data[:, col["q_v"]], q_v_d=data[:, col["q_v_d"]],
                   f_d=block("f_d"), f_d_hat=block("f_d_hat"))


@dataclass
class ScenarioData:
    name: str
    cases: dict[str, CaseSeries]
    summary: dict[str, object]

    def case_summary(self, case: str) -> dict[str, object]:
        cases = self.summary["cases"]
        assert isinstance(cases, dict)
        return cases[case]


def _from_result(s: ScenarioResult) -> ScenarioData:
    return ScenarioData(name=s.name, summary=s.summary,
                        cases={n: CaseSeries.from_result(n, r) for n, r in s.results.items()})


def simulate_scenarios(model: UVMSModel, duration: float | None = None,
                       progress: bool = True, loop: ClosedLoop | None = None,
                       workers: int = 1) -> dict[str, ScenarioResult]:
    """Run both scenarios. ``duration`` shortens every case (tests); None runs the task's
    full duration through ``validation.scenarios.run_scenario``."""
    loop = loop or ClosedLoop(model)
    prog = stderr_progress if progress else None
    out: dict[str, ScenarioResult] = {}
    for name in SCENARIO_NAMES:
        out[name] = run_scenario(model, name, loop=loop, progress=prog, duration=duration,
                                 workers=workers)
    return out


def load_scenarios(from_dir: Path, model: UVMSModel) -> dict[str, ScenarioData]:
    """Read DIR/SCENARIO/summary.json and DIR/SCENARIO/CASE.csv as ``uvms simulate`` wrote."""
    if not from_dir.is_dir():
        raise ReportError(f"--from {from_dir}: no such directory (write it first with "
                          f"`uvms simulate --scenario NAME --out {from_dir}` for "
                          f"{' and '.join(SCENARIO_NAMES)})")
    actuators = actuator_names(model)
    out: dict[str, ScenarioData] = {}
    for name in SCENARIO_NAMES:
        d = from_dir / name
        summary_path = d / "summary.json"
        if not summary_path.is_file():
            raise ReportError(f"--from {from_dir}: missing {summary_path} (run `uvms simulate "
                              f"--scenario {name} --out {from_dir}`)")
        try:
            summary = json.loads(summary_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ReportError(f"{summary_path}: not valid JSON ({exc})") from None
        if not isinstance(summary, dict) or not isinstance(summary.get("cases"), dict):
            raise ReportError(f"{summary_path}: not a `uvms simulate` summary (no 'cases')")
        digest = summary.get("parameter_hash")
        if digest != model.params.digest:
            raise ReportError(
                f"{summary_path}: results were made with parameter hash {digest} "
                f"({summary.get('params')}), but {model.params.source} has "
                f"{model.params.digest}; pass the same file with --params or re-simulate")
        files = summary.get("files")
        if not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
            raise ReportError(f"{summary_path}: records no file hashes (written by an older "
                              f"`uvms simulate`); re-simulate into {from_dir}")
        stale = mismatched_files(d, files)
        if stale:
            raise ReportError(f"{d}: {'; '.join(stale)} (a mixed or truncated directory, e.g. "
                              f"an interrupted run beside an earlier one); re-simulate")
        expected = [c.name for c in scenario_cases(model, name)]
        missing = [c for c in expected if c not in summary["cases"]]
        if missing:
            raise ReportError(f"{summary_path}: missing cases {', '.join(missing)}")
        cases = {}
        for case in expected:
            p = d / f"{case}.csv"
            if not p.is_file() or p.name not in files:
                raise ReportError(f"--from {from_dir}: missing {p}")
            cases[case] = CaseSeries.from_csv(case, p, actuators)
        out[name] = ScenarioData(name=name, cases=cases, summary=summary)
    return out


# --------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------

@dataclass
class Table:
    title: str
    header: list[str]
    rows: list[list[str]]
    note: str = ""

    def markdown(self) -> str:
        def row(cells: Sequence[str]) -> str:
            return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

        lines = [f"**{self.title}**", "", row(self.header),
                 "|" + "|".join("---" for _ in self.header) + "|"]
        lines += [row(r) for r in self.rows]
        if self.note:
            lines += ["", self.note]
        return "\n".join(lines)

    def html(self) -> str:
        head = "".join(f"<th>{html.escape(h)}</th>" for h in self.header)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>\n"
                       for r in self.rows)
        note = f'<p class="note">{html.escape(self.note)}</p>\n' if self.note else ""
        return (f"<h3>{html.escape(self.title)}</h3>\n<table>\n<thead><tr>{head}</tr></thead>\n"
                f"<tbody>\n{body}</tbody>\n</table>\n{note}")


def _pct(new: float, ref: float) -> str:
    if abs(ref) < 1e-9:
        return "n/a"
    return f"{100.0 * (new - ref) / ref:+.1f} %"


def _num(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f}"


def _peak(s: ScenarioData, case: str, kind: str, key: str) -> float:
    block = s.case_summary(case)[kind]
    assert isinstance(block, dict)
    return float(block[key])


def _joints(model: UVMSModel) -> list[str]:
    return actuator_names(model)[6:]


def _c3_note(model: UVMSModel, data: dict[str, ScenarioData]) -> str:
    last = model.params.clamping.joints[-1].name
    peak = max(_peak(s, c, "peak_joint_torque", last) for s in data.values() for c in s.cases)
    return (f"{last} has a horizontal axis: with the loop closed it only holds the height, "
            f"so its torque sees nothing but buoyancy error (largest peak here {peak:.1e} "
            f"N m); the paper leaves it out of its torque tables.")


def torque_tables(model: UVMSModel, data: dict[str, ScenarioData]) -> list[Table]:
    vt, di = data["valve-turn"], data["disturbance"]
    joints = _joints(model)
    rows = []
    for j in joints:
        nc = _peak(vt, "non-cooperative", "peak_joint_torque", j)
        co = _peak(vt, "cooperative", "peak_joint_torque", j)
        rows.append([j, _num(nc), _num(co), _pct(co, nc)])
    t1 = Table("Valve turn: peak |joint torque| (N m)",
               ["joint", "non-cooperative", "cooperative", "change coop vs non-coop"], rows,
               _c3_note(model, data))
    rows = []
    for j in joints:
        no = _peak(di, "no-compensation", "peak_joint_torque", j)
        ve = _peak(di, "vehicle-compensation", "peak_joint_torque", j)
        co = _peak(di, "cooperative-compensation", "peak_joint_torque", j)
        un = _peak(vt, "cooperative", "peak_joint_torque", j)
        rows.append([j, _num(no), _num(ve), _num(co), _pct(co, ve), _pct(co, no), _num(un)])
    t2 = Table("Disturbance: peak |joint torque| (N m)",
               ["joint", "no compensation", "vehicle-only", "cooperative",
                "change coop vs vehicle-only", "change coop vs none", "undisturbed (coop)"],
               rows)
    return [t1, t2]


def _observer_block(s: ScenarioData, case: str) -> dict[str, object]:
    block = s.case_summary(case).get("observer")
    if not isinstance(block, dict):
        raise ReportError(f"{s.name}/{case}: the summary has no observer results (made by an "
                          "older version? re-simulate)")
    return block


def _value(s: ScenarioData, case: str, key: str) -> float:
    v = s.case_summary(case)[key]
    assert isinstance(v, (int, float))
    return float(v)


def _seconds(x: object) -> str:
    return "n/a" if x is None else f"{float(x):.3f}"  # type: ignore[arg-type]


def observer_tables(model: UVMSModel, data: dict[str, ScenarioData]) -> list[Table]:
    di = data["disturbance"]
    joints = _joints(model)
    rows = []
    for case, label in (("observer-compensation", "paper direction"),
                        ("resisting-observer-compensation", "resisting direction")):
        ob = _observer_block(di, case)
        f = di.case_summary(case)["disturbance"]
        assert isinstance(f, list)
        angle = float(np.rad2deg(np.arctan2(float(f[1]), float(f[0]))))
        rows.append([f"{label} ({angle:.1f} deg)", _seconds(ob.get("settling_time_s")),
                     f"{100 * float(ob['max_relative_error_after_2s']):.3f} %"
                     if "max_relative_error_after_2s" in ob else "n/a",
                     f"{100 * float(ob['final_relative_error']):.4f} %",
                     f"{float(ob['max_abs_r_unexplained']):.1e}"])
    t1 = Table(f"Disturbance observer: estimate of the horizontal force (bandwidth "
               f"{model.params.observer.bandwidth:g} 1/s)",
               ["case", f"settling time to {100 * ESTIMATE_TOLERANCE:g} % (s)",
                "max error after 2 s", "final error", "max |r_unexplained| (N m)"], rows,
               "Error: |f_xy_hat - f_xy| / |f_xy| at every tick, the estimate the controller "
               "is given against the force acting in that period.")
    rows = []
    for j in joints:
        kn = _peak(di, "cooperative-compensation", "peak_joint_torque", j)
        ob = _peak(di, "observer-compensation", "peak_joint_torque", j)
        rows.append([f"peak |{j}| (N m)", _num(kn), _num(ob), _pct(ob, kn)])
    for key, label in (("valve_error_rms_deg", "valve error RMS (deg)"),
                       ("valve_error_max_deg", "valve error max (deg)")):
        kn = _value(di, "cooperative-compensation", key)
        ob = _value(di, "observer-compensation", key)
        rows.append([label, _num(kn), _num(ob), _pct(ob, kn)])
    t2 = Table("Cooperative compensation: measured disturbance vs observer estimate",
               ["quantity", "measured f_d", "observer estimate", "change"], rows)
    rows = []
    for key, label in (("valve_error_rms_deg", "valve error RMS (deg)"),
                       ("valve_error_max_deg", "valve error max (deg)"),
                       ("valve_final_deg", "final valve angle (deg)")):
        no = _value(di, "resisting-no-compensation", key)
        ob = _value(di, "resisting-observer-compensation", key)
        rows.append([label, _num(no), _num(ob), _pct(ob, no)])
    t3 = Table("Disturbance in the direction that most resists the turn: no compensation vs "
               "cooperative compensation with the observer", ["quantity", "no compensation",
                                                              "observer compensation",
                                                              "change"], rows)
    return [t1, t2, t3]


def _all_cases(data: dict[str, ScenarioData]) -> list[tuple[str, ScenarioData, str]]:
    return [(f"{s.name} / {c}", s, c) for s in data.values() for c in s.cases]


def valve_table(data: dict[str, ScenarioData]) -> Table:
    rows = []
    for label, s, c in _all_cases(data):
        cs = s.case_summary(c)
        rows.append([label, _num(float(cs["valve_error_rms_deg"])),
                     _num(float(cs["valve_error_max_deg"])),
                     _num(float(cs["valve_final_deg"]), 2),
                     f"{float(cs['max_constraint_residual']):.1e}"])
    return Table("Valve-angle error (deg) and constraint residual",
                 ["case", "RMS error", "max |error|", "final valve angle", "max |g| (m, rad)"],
                 rows)


def vehicle_table(data: dict[str, ScenarioData]) -> Table:
    rows = []
    for label, s, c in _all_cases(data):
        cs = s.case_summary(c)
        peak = cs["peak_vehicle_effort"]
        integ = cs["effort_integral_per_actuator"]
        assert isinstance(peak, dict) and isinstance(integ, dict)
        rows.append([label, *(_num(float(peak[a]), 2) for a in VEHICLE_AXES),
                     _num(sum(float(integ[a]) for a in VEHICLE_AXES[:3]), 1),
                     _num(sum(float(integ[a]) for a in VEHICLE_AXES[3:]), 1),
                     _num(float(cs["effort_integral"]), 4)])
    return Table(
        "Vehicle effort: peak |force| (N) and |moment| (N m) per axis; effort integrals",
        ["case", *(f"peak {a}" for a in VEHICLE_AXES), "int |X|+|Y|+|Z| dt (N s)",
         "int |K|+|M|+|N| dt (N m s)", "int sum (tau/capacity)^2 dt (s)"], rows,
        "The last column sums, over all 12 actuators, the time integral of (effort / "
        "capacity)^2: the quantity the weighted pseudoinverse trades off.")


def margin_tables(a: LinearAnalysis) -> list[Table]:
    frictions = list(a.task)
    header = ["valve angle (deg)"]
    for fr in frictions:
        header += [f"max Re, {fr} (1/s)", f"spectral radius, {fr}", f"min zeta, {fr}"]
    header += ["lambda_min(M_hat) (kg m^2)", "J_f K_P^-1 J_f^T (deg per N m)"]
    rows = []
    n = len(a.task[frictions[0]].points)
    for k in range(n):
        p0 = a.task[frictions[0]].points[k]
        row = [_num(p0.q_v_deg, 1)]
        for fr in frictions:
            p = a.task[fr].points[k]
            row += [f"{p.margin:.4f}", f"{p.spectral_radius:.7f}",
                    _num(p.least_damping_ratio)]
        row += [f"{float(np.min(p0.m_hat_eigenvalues)):.4f}",
                f"{np.rad2deg(p0.valve_compliance):.4f}"]
        rows.append(row)
    worst = ["worst"]
    for fr in frictions:
        ta = a.task[fr]
        worst += [f"{ta.worst_margin:.4f}", f"{ta.worst_spectral_radius:.7f}",
                  _num(min(p.least_damping_ratio for p in ta.points))]
    worst += ["", ""]
    rows.append(worst)
    t1 = Table(f"Closed-loop eigenvalues along the task (K_P = {a.kp.tolist()} N m/rad, "
               f"K_D = {a.kd.tolist()} N m s/rad, ZOH at {1 / a.dt:g} Hz)", header, rows,
               "Linearised about the desired motion at rest at each point (q_u_dot = 0). "
               "stick: valve friction slope at rest T_c/w + c_v; slide: viscous c_v only "
               "(the slope while the valve turns).")
    sweeps = list(a.sweeps)
    header = ["K_D (N m s/rad)"]
    for fr in sweeps:
        header += [f"worst max Re, {fr} (1/s)", f"worst spectral radius, {fr}"]
    rows = []
    kd = a.sweeps[sweeps[0]].kd
    for i, k in enumerate(kd):
        row = [_num(float(k), 1)]
        for fr in sweeps:
            s = a.sweeps[fr]
            row += [f"{s.margin[i]:.4f}", f"{s.spectral_radius[i]:.6f}"]
        rows.append(row)
    limits = "; ".join(f"{fr}: discrete-time limit K_D = {a.sweeps[fr].kd_limit:.1f}"
                       for fr in sweeps)
    est = min(s.kd_limit_estimate for s in a.sweeps.values())
    t2 = Table("K_D sweep (same K_D on W1..W3, worst point of the task)", header, rows,
               f"{limits} (bisection); 2 lambda_min(M_hat)/T = {est:.1f} predicts it for the "
               "sampled velocity loop of the lightest mode.")
    rows = [[_num(c.q_v_deg, 1), c.friction, f"{c.perturbation:g}", f"{c.relative_error:.2e}",
             f"{c.decay_nonlinear:.4f}", f"{c.decay_linear:.4f}"] for c in a.cross_checks]
    t3 = Table("Cross-check: nonlinear closed loop vs discrete linear model",
               ["valve angle (deg)", "friction", "perturbation (rad)",
                "max |x_nl - x_lin| / max |x_lin|", "decay nonlinear (1/s)",
                "decay linear (1/s)"], rows,
               "Same start (every independent joint perturbed, at rest), the controller at its "
               "rate with zero-order hold, RK4 plant with projection as in "
               "validation.closed_loop.")
    return [t1, t2, t3]


# --------------------------------------------------------------------------------------------
# Observations computed from the data (honest notes, not hard-coded claims)
# --------------------------------------------------------------------------------------------

def _max_diff(a: CaseSeries, b: CaseSeries) -> float:
    n = min(len(a.t), len(b.t))
    return float(np.rad2deg(np.max(np.abs(a.valve_error[:n] - b.valve_error[:n]))))


def observations(model: UVMSModel, data: dict[str, ScenarioData]) -> list[str]:
    vt, di = data["valve-turn"], data["disturbance"]
    notes = []
    same = _max_diff(vt.cases["cooperative"], vt.cases["non-cooperative"])
    notes.append(
        f"The valve motion is the same in both modes (valve error differs by at most "
        f"{same:.1e} deg): the distribution satisfies F^T tau = u exactly, so it moves effort "
        f"between actuators without changing the motion of q_u.")

    def rms(s: ScenarioData, c: str) -> float:
        return float(s.case_summary(c)["valve_error_rms_deg"])

    r_no, r_ve = rms(di, "no-compensation"), rms(di, "vehicle-compensation")
    r_co, r_un = rms(di, "cooperative-compensation"), rms(vt, "cooperative")
    back = max(_max_diff(di.cases["cooperative-compensation"], vt.cases["cooperative"]),
               _max_diff(di.cases["vehicle-compensation"], vt.cases["cooperative"]))
    f = model.params.disturbance
    text = (f"Disturbance ({f.force:g} N at {np.rad2deg(f.direction):g} deg to the body x "
            f"axis): with compensation the valve error returns to the undisturbed run "
            f"(RMS {r_co:.3f} / {r_ve:.3f} deg cooperative / vehicle-only vs {r_un:.3f} deg "
            f"undisturbed; largest difference {back:.1e} deg).")
    if r_no < min(r_co, r_ve):
        final = float(di.case_summary("no-compensation")["valve_final_deg"])
        text += (f" Without compensation the error is smaller (RMS {r_no:.3f} deg, final "
                 f"valve angle {final:.2f} deg): in this direction the disturbance pushes the "
                 f"valve along its turn and assists it, so removing it gives a larger absolute "
                 f"error than leaving it. Compensation restores the designed behaviour; it "
                 f"does not reduce the error below the undisturbed one.")
    else:
        text += f" Without compensation the RMS error is {r_no:.3f} deg."
    notes.append(text)
    notes.append(observer_note(model, di))
    return notes


def observer_note(model: UVMSModel, di: ScenarioData) -> str:
    ob = _observer_block(di, "observer-compensation")
    settle = ob.get("settling_time_s")
    r_kn = _value(di, "cooperative-compensation", "valve_error_rms_deg")
    r_ob = _value(di, "observer-compensation", "valve_error_rms_deg")
    r_rn = _value(di, "resisting-no-compensation", "valve_error_rms_deg")
    r_ro = _value(di, "resisting-observer-compensation", "valve_error_rms_deg")
    return (f"Disturbance observer (beyond the paper, docs/observer.md): the horizontal force "
            f"is estimated from the constrained dynamics to within "
            f"{100 * ESTIMATE_TOLERANCE:g} % after {_seconds(settle)} s (bandwidth "
            f"{model.params.observer.bandwidth:g} 1/s). Cooperative compensation with the "
            f"estimate gives a valve error RMS of {r_ob:.3f} deg against {r_kn:.3f} deg with "
            f"the measured disturbance; in the direction that most resists the turn it cuts "
            f"the error from {r_rn:.3f} to {r_ro:.3f} deg RMS. Only J_b^T f_d is observable "
            f"(2 of its 3 values in this arrangement): the force is reconstructed under the "
            f"assumption that the disturbance is a horizontal force on the vehicle.")


# --------------------------------------------------------------------------------------------
# Figures (object-oriented matplotlib: no pyplot state, Agg canvas)
# --------------------------------------------------------------------------------------------

def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=FIGURE_DPI, metadata=PNG_METADATA)
    return path


def _series(data: dict[str, ScenarioData], scenario: str) -> list[CaseSeries]:
    out = list(data[scenario].cases.values())
    if scenario == "disturbance":  # the observer cases have a figure of their own
        out = [data[scenario].cases[c] for c in PAPER_DISTURBANCE_CASES]
        ref = data["valve-turn"].cases["cooperative"]
        out.append(dataclasses.replace(ref, name=UNDISTURBED))
    return out


def _line(ax: Axes, s: CaseSeries, y: np.ndarray) -> None:
    st = CASE_STYLE.get(s.name, {"color": None, "ls": "-", "lw": 1.4, "label": s.name})
    ax.plot(s.t, y, color=st["color"], ls=st["ls"], lw=st["lw"], alpha=st.get("alpha", 1.0),
            label=str(st["label"]))


def _mark_zero(ax: Axes, peak: float) -> None:
    """A panel whose effort is numerically zero in every case: say so instead of plotting
    round-off at 1e-14 scale."""
    ax.set_ylim(-1.0, 1.0)
    ax.text(0.5, 0.75, f"zero in every case (max |value| {peak:.0e})",
            transform=ax.transAxes, ha="center", va="center", fontsize=8, color="0.3")


def _grid_figure(series: list[CaseSeries], columns: Sequence[int], labels: Sequence[str],
                 units: Sequence[str], title: str) -> tuple[Figure, list[Axes]]:
    """3 x 2 panels, filled column by column, one actuator each; returns the panels in
    actuator order."""
    fig = Figure(figsize=(9.0, 7.0), layout="constrained")
    grid = fig.subplots(3, 2, sharex=True)
    panels = []
    for k, (col, lab, unit) in enumerate(zip(columns, labels, units, strict=True)):
        ax = grid[k % 3, k // 3]
        for s in series:
            _line(ax, s, s.tau[:, col])
        peak = max(float(np.max(np.abs(s.tau[:, col]))) for s in series)
        if peak < ZERO_EFFORT:
            _mark_zero(ax, peak)
        ax.set_ylabel(f"{lab} ({unit})")
        ax.grid(True, alpha=0.3)
        panels.append(ax)
    for ax in grid[-1]:
        ax.set_xlabel("time (s)")
    grid[0, 0].legend(fontsize=8, loc="best")
    fig.suptitle(title)
    return fig, panels


def _stem(scenario: str, what: str) -> str:
    return f"{scenario.replace('-', '_')}_{what}"


def figure_joint_torques(model: UVMSModel, data: dict[str, ScenarioData],
                         scenario: str) -> Figure:
    joints = _joints(model)
    fig, panels = _grid_figure(_series(data, scenario), range(6, 6 + len(joints)), joints,
                               ["N m"] * len(joints), FIGURES[_stem(scenario, "joint_torques")])
    panels[-1].set_title("(the paper omits this joint)", fontsize=8)
    return fig


def figure_vehicle(model: UVMSModel, data: dict[str, ScenarioData], scenario: str) -> Figure:
    units = ["N", "N", "N", "N m", "N m", "N m"]
    labels = [f"{a} ({'force' if i < 3 else 'moment'})" for i, a in enumerate(VEHICLE_AXES)]
    fig, _ = _grid_figure(_series(data, scenario), range(6), labels, units,
                          FIGURES[_stem(scenario, "vehicle_effort")])
    return fig


def figure_valve_error(data: dict[str, ScenarioData], scenario: str) -> Figure:
    series = _series(data, scenario)
    fig = Figure(figsize=(8.0, 5.5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ref = series[0]
    ax1.plot(ref.t, np.rad2deg(ref.q_v_d), color="black", lw=1.0, ls=":", label="desired")
    for s in series:
        _line(ax1, s, np.rad2deg(s.q_v))
        _line(ax2, s, np.rad2deg(s.valve_error))
    ax1.set_ylabel("valve angle (deg)")
    ax2.set_ylabel("valve error q_v_d - q_v (deg)")
    ax2.set_xlabel("time (s)")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    ax1.legend(fontsize=8, loc="best")
    fig.suptitle(FIGURES[_stem(scenario, "valve_error")])
    return fig


def figure_observer(data: dict[str, ScenarioData]) -> Figure:
    di = data["disturbance"]
    fig = Figure(figsize=(9.0, 9.0), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(3, 1)
    observed = [di.cases[c] for c in ("observer-compensation",
                                      "resisting-observer-compensation")]
    # The onset: ten time constants of the observer.
    bandwidth = _observer_block(di, "observer-compensation")["bandwidth"]
    assert isinstance(bandwidth, (int, float))
    span = 10.0 / float(bandwidth)
    for s in observed:
        if s.f_d is None or s.f_d_hat is None:
            raise ReportError(f"disturbance/{s.name}: no observer columns in the results "
                              "(made by an older version? re-simulate)")
        st = CASE_STYLE[s.name]
        window = s.t <= min(span, float(s.t[-1]))
        for i, axis in enumerate(VEHICLE_AXES[:2]):
            ax1.plot(s.t[window], s.f_d[window, i], color="black", lw=0.8, ls=":")
            ax1.plot(s.t[window], s.f_d_hat[window, i], color=str(st["color"]),
                     ls="-" if i == 0 else "--", lw=1.4, label=f"{axis} estimate, {st['label']}")
        ref = float(np.linalg.norm(s.f_d[-1, :2])) or 1.0
        err = np.linalg.norm(s.f_d_hat[:, :2] - s.f_d[:, :2], axis=1) / ref
        ax2.semilogy(s.t, np.maximum(err, 1e-8), color=str(st["color"]), lw=1.2,
                     label=str(st["label"]))
    ax1.set_ylabel("force (N)\n(dotted: acting)")
    ax1.set_xlabel(f"time (s), the first {span:.3g} s (ten observer time constants)")
    ax2.axhline(ESTIMATE_TOLERANCE, color="red", lw=0.8, ls=":")
    ax2.axvline(2.0, color="red", lw=0.8, ls=":")
    ax2.set_ylabel("|f_xy_hat - f_xy| / |f_xy|")
    ax2.set_xlabel("time (s)")
    known = di.cases["cooperative-compensation"]
    ax3.plot(known.t, np.rad2deg(known.valve_error), color="tab:blue", lw=3.5, alpha=0.5,
             label="cooperative compensation, measured disturbance")
    for c in ("observer-compensation", "resisting-no-compensation",
              "resisting-observer-compensation"):
        s = di.cases[c]
        _line(ax3, s, np.rad2deg(s.valve_error))
    ax3.set_ylabel("valve error q_v_d - q_v (deg)")
    ax3.set_xlabel("time (s)")
    for ax in (ax1, ax2, ax3):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(FIGURES["disturbance_observer"])
    return fig


def figure_peak_bars(model: UVMSModel, data: dict[str, ScenarioData]) -> Figure:
    joints = _joints(model)
    fig = Figure(figsize=(9.0, 6.5), layout="constrained")
    axes = fig.subplots(2, 1)
    groups = [("valve-turn", ["non-cooperative", "cooperative"], "Valve turn"),
              ("disturbance", ["no-compensation", "vehicle-compensation",
                               "cooperative-compensation"], "Disturbance")]
    x = np.arange(len(joints))
    for ax, (scen, cases, title) in zip(axes, groups, strict=True):
        width = 0.8 / len(cases)
        for i, c in enumerate(cases):
            vals = [_peak(data[scen], c, "peak_joint_torque", j) for j in joints]
            st = CASE_STYLE[c]
            bars = ax.bar(x + (i - (len(cases) - 1) / 2) * width, vals, width,
                          color=str(st["color"]), label=str(st["label"]))
            ax.bar_label(bars, fmt="%.2f", fontsize=7, padding=1)
        ax.set_xticks(x, [*joints[:-1], f"{joints[-1]}\n(omitted in paper)"])
        ax.set_ylabel("peak |torque| (N m)")
        ax.set_title(title, fontsize=10)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=8)
        ax.margins(y=0.15)
    fig.suptitle(FIGURES["peak_torque_bars"])
    return fig


def figure_kd_margin(a: LinearAnalysis) -> Figure:
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    kd_default = float(np.max(a.kd))
    for fr, s in a.sweeps.items():
        color, label = FRICTION_STYLE.get(fr, ("black", fr))
        ax1.plot(s.kd, s.margin, "o-", color=color, ms=3, label=label)
        rate = np.log(s.spectral_radius) / a.dt
        ax2.plot(s.kd, rate, "o-", color=color, ms=3,
                 label=f"{label}: unstable above K_D = {s.kd_limit:.1f}")
        if s.kd_limit < s.kd[-1]:
            ax2.axvline(s.kd_limit, color=color, ls=":", lw=1.0)
    est = min(s.kd_limit_estimate for s in a.sweeps.values())
    ax2.axvline(est, color="black", ls="--", lw=0.8,
                label=f"2 lambda_min(M_hat) / T = {est:.1f}")
    for ax in (ax1, ax2):
        ax.axhline(0.0, color="red", lw=0.8)
        ax.axvline(kd_default, color="tab:blue", lw=0.8, alpha=0.6)
        ax.grid(True, alpha=0.3)
    ax1.annotate("default K_D", (kd_default, 0.0), xytext=(4, -12),
                 textcoords="offset points", fontsize=8, color="tab:blue")
    ax1.set_ylabel("continuous: max Re(eigenvalue)\n(1/s, worst task point)")
    ax2.set_yscale("symlog", linthresh=0.1)
    ax2.set_ylabel("discrete (ZOH): ln(spectral radius) / T\n(1/s, worst task point)")
    ax2.set_xlabel("K_D (N m s/rad, every joint)")
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8, loc="upper left")
    fig.suptitle(FIGURES["kd_margin"])
    return fig


def figure_task_eigenvalues(a: LinearAnalysis) -> Figure:
    fig = Figure(figsize=(10.0, 4.5), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    for fr, ta in a.task.items():
        color, label = FRICTION_STYLE.get(fr, ("black", fr))
        qv = [p.q_v_deg for p in ta.points]
        ax1.plot(qv, [p.margin for p in ta.points], "o-", color=color, label=label)
        poles = np.concatenate([p.poles_c for p in ta.points])
        ax2.plot(poles.real, poles.imag, "x" if fr == "stick" else "+", color=color,
                 label=label, ms=6)
    ax1.axhline(0.0, color="red", lw=0.8)
    ax1.set_xlabel("valve angle along the task (deg)")
    ax1.set_ylabel("max Re(eigenvalue) (1/s)")
    ax1.grid(True, alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.set_xscale("symlog", linthresh=1.0)
    ax2.axvline(0.0, color="red", lw=0.8)
    ax2.set_xlabel("Re (1/s, symmetric log)")
    ax2.set_ylabel("Im (rad/s)")
    ax2.grid(True, alpha=0.3)
    ax2.set_title("all task points", fontsize=9)
    fig.suptitle(FIGURES["task_eigenvalues"])
    return fig


def render_figures(model: UVMSModel, data: dict[str, ScenarioData], a: LinearAnalysis,
                   fig_dir: Path) -> dict[str, Path]:
    fig_dir.mkdir(parents=True, exist_ok=True)
    figs = {
        "valve_turn_joint_torques": figure_joint_torques(model, data, "valve-turn"),
        "valve_turn_valve_error": figure_valve_error(data, "valve-turn"),
        "valve_turn_vehicle_effort": figure_vehicle(model, data, "valve-turn"),
        "peak_torque_bars": figure_peak_bars(model, data),
        "disturbance_joint_torques": figure_joint_torques(model, data, "disturbance"),
        "disturbance_valve_error": figure_valve_error(data, "disturbance"),
        "disturbance_vehicle_effort": figure_vehicle(model, data, "disturbance"),
        "disturbance_observer": figure_observer(data),
        "kd_margin": figure_kd_margin(a),
        "task_eigenvalues": figure_task_eigenvalues(a),
    }
    return {stem: _save(fig, fig_dir / f"{stem}.png") for stem, fig in figs.items()}


# --------------------------------------------------------------------------------------------
# HTML and Markdown
# --------------------------------------------------------------------------------------------

CSS = """body { font-family: sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em;
       color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; }
td:first-child, th:first-child { text-align: left; }
figure { margin: 1em 0 2em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
.note { font-size: 0.9em; color: #444; max-width: 60em; }
code { background: #f4f4f4; padding: 0 0.2em; }"""


def _figure_html(stem: str, path: Path, base: Path) -> str:
    rel = path.relative_to(base).as_posix()
    cap = html.escape(FIGURES[stem])
    return (f'<figure id="{stem}"><img src="{html.escape(rel)}" alt="{cap}">'
            f"<figcaption>{cap}</figcaption></figure>\n")


def _linear_notes(model: UVMSModel, a: LinearAnalysis) -> list[str]:
    fr = friction_vector(model, "stick")
    creep = ""
    if "stick" in a.task:
        last = a.task["stick"].points[-1]
        creep = (f" At {last.q_v_deg:.0f} deg the slowest pole is {last.margin:.4f} 1/s; the "
                 f"P spring seen at the valve, 1 / (J_f K_P^-1 J_f^T), against this damper "
                 f"predicts {last.creep_rate_estimate:.4f} 1/s.")
    return [
        "State x = [q_u - q_u*, q_u_dot] on the constraint manifold (dependent joints follow "
        "q_u through Lambda); linearised about the desired motion at rest at each of "
        f"{len(next(iter(a.task.values())).points)} points of the nominal valve task.",
        "Hydrodynamic damping is included; the model smooths |x| as sqrt(x^2 + eps^2), so "
        "the quadratic hull and link drag have slope d_q eps (about 1e-3 d_q) at rest: "
        "effectively only the linear hull damping acts in the linearisation.",
        f"Valve friction: at rest its slope is T_c/w + c_v = {friction_slope(fr):.0f} N m s/rad "
        "(stick), a very stiff damper on the valve direction that gives the slow creep mode "
        "seen at the end of the task; while the valve turns the tanh is saturated and only "
        f"c_v = {fr[1]:g} N m s/rad remains (slide). The linear stick model treats stiction "
        "as a damper; the real Coulomb friction is a bounded torque that leaves a steady "
        "error (see the final valve angle in the table above): about J_f K_P^-1 J_f^T "
        "times the friction torque, which is why the valve error grows along the task." + creep,
        "Because F^T (F^T)^#_W = I the eigenvalues are the same in every controller mode and "
        "for any weights: the weights move torque between actuators, not the poles.",
        "The discrete loop is the plant discretised for a zero-order hold at the controller "
        "period (control.sample_system) closed with the sampled PD; at high K_D a light mode "
        "of M_hat makes it unstable (K_D T / lambda_min(M_hat) > 2) although the continuous "
        "loop only gets more damped.",
    ]


COSIM_BEGIN = "<!-- uvms cosim: begin -->"
COSIM_END = "<!-- uvms cosim: end -->"
COSIM_KEYS = ("q_all", "q_u_dot", "tau_r", "residual", "valve")


PARAMS_META = "uvms-params-sha256"


def cosim_section_html(out_dir: Path, params_sha256: str) -> str:
    """Section 5 of report.html: what `uvms cosim --out out_dir` left in out_dir/cosim/ (one
    <scenario>.json summary + <scenario>.png overlay per scenario), between markers so that
    `uvms cosim` can replace it in a report written earlier (``refresh_cosim_section``). Only
    results of the report's own parameters (``params_sha256``) are shown; others are named
    as such."""
    d = out_dir / "cosim"
    runs, foreign = [], []
    for js in sorted(d.glob("*.json")) if d.is_dir() else []:
        try:
            summary = json.loads(js.read_text())
            cases = summary["cases"]
            tol = summary["tolerances"]
        except (ValueError, KeyError, TypeError):
            continue  # not a co-simulation summary
        if summary.get("params_sha256") != params_sha256:
            foreign.append((js.stem, str(summary.get("params_sha256") or "none")))
            continue
        runs.append((js.stem, summary, cases, tol))
    parts = [COSIM_BEGIN, "\n<h2>5. FMU co-simulation check</h2>\n"]
    for scenario, digest in foreign:
        parts.append(f'<p class="note">{html.escape(scenario)}: the results in cosim/ were made '
                     f"with other parameters (hash <code>{html.escape(digest[:16])}</code>), "
                     "not shown; run <code>uvms cosim --scenario "
                     f"{html.escape(scenario)} --params FILE --out DIR</code> with this "
                     "report's parameter file.</p>\n")
    if not runs:
        parts.append('<p class="note">Not run for this output directory: <code>uvms cosim '
                     "--scenario valve-turn|disturbance --out DIR</code> runs UVMSController + "
                     "UVMSPlant against the Python closed loop and adds the overlay here.</p>\n")
    for scenario, summary, cases, tol in runs:
        verdict = "passed" if summary.get("passed") else "FAILED"
        if summary.get("partial", True):  # shorter than the scenario, or of unknown length
            verdict += (f" over {summary['duration']:g} s of {summary['scenario_duration']:g} s "
                        "only (partial: run `uvms cosim` without --duration)"
                        if "duration" in summary else " (partial: duration not recorded)")
        parts.append(f"<h3>{html.escape(scenario)}: {verdict}</h3>\n")
        png = d / f"{scenario}.png"
        if png.is_file():
            cap = html.escape(f"Co-simulation {scenario}: FMUs (dashed) over the Python "
                              "reference (thick), and their differences")
            parts.append(f'<figure id="cosim_{html.escape(scenario)}"><img src="cosim/'
                         f'{html.escape(png.name)}" alt="{cap}"><figcaption>{cap}'
                         "</figcaption></figure>\n")
        rows = [[str(c["case"]), str(c["fmi_version"]),
                 *(f"{float(c['max_diff'][k]):.2e}" for k in COSIM_KEYS),
                 f"{float(c['cosim_seconds']):.3f}", "ok" if c["passed"] else "FAIL"]
                for c in cases]
        rows.append(["tolerance", "", *(f"{float(tol[k]):.0e}" if k in tol else "-"
                                        for k in COSIM_KEYS), "", ""])
        parts.append(Table(f"{scenario}: max |FMU - Python reference|",
                           ["case", "FMI", *COSIM_KEYS, "co-sim s", "result"], rows).html())
    parts.append(COSIM_END + "\n")
    return "".join(parts)


def refresh_cosim_section(out_dir: Path) -> Path | None:
    """Replace the co-simulation section of out_dir/report.html with the current results;
    None when there is no report there (or it has no section to replace)."""
    path = out_dir / "report.html"
    if not path.is_file():
        return None
    text = path.read_text()
    i, j = text.find(COSIM_BEGIN), text.find(COSIM_END)
    m = re.search(rf'<meta name="{PARAMS_META}" content="([0-9a-f]+)">', text)
    if i < 0 or j < i or m is None:
        return None
    path.write_text(text[:i] + cosim_section_html(out_dir, m.group(1))
                    + text[j + len(COSIM_END) + 1:])
    return path


def params_paragraph(p: UVMSParams, seconds: float) -> str:
    """The report's first paragraph: which parameter file (its path escaped: any file name
    reaches the HTML), the gains and the task."""
    return (
        f"<p>Parameters <code>{html.escape(display_path(p.source))}</code> (hash "
        f"<code>{html.escape(p.digest)}</code>); controller at {p.controller.rate_hz:g} Hz "
        f"with zero-order hold; K_P = {p.controller.kp.tolist()} N m/rad, K_D = "
        f"{p.controller.kd.tolist()} N m s/rad; valve turn "
        f"{np.rad2deg(p.task.valve_turn):g} deg from {np.rad2deg(p.start.q_v):g} deg; "
        f"{seconds:g} s per case. How to read each figure: docs/report.md.</p>\n")


def render_html(model: UVMSModel, data: dict[str, ScenarioData], a: LinearAnalysis,
                tables: dict[str, list[Table]], figures: dict[str, Path], out_dir: Path,
                notes: list[str]) -> Path:
    p = model.params
    parts = [
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f'<meta name="{PARAMS_META}" content="{p.digest}">\n'
        "<title>UVMS cooperative valve turning: report</title>\n"
        f"<style>\n{CSS}\n</style>\n</head>\n<body>\n",
        "<h1>Cooperative dual-arm UVMS: valve-turning experiments</h1>\n",
        params_paragraph(p, float(data['valve-turn'].cases['cooperative'].t[-1])),
        "<h2>1. Valve turn: non-cooperative vs cooperative</h2>\n",
        _figure_html("valve_turn_joint_torques", figures["valve_turn_joint_torques"], out_dir),
        _figure_html("valve_turn_valve_error", figures["valve_turn_valve_error"], out_dir),
        _figure_html("valve_turn_vehicle_effort", figures["valve_turn_vehicle_effort"],
                     out_dir),
        _figure_html("peak_torque_bars", figures["peak_torque_bars"], out_dir),
        tables["torque"][0].html(),
        f'<p class="note">{html.escape(notes[0])}</p>\n',
        "<h2>2. Disturbance: no / vehicle-only / cooperative compensation</h2>\n",
        f'<p class="note">{html.escape(notes[1])}</p>\n',
        _figure_html("disturbance_joint_torques", figures["disturbance_joint_torques"],
                     out_dir),
        _figure_html("disturbance_valve_error", figures["disturbance_valve_error"], out_dir),
        _figure_html("disturbance_vehicle_effort", figures["disturbance_vehicle_effort"],
                     out_dir),
        tables["torque"][1].html(),
        "<h3>Disturbance observer (beyond the paper)</h3>\n",
        f'<p class="note">{html.escape(notes[2])}</p>\n',
        _figure_html("disturbance_observer", figures["disturbance_observer"], out_dir),
        *(t.html() for t in tables["observer"]),
        "<h2>3. Summary tables (all cases)</h2>\n",
        *(t.html() for t in tables["summary"]),
        "<h2>4. Linear analysis: closed-loop eigenvalues</h2>\n",
        "<ul>\n", *(f"<li>{html.escape(n)}</li>\n" for n in _linear_notes(model, a)), "</ul>\n",
        _figure_html("task_eigenvalues", figures["task_eigenvalues"], out_dir),
        _figure_html("kd_margin", figures["kd_margin"], out_dir),
        *(t.html() for t in tables["margins"]),
        cosim_section_html(out_dir, p.digest),
        pil_section_html(out_dir, p.digest),
        sweep_section_html(out_dir, p.digest),
        "</body>\n</html>\n",
    ]
    path = out_dir / "report.html"
    atomic_write_text(path, "".join(parts))
    return path


def render_markdown(tables: dict[str, list[Table]], notes: list[str]) -> str:
    blocks = [t.markdown() for group in ("torque", "observer", "summary", "margins")
              for t in tables[group]]
    return "\n\n".join([*blocks, *notes]) + "\n"


# --------------------------------------------------------------------------------------------
# Driver
# --------------------------------------------------------------------------------------------

@dataclass
class ReportOutput:
    html: Path
    markdown: Path
    analysis_json: Path
    figures: dict[str, Path]
    scenario_files: list[Path]
    analysis: LinearAnalysis
    text: str


def build_report(model: UVMSModel, out_dir: Path, from_dir: Path | None = None,
                 duration: float | None = None, points: int = TASK_POINTS,
                 kd_values: Sequence[float] = KD_SWEEP, progress: bool = True,
                 workers: int = 1) -> ReportOutput:
    """Simulate (or load with ``from_dir``) both scenarios, run the linear analysis, write
    figures, report.html, summary.md and linear_analysis.json into ``out_dir``.

    ``duration`` (s) shortens every simulated case and ``points``/``kd_values`` shrink the
    linear analysis; both are for quick checks, the command uses the defaults.
    """
    log: Callable[[str], None] = (
        (lambda m: print(m, file=sys.stderr, flush=True)) if progress else (lambda m: None))
    written: list[Path] = []
    if from_dir is not None:
        data = load_scenarios(from_dir, model)
        log(f"loaded {', '.join(SCENARIO_NAMES)} from {from_dir}")
    else:
        p = model.params
        per_case = p.task.duration if duration is None else duration
        log(f"simulating {', '.join(SCENARIO_NAMES)} ({per_case:g} s per case at "
            f"{p.controller.rate_hz:g} Hz)")
        sims = simulate_scenarios(model, duration=duration, progress=progress, workers=workers)
        for s in sims.values():
            written += write_scenario(out_dir, model, s)
        data = {n: _from_result(s) for n, s in sims.items()}
    t0 = time.perf_counter()
    log(f"linear analysis: {points} task points, K_D sweep of {len(kd_values)} values ...")
    analysis = run_linear_analysis(model, points=points, kd_values=kd_values,
                                   lin=ClosedLoopLinearisation(model))
    log(f"linear analysis done in {time.perf_counter() - t0:.1f} s; rendering figures")
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = render_figures(model, data, analysis, out_dir / "figures")
    tables = {"torque": torque_tables(model, data), "observer": observer_tables(model, data),
              "summary": [valve_table(data), vehicle_table(data)],
              "margins": margin_tables(analysis)}
    notes = observations(model, data)
    html_path = render_html(model, data, analysis, tables, figures, out_dir, notes)
    text = render_markdown(tables, notes)
    md_path = out_dir / "summary.md"
    atomic_write_text(md_path, text)
    js_path = out_dir / "linear_analysis.json"
    atomic_write_text(js_path,
                      json.dumps(analysis_summary(analysis), indent=2, sort_keys=True) + "\n")
    return ReportOutput(html=html_path, markdown=md_path, analysis_json=js_path,
                        figures=figures, scenario_files=written, analysis=analysis, text=text)


def _cmd_report(args: argparse.Namespace) -> int:
    from codegen.outdir import OutputDirError, prepare_output_dir
    from modeling.model import build_model

    try:
        if args.from_dir is not None and not args.from_dir.is_dir():
            raise ReportError(f"--from {args.from_dir}: no such directory (write it first with "
                              f"`uvms simulate --scenario NAME --out {args.from_dir}` for "
                              f"{' and '.join(SCENARIO_NAMES)})")
        params = load_params(args.params)
        for d in (args.out, args.out / "figures"):  # before the simulations, not after them
            prepare_output_dir(d)
        model = build_model(params)
        out = build_report(model, args.out, from_dir=args.from_dir, workers=default_workers())
    except (ReportError, OutputDirError) as exc:
        print(f"uvms: error: {exc}", file=sys.stderr)
        return 2
    print(out.text)
    for path in [*out.scenario_files, *out.figures.values(), out.markdown, out.analysis_json,
                 out.html]:
        print(f"wrote {path}")
    return 0


def add_report_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``uvms report [--params FILE] [--out DIR] [--from DIR]``."""
    p = subparsers.add_parser(
        "report", help="run both scenarios (or load them) and write figures and report.html")
    p.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH, metavar="FILE",
                   help=f"parameter file (default: {DEFAULT_PARAMS_PATH.name} in params/)")
    p.add_argument("--out", type=Path, default=Path("out"), metavar="DIR",
                   help="output directory (default: out/): report.html, figures/, summary.md; "
                        "simulated scenarios go to DIR/SCENARIO/")
    p.add_argument("--from", dest="from_dir", type=Path, default=None, metavar="DIR",
                   help="load the scenarios from DIR/SCENARIO/ (written by `uvms simulate "
                        "--out DIR`) instead of simulating them")
    p.set_defaults(func=_cmd_report)
