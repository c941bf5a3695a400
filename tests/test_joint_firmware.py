"""The joint-module firmware's torque loop (firmware/joint/) in closed loop with the joint plant
of the sympy model, against python-control's prediction of the designed loop (docs/joint.md).

The C core runs from the host build's libjoint_sil.so (``firmware.tools.joint_sil.JointCore``,
the image's sources) one torque-loop period per call; the plant, the true seal and the sensor
quantisation are Python (``modeling.joint_module``), and the expected curves come from
python-control (``joint_sil.predicted_output_torque``), never from the code under test.

Commands: a 5 N m step (1 s) and a 0.5 Hz, 5 N m sine (one period, 2 s), half the joint's
capacity. Error measure: max |firmware - prediction| over the run / 5 N m (and the RMS, same
normalisation). Measured (`pytest tests/test_joint_firmware.py -s` prints them):

| case | max | RMS |
|---|---|---|
| locked output (design condition), step / sine | 1.2 % / 0.13 % | 0.13 % / 0.03 % |
| rig + true seal, compensation on, step / sine | 3.8 % / 5.7 % | 2.8 % / 3.2 % |
| rig + true seal, compensation off, step / sine | 23 % / 29 % | 19 % / 19 % |

On the rig the 2 % of issue 11 is not met (a strict xfail records it). Measured cause
(docs/joint.md, "Why the rig misses 2 %"): the run is the linear closed loop driven by the
command, the seal torque and the firmware's estimate (superposition reproduces it to 0.06 %
for the sine); the estimate reaches the output through the loop's T_ref -> T_out (G_cl), the
seal through its own path S, and on a moving load G_cl + S is far from 0 (the loop's bandwidth
there is ~1 Hz: the back EMF). With the true seal equal to the calibration (a perfect model;
estimate error 0.33 % for the sine) the deviation is still 2.4 % / 4.3 %: the Dahl state's lag
and the encoder's quantised rate are not the cause.
"""

from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from firmware.tools import build as fb
from firmware.tools import joint_sil as js
from modeling import joint_module as jmod
from modeling.params import load_params

REPO = Path(__file__).resolve().parent.parent
CORE_HEADER = REPO / "firmware" / "joint" / "include" / "joint" / "joint_core.h"
T = 1e-4
AMP = 5.0
LOCKED_TOLERANCE = 0.02  # issue 11: within 2 % of the prediction
RIG_OFF_OVER_ON_MAX = 3.0  # compensation off is at least this much worse (max error)
RIG_OFF_OVER_ON_RMS = 4.0  # ... and RMS error
BENCH_BETA = 0.7  # back-EMF feed-forward of the bench (the images run with 0: joint_core.h)


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def library():
    fb.build("host")
    return js.default_library()


def _commands() -> dict[str, np.ndarray]:
    t_step = np.arange(round(1.0 / T)) * T
    t_sine = np.arange(round(2.0 / T)) * T
    return {"step": np.full_like(t_step, AMP), "sine": AMP * np.sin(2 * np.pi * 0.5 * t_sine)}


@pytest.fixture(scope="module")
def runs(params, library):
    out = {}
    for name, cmd in _commands().items():
        out[name, "pred_locked"] = js.predicted_output_torque(cmd, params, locked=True,
                                                              library=library)
        out[name, "pred_rig"] = js.predicted_output_torque(cmd, params, library=library)
        out[name, "locked"] = js.rig_run(cmd, params, locked=True, library=library)
        out[name, "on"] = js.rig_run(cmd, params, library=library)
        out[name, "off"] = js.rig_run(cmd, params, friction_compensation=False, library=library)
        out[name, "no_emf"] = js.rig_run(cmd, params, back_emf_feedforward=0.0,
                                         library=library)
        out[name, "emf"] = js.rig_run(cmd, params, back_emf_feedforward=BENCH_BETA,
                                      library=library)
    return out


def _err(run: js.RigRun, pred: np.ndarray) -> tuple[float, float]:
    e = run.output_torque - pred
    return float(np.abs(e).max() / AMP), float(np.sqrt(np.mean(e**2)) / AMP)


@pytest.mark.parametrize("signal", ["step", "sine"])
def test_firmware_follows_the_prediction_on_the_locked_output(runs, signal):
    """The design condition (output held; the seal cannot move): the firmware's loop is the
    designed one, within 2 % (what remains: the slew limit in the step's first periods, ADC
    quantisation)."""
    run = runs[signal, "locked"]
    mx, rms = _err(run, runs[signal, "pred_locked"])
    print(f"locked {signal}: max {mx:.2%} RMS {rms:.2%}")
    assert run.errors == 0
    assert mx <= LOCKED_TOLERANCE


@pytest.mark.parametrize("signal", ["step", "sine"])
def test_seal_compensation_brings_the_rig_closer_to_the_prediction(runs, signal):
    """Test rig with the true seal (calibration x [0.85, 1.10, 1.20]): with the Dahl + viscous
    feed-forward the torque delivered to the load deviates from the seal-free prediction at
    least 3x less (max) and 4x less (RMS) than without it."""
    pred = runs[signal, "pred_rig"]
    on, off = _err(runs[signal, "on"], pred), _err(runs[signal, "off"], pred)
    print(f"rig {signal}: compensation on max {on[0]:.2%} RMS {on[1]:.2%}, "
          f"off max {off[0]:.2%} RMS {off[1]:.2%}")
    assert runs[signal, "on"].errors == 0 and runs[signal, "off"].errors == 0
    assert off[0] >= RIG_OFF_OVER_ON_MAX * on[0]
    assert off[1] >= RIG_OFF_OVER_ON_RMS * on[1]


@pytest.mark.xfail(strict=True, reason="issue 11's 2 % is not reached on the moving rig: the "
                   "compensation reaches the output through the closed loop, the seal through "
                   "its own path, and the two differ on a moving load (measured 3.8 % step, "
                   "5.7 % sine; 2.4 % / 4.3 % with a perfect seal model; docs/joint.md)")
@pytest.mark.parametrize("signal", ["step", "sine"])
def test_rig_with_compensation_within_two_percent(runs, signal):
    mx, _ = _err(runs[signal, "on"], runs[signal, "pred_rig"])
    assert mx <= LOCKED_TOLERANCE


@pytest.mark.parametrize("signal", ["step", "sine"])
def test_a_perfect_seal_model_still_misses_two_percent_on_the_rig(params, library, signal):
    """The cause of the xfail above is not the calibration mismatch nor the estimate's lag or
    quantisation: with the rig's true seal equal to the calibration the deviation from the
    seal-free prediction is still above 2 % (measured 2.4 % step, 4.3 % sine) and not below
    half of the file's case."""
    jm = params.joint_module
    rig = dataclasses.replace(jm.test_rig, true_seal_scale=np.ones(3))
    perfect = dataclasses.replace(params, joint_module=dataclasses.replace(jm, test_rig=rig))
    cmd = _commands()[signal]
    pred = js.predicted_output_torque(cmd, params, library=library)
    mx, _ = _err(js.rig_run(cmd, perfect, library=library), pred)
    mx_file, _ = _err(js.rig_run(cmd, params, library=library), pred)
    print(f"rig {signal}, true seal = calibration: max {mx:.2%} (file's seal {mx_file:.2%})")
    assert mx > LOCKED_TOLERANCE
    assert mx >= 0.5 * mx_file


def test_back_emf_feedforward_improves_tracking_while_the_output_moves(runs):
    """Tracking of the command itself (RMS |delivered - command| / 5 N m) on the rig: the
    back-EMF feed-forward at the bench's beta = 0.7 (the images run without it) more than halves
    the error of the 0.5 Hz sine (36.5 % -> 16.5 %) and cuts the step's by a quarter (31.8 % ->
    23.5 %)."""
    got = {}
    for signal in ("step", "sine"):
        cmd = _commands()[signal]
        for key in ("emf", "no_emf"):
            r = runs[signal, key]
            got[signal, key] = float(np.sqrt(np.mean((r.output_torque - cmd) ** 2)) / AMP)
    print("tracking RMS: " + ", ".join(f"{s} {k} {v:.1%}" for (s, k), v in got.items()))
    assert got["sine", "emf"] <= 0.55 * got["sine", "no_emf"]
    assert got["step", "emf"] <= 0.8 * got["step", "no_emf"]


def _header_float(name: str) -> float:
    m = re.search(rf"#define {name} ([0-9.e+-]+)f", CORE_HEADER.read_text())
    assert m, name
    return float(m.group(1))


def test_back_emf_constant_is_the_motors(params):
    """joint_core.h carries k_e (uvms_joint_config.h does not yet): it must be the parameter
    file's torque constant (k_e = k_t in SI)."""
    assert _header_float("JOINT_MOTOR_BACK_EMF_V_S_PER_RAD") == pytest.approx(
        params.joint_module.motor.torque_constant, rel=1e-6)


def _closed_loop(plant: jmod.DiscretePlant, cal, jm, beta: float, dahl_slope: float
                 ) -> np.ndarray:
    """The firmware's linear law around a discrete plant: PI on the sensed torque, the seal
    estimate linearised (``dahl_slope`` x angle: Dahl while sticking, 0 sliding; viscous b x the
    filtered encoder rate) and beta times the back EMF of that rate. State [x, I, v, q_prev]."""
    A, Bd, C = plant.A, plant.B[:, 0], plant.C
    n = A.shape[0]
    Cs, Cq = C[plant.outputs.index("sensed_torque")], C[plant.outputs.index("output_angle")]
    Tp = plant.T
    a = np.exp(-2 * np.pi * jm.torque_loop.velocity_filter_hz * Tp)
    k_emf = beta * jm.gear.ratio * jm.motor.torque_constant * jm.driver.duty_full_scale / (
        jm.driver.bus_voltage)
    N = n + 3
    v_new = np.zeros(N)
    v_new[:n] = (1 - a) * Cq / Tp
    v_new[n + 1] = a
    v_new[n + 2] = -(1 - a) / Tp
    err = np.zeros(N)
    err[:n] = -Cs + dahl_slope * Cq
    err += cal.viscous_b * v_new
    i_new = cal.pi_ki * Tp * err
    i_new[n] += 1.0
    u = cal.pi_kp * err + i_new + k_emf * v_new
    Acl = np.zeros((N, N))
    Acl[:n, :n] = A
    Acl[:n] += np.outer(Bd, u)
    Acl[n] = i_new
    Acl[n + 1] = v_new
    Acl[n + 2, :n] = Cq
    return Acl


def _rho(plant, cal, jm, beta, dahl_slope=0.0) -> float:
    ev = np.linalg.eigvals(_closed_loop(plant, cal, jm, beta, dahl_slope))
    # Without a spring to ground the whole module turns as one body: that eigenvalue 1 belongs
    # to no torque (validation/joint_design.spectral_radius drops it the same way).
    return float(max(abs(z) for z in ev if abs(z - 1.0) > 1e-7))


def _load_cases(params, case: str):
    """(calibration, plant, Dahl slope of the estimate) for every module on the bench and on
    the arm's lightest and heaviest mode of M_hat (validation/joint_design), the plant's seal
    the true one (calibration x test_rig.true_seal_scale) linearised for ``case``."""
    jm = params.joint_module
    for cal in jm.joints:
        sigma0, _, b = jmod.true_seal(params, cal.joint)
        for inertia in (0.0, 0.0641, 30.3):
            seal = (sigma0 if case == "stick" else 0.0, b)
            yield (cal, jmod.discrete_plant(jm, "load", inertia, seal),
                   cal.dahl_sigma0 if case == "stick" else 0.0)


def test_default_back_emf_fraction_is_stable_on_moving_loads(params):
    """The default beta keeps the loop stable on the test rig and, with the seal sliding, on
    the bench and the arm's lightest and heaviest mode for every module; full cancellation
    (beta = 1) is unstable on the rig, which is why the default is below 1."""
    jm = params.joint_module
    beta = _header_float("JOINT_BACK_EMF_FEEDFORWARD_DEFAULT")
    rig = jmod.discrete_plant(jm, "rig")
    assert _rho(rig, jm.joints[0], jm, beta) < 1.0
    assert _rho(rig, jm.joints[0], jm, 1.0) > 1.0
    assert max(_rho(p, cal, jm, beta, k) for cal, p, k in _load_cases(params, "slide")) < 1.0


def test_dahl_feedforward_over_the_true_presliding_stiffness_destabilises_sticking(params):
    """A finding, not a wish: while the seal sticks, the Dahl estimate is sigma0_hat x angle fed
    back positively; the true seal here is 0.85 x as stiff, so the joint alone has a net
    negative stiffness of 0.15 sigma0 (~14 N m/rad) within the presliding range (+-Tc/sigma0,
    ~9 mrad) and drifts into sliding, with or without the back-EMF term. In the arm the outer
    PD's K_P (300 N m/rad) is 20 x stiffer; that coupled case is not checked here."""
    jm = params.joint_module
    for beta in (0.0, _header_float("JOINT_BACK_EMF_FEEDFORWARD_DEFAULT")):
        assert min(_rho(p, cal, jm, beta, k) for cal, p, k in _load_cases(params, "stick")) > 1.0


def _joint_headers(params) -> dict[str, str]:
    """generated_c/joint/ as the generator renders it for ``params`` (codegen.joint; the first
    six names stand for the vehicle's coordinates, before the joints, as in q_all)."""
    from codegen import generate as cg
    from codegen.joint import joint_files

    names = [f"n{i}" for i in range(6)] + [j.name for j in (*params.working.joints,
                                                            *params.clamping.joints)]
    common = {"banner": cg.banner(params), "params_file": cg.params_label(params)}
    return joint_files(cg._environment(), common, params, names)


def test_a_calibration_change_changes_the_image(params, tmp_path):
    """Issue 11: one calibration value changed (W1's Dahl Tc + 1 %), generated_c/joint/
    regenerated, the STM32F405 joint image rebuilt: its bytes differ from the image of the
    parameter file (same size: only the table's value moved). The generator's rendering of
    the unchanged file reproduces the committed header byte for byte (so the copy below is a
    regeneration, not an edit)."""
    committed = REPO / "generated_c" / "joint" / "uvms_joint_config.h"
    assert _joint_headers(params)["joint/uvms_joint_config.h"] == committed.read_text()
    cal = list(params.joint_module.joints)
    cal[0] = dataclasses.replace(cal[0], dahl_tc=cal[0].dahl_tc * 1.01)
    other = dataclasses.replace(params, joint_module=dataclasses.replace(
        params.joint_module, joints=tuple(cal)))
    gen = tmp_path / "generated_c"
    shutil.copytree(REPO / "generated_c", gen)
    (gen / "joint" / "uvms_joint_config.h").write_text(
        _joint_headers(other)["joint/uvms_joint_config.h"])
    default = fb.build("stm32f405").tree / "joint" / "joint.bin"
    tree = tmp_path / "build"
    for cmd in (["cmake", "--preset", "stm32f405", "-B", str(tree), f"-DUVMS_GENERATED_DIR={gen}"],
                ["cmake", "--build", str(tree), "--target", "joint"]):
        r = subprocess.run(cmd, cwd=fb.FIRMWARE_DIR, capture_output=True, text=True)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    changed = (tree / "joint" / "joint.bin").read_bytes()
    assert len(changed) == len(default.read_bytes())
    assert changed != default.read_bytes()


def test_flash_dry_run_takes_the_joint_image():
    """`uvms firmware flash --board stm32f405 joint --dry-run` checks the image and prints the
    OpenOCD command (firmware/tools/flash.py); no probe is touched."""
    fb.build("stm32f405")
    r = subprocess.run([sys.executable, "-m", "uvms.cli", "firmware", "flash", "--board",
                        "stm32f405", "joint", "--dry-run"], cwd=REPO, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "joint 0.1.0 for stm32f405" in r.stdout and "checks passed" in r.stdout
    assert "program {" in r.stdout and "joint.elf} verify reset exit" in r.stdout

