"""Load and validate the UVMS parameter file (TOML).

The loader is strict: unknown keys, missing keys, wrong types and physically impossible
values are all reported, one line per problem, each naming the dotted field path. Nothing
downstream ever sees an unvalidated value. Angles are read in degrees (``*_deg`` keys) and
stored in radians.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SCHEMA_VERSION = 1
DEFAULT_PARAMS_PATH = Path(__file__).resolve().parent.parent / "params" / "default.toml"

# Number of constraint equations of the closure (paper eq. 1) and of clamping-arm joints it
# allows: 6 (working arm) + 4 (clamping arm: x, y, z, yaw) equations against 6 vehicle + 3
# clamping + 1 valve dependent coordinates, so G_v is square only with 3 clamping joints.
N_CLOSURE = 10
N_CLAMPING_JOINTS = 3
# The joint modules' CAN buses, one per arm (docs/joint.md), in node order.
BUSES = ("working", "clamping")


class ParameterError(ValueError):
    """Raised when a parameter file is invalid; ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str], source: str = "") -> None:
        # One line each, whatever the file or its name holds (a key or path with a newline).
        self.problems = [one_line(p) for p in problems]
        self.source = one_line(source)
        problems = self.problems
        source = self.source
        prefix = f"{source}: " if source else ""
        super().__init__("\n".join(prefix + p for p in problems))


def one_line(text_: str) -> str:
    """``text_`` with control characters (newlines, tabs, escapes) written as escapes, so that
    a message stays one line on a terminal whatever a key, value or file name holds."""
    if text_.isprintable():
        return text_
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text_)


def show(v: Any, limit: int = 60) -> str:
    """repr of a value for a message: escaped (one line) and cut to ``limit`` characters, so
    that a 400-digit integer or a list of a million entries does not flood the terminal."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 10**limit:
        return f"an integer of more than {limit} digits"  # repr itself would be slow
    try:
        r = one_line(repr(v) if not isinstance(v, (list, dict)) or len(v) < 1000
                     else f"{type(v).__name__} of {len(v)} entries")
    except RecursionError:  # a list nested 50 000 deep
        r = f"a {type(v).__name__} nested too deep to show"
    return r if len(r) <= limit else r[:limit - 3] + "..."


def _key(k: str) -> str:
    """A key as it appears in a dotted path: bare when TOML allows it bare, else quoted."""
    k = str(k)
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


# --------------------------------------------------------------------------- schema
# A field spec is a callable (path, value, problems) -> converted value or None.

FieldSpec = Callable[[str, Any, list[str]], Any]

# Largest magnitude of any real number in the file. The largest value of the default file is
# torque_loop.cpu_hz 1.68e8; every quantity of a vehicle-manipulator of this class in SI units
# (kg, m, s, N, Hz) lies far below 1e9. The model multiplies a handful of parameters per term
# (rho V l^3, m l^2, ...), so inputs within 1e9 keep every term below 1e100 and the model
# finite (a 1e308 density or link length overflowed to inf); 1e9 is a typo, not a design.
MAX_MAGNITUDE = 1e9


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _real(v: Any) -> float | None:
    """float(v) for a number within MAX_MAGNITUDE (finite), else None. Integers are compared
    before conversion: float() of a 400-digit integer raises OverflowError."""
    if isinstance(v, int):
        return float(v) if abs(v) <= MAX_MAGNITUDE else None
    x = float(v)
    return x if math.isfinite(x) and abs(x) <= MAX_MAGNITUDE else None


def _bad_real(v: Any) -> str:
    """Why a number was refused by _real."""
    if isinstance(v, float) and not math.isfinite(v):
        return f"must be finite, got {v}"
    return f"must be within +-{MAX_MAGNITUDE:g} (MAX_MAGNITUDE), got {show(v, 24)}"


def number(*, positive: bool = False, nonneg: bool = False, lo: float | None = None,
           hi: float | None = None) -> FieldSpec:
    def check(path: str, v: Any, problems: list[str]) -> float | None:
        if not _is_number(v):
            problems.append(f"{path}: expected a number, got {type(v).__name__} {show(v)}")
            return None
        x = _real(v)
        if x is None:
            problems.append(f"{path}: {_bad_real(v)}")
        elif positive and x <= 0.0:
            problems.append(f"{path}: must be positive, got {x:g}")
        elif nonneg and x < 0.0:
            problems.append(f"{path}: must not be negative, got {x:g}")
        elif lo is not None and x < lo:
            problems.append(f"{path}: must be >= {lo:g}, got {x:g}")
        elif hi is not None and x > hi:
            problems.append(f"{path}: must be <= {hi:g}, got {x:g}")
        else:
            return x
        return None
    return check


def integer(*, equals: int | None = None) -> FieldSpec:
    def check(path: str, v: Any, problems: list[str]) -> int | None:
        if not isinstance(v, int) or isinstance(v, bool):
            problems.append(f"{path}: expected an integer, got {type(v).__name__} {show(v)}")
            return None
        if equals is not None and v != equals:
            problems.append(f"{path}: unsupported value {show(v)} (this toolchain reads "
                            f"{equals})")
            return None
        return v
    return check


def text() -> FieldSpec:
    def check(path: str, v: Any, problems: list[str]) -> str | None:
        if not isinstance(v, str) or not v.strip():
            problems.append(f"{path}: expected a non-empty string, got {show(v)}")
            return None
        return v
    return check


# Names that reach generated code (UVMS_IDX_<NAME>, UVMS_JOINT_ENTRY_<NAME>, FMU variables
# q_<name>, CSV columns): C identifiers, so that nothing needs escaping and no two names become
# one identifier (W 2 and W-2 both gave UVMS_IDX_W_2). 16 characters keep the longest generated
# identifier (UVMS_JOINT_ENTRY_ + name, 33 characters) within C99's 63 significant characters
# of a macro name, and table columns readable.
MAX_NAME_LENGTH = 16
NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def identifier() -> FieldSpec:
    """A name that becomes part of C identifiers: letter, then letters, digits or '_'."""
    def check(path: str, v: Any, problems: list[str]) -> str | None:
        if not isinstance(v, str):
            problems.append(f"{path}: expected a name (string), got {type(v).__name__} "
                            f"{show(v)}")
        elif not NAME_PATTERN.fullmatch(v):
            problems.append(f"{path}: {show(v)} is not a valid name: a letter, then letters, "
                            "digits or '_' (it becomes part of C identifiers in the generated "
                            "code)")
        elif len(v) > MAX_NAME_LENGTH:
            problems.append(f"{path}: {show(v)} is longer than {MAX_NAME_LENGTH} characters")
        else:
            return v
        return None
    return check


def vector(n: int, *, positive: bool = False, nonneg: bool = False, unit: bool = False,
           nonzero: bool = False) -> FieldSpec:
    def check(path: str, v: Any, problems: list[str]) -> np.ndarray | None:
        if not isinstance(v, list) or len(v) != n:
            got = (f"{len(v)} entries" if isinstance(v, list)
                   else f"{type(v).__name__} {show(v)}")
            problems.append(f"{path}: expected a list of {n} numbers, got {got}")
            return None
        bad = [i for i, x in enumerate(v) if not _is_number(x) or _real(x) is None]
        if bad:
            x = v[bad[0]]
            why = _bad_real(x) if _is_number(x) else f"is not a number ({show(x)})"
            problems.append(f"{path}: entry {bad[0]} {why}")
            return None
        a = np.array([_real(x) for x in v])
        if positive and np.any(a <= 0.0):
            i = int(np.argmax(a <= 0.0))
            problems.append(f"{path}: entry {i} must be positive, got {a[i]:g}")
            return None
        if nonneg and np.any(a < 0.0):
            i = int(np.argmax(a < 0.0))
            problems.append(f"{path}: entry {i} must not be negative, got {a[i]:g}")
            return None
        norm = float(np.linalg.norm(a))
        if (unit or nonzero) and norm < 1e-9:
            problems.append(f"{path}: must not be the zero vector")
            return None
        if unit:
            a = a / norm
        return a
    return check


def per_joint(*, positive: bool = False) -> FieldSpec:
    """A non-empty list of numbers whose length is checked against an arm later (one value per
    joint, e.g. the gains of the working arm's joints)."""
    def check(path: str, v: Any, problems: list[str]) -> np.ndarray | None:
        if not isinstance(v, list) or not v:
            problems.append(f"{path}: expected a list of numbers, one per joint")
            return None
        return vector(len(v), positive=positive)(path, v, problems)
    return check


def inertia_matrix() -> FieldSpec:
    def check(path: str, v: Any, problems: list[str]) -> np.ndarray | None:
        if (not isinstance(v, list) or len(v) != 3
                or any(not isinstance(r, list) or len(r) != 3 for r in v)):
            problems.append(f"{path}: expected a 3x3 matrix as a list of 3 rows of 3 numbers")
            return None
        if any(not _is_number(x) or _real(x) is None for r in v for x in r):
            problems.append(f"{path}: entries must be finite numbers within "
                            f"+-{MAX_MAGNITUDE:g} (MAX_MAGNITUDE)")
            return None
        a = np.array([[_real(x) for x in r] for r in v], dtype=float)
        if np.max(np.abs(a - a.T)) > 1e-9 * max(1.0, float(np.max(np.abs(a)))):
            problems.append(f"{path}: must be symmetric")
            return None
        eig = np.linalg.eigvalsh(a)
        if eig[0] <= 0.0:
            problems.append(f"{path}: must be positive definite (smallest eigenvalue {eig[0]:.3g})")
            return None
        # A physical inertia tensor also obeys the triangle inequality of its principal moments.
        if eig[2] > eig[0] + eig[1] + 1e-12:
            problems.append(f"{path}: principal moments {np.round(eig, 6).tolist()} violate "
                            "I1 + I2 >= I3, no rigid body has them")
            return None
        return a
    return check


def optional(spec: FieldSpec) -> FieldSpec:
    spec.optional = True  # type: ignore[attr-defined]
    return spec


def integer_in(lo: int, hi: int) -> FieldSpec:
    """An integer in [lo, hi]."""
    def check(path: str, v: Any, problems: list[str]) -> int | None:
        if not isinstance(v, int) or isinstance(v, bool):
            problems.append(f"{path}: expected an integer, got {type(v).__name__} {show(v)}")
            return None
        if not lo <= v <= hi:
            problems.append(f"{path}: must be in {lo}..{hi}, got {show(v, 24)}")
            return None
        return v
    return check


def one_of(*values: Any) -> FieldSpec:
    """One of a fixed set of values (strings or integers, compared exactly)."""
    def check(path: str, v: Any, problems: list[str]) -> Any:
        if isinstance(v, bool) or not isinstance(v, (str, int)) or v not in values:
            known = ", ".join(repr(x) for x in values)
            problems.append(f"{path}: must be one of {known}, got {show(v)}")
            return None
        return v
    return check


def _table(path: str, raw: Any, schema: dict[str, Any], problems: list[str]) -> dict[str, Any]:
    """Validate a TOML table against ``schema``; returns converted values (None if invalid)."""
    if not isinstance(raw, dict):
        problems.append(f"{path or '<file>'}: expected a table, got {type(raw).__name__}")
        return {}
    out: dict[str, Any] = {}
    for key in raw:
        if key not in schema:
            where = f"{path}.{_key(key)}" if path else _key(key)
            known = ", ".join(sorted(schema))
            problems.append(f"{where}: unknown key (known here: {known})")
    for key, spec in schema.items():
        where = f"{path}.{key}" if path else key
        if key not in raw:
            if getattr(spec, "optional", False):
                out[key] = None
            else:
                problems.append(f"{where}: missing")
                out[key] = None
            continue
        if isinstance(spec, dict):
            out[key] = _table(where, raw[key], spec, problems)
        elif isinstance(spec, list):  # array of tables: [min_count, item schema]
            lo, item_schema = spec
            items = raw[key]
            if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
                problems.append(f"{where}: expected an array of tables ([[{where}]])")
                out[key] = []
            elif len(items) < lo:
                problems.append(f"{where}: needs at least {lo} entries, got {len(items)}")
                out[key] = []
            else:
                out[key] = [_table(f"{where}[{i}]", it, item_schema, problems)
                            for i, it in enumerate(items)]
        else:
            out[key] = spec(where, raw[key], problems)
    return out


def flags(n: int) -> FieldSpec:
    """A list of ``n`` booleans."""
    def check(path: str, v: Any, problems: list[str]) -> tuple[bool, ...] | None:
        if not isinstance(v, list) or len(v) != n or not all(isinstance(x, bool) for x in v):
            problems.append(f"{path}: expected a list of {n} booleans (true/false)")
            return None
        return tuple(v)
    return check


def sign() -> FieldSpec:
    """+1 or -1 (the sense of a mounted actuator)."""
    def check(path: str, v: Any, problems: list[str]) -> int | None:
        if not isinstance(v, int) or isinstance(v, bool) or v not in (1, -1):
            problems.append(f"{path}: expected 1 or -1, got {show(v)}")
            return None
        return v
    return check


def number_list(min_len: int) -> FieldSpec:
    """A list of at least ``min_len`` finite numbers (a table's column)."""
    def check(path: str, v: Any, problems: list[str]) -> np.ndarray | None:
        if not isinstance(v, list) or len(v) < min_len:
            problems.append(f"{path}: expected a list of at least {min_len} numbers")
            return None
        return vector(len(v))(path, v, problems)
    return check


# Tilting thrusters of the vehicle (DESIGN.md 2.8, docs/thrusters.md).
N_THRUSTERS = 4  # TTURT; the vehicle board drives four ESCs and four servos (vehicle_board.h)
# Largest pulse offset from 1500 us that the vehicle board passes on (it clamps to 1100..1900).
MAX_PULSE_OFFSET_US = 400.0

THRUSTER_UNIT_SCHEMA: dict[str, Any] = {
    "name": identifier(),
    "position": vector(3),
    "thrust_direction": vector(3, unit=True),
    "tilt_axis": vector(3, unit=True),
    "weight": number(positive=True),
    "esc_direction": sign(),
    "servo_direction": sign(),
}

THRUSTERS_SCHEMA: dict[str, Any] = {
    "max_forward_thrust": number(positive=True),
    "max_reverse_thrust": number(positive=True),
    "tilt_limit_deg": number(positive=True, hi=90.0),
    "tilt_rate_limit_deg_s": number(positive=True),
    "hold_thrust": number(nonneg=True),
    "flip_hysteresis_deg": number(nonneg=True, hi=45.0),
    "primary_axes": flags(6),
    "esc": {
        "deadband_us": number(nonneg=True),
        "full_offset_us": number(positive=True, hi=MAX_PULSE_OFFSET_US),
        "curve_command": number_list(2),
        "curve_forward": number_list(2),
        "curve_reverse": number_list(2),
    },
    "servo": {"full_offset_us": number(positive=True, hi=MAX_PULSE_OFFSET_US)},
    "units": [N_THRUSTERS, THRUSTER_UNIT_SCHEMA],
}


JOINT_SCHEMA: dict[str, Any] = {
    "name": identifier(),
    "axis": vector(3, unit=True),
    "origin_rpy_deg": optional(vector(3)),
    "link_length": number(positive=True),
    "link_direction": vector(3, unit=True),
    "link_radius": number(positive=True),
    "link_mass": number(positive=True),
    "link_com": vector(3),
    "link_inertia": inertia_matrix(),
    "link_displaced_volume": number(nonneg=True),
    "link_center_of_buoyancy": vector(3),
    "link_drag_coefficient": number(nonneg=True),
    "link_added_mass_coefficient": number(nonneg=True),
}

ARM_SCHEMA: dict[str, Any] = {
    "mount_position": vector(3),
    "mount_rpy_deg": vector(3),
    "tool_rpy_deg": vector(3),
    "joints": [1, JOINT_SCHEMA],
}

# Joint modules (paper sec. 4.1; docs/joint.md): hardware common to all six, then one
# calibration entry per joint of the arms.
JOINT_CALIBRATION_SCHEMA: dict[str, Any] = {
    "joint": identifier(),
    "bus": one_of(*BUSES),
    "node_id": integer_in(1, 127),
    "torque_offset_counts": number(nonneg=True),
    "torque_gain": number(),
    "encoder_counts_per_rev": integer_in(16, 1 << 24),
    "encoder_direction": one_of(1, -1),
    "encoder_zero_counts": integer_in(0, (1 << 24) - 1),
    "motor_direction": one_of(1, -1),
    "dahl_sigma0": number(positive=True),
    "dahl_tc": number(nonneg=True),
    "viscous_b": number(nonneg=True),
    "pi_kp": number(positive=True),
    "pi_ki": number(nonneg=True),
    "torque_rate_gain": number(nonneg=True),
    "duty_limit": integer_in(1, 1 << 16),
    "duty_slew": integer_in(1, 1 << 16),
    "over_torque": number(positive=True),
    "command_timeout_periods": integer_in(1, 1000),
}

JOINT_MODULE_SCHEMA: dict[str, Any] = {
    "motor": {
        "terminal_resistance": number(positive=True),
        "terminal_inductance": number(positive=True),
        "torque_constant": number(positive=True),
        "speed_constant_rpm_per_volt": number(positive=True),
        "rotor_inertia": number(positive=True),
        "nominal_voltage": number(positive=True),
        "no_load_speed_rpm": number(positive=True),
        "no_load_current": number(nonneg=True),
        "nominal_current": number(positive=True),
        "nominal_torque": number(positive=True),
    },
    "driver": {
        "bus_voltage": number(positive=True),
        "duty_full_scale": integer_in(1, 1 << 16),
        "pwm_hz": number(positive=True),
    },
    "gear": {
        "ratio": number(lo=1.0),
        "stiffness": number(positive=True),
        "stiffness_high": number(positive=True),
        "damping": number(nonneg=True),
        "wave_generator_inertia": number(nonneg=True),
        "output_inertia": number(positive=True),
        "repeated_peak_torque": number(positive=True),
    },
    "torque_sensor": {
        "stiffness": number(positive=True),
        "damping": number(nonneg=True),
        "range": number(positive=True),
        "adc_bits": integer_in(8, 24),
        "noise_counts": number(nonneg=True),
        "valid_margin_counts": integer_in(0, 1 << 23),
    },
    "output": {"inertia": number(positive=True)},
    "test_rig": {
        "inertia": number(nonneg=True),
        "stiffness": number(positive=True),
        "damping": number(nonneg=True),
        "true_seal_scale": vector(3, positive=True),
    },
    "torque_loop": {
        "rate_hz": number(positive=True),
        "cpu_hz": number(positive=True),
        "step_budget_instructions": integer_in(1, 1 << 24),
        "max_cpu_share": number(positive=True, hi=1.0),
        "velocity_filter_hz": number(positive=True),
        "torque_rate_filter_hz": number(positive=True),
    },
    "joints": [1, JOINT_CALIBRATION_SCHEMA],
}

# Range of controller.rate_hz. Below 10 Hz no joint of this arm can be held: the sampled-loop
# limit 2 lambda_min(M_hat)/T falls under 1.3 N m s/rad (64 at 500 Hz, checked with the model,
# modeling/assembly.py); above 10 kHz the joint modules' torque loop (10 kHz, >= 4 x the
# controller rate) could not follow, and each controller period would be shorter than a CAN
# frame of the command.
MIN_CONTROL_RATE_HZ = 10.0
MAX_CONTROL_RATE_HZ = 10_000.0
# Largest number of controller periods of one simulated case (task.duration x rate_hz + 1):
# about 13 x the default 15 001. A case records about 61 values per period (488 bytes), so a
# case holds at most ~100 MB and the six cases of the disturbance scenario ~600 MB; a run
# of this length takes tens of minutes in Python. hold_time = 1e300 asked for 1e303 periods.
MAX_RUN_PERIODS = 200_000

SCHEMA: dict[str, Any] = {
    "schema_version": integer(equals=SCHEMA_VERSION),
    "environment": {"gravity": number(nonneg=True), "water_density": number(nonneg=True)},
    "vehicle": {
        "mass": number(positive=True),
        "inertia": inertia_matrix(),
        "center_of_gravity": vector(3),
        "center_of_buoyancy": vector(3),
        "displaced_volume": number(nonneg=True),
        "added_mass": vector(6, nonneg=True),
        "linear_damping": vector(6, nonneg=True),
        "quadratic_damping": vector(6, nonneg=True),
    },
    "valve": {
        "wheel_diameter": number(positive=True),
        "grip_rpy_deg": vector(3),
        "coulomb_friction": number(nonneg=True),
        "viscous_friction": number(nonneg=True),
        "friction_smoothing_speed": number(positive=True),
        "centre": optional(vector(3)),
    },
    "start_posture": {
        "vehicle_rpy_deg": vector(3),
        "vehicle_position": optional(vector(3)),
        "working_deg": lambda p, v, pr: _angle_list(p, v, pr),
        "clamping_deg": lambda p, v, pr: _angle_list(p, v, pr),
        "valve_deg": number(lo=-360.0, hi=360.0),
    },
    "task": {
        "valve_turn_deg": number(lo=-360.0, hi=360.0),
        "peak_speed": number(positive=True),
        "ramp_time": number(positive=True),
        "hold_time": number(nonneg=True),
        "max_G_v_condition": number(lo=1.0),
    },
    "actuators": {
        "vehicle_capacity": vector(6, positive=True),
        "joint_capacity": number(positive=True),
        "vehicle_weights": vector(6, positive=True),
        "joint_weight": number(positive=True),
    },
    "thrusters": THRUSTERS_SCHEMA,
    "controller": {
        "kp": per_joint(positive=True),
        "kd": per_joint(positive=True),
        "rate_hz": number(lo=MIN_CONTROL_RATE_HZ, hi=MAX_CONTROL_RATE_HZ),
    },
    "disturbance": {"force": number(nonneg=True), "direction_deg": number(lo=-360.0, hi=360.0)},
    "observer": {"bandwidth": number(positive=True), "firmware_bandwidth": number(positive=True)},
    "arms": {"working": ARM_SCHEMA, "clamping": ARM_SCHEMA},
    "joint_module": JOINT_MODULE_SCHEMA,
}


def _angle_list(path: str, v: Any, problems: list[str]) -> np.ndarray | None:
    if not isinstance(v, list) or not v:
        problems.append(f"{path}: expected a list of joint angles in degrees")
        return None
    return vector(len(v))(path, v, problems)


# --------------------------------------------------------------------------- typed result


@dataclass(frozen=True)
class Joint:
    name: str
    axis: np.ndarray
    origin_rpy: np.ndarray  # rad
    link_length: float
    link_direction: np.ndarray
    link_radius: float
    link_mass: float
    link_com: np.ndarray
    link_inertia: np.ndarray  # about the CoM, joint frame
    link_displaced_volume: float
    link_center_of_buoyancy: np.ndarray
    link_drag_coefficient: float
    link_added_mass_coefficient: float

    @property
    def link_vector(self) -> np.ndarray:
        return self.link_length * self.link_direction


@dataclass(frozen=True)
class Arm:
    name: str
    mount_position: np.ndarray
    mount_rpy: np.ndarray
    tool_rpy: np.ndarray
    joints: tuple[Joint, ...]


@dataclass(frozen=True)
class Vehicle:
    mass: float
    inertia: np.ndarray
    center_of_gravity: np.ndarray
    center_of_buoyancy: np.ndarray
    displaced_volume: float
    added_mass: np.ndarray
    linear_damping: np.ndarray
    quadratic_damping: np.ndarray


@dataclass(frozen=True)
class Valve:
    wheel_radius: float
    grip_rpy: np.ndarray
    coulomb_friction: float
    viscous_friction: float
    friction_smoothing_speed: float
    centre: np.ndarray | None


@dataclass(frozen=True)
class StartPosture:
    vehicle_rpy: np.ndarray
    vehicle_position: np.ndarray | None
    q_w: np.ndarray
    q_c: np.ndarray
    q_v: float


@dataclass(frozen=True)
class Task:
    valve_turn: float  # rad
    peak_speed: float  # rad/s
    ramp_time: float  # s, speed ramps up (and down) over this time
    hold_time: float  # s, at rest after the turn
    max_G_v_condition: float

    @property
    def cruise_time(self) -> float:
        return abs(self.valve_turn) / self.peak_speed - self.ramp_time

    @property
    def duration(self) -> float:
        """Length of the valve-turn experiment: two ramps, cruise and hold."""
        return 2.0 * self.ramp_time + self.cruise_time + self.hold_time


@dataclass(frozen=True)
class Actuators:
    vehicle_capacity: np.ndarray
    joint_capacity: float
    vehicle_weights: np.ndarray
    joint_weight: float


@dataclass(frozen=True)
class Controller:
    kp: np.ndarray
    kd: np.ndarray
    rate_hz: float


@dataclass(frozen=True)
class ThrusterUnit:
    name: str
    position: np.ndarray  # m in {B}: the point where the thrust acts (on the tilt axis)
    thrust_direction: np.ndarray  # unit, d0: direction of positive thrust at tilt 0
    tilt_axis: np.ndarray  # unit, e: body-fixed, perpendicular to d0
    weight: float  # w_i of the allocation cost sum w_i f_i^2
    esc_direction: int  # +1 / -1: sense of the ESC command
    servo_direction: int  # +1 / -1: sense of the servo command


@dataclass(frozen=True)
class EscMapping:
    deadband_us: float  # us each side of 1500 where the ESC gives no thrust
    full_offset_us: float  # us from 1500 at full thrust
    curve_command: np.ndarray  # command fraction beyond the deadband, 0..1 increasing
    curve_forward: np.ndarray  # thrust / max_forward_thrust at curve_command
    curve_reverse: np.ndarray  # thrust / max_reverse_thrust at curve_command


@dataclass(frozen=True)
class Thrusters:
    max_forward_thrust: float  # N
    max_reverse_thrust: float  # N (magnitude)
    tilt_limit: float  # rad, tilts stay in [-tilt_limit, tilt_limit]
    tilt_rate_limit: float  # rad/s
    hold_thrust: float  # N
    flip_hysteresis: float  # rad
    primary_axes: tuple[bool, ...]  # X Y Z K M N kept first when the wrench saturates
    esc: EscMapping
    servo_full_offset_us: float  # us from 1500 at tilt +-tilt_limit
    units: tuple[ThrusterUnit, ...]


@dataclass(frozen=True)
class Disturbance:
    force: float
    direction: float  # rad, in the body x-y plane from x

    @property
    def wrench(self) -> np.ndarray:
        """Body-frame wrench [F; M] applied at the body origin."""
        return np.array([self.force * math.cos(self.direction),
                         self.force * math.sin(self.direction), 0.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class JointMotor:
    """BLDC motor data-sheet figures (terminal values phase to phase, at 25 C)."""

    terminal_resistance: float  # Ohm
    terminal_inductance: float  # H
    torque_constant: float  # N m/A (= back-EMF constant in V s/rad)
    speed_constant_rpm_per_volt: float
    rotor_inertia: float  # kg m^2
    nominal_voltage: float  # V
    no_load_speed_rpm: float
    no_load_current: float  # A
    nominal_current: float  # A, max continuous
    nominal_torque: float  # N m, max continuous

    @property
    def viscous_friction(self) -> float:
        """Motor-side bearing and iron-loss drag as a viscous coefficient (N m s/rad): the
        no-load torque k_t I_0 at the no-load speed."""
        return self.torque_constant * self.no_load_current / (
            self.no_load_speed_rpm * 2.0 * math.pi / 60.0)


@dataclass(frozen=True)
class JointDriver:
    bus_voltage: float  # V
    duty_full_scale: int  # counts for 100 % duty (paper: -4096..4096)
    pwm_hz: float

    @property
    def volts_per_count(self) -> float:
        return self.bus_voltage / self.duty_full_scale


@dataclass(frozen=True)
class JointGear:
    ratio: float
    stiffness: float  # N m/rad, flexspline torsional stiffness of the design (low-torque K1)
    stiffness_high: float  # N m/rad, high-torque region (K3): the robustness check
    damping: float  # N m s/rad, across the flexspline
    wave_generator_inertia: float  # kg m^2, on the motor shaft
    output_inertia: float  # kg m^2, flexspline output flange + torque-sensor hub
    repeated_peak_torque: float  # N m


@dataclass(frozen=True)
class JointTorqueSensor:
    stiffness: float  # N m/rad
    damping: float  # N m s/rad
    range: float  # N m, rated (+-)
    adc_bits: int
    noise_counts: float  # ADC noise, RMS counts
    valid_margin_counts: int  # readings this close to 0 or full scale are a sensor fault

    @property
    def adc_max(self) -> int:
        return (1 << self.adc_bits) - 1


@dataclass(frozen=True)
class JointTestRig:
    """Load of the software-in-the-loop plant: an inertia on a torsion spring on the output."""

    inertia: float  # kg m^2, added to the output axis
    stiffness: float  # N m/rad
    damping: float  # N m s/rad
    true_seal_scale: np.ndarray  # true seal [sigma0, Tc, b] / calibration estimate


@dataclass(frozen=True)
class JointTorqueLoop:
    rate_hz: float
    cpu_hz: float
    step_budget_instructions: int
    max_cpu_share: float
    velocity_filter_hz: float
    torque_rate_filter_hz: float  # first-order filter of the sensed torque's backward difference

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class JointCalibration:
    """One joint module's calibration (a row of the table; docs/joint.md defines each field)."""

    joint: str
    bus: str
    node_id: int
    torque_offset_counts: float
    torque_gain: float  # N m per ADC count (its sign is the sensor's mounting direction)
    encoder_counts_per_rev: int
    encoder_direction: int
    encoder_zero_counts: int
    motor_direction: int
    dahl_sigma0: float  # N m/rad
    dahl_tc: float  # N m
    viscous_b: float  # N m s/rad
    pi_kp: float  # duty counts per N m
    pi_ki: float  # duty counts per (N m s)
    torque_rate_gain: float  # duty counts per (N m/s) of the filtered sensed-torque rate
    duty_limit: int  # counts
    duty_slew: int  # counts per torque-loop period
    over_torque: float  # N m
    command_timeout_periods: int  # outer (controller) periods


@dataclass(frozen=True)
class JointModule:
    motor: JointMotor
    driver: JointDriver
    gear: JointGear
    torque_sensor: JointTorqueSensor
    output_inertia: float  # kg m^2, output axis after the sensor (shaft, seal sleeve, flange)
    test_rig: JointTestRig
    torque_loop: JointTorqueLoop
    joints: tuple[JointCalibration, ...]  # in node order: bus (BUSES order), then node id

    def calibration(self, name: str) -> JointCalibration:
        for c in self.joints:
            if c.joint == name:
                return c
        raise KeyError(f"no joint module calibration for joint {name!r}")


@dataclass(frozen=True)
class Observer:
    """Defaults of the disturbance observer (modeling/observer.py); runtime inputs there."""

    bandwidth: float  # 1/s
    firmware_bandwidth: float  # 1/s, the vehicle firmware's, on the joint modules' encoder rates


@dataclass(frozen=True)
class UVMSParams:
    thrusters: Thrusters
    gravity: float
    water_density: float
    vehicle: Vehicle
    valve: Valve
    start: StartPosture
    task: Task
    actuators: Actuators
    controller: Controller
    disturbance: Disturbance
    observer: Observer
    working: Arm
    clamping: Arm
    joint_module: JointModule
    source: str
    digest: str  # sha256 of the canonical validated content
    # The canonical validated content itself (what ``digest`` hashes), keyed as in the file:
    # generated_c/manifest.json stores it so that `uvms generate --check` can name changes.
    content: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_w(self) -> int:
        return len(self.working.joints)

    @property
    def n_c(self) -> int:
        return len(self.clamping.joints)

    @property
    def weights(self) -> np.ndarray:
        """Diagonal of W (paper eq. 17): vehicle axes, working joints, clamping joints."""
        return np.concatenate([self.actuators.vehicle_weights,
                               np.full(self.n_w + self.n_c, self.actuators.joint_weight)])


def _deg(a: np.ndarray | float) -> Any:
    return np.deg2rad(a)


def _arm(name: str, d: dict[str, Any]) -> Arm:
    joints = tuple(
        Joint(
            name=j["name"], axis=j["axis"],
            origin_rpy=_deg(j["origin_rpy_deg"]) if j["origin_rpy_deg"] is not None
            else np.zeros(3),
            link_length=j["link_length"], link_direction=j["link_direction"],
            link_radius=j["link_radius"], link_mass=j["link_mass"], link_com=j["link_com"],
            link_inertia=j["link_inertia"], link_displaced_volume=j["link_displaced_volume"],
            link_center_of_buoyancy=j["link_center_of_buoyancy"],
            link_drag_coefficient=j["link_drag_coefficient"],
            link_added_mass_coefficient=j["link_added_mass_coefficient"],
        )
        for j in d["joints"]
    )
    return Arm(name=name, mount_position=d["mount_position"], mount_rpy=_deg(d["mount_rpy_deg"]),
               tool_rpy=_deg(d["tool_rpy_deg"]), joints=joints)


def _thruster_checks(th: dict[str, Any], problems: list[str]) -> None:
    """Checks of the [thrusters] section that involve more than one field."""
    units = th["units"]
    if len(units) != N_THRUSTERS:
        problems.append(f"thrusters.units: the vehicle has {N_THRUSTERS} tilting thrusters "
                        f"(vehicle_board.h), got {len(units)}")
    seen: set[str] = set()
    for i, u in enumerate(units):
        where = f"thrusters.units[{i}]"
        if u["name"] is not None:
            if u["name"].upper() in seen:
                problems.append(f"{where}.name: duplicate thruster name {show(u['name'])} "
                                "(names are compared without case)")
            seen.add(u["name"].upper())
        d0, e = u["thrust_direction"], u["tilt_axis"]
        if d0 is not None and e is not None and abs(float(d0 @ e)) > 1e-9:
            problems.append(f"{where}.tilt_axis: must be perpendicular to thrust_direction "
                            f"(cos of the angle between them is {float(d0 @ e):.3g}): the tilt "
                            "turns the thrust in the plane normal to the axis")
    esc = th["esc"]
    cmd = esc["curve_command"]
    if cmd is not None and (cmd[0] != 0.0 or cmd[-1] != 1.0 or np.any(np.diff(cmd) <= 0.0)):
        problems.append("thrusters.esc.curve_command: must rise strictly from 0 to 1")
    for key in ("curve_forward", "curve_reverse"):
        c = esc[key]
        if c is None or cmd is None:
            continue
        if len(c) != len(cmd):
            problems.append(f"thrusters.esc.{key}: has {len(c)} points but curve_command has "
                            f"{len(cmd)}")
        elif c[0] != 0.0 or c[-1] != 1.0 or np.any(np.diff(c) <= 0.0):
            # Strictly rising so that thrust -> command has one answer.
            problems.append(f"thrusters.esc.{key}: must rise strictly from 0 to 1 (thrust "
                            "fraction at each command)")
    if (esc["deadband_us"] is not None and esc["full_offset_us"] is not None
            and esc["deadband_us"] >= esc["full_offset_us"]):
        problems.append(f"thrusters.esc.deadband_us: {esc['deadband_us']:g} leaves no command "
                        f"range below full_offset_us {esc['full_offset_us']:g}")
    hold = th["hold_thrust"]
    lims = [x for x in (th["max_forward_thrust"], th["max_reverse_thrust"]) if x is not None]
    if hold is not None and lims and hold >= min(lims):
        problems.append(f"thrusters.hold_thrust: {hold:g} N is not below the thrust limits")
    if th["primary_axes"] is not None and not any(th["primary_axes"]):
        problems.append("thrusters.primary_axes: at least one axis must be primary")
# Names of the other coordinates and efforts in results and generated code (q_x, tau_X, ...):
# a joint of the same name would give two columns of one name.
RESERVED_NAMES = frozenset({"x", "y", "z", "phi", "theta", "psi", "k", "m", "n", "valve"})


def _cross_checks(v: dict[str, Any], problems: list[str]) -> None:
    """Checks that involve more than one field."""
    arms = v["arms"]
    names: dict[str, str] = {}
    for arm_name in ("working", "clamping"):
        for i, j in enumerate(arms[arm_name]["joints"]):
            if j["name"] is not None and j["name"].lower() in RESERVED_NAMES:
                problems.append(f"arms.{arm_name}.joints[{i}].name: {j['name']!r} is taken by a "
                                f"vehicle coordinate, force or the valve (reserved, in any case: "
                                f"{' '.join(sorted(RESERVED_NAMES))})")
            # Case-insensitive: the generated C upper-cases names (UVMS_IDX_W1).
            key = j["name"].upper() if j["name"] is not None else None
            if key is None:
                continue
            if key in names:
                problems.append(f"arms.{arm_name}.joints[{i}].name: duplicate joint name "
                                f"{j['name']!r} (also in {names[key]}; names are compared "
                                f"without case)")
            names[key] = f"arms.{arm_name}"
    nc = len(arms["clamping"]["joints"])
    if nc != N_CLAMPING_JOINTS:
        problems.append(f"arms.clamping.joints: the closure (4 clamping equations) needs exactly "
                        f"{N_CLAMPING_JOINTS} clamping joints, got {nc}")
    start = v["start_posture"]
    for key, arm_name in (("working_deg", "working"), ("clamping_deg", "clamping")):
        n = len(arms[arm_name]["joints"])
        if start[key] is not None and len(start[key]) != n:
            problems.append(f"start_posture.{key}: has {len(start[key])} angles but "
                            f"arms.{arm_name} has {n} joints")
    ta = v["task"]
    if ta["valve_turn_deg"] == 0.0:
        problems.append("task.valve_turn_deg: must not be zero (the task turns the valve; the "
                        "sign gives the direction)")
    elif (ta["valve_turn_deg"] is not None and ta["peak_speed"] is not None
          and ta["ramp_time"] is not None):
        reach = ta["peak_speed"] * ta["ramp_time"]
        if reach > abs(math.radians(ta["valve_turn_deg"])):
            problems.append(f"task.ramp_time: at peak_speed the two ramps alone turn the valve "
                            f"{math.degrees(reach):.1f} deg, more than valve_turn_deg "
                            f"{ta['valve_turn_deg']:g}; shorten the ramps")
    _run_size_check(v, problems)
    for arm_name in ("working", "clamping"):
        for i, j in enumerate(arms[arm_name]["joints"]):
            _link_point_checks(f"arms.{arm_name}.joints[{i}]", j, problems)
    nw = len(arms["working"]["joints"])
    for key in ("kp", "kd"):
        gains = v["controller"][key]
        if gains is not None and len(gains) != nw:
            # Gains act on the independent (working) joints, one per joint.
            problems.append(f"controller.{key}: gains are given for {len(gains)} independent "
                            f"joints but arms.working has {nw}")
    _joint_module_checks(v, problems)


def _run_size_check(v: dict[str, Any], problems: list[str]) -> None:
    """The simulated experiment (task.duration at controller.rate_hz) must fit MAX_RUN_PERIODS;
    the problem names the task field that makes it long."""
    ta, rate = v["task"], v["controller"]["rate_hz"]
    if None in (ta["valve_turn_deg"], ta["peak_speed"], ta["ramp_time"], ta["hold_time"], rate):
        return
    parts = {"task.ramp_time": 2.0 * ta["ramp_time"],
             "task.peak_speed": abs(math.radians(ta["valve_turn_deg"])) / ta["peak_speed"]
             - ta["ramp_time"], "task.hold_time": ta["hold_time"]}
    duration = sum(parts.values())
    periods = duration * rate + 1.0
    if not periods <= MAX_RUN_PERIODS:
        field = max(parts, key=lambda k: parts[k])
        problems.append(f"{field}: the valve-turn experiment lasts {duration:.4g} s, "
                        f"{periods:.4g} controller periods at controller.rate_hz {rate:g} Hz, "
                        f"more than the {MAX_RUN_PERIODS} a simulated run holds "
                        f"(MAX_RUN_PERIODS)")


def _link_point_checks(where: str, j: dict[str, Any], problems: list[str]) -> None:
    """The centre of mass and of buoyancy of a link lie in the link: within the sphere of
    radius link_length + link_radius about its joint (tube and module). A point far outside
    (1e308 m) gave a non-finite model; one 100 m away is a typo of the same kind."""
    if None in (j["link_length"], j["link_radius"]):
        return
    reach = j["link_length"] + j["link_radius"]
    for key in ("link_com", "link_center_of_buoyancy"):
        c = j[key]
        if c is not None and float(np.linalg.norm(c)) > reach:
            problems.append(f"{where}.{key}: {float(np.linalg.norm(c)):.4g} m from the joint, "
                            f"outside the link (link_length + link_radius = {reach:.4g} m)")


# Tolerance of the data-sheet consistency k_t * k_n = 1 (SI): maxon rounds both to 3 digits.
MOTOR_CONSTANT_TOLERANCE = 0.02


def _joint_module_checks(v: dict[str, Any], problems: list[str]) -> None:
    """Cross-checks of the joint-module section against itself, the arms and the controller."""
    jm = v["joint_module"]
    arm_of = {j["name"]: arm for arm in BUSES for j in v["arms"][arm]["joints"]}
    seen: dict[str, int] = {}
    nodes: dict[tuple[str, int], int] = {}
    for i, c in enumerate(jm["joints"]):
        where = f"joint_module.joints[{i}]"
        name = c["joint"]
        if name is None:
            continue
        if name not in arm_of:
            problems.append(f"{where}.joint: {show(name)} is not a joint of arms.working or "
                            f"arms.clamping (known: {' '.join(arm_of)})")
        elif name in seen:
            problems.append(f"{where}.joint: {show(name)} has a second calibration entry (first "
                            f"at joint_module.joints[{seen[name]}])")
        else:
            seen[name] = i
            if c["bus"] is not None and c["bus"] != arm_of[name]:
                problems.append(f"{where}.bus: joint {name} belongs to arms.{arm_of[name]}, so "
                                f"its module sits on the {arm_of[name]!r} bus, not {c['bus']!r}")
        key = (c["bus"], c["node_id"])
        if None not in key:
            if key in nodes:
                problems.append(f"{where}.node_id: node {key[1]} on the {key[0]!r} bus is taken "
                                f"by joint_module.joints[{nodes[key]}]")
            nodes.setdefault(key, i)
        _calibration_checks(where, c, jm, v["actuators"]["joint_capacity"], problems)
    missing = [n for n in arm_of if n not in seen]
    if missing:
        problems.append(f"joint_module.joints: no calibration entry for joint(s) "
                        f"{' '.join(missing)} (one entry per arm joint)")
    order = [(BUSES.index(c["bus"]), c["node_id"]) for c in jm["joints"]
             if c["bus"] is not None and c["node_id"] is not None]
    if order != sorted(order):
        problems.append("joint_module.joints: entries must be in node order (working bus "
                        "first, then clamping; node ids rising), as the generated table is")
    mo = jm["motor"]
    if mo["torque_constant"] is not None and mo["speed_constant_rpm_per_volt"] is not None:
        product = mo["torque_constant"] * mo["speed_constant_rpm_per_volt"] * 2 * math.pi / 60
        if abs(product - 1.0) > MOTOR_CONSTANT_TOLERANCE:
            problems.append(f"joint_module.motor.speed_constant_rpm_per_volt: torque constant x "
                            f"speed constant is {product:.3f}, not 1 (SI): one of them is wrong")
    tl, dr = jm["torque_loop"], jm["driver"]
    outer = v["controller"]["rate_hz"]
    rate = tl["rate_hz"]
    if rate is not None and outer is not None:
        ratio = rate / outer
        if ratio < 4.0 or abs(ratio - round(ratio)) > 1e-9:
            problems.append(f"joint_module.torque_loop.rate_hz: {rate:g} Hz must be an integer "
                            f"multiple, at least 4, of controller.rate_hz {outer:g} Hz")
    if rate is not None and dr["pwm_hz"] is not None:
        ratio = dr["pwm_hz"] / rate
        if ratio < 1.0 or abs(ratio - round(ratio)) > 1e-9:
            problems.append(f"joint_module.driver.pwm_hz: {dr['pwm_hz']:g} Hz must be an integer "
                            f"multiple of the torque-loop rate {rate:g} Hz (the torque sample "
                            f"is taken at a fixed point of the PWM period)")
    fr = tl["torque_rate_filter_hz"]
    if None not in (rate, fr) and 2.0 * fr >= rate:
        problems.append(f"joint_module.torque_loop.torque_rate_filter_hz: {fr:g} Hz is not "
                        f"below the torque loop's Nyquist frequency {rate / 2:g} Hz")
    if None not in (rate, tl["cpu_hz"], tl["step_budget_instructions"], tl["max_cpu_share"]):
        share = tl["step_budget_instructions"] / tl["cpu_hz"] * rate
        if share > tl["max_cpu_share"]:
            problems.append(f"joint_module.torque_loop.rate_hz: a step of "
                            f"{tl['step_budget_instructions']} instructions at "
                            f"{tl['cpu_hz'] / 1e6:g} MHz takes {100 * share:.0f} % of the "
                            f"period, more than max_cpu_share {100 * tl['max_cpu_share']:.0f} %")
    ge = jm["gear"]
    if None not in (ge["stiffness"], ge["stiffness_high"]) and (
            ge["stiffness_high"] < ge["stiffness"]):
        problems.append(f"joint_module.gear.stiffness_high: {ge['stiffness_high']:g} is below "
                        f"stiffness {ge['stiffness']:g} (the flexspline stiffens with torque)")


def _calibration_checks(where: str, c: dict[str, Any], jm: dict[str, Any], capacity: float,
                        problems: list[str]) -> None:
    """Limits of one calibration entry against the hardware."""
    ts, dr, ge = jm["torque_sensor"], jm["driver"], jm["gear"]
    fs = dr["duty_full_scale"]
    if None not in (c["duty_limit"], fs) and c["duty_limit"] > fs:
        problems.append(f"{where}.duty_limit: {c['duty_limit']} exceeds the duty full scale "
                        f"{fs}")
    if None not in (c["duty_slew"], c["duty_limit"]) and c["duty_slew"] > c["duty_limit"]:
        problems.append(f"{where}.duty_slew: {c['duty_slew']} counts per period exceeds "
                        f"duty_limit {c['duty_limit']} (no slew limit at all)")
    tl = jm["torque_loop"]
    kdt, fr, rate = c["torque_rate_gain"], tl["torque_rate_filter_hz"], tl["rate_hz"]
    if None not in (kdt, fr, rate, c["torque_gain"], c["duty_slew"]) and 2.0 * fr < rate:
        # One ADC count of change (noise) moves the filtered rate by (1 - a) / T per count in
        # the next period; through k_dt that duty step must stay within the slew limit, or
        # sensor noise alone keeps the duty on its slew limit (a nonlinear loop).
        a = math.exp(-2.0 * math.pi * fr / rate)
        step = kdt * abs(c["torque_gain"]) * (1.0 - a) * rate
        if step > c["duty_slew"]:
            problems.append(f"{where}.torque_rate_gain: one ADC count of sensor change gives "
                            f"{step:.3g} duty counts through the torque-rate term, more than "
                            f"duty_slew {c['duty_slew']}")
    ot = c["over_torque"]
    if ot is not None and capacity is not None and ot <= capacity:
        problems.append(f"{where}.over_torque: {ot:g} N m must exceed the joint capacity "
                        f"{capacity:g} N m (actuators.joint_capacity), or commands trip it")
    if ot is not None and ts["range"] is not None and ot > ts["range"]:
        problems.append(f"{where}.over_torque: {ot:g} N m is beyond the torque sensor's range "
                        f"{ts['range']:g} N m: it could not be measured")
    if ot is not None and ge["repeated_peak_torque"] is not None and (
            ot > ge["repeated_peak_torque"]):
        problems.append(f"{where}.over_torque: {ot:g} N m is above the gear's repeated peak "
                        f"torque {ge['repeated_peak_torque']:g} N m")
    gain, off, bits = c["torque_gain"], c["torque_offset_counts"], ts["adc_bits"]
    if gain is not None and gain == 0.0:
        problems.append(f"{where}.torque_gain: must not be zero")
    elif None not in (gain, off, bits, ot, ts["valid_margin_counts"]):
        lo = off - ot / abs(gain)
        hi = off + ot / abs(gain)
        m = ts["valid_margin_counts"]
        if lo < m or hi > (1 << bits) - 1 - m:
            problems.append(f"{where}.torque_gain: +-over_torque spans ADC counts {lo:.0f}.."
                            f"{hi:.0f}, outside the valid {m}..{(1 << bits) - 1 - m}: the trip "
                            f"would read as a sensor fault (or never be seen)")
    cpr, zero = c["encoder_counts_per_rev"], c["encoder_zero_counts"]
    if None not in (cpr, zero) and zero >= cpr:
        problems.append(f"{where}.encoder_zero_counts: {zero} is not below "
                        f"encoder_counts_per_rev {cpr}")


def _canonical(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return [_canonical(x) for x in obj.tolist()]
    if isinstance(obj, dict):
        return {k: _canonical(obj[k]) for k in sorted(obj)}
    if isinstance(obj, list):
        return [_canonical(x) for x in obj]
    if isinstance(obj, float):
        return float(repr(obj)) if math.isfinite(obj) else str(obj)
    return obj


def flatten_content(content: Any, prefix: str = "") -> dict[str, Any]:
    """{dotted name: value} of canonical content, named as the loader's errors name fields
    (``arms.working.joints[0].link_length``); lists of numbers stay one value."""
    if isinstance(content, dict):
        out: dict[str, Any] = {}
        for k, v in content.items():
            out.update(flatten_content(v, f"{prefix}.{k}" if prefix else k))
        return out
    if isinstance(content, list) and any(isinstance(x, (dict, list)) for x in content):
        out = {}
        for i, v in enumerate(content):
            out.update(flatten_content(v, f"{prefix}[{i}]"))
        return out
    return {prefix: content}


_ABSENT = "<absent>"


def diff_content(old: dict[str, Any], new: dict[str, Any]) -> list[tuple[str, Any, Any]]:
    """(dotted name, old value, new value) of every field that differs between two canonical
    contents (``UVMSParams.content``), in sorted order of the names; a field only on one side
    has ``"<absent>"`` on the other."""
    a, b = flatten_content(old), flatten_content(new)
    names = [*b, *(k for k in a if k not in b)]
    return [(k, a.get(k, _ABSENT), b.get(k, _ABSENT)) for k in names
            if a.get(k, _ABSENT) != b.get(k, _ABSENT)]


def _joint_module(d: dict[str, Any]) -> JointModule:
    rig = d["test_rig"]
    return JointModule(
        motor=JointMotor(**d["motor"]), driver=JointDriver(**d["driver"]),
        gear=JointGear(**d["gear"]), torque_sensor=JointTorqueSensor(**d["torque_sensor"]),
        output_inertia=d["output"]["inertia"],
        test_rig=JointTestRig(inertia=rig["inertia"], stiffness=rig["stiffness"],
                              damping=rig["damping"], true_seal_scale=rig["true_seal_scale"]),
        torque_loop=JointTorqueLoop(**d["torque_loop"]),
        joints=tuple(JointCalibration(**c) for c in d["joints"]))


def parse_params(raw: dict[str, Any], source: str = "<dict>") -> UVMSParams:
    """Validate a parsed TOML document; raises ParameterError listing every problem."""
    problems: list[str] = []
    v = _table("", raw, SCHEMA, problems)
    if not problems:
        _cross_checks(v, problems)
        _thruster_checks(v["thrusters"], problems)
    if problems:
        raise ParameterError(problems, source)
    # Of the validated values, not of the raw TOML: 30 and 30.0, or an axis [0, 0, 2] and
    # [0, 0, 1], give the same model and so the same hash.
    content = _canonical(v)
    digest = hashlib.sha256(json.dumps(content, sort_keys=True,
                                       separators=(",", ":")).encode()).hexdigest()
    ve, va, st, ta, ac, co, di = (v[k] for k in ("vehicle", "valve", "start_posture", "task",
                                                  "actuators", "controller", "disturbance"))
    return UVMSParams(
        thrusters=_thrusters(v["thrusters"]),
        gravity=v["environment"]["gravity"], water_density=v["environment"]["water_density"],
        vehicle=Vehicle(**ve),
        valve=Valve(wheel_radius=va["wheel_diameter"] / 2.0, grip_rpy=_deg(va["grip_rpy_deg"]),
                    coulomb_friction=va["coulomb_friction"],
                    viscous_friction=va["viscous_friction"],
                    friction_smoothing_speed=va["friction_smoothing_speed"],
                    centre=va["centre"]),
        start=StartPosture(vehicle_rpy=_deg(st["vehicle_rpy_deg"]),
                           vehicle_position=st["vehicle_position"],
                           q_w=_deg(st["working_deg"]), q_c=_deg(st["clamping_deg"]),
                           q_v=float(_deg(st["valve_deg"]))),
        task=Task(valve_turn=float(_deg(ta["valve_turn_deg"])), peak_speed=ta["peak_speed"],
                  ramp_time=ta["ramp_time"], hold_time=ta["hold_time"],
                  max_G_v_condition=ta["max_G_v_condition"]),
        actuators=Actuators(**ac),
        controller=Controller(**co),
        disturbance=Disturbance(force=di["force"], direction=float(_deg(di["direction_deg"]))),
        observer=Observer(**v["observer"]),
        working=_arm("working", v["arms"]["working"]),
        clamping=_arm("clamping", v["arms"]["clamping"]),
        joint_module=_joint_module(v["joint_module"]),
        source=source, digest=digest, content=content,
    )


def _thrusters(th: dict[str, Any]) -> Thrusters:
    esc = th["esc"]
    return Thrusters(
        max_forward_thrust=th["max_forward_thrust"], max_reverse_thrust=th["max_reverse_thrust"],
        tilt_limit=float(_deg(th["tilt_limit_deg"])),
        tilt_rate_limit=float(_deg(th["tilt_rate_limit_deg_s"])), hold_thrust=th["hold_thrust"],
        flip_hysteresis=float(_deg(th["flip_hysteresis_deg"])), primary_axes=th["primary_axes"],
        esc=EscMapping(**esc), servo_full_offset_us=th["servo"]["full_offset_us"],
        units=tuple(ThrusterUnit(**u) for u in th["units"]))


def load_params(path: str | Path | None = None) -> UVMSParams:
    """Read and validate a parameter file (default: params/default.toml)."""
    p = Path(path) if path is not None else DEFAULT_PARAMS_PATH
    try:
        text_ = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParameterError(["file not found"], str(p)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError([f"cannot read file ({exc})"], str(p)) from None
    if len(text_) > MAX_FILE_CHARS:
        raise ParameterError([f"{len(text_)} characters, more than a parameter file has "
                              f"({MAX_FILE_CHARS}, MAX_FILE_CHARS)"], str(p))
    try:
        raw = tomllib.loads(text_)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError([f"not valid TOML: {exc}"], str(p)) from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise ParameterError([f"{_deepest_field(text_)}: arrays or inline tables nested too "
                              "deep to parse"], str(p)) from None
    return parse_params(raw, str(p))


# The default file has 25 000 characters; 1 M is a generated or wrong file, not parameters.
MAX_FILE_CHARS = 1_000_000


def _deepest_field(text_: str) -> str:
    """Dotted key of the line whose brackets nest deepest (after the last table header above
    it): where a file too deep for tomllib goes wrong. Strings and comments are not parsed,
    so this is a pointer for the message, not a TOML parser."""
    table, best, best_depth = "", "<file>", -1
    for line in text_.splitlines():
        head = re.match(r"\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$", line)
        if head:
            table = head.group(1)
            continue
        m = re.match(r"\s*([A-Za-z0-9_.\"'-]+)\s*=", line)
        depth = max((line[:i + 1].count("[") + line[:i + 1].count("{")
                     - line[:i + 1].count("]") - line[:i + 1].count("}")
                     for i in range(0, len(line), max(1, len(line) // 64))), default=0)
        if m and depth > best_depth:
            key = m.group(1).strip("\"'")
            best, best_depth = (f"{table}.{key}" if table else key), depth
    return best
