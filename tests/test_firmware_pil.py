"""Processor-in-the-loop (validation/pil.py, `uvms firmware pil`): the vehicle image under QEMU
with the joint-module library, the plant and the operator on the host.

Claims checked: a 3 s valve turn agrees with the Python closed loop within the stated
tolerances (validation/pil_check.py TOLERANCES); the comparison catches a broken loop (the
thrusters' wrench with its sign flipped, and the firmware in another mode than the reference);
two runs give byte-identical outputs and the same frames; the command writes the CSV/JSON of
`uvms simulate`, the overlay figure and the report section; bad inputs give one line, exit 2.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from firmware.tools import build as fb
from modeling import build_model, load_params
from uvms.cli import main
from uvms.firmware_commands import PIL_MODE_NAMES, PIL_PLANTS, PIL_SCENARIOS
from validation import pil, pil_check
from validation.closed_loop import ClosedLoop, ClosedLoopCase
from validation.pil_plant import PLANTS
from validation.pil_report import pil_section_html
from validation.report import PARAMS_META
from validation.scenarios import SCENARIO_NAMES

SHORT = 3.0  # s of the valve turn: the speed ramp, joint torques up to 0.6 N m
TOL = pil_check.tolerances("valve-turn", "cooperative")


@pytest.fixture(scope="module")
def built() -> None:
    fb.build("host")
    fb.build("qemu-mps2-an386")


@pytest.fixture(scope="module")
def model():
    return build_model(load_params())


@pytest.fixture(scope="module")
def loop(model) -> ClosedLoop:
    return ClosedLoop(model)


@pytest.fixture(scope="module")
def short_run(built, model, loop):
    run = pil.run_pil(model, loop, "valve-turn", "cooperative", SHORT)
    ref = loop.run(pil.pil_case(model, "valve-turn", "cooperative", SHORT))
    return run, ref


def test_the_command_choices_are_the_modules():
    assert PIL_SCENARIOS == SCENARIO_NAMES
    assert tuple(pil.PIL_MODES) == PIL_MODE_NAMES
    assert PIL_PLANTS == PLANTS


def test_short_valve_turn_within_tolerances(short_run, model):
    run, ref = short_run
    assert run.fault_time is None
    cmp = pil_check.compare(model, run.result, ref, "valve-turn", "cooperative",
                            run.fault_time)
    assert cmp.passed, cmp.lines()
    # The image ran the task: RUNNING throughout, the modules enabled, torques and thrust.
    assert set(run.firmware.state[50:].tolist()) == {2}  # RUNNING (VehicleStatus every 50)
    assert np.all(run.firmware.joint_state == 2)  # JOINT_STATE_ENABLED
    assert np.max(np.abs(run.result.tau_r[:, 6:])) > 0.4
    assert np.max(np.abs(run.result.tau_r[:, :2])) > 0.2  # the thrusters' wrench, X and Y
    assert np.any(run.firmware.esc_pulse_us != 1500)


def test_a_broken_loop_exceeds_the_tolerances(short_run, model, loop):
    run, ref = short_run
    # The firmware in cooperative mode against a non-cooperative reference.
    other = loop.run(ClosedLoopCase("non-cooperative", mode="non-cooperative", duration=SHORT))
    wrong = pil_check.compare(model, run.result, other, "valve-turn", "cooperative")
    assert not wrong.passed
    assert wrong.errors["joint_torque"] > TOL["joint_torque"]
    # The thrusters' wrench reaching the plant with the wrong sign.
    flip = np.ones(12)
    flip[:6] = -1.0
    bad = pil.run_pil(model, loop, "valve-turn", "cooperative", SHORT, tamper=lambda u: flip * u)
    cmp = pil_check.compare(model, bad.result, ref, "valve-turn", "cooperative", bad.fault_time)
    assert not cmp.passed
    assert cmp.errors["wrench_planar"] > TOL["wrench_planar"]


def test_disturbance_compensation_over_the_bus(built, model, loop):
    """The disturbance scenario with compensation selected over the bus (set_source): measured
    (DisturbanceWrench every period) within its tolerances of the Python case compensating the
    known f_d, with other efforts than without the frames; observer: the image reports source
    observer and a nonzero estimate over VehicleDisturbance."""
    dur = 1.5
    run = pil.run_pil(model, loop, "disturbance", "cooperative", dur, compensation="measured")
    assert run.fault_time is None and run.compensation == "measured"
    ref = loop.run(pil.pil_case(model, "disturbance", "cooperative", dur, "measured"))
    assert ref.case.compensate and not ref.case.observer
    cmp = pil_check.compare(model, run.result, ref, "disturbance", "cooperative",
                            run.fault_time, "measured")
    assert cmp.passed, cmp.lines()
    # The frames do change the compensation: the same run without them (source none) commands
    # other efforts. (Over 1.5 s the tolerances, set by the servo transient of the first 0.3 s,
    # do not tell the two apart: docs/firmware_pil.md.)
    bare = pil.run_pil(model, loop, "disturbance", "cooperative", dur)
    diff = np.abs(run.result.tau_r - bare.result.tau_r)
    assert diff[:, :6].max() > 2.0 and diff[:, 6:].max() > 0.2, (diff.max(axis=0))
    obs = pil.run_pil(model, loop, "disturbance", "cooperative", 0.5, compensation="observer")
    assert obs.fault_time is None
    assert obs.result.f_d_hat is not None
    assert np.max(np.abs(obs.firmware.f_d_hat)) > 1.0  # the estimate reached the telemetry
    with pytest.raises(ValueError, match="no disturbance"):
        pil.pil_case(model, "valve-turn", "cooperative", dur, "measured")


def test_the_observer_takes_the_reported_joint_torques_at_its_bandwidth(built, model, loop):
    """The firmware's observer inputs in the PIL loop (docs/firmware_pil.md, "Observer
    inputs"): the modules' torque sensor sits before the seal (delivered = sensed - seal, up to
    the sensor's damping term), so they report the sensed torque less their seal estimate
    (JointFeedback.torque), which the Python observer on the PIL trajectory takes far better
    than the commanded or the sensed torques; the JointFeedback joint rates are too noisy for
    100 1/s, and at [observer] firmware_bandwidth the firmware's own estimate is within
    issue 12's 10 % after 2 s."""
    from validation.pil_observer_inputs import image_rates, input_errors, relative_error

    # 3 s: the errors are taken after issue 12's 2 s. Measured: max |delivered - (sensed -
    # seal)| 6.3e-5 N m; mean errors delivered 3.2e-5, reported 0.050 (torque rms 0.053 N m
    # off the delivered: the true seal drifts from the calibration), commanded 0.214, sensed
    # 0.616; with the JointFeedback rates, sliced: delivered 0.213 at 100 1/s, 0.017 at 5 1/s;
    # the firmware's estimate 0.047 mean, 0.077 max.
    run = pil.run_pil(model, loop, "disturbance", "cooperative", 3.0, compensation="observer")
    fw = run.firmware
    delivered = run.result.tau_r[:, 6:]
    assert np.max(np.abs(delivered - (fw.sensed_torque - fw.seal_torque))) < 2e-3
    assert np.sqrt(np.mean(fw.seal_torque[:, :5] ** 2)) > 0.3  # the seal is not small
    err = {e.name: e for e in input_errors(model, loop, run)}
    assert err["delivered"].max < 1e-3, err
    assert err["reported"].rms_torque_error < 0.1, err
    assert err["reported"].mean < 0.1 and err["reported"].mean < 0.5 * err["commanded"].mean
    assert err["sensed"].mean > err["commanded"].mean > 0.1, err
    fb = image_rates(model, run)
    assert np.sqrt(np.mean((fb - run.result.q_u_dot) ** 2)) > 1e-3
    fast = input_errors(model, loop, run, inputs=("delivered",), every=7, rates=fb,
                        bandwidth=model.params.observer.bandwidth)[0]
    slow = input_errors(model, loop, run, inputs=("delivered",), every=7, rates=fb,
                        bandwidth=model.params.observer.firmware_bandwidth)[0]
    assert fast.mean > 0.1 and slow.mean < 0.05, (fast, slow)
    own = relative_error(run, run.result.f_d_hat)[run.result.t >= 2.0]
    assert own.max() < 0.1, (own.mean(), own.max())
    # and the run within the observer tolerances of the Python loop's at the same bandwidth
    ref = loop.run(pil.pil_case(model, "disturbance", "cooperative", 3.0, "observer"))
    assert ref.case.observer_bandwidth == model.params.observer.firmware_bandwidth
    cmp = pil_check.compare(model, run.result, ref, "disturbance", "cooperative",
                            run.fault_time, "observer")
    assert cmp.passed, cmp.lines()


def test_two_runs_are_identical(built, model, loop, tmp_path):
    ref = loop.run(pil.pil_case(model, "valve-turn", "cooperative", 0.3))
    outs = []
    for i in range(2):
        run = pil.run_pil(model, loop, "valve-turn", "cooperative", 0.3)
        cmp = pil_check.compare(model, run.result, ref, "valve-turn", "cooperative")
        paths = pil_check.write_outputs(tmp_path / str(i), model, run, ref, cmp)
        outs.append((run.frames_sha256, [p.read_bytes() for p in paths]))
    assert outs[0] == outs[1]


def test_command_writes_simulate_outputs_and_report_section(built, tmp_path, capsys):
    out = tmp_path / "pil" / "valve-turn-cooperative"
    digest = load_params().digest
    # A report written earlier (its PIL section empty): the command refreshes the section.
    (tmp_path / "report.html").write_text(
        f'<meta name="{PARAMS_META}" content="{digest}">\n'
        + pil_section_html(tmp_path, digest) + "</body>\n")
    # The CasADi plant: the FMU plant is checked on its own below (it needs an FMU build).
    assert main(["firmware", "pil", "--scenario", "valve-turn", "--duration", "0.2",
                 "--plant", "casadi", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "exchanges per s" in text and "valve_angle" in text
    assert "updated" in text and "section 6" in text
    page = (tmp_path / "report.html").read_text()
    assert "valve-turn-cooperative: within the tolerances" in page and page.endswith("</body>\n")
    with (out / "cooperative.csv").open() as fh:
        header = next(csv.reader(fh))
    with (out / "cooperative-python.csv").open() as fh:
        assert next(csv.reader(fh)) == header
    assert header[:4] == ["t", "q_v", "q_v_d", "valve_error"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "valve-turn"
    assert summary["pil"]["comparison"]["passed"]
    assert (out / "overlay.png").is_file()
    section = pil_section_html(tmp_path, summary["parameter_hash"])
    assert "valve-turn-cooperative: within the tolerances" in section
    assert "pil/valve-turn-cooperative/overlay.png" in section
    assert "No PIL run" in pil_section_html(tmp_path / "empty", summary["parameter_hash"])


def test_the_fmu_plant_gives_the_casadi_plant_run(built, model, loop, tmp_path):
    from validation.cosim import ensure_fmus

    fmu = ensure_fmus(model, tmp_path / "fmu", ["2.0"])["2.0"]["UVMSPlant"]
    a = pil.run_pil(model, loop, "valve-turn", "cooperative", 0.5, plant="casadi")
    b = pil.run_pil(model, loop, "valve-turn", "cooperative", 0.5, plant="fmu", fmu_path=fmu)
    # The same RK4 step and projection in generated C: round-off apart (validation/cosim.py),
    # too small to move a bus frame's quantised value.
    assert np.max(np.abs(a.result.q_all - b.result.q_all)) <= 1e-9
    assert np.max(np.abs(a.result.tau_r - b.result.tau_r)) <= 1e-6
    assert np.max(np.abs(a.result.residual - b.result.residual)) <= 1e-8


def _one_line_error(capsys, argv: list[str], needle: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(("uvms: error:", "usage:", "uvms firmware pil: error:"))
    assert needle in err[-1], err


def test_bad_inputs(capsys, tmp_path, monkeypatch):
    with pytest.raises(SystemExit) as e:
        main(["firmware", "pil", "--scenario", "valve-spin"])
    assert e.value.code == 2
    assert "invalid choice: 'valve-spin'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["firmware", "pil", "--scenario", "valve-turn", "--mode", "solo"])
    assert e.value.code == 2
    _one_line_error(capsys, ["firmware", "pil", "--scenario", "valve-turn", "--image",
                             str(tmp_path / "none.elf")],
                    "run `uvms firmware build --board qemu-mps2-an386`")
    _one_line_error(capsys, ["firmware", "pil", "--scenario", "valve-turn", "--duration",
                             "0.0001"], "--duration")
    other = tmp_path / "other.toml"
    text = Path(load_params().source).read_text()
    other.write_text(text.replace("force = 20.0 ", "force = 21.0 ", 1))
    assert load_params(other).digest != load_params().digest
    _one_line_error(capsys, ["firmware", "pil", "--scenario", "valve-turn", "--params",
                             str(other)], "built from parameters")
    real_which = shutil.which
    monkeypatch.setattr(fb.shutil, "which",
                        lambda n: None if n == "qemu-system-arm" else real_which(n))
    _one_line_error(capsys, ["firmware", "pil", "--scenario", "valve-turn"],
                    "qemu-system-arm not found")
