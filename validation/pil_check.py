"""The processor-in-the-loop run against the Python closed loop: the differences per quantity,
the tolerances, and the outputs (the CSV and JSON of ``uvms simulate``).

The two loops differ by the float controller, the bus quantisation (JointFeedback angle
1.25e-5 rad, rate 2e-4 rad/s; Nav position 0.5 mm), the joint feedback one period old, the
joint modules (torque-loop rise time, sensor noise, and above all the seal friction the
firmware's compensation leaves: the outer PD loop makes up for it with a larger error, which
also raises the thrust share of u), and the thrusters (the allocation withholds thrust while a
servo turns towards its tilt at the tilt rate limit, and tilting thrusters push out of the
plane on the way; pulses of 1 us). They must agree like two implementations of one
controller on two plants, not bit for bit.

TOLERANCES: max |PIL - Python| over the whole run per scenario (and mode where it differs),
about 1.7-2x the maxima of the 30 s runs in each mode (docs/firmware_pil.md gives the
measurements; the runs are deterministic, so the margin is for other durations and
platforms, not for noise). The body wrench
is split: the task's planar axes X, Y, N, where the controller demands thrust, and Z, K, M,
which only the thrusters' pointing transient touches. The disturbance scenario starts with
a 20 N step at t = 0 that the thrusters answer only once the servos have turned (0.5 s),
the arms carrying it meanwhile: hence its larger joint-torque and wrench bounds. A broken loop
exceeds them: the thrusters' wrench with its sign flipped, or the firmware in another mode
than the reference (tests/test_firmware_pil.py).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from modeling.model import UVMSModel

from .closed_loop import ClosedLoopResult
from .pil import PilRun
from .scenarios import VEHICLE_AXES, actuator_names, display_path, summarize_case, write_case_csv

TOLERANCES = {
    # measured (30 s, cooperative and vehicle-only; non-cooperative <= these, no thrust):
    # valve 3.2e-3 (3.4e-3), joints 0.116 (0.110), planar 0.342, Z K M 0.265
    "valve-turn": {"valve_angle": 6e-3, "joint_torque": 0.25, "wrench_planar": 0.6,
                   "wrench_out_of_plane": 0.5},
    # measured (30 s, cooperative and vehicle-only): valve 3.5e-3, joints 0.352,
    # planar 0.798, Z K M 3.64
    "disturbance": {"valve_angle": 6e-3, "joint_torque": 0.6, "wrench_planar": 1.4,
                    "wrench_out_of_plane": 6.0},
    # measured (30 s): valve 3.6e-3, joints 0.881 (C2 at 2.6 s: the arms alone answer the
    # 20 N step with a lightly damped swing, C2 up to 5.2 N m, and the PIL loop's is
    # slightly out of phase), no thrust
    "disturbance/non-cooperative": {"valve_angle": 6e-3, "joint_torque": 1.5,
                                    "wrench_planar": 1.4, "wrench_out_of_plane": 6.0},
    # Compensation over the bus (--compensation), cooperative, 30 s, casadi plant.
    # measured (DisturbanceWrench): valve 3.2e-3, joints 0.689 (C1, 0.10 s), planar 2.61 (N,
    # t = 0), Z K M 6.78 (0.26 s); after the first second (measured before issue 11's joint
    # change) 3.26e-3 / 0.221 / 0.782 / 0: the
    # Python loop applies the 20 N compensation at t = 0, the thrusters only once their servos
    # have turned (the arms carry it meanwhile, the tilting thrusters push out of the plane).
    "disturbance+measured": {"valve_angle": 6e-3, "joint_torque": 1.2, "wrench_planar": 5.0,
                             "wrench_out_of_plane": 12.0},
    # vehicle-only: the whole compensation is thrust, so the t = 0 difference is the whole
    # -f_d: planar 14.1 (X, t = 0), Z K M 11.3 (0.26 s), joints 0.626, valve 3.1e-3; after the
    # first second (measured before issue 11's joint change) 0.875 / 0 / 0.246 / 3.18e-3.
    "disturbance+measured/vehicle-only": {"valve_angle": 6e-3, "joint_torque": 1.2,
                                          "wrench_planar": 25.0, "wrench_out_of_plane": 20.0},
    # observer (the firmware's, sliced, at [observer] firmware_bandwidth 5 1/s on the modules'
    # JointFeedback torques, held from the end of the turn; the reference's observer at the
    # same bandwidth, not held): valve 2.7e-3 (26.3 s), joints 0.563 (W1, 0.20 s), planar 1.67
    # (N, 0.15 s), Z K M 6.31 (0.32 s): the onset, before either estimate is there. The
    # firmware's estimate is within 9.9 % of |f_d| after 2 s, the Python observer's within
    # 7e-5 (docs/firmware_pil.md, "Observer inputs").
    "disturbance+observer": {"valve_angle": 6e-3, "joint_torque": 1.2, "wrench_planar": 3.0,
                             "wrench_out_of_plane": 12.0},
    # vehicle-only: the compensation is all thrust: planar 7.06 (Y, 0.20 s), valve 2.4e-3,
    # joints 0.544, Z K M 2.88.
    "disturbance+observer/vehicle-only": {"valve_angle": 6e-3, "joint_torque": 1.2,
                                          "wrench_planar": 14.0, "wrench_out_of_plane": 12.0},
    # non-cooperative (no thrust): valve 3.3e-3, joints 0.749 (C2, 2.29 s: the arms' swing
    # after the 20 N step, as without compensation).
    "disturbance+observer/non-cooperative": {"valve_angle": 6e-3, "joint_torque": 1.5,
                                             "wrench_planar": 3.0, "wrench_out_of_plane": 12.0},
}


def tolerances(scenario: str, mode: str, compensation: str = "none") -> dict[str, float]:
    """The bounds of a run (``mode``: the PIL command's name, validation.pil.PIL_MODES;
    ``compensation``: validation.pil.COMPENSATIONS, disturbance scenario)."""
    if compensation != "none":
        key = f"{scenario}+{compensation}"
        return dict(TOLERANCES.get(f"{key}/{mode}", TOLERANCES[key]))
    return dict(TOLERANCES.get(f"{scenario}/{mode}", TOLERANCES[scenario]))


UNITS = {"valve_angle": "rad", "joint_torque": "N m", "wrench_planar": "N, N m",
         "wrench_out_of_plane": "N, N m"}
PLANAR, OUT_OF_PLANE = (0, 1, 5), (2, 3, 4)  # X Y N; Z K M


@dataclass
class PilComparison:
    errors: dict[str, float]  # max |PIL - Python| per quantity
    where: dict[str, str]  # which channel and time
    tolerances: dict[str, float]
    fault_time: float | None = None  # the vehicle faulted: the run fails whatever the errors

    @property
    def passed(self) -> bool:
        return self.fault_time is None and all(self.errors[k] <= tol
                                               for k, tol in self.tolerances.items())

    def lines(self) -> list[str]:
        out = []
        for k, tol in self.tolerances.items():
            e = self.errors[k]
            verdict = "ok" if e <= tol else "BEYOND"
            out.append(f"  {k:19s} max |PIL - Python| {e:.3e} {UNITS[k]:7s} (tolerance "
                       f"{tol:.1e}, {self.where[k]})  {verdict}")
        if self.fault_time is not None:
            out.append(f"  the vehicle reported FAULTED from t = {self.fault_time:.3f} s")
        return out

    def as_dict(self) -> dict[str, object]:
        return {"errors": self.errors, "where": self.where, "tolerances": self.tolerances,
                "fault_time": self.fault_time, "passed": self.passed}


def _worst(diff: np.ndarray, t: np.ndarray, labels: list[str]) -> tuple[float, str]:
    d = np.abs(diff).reshape(len(t), -1)
    k, j = np.unravel_index(int(np.argmax(d)), d.shape)
    return float(d[k, j]), f"{labels[j]} at t = {t[k]:.3f} s"


def compare(model: UVMSModel, pil: ClosedLoopResult, ref: ClosedLoopResult, scenario: str,
            mode: str, fault_time: float | None = None,
            compensation: str = "none") -> PilComparison:
    """max |PIL - Python| per quantity against ``tolerances(scenario, mode)`` (the PIL run's
    scenario and mode); ``fault_time`` (PilRun.fault_time) fails the comparison."""
    if pil.t.shape != ref.t.shape:
        raise ValueError(f"runs of different length: {pil.t.size} and {ref.t.size} samples")
    names = actuator_names(model)
    errors, where = {}, {}
    planar, oop = list(PLANAR), list(OUT_OF_PLANE)
    for key, a, b, labels in (
            ("valve_angle", pil.q_v, ref.q_v, ["valve"]),
            ("joint_torque", pil.tau_r[:, 6:], ref.tau_r[:, 6:], names[6:]),
            ("wrench_planar", pil.tau_r[:, planar], ref.tau_r[:, planar],
             [VEHICLE_AXES[i] for i in planar]),
            ("wrench_out_of_plane", pil.tau_r[:, oop], ref.tau_r[:, oop],
             [VEHICLE_AXES[i] for i in oop])):
        errors[key], where[key] = _worst(a - b, pil.t, labels)
    return PilComparison(errors, where, tolerances(scenario, mode, compensation), fault_time)


def output_dir(root: Path, scenario: str, mode: str) -> Path:
    return root / f"{scenario}-{mode}"


def write_firmware_csv(path: Path, run: PilRun) -> None:
    """Per task period what the image sent: joint torque commands, pulses, telemetry."""
    fw, t = run.firmware, run.result.t
    joints = ("W1", "W2", "W3", "C1", "C2", "C3")
    header = (["t", "state"] + [f"cmd_{j}" for j in joints] + [f"esc{i}" for i in range(4)]
              + [f"servo{i}" for i in range(4)] + [f"wrench_{a}" for a in VEHICLE_AXES]
              + ["valve_telemetry"] + [f"module_state_{j}" for j in joints]
              + ["f_d_hat_X", "f_d_hat_Y"])
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k in range(len(t)):
            row = [f"{t[k]:.12g}", str(fw.state[k])]
            row += [f"{x:.12g}" for x in (*fw.torque_cmd[k], *fw.esc_pulse_us[k],
                                          *fw.servo_pulse_us[k], *fw.wrench_telemetry[k],
                                          fw.valve_telemetry[k])]
            row += [str(int(s)) for s in fw.joint_state[k]]
            row += [f"{x:.12g}" for x in fw.f_d_hat[k]]
            w.writerow(row)


def write_outputs(out_dir: Path, model: UVMSModel, run: PilRun, ref: ClosedLoopResult,
                  cmp: PilComparison) -> list[Path]:
    """<case>.csv (PIL) and <case>-python.csv (reference) in the columns of ``uvms simulate``,
    firmware.csv, summary.json (``uvms simulate``'s summary plus a "pil" block). Nothing in
    them depends on the wall clock, so two runs write identical files."""
    out_dir.mkdir(parents=True, exist_ok=True)
    name = run.result.case.name
    paths = [out_dir / f"{name}.csv", out_dir / f"{name}-python.csv",
             out_dir / "firmware.csv", out_dir / "summary.json"]
    write_case_csv(paths[0], model, run.result)
    write_case_csv(paths[1], model, ref)
    write_firmware_csv(paths[2], run)
    summary = {
        "scenario": run.scenario,
        "params": display_path(model.params.source),
        "parameter_hash": model.params.digest,
        "controller_rate_hz": model.params.controller.rate_hz,
        "cases": {name: summarize_case(model, run.result),
                  f"{name}-python": summarize_case(model, ref)},
        "pil": {"mode": run.mode, "compensation": run.compensation, "case": name,
                "plant": run.plant,
                "wrench_source": run.wrench_source, "duration": float(run.result.t[-1]),
                "periods": int(run.result.t.size), "handshake_periods": run.handshake_periods,
                "frames_exchanged": run.frames_exchanged, "frames_sha256": run.frames_sha256,
                "comparison": cmp.as_dict()},
    }
    paths[3].write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return paths
