"""The joint-module headers of generated_c/joint/ (docs/joint.md): the calibration table and
the exactly discretised joint plant for the firmware's software-in-the-loop tests.

Numbers are emitted rounded to 12 significant digits: the discretisation goes through a
matrix exponential whose last bits may differ between BLAS builds, and the tree must regenerate
byte-identically. No entry is zeroed: a coupling of 1e-15 of the largest entry still moves
the sensed torque (the sensor stiffness is 2e4 N m/rad, the duty register holds hundreds).
"""

from __future__ import annotations

import math

import numpy as np

from modeling import joint_module as jmod
from modeling.params import BUSES, UVMSParams

from .emitter import PRECISIONS

SIGNIFICANT_DIGITS = 12

_FLOAT = next(p for p in PRECISIONS if p.name == "float")
_DOUBLE = next(p for p in PRECISIONS if p.name == "double")

# (name, C type, unit and meaning) of every field of uvms_joint_calibration, in order.
CALIBRATION_FIELDS = (
    ("bus", "int32_t", "CAN bus: UVMS_JOINT_BUS_WORKING or UVMS_JOINT_BUS_CLAMPING"),
    ("node_id", "int32_t", "node id on that bus (1..127)"),
    ("model_index", "int32_t", "index of the joint in the model's q_all (UVMS_IDX_<NAME>)"),
    ("torque_offset_counts", "float", "torque-sensor ADC counts at zero torque (counts)"),
    ("torque_gain", "float", "torque per ADC count above the offset (N m/count); its sign is "
     "the sensor's mounting direction"),
    ("encoder_counts_per_rev", "int32_t", "output encoder counts per output revolution"),
    ("encoder_direction", "int32_t", "+1: counts rise with the joint angle, -1: they fall"),
    ("encoder_zero_counts", "int32_t", "encoder count at joint angle zero (counts)"),
    ("motor_direction", "int32_t", "+1: positive duty gives positive output torque, -1: "
     "negative duty does"),
    ("dahl_sigma0", "float", "Dahl rest stiffness of the seal friction sigma0 (N m/rad)"),
    ("dahl_tc", "float", "Dahl (Coulomb) level of the seal friction Tc (N m)"),
    ("viscous_b", "float", "viscous seal friction b (N m s/rad)"),
    ("pi_kp", "float", "PI proportional gain (duty counts per N m)"),
    ("pi_ki", "float", "PI integral gain (duty counts per N m s; the integrator adds "
     "pi_ki * T * e each torque-loop period T)"),
    ("torque_rate_gain", "float", "torque-rate (D) gain (duty counts per N m/s): the duty "
     "loses torque_rate_gain times the filtered backward difference of the sensed torque, "
     "outside the integrator"),
    ("duty_limit", "int32_t", "largest |duty| written to the PWM (counts)"),
    ("duty_slew", "int32_t", "largest duty change per torque-loop period (counts)"),
    ("over_torque", "float", "|sensed torque| above this latches the over-torque error (N m)"),
    ("command_timeout_periods", "int32_t", "outer (controller) periods without a valid "
     "torque command before the command-timeout error"),
)


def _round(x: float) -> float:
    if x == 0.0 or not math.isfinite(x):
        return float(x)
    return float(f"{x:.{SIGNIFICANT_DIGITS}g}")


def _clean(M: np.ndarray) -> np.ndarray:
    M = np.atleast_2d(np.asarray(M, dtype=float))
    return np.vectorize(_round, otypes=[float])(M) + 0.0  # + 0.0: no negative zeros


def _double(x: float) -> str:
    return _DOUBLE.literal(_round(float(x)) + 0.0)


def _matrix_rows(M: np.ndarray) -> list[str]:
    return ["{ " + ", ".join(_double(x) for x in row) + " }" for row in _clean(M)]


def _integral(x: float, what: str) -> int:
    if abs(x - round(x)) > 1e-9:
        raise ValueError(f"{what} must be a whole number for the firmware, got {x!r}")
    return round(x)


def calibration_rows(params: UVMSParams, names: list[str]) -> list[dict[str, object]]:
    """One dict per calibration entry (node order): field name -> C literal, plus the joint."""
    rows = []
    for c in params.joint_module.joints:
        vals = {
            "bus": str(BUSES.index(c.bus)), "node_id": str(c.node_id),
            "model_index": str(names.index(c.joint)),
        }
        for name, ctype, _ in CALIBRATION_FIELDS:
            if name in vals:
                continue
            v = getattr(c, name)
            vals[name] = _FLOAT.literal(v) if ctype == "float" else str(int(v))
        rows.append({"joint": c.joint, "values": [vals[n] for n, _, _ in CALIBRATION_FIELDS]})
    return rows


def sha_bytes(digest: str) -> list[str]:
    return [f"0x{digest[i:i + 2]}" for i in range(0, len(digest), 2)]


def config_context(params: UVMSParams, names: list[str]) -> dict[str, object]:
    jm = params.joint_module
    ts = jm.torque_sensor
    rate = _integral(jm.torque_loop.rate_hz, "joint_module.torque_loop.rate_hz")
    outer = _integral(params.controller.rate_hz, "controller.rate_hz")
    pwm = _integral(jm.driver.pwm_hz, "joint_module.driver.pwm_hz")
    f = _FLOAT.literal
    ints = [
        ("COUNT", len(jm.joints), "joint modules (entries of UVMS_JOINT_CALIBRATIONS)"),
        ("TORQUE_LOOP_HZ", rate, "torque-loop rate (Hz)"),
        ("OUTER_LOOP_HZ", outer, "outer (controller) rate (Hz): torque commands arrive at it"),
        ("TORQUE_LOOPS_PER_OUTER", rate // outer, "torque-loop periods per outer period"),
        ("PWM_HZ", pwm, "PWM frequency (Hz)"),
        ("DUTY_FULL_SCALE", jm.driver.duty_full_scale, "duty counts of 100 % (the command "
         "range is -UVMS_JOINT_DUTY_FULL_SCALE..UVMS_JOINT_DUTY_FULL_SCALE)"),
        ("ADC_BITS", ts.adc_bits, "torque-sensor ADC resolution (bits)"),
        ("ADC_VALID_MIN", ts.valid_margin_counts, "lowest valid torque-sensor reading (counts); "
         "below it the bridge is broken or saturated"),
        ("ADC_VALID_MAX", ts.adc_max - ts.valid_margin_counts, "highest valid torque-sensor "
         "reading (counts)"),
        ("BUS_WORKING", BUSES.index("working"), "value of uvms_joint_calibration.bus: the "
         "working arm's CAN bus"),
        ("BUS_CLAMPING", BUSES.index("clamping"), "value of uvms_joint_calibration.bus: the "
         "clamping arm's CAN bus"),
    ]
    floats = [
        ("TORQUE_LOOP_PERIOD_S", f(jm.torque_loop.period), "torque-loop period T (s)"),
        ("GEAR_RATIO", f(jm.gear.ratio), "harmonic-drive ratio (motor turns per output turn)"),
        ("CAPACITY_NM", f(params.actuators.joint_capacity), "joint torque capacity (N m), "
         "paper Table 2"),
        ("VELOCITY_FILTER_HZ", f(jm.torque_loop.velocity_filter_hz), "cut-off of the "
         "first-order filter of the encoder rate used by the viscous seal term (Hz)"),
        ("TORQUE_RATE_FILTER_HZ", f(jm.torque_loop.torque_rate_filter_hz), "cut-off of the "
         "first-order filter of the sensed torque's backward difference (torque-rate term, "
         "Hz)"),
        ("SUPPLY_VOLTS_PER_COUNT", f(jm.driver.volts_per_count), "bridge voltage per duty count "
         "(V), bus voltage / full scale"),
    ]
    return {
        "ints": ints, "floats": floats, "fields": CALIBRATION_FIELDS,
        "rows": calibration_rows(params, names),
        "indices": [(c.joint.upper(), k) for k, c in enumerate(jm.joints)],
        "sha": sha_bytes(params.digest),
    }


def plant_context(params: UVMSParams) -> dict[str, object]:
    jm = params.joint_module
    # Exact (mpmath) exponential: the constants are then the same on every machine.
    rig = jmod.discrete_plant(jm, "rig", exact=True)
    locked = jmod.discrete_plant(jm, "locked", exact=True)
    seals = [(c.joint, [_double(v) for v in jmod.true_seal(params, c.joint)])
             for c in jm.joints]
    ts = jm.torque_sensor
    return {
        "rig": rig, "locked": locked,
        "rig_A": _matrix_rows(rig.A), "rig_B": _matrix_rows(rig.B),
        "rig_C": _matrix_rows(rig.C), "rig_D": _matrix_rows(rig.D),
        "locked_A": _matrix_rows(locked.A), "locked_B": _matrix_rows(locked.B),
        "locked_C": _matrix_rows(locked.C), "locked_D": _matrix_rows(locked.D),
        "dt": _double(rig.T),
        "state_units": dict(zip((*jmod.STATE_NAMES, "duty_applied"),
                                (*jmod.STATE_UNITS, "counts"), strict=True)),
        "input_units": dict(zip(jmod.INPUT_NAMES, jmod.INPUT_UNITS, strict=True)),
        "output_units": dict(zip(jmod.OUTPUT_NAMES, jmod.OUTPUT_UNITS, strict=True)),
        "seals": seals,
        "noise_counts": _double(ts.noise_counts),
        "rig_values": [("RIG_INERTIA", _double(jm.output_inertia + jm.test_rig.inertia),
                        "inertia of the output axis with the rig (kg m^2)"),
                       ("RIG_STIFFNESS", _double(jm.test_rig.stiffness),
                        "rig torsion-bar stiffness (N m/rad)"),
                       ("RIG_DAMPING", _double(jm.test_rig.damping),
                        "rig damping (N m s/rad)")],
    }


def joint_files(env, common: dict[str, object], params: UVMSParams,
                names: list[str]) -> dict[str, str]:
    """{relative path: text} of generated_c/joint/."""
    return {
        "joint/uvms_joint_config.h": env.get_template("joint/uvms_joint_config.h.j2").render(
            **common, **config_context(params, names)),
        "joint/uvms_joint_plant.h": env.get_template("joint/uvms_joint_plant.h.j2").render(
            **common, **plant_context(params)),
    }
