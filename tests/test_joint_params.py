"""The [joint_module] section: the default is complete and consistent; malformed tables are
refused with one line naming the field."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from modeling.params import DEFAULT_PARAMS_PATH, ParameterError, load_params

DEFAULT_TEXT = DEFAULT_PARAMS_PATH.read_text()


def _sub(pattern: str, repl: str):
    def edit(text: str) -> str:
        new, n = re.subn(pattern, repl, text, count=1, flags=re.MULTILINE)
        assert n == 1, f"pattern {pattern!r} not found in the default file"
        return new
    return edit


MALFORMED = [
    ("unknown-joint", _sub(r'^joint = "W2"', 'joint = "W9"'), "joint_module.joints[1].joint",
     "not a joint of arms.working or arms.clamping"),
    ("missing-joint", _sub(r'^joint = "W2"', 'joint = "W1"'), "joint_module.joints[1].joint",
     "second calibration entry"),
    ("missing-entry-reported", _sub(r'^joint = "W2"', 'joint = "W1"'), "joint_module.joints",
     "no calibration entry for joint(s) W2"),
    ("wrong-bus", _sub(r'^bus = "working"\nnode_id = 2', 'bus = "clamping"\nnode_id = 2'),
     "joint_module.joints[1].bus", "belongs to arms.working"),
    ("bad-bus-name", _sub(r'^bus = "working"', 'bus = "left"'), "joint_module.joints[0].bus",
     "must be one of"),
    ("duplicate-node", _sub(r"^node_id = 2 ", "node_id = 1 "), "joint_module.joints[1].node_id",
     "is taken"),
    ("node-order", _sub(r"^node_id = 1 ", "node_id = 4 "), "joint_module.joints",
     "node order"),
    ("direction", _sub(r"^encoder_direction = 1", "encoder_direction = 2"),
     "joint_module.joints[0].encoder_direction", "must be one of"),
    ("duty-limit", _sub(r"^duty_limit = 512", "duty_limit = 5000"),
     "joint_module.joints[0].duty_limit", "exceeds the duty full scale"),
    ("slew", _sub(r"^duty_slew = 64", "duty_slew = 600"), "joint_module.joints[0].duty_slew",
     "exceeds duty_limit"),
    ("over-torque-below-capacity", _sub(r"^over_torque = 15.0", "over_torque = 9.0"),
     "joint_module.joints[0].over_torque", "must exceed the joint capacity"),
    ("over-torque-above-sensor", _sub(r"^over_torque = 15.0", "over_torque = 25.0"),
     "joint_module.joints[0].over_torque", "beyond the torque sensor's range"),
    ("adc-span", _sub(r"^torque_gain = 0.009790", "torque_gain = 0.004"),
     "joint_module.joints[0].torque_gain", "outside the valid"),
    ("zero-gain", _sub(r"^torque_gain = 0.009790", "torque_gain = 0.0"),
     "joint_module.joints[0].torque_gain", "must not be zero"),
    ("encoder-zero", _sub(r"^encoder_zero_counts = 40211", "encoder_zero_counts = 200000"),
     "joint_module.joints[0].encoder_zero_counts", "not below"),
    ("rate-not-multiple", _sub(r"^rate_hz = 10000.0", "rate_hz = 1700.0"),
     "joint_module.torque_loop.rate_hz", "integer multiple, at least 4"),
    ("pwm-not-multiple", _sub(r"^pwm_hz = 20000.0", "pwm_hz = 25000.0"),
     "joint_module.driver.pwm_hz", "integer multiple of the torque-loop rate"),
    ("cpu-budget", _sub(r"^rate_hz = 10000.0", "rate_hz = 40000.0"),
     "joint_module.torque_loop.rate_hz", "more than max_cpu_share"),
    ("motor-constants", _sub(r"^speed_constant_rpm_per_volt = 182.0",
                             "speed_constant_rpm_per_volt = 150.0"),
     "joint_module.motor.speed_constant_rpm_per_volt", "not 1 (SI)"),
    ("stiffness-order", _sub(r"^stiffness_high = 1.6e4", "stiffness_high = 0.5e4"),
     "joint_module.gear.stiffness_high", "below stiffness"),
    ("negative-resistance", _sub(r"^terminal_resistance = 0.288", "terminal_resistance = -0.288"),
     "joint_module.motor.terminal_resistance", "must be positive"),
    ("torque-rate-negative", _sub(r"^torque_rate_gain = 0.15", "torque_rate_gain = -0.15"),
     "joint_module.joints[0].torque_rate_gain", "must not be negative"),
    ("torque-rate-missing", _sub(r"^torque_rate_gain = 0.15 .*\n", ""),
     "joint_module.joints[0].torque_rate_gain", "missing"),
    ("torque-rate-noise-beyond-slew", _sub(r"^torque_rate_gain = 0.15", "torque_rate_gain = 2.0"),
     "joint_module.joints[0].torque_rate_gain", "more than duty_slew"),
    ("torque-rate-filter-nyquist", _sub(r"^torque_rate_filter_hz = 1000.0",
                                        "torque_rate_filter_hz = 5000.0"),
     "joint_module.torque_loop.torque_rate_filter_hz", "Nyquist"),
    ("unknown-key", _sub(r"^dahl_tc = 0.84 ", "dahl_tcc = 0.84 "),
     "joint_module.joints[0].dahl_tcc", "unknown key"),
]


@pytest.mark.parametrize(("edit", "field", "words"), [m[1:] for m in MALFORMED],
                         ids=[m[0] for m in MALFORMED])
def test_malformed_joint_module_is_refused(tmp_path: Path, edit, field, words):
    path = tmp_path / "params.toml"
    path.write_text(edit(DEFAULT_TEXT))
    with pytest.raises(ParameterError) as info:
        load_params(path)
    problems = info.value.problems
    hit = [p for p in problems if p.startswith(field) and words in p]
    assert hit, f"no problem names {field!r} with {words!r}: {problems}"
    assert all("\n" not in p for p in problems)


def test_every_arm_joint_has_exactly_one_calibration_in_node_order():
    p = load_params()
    arm = [j.name for j in (*p.working.joints, *p.clamping.joints)]
    cal = [c.joint for c in p.joint_module.joints]
    assert sorted(cal) == sorted(arm) and len(set(cal)) == len(cal)
    assert [c.bus for c in p.joint_module.joints] == ["working"] * 3 + ["clamping"] * 3
    assert [c.node_id for c in p.joint_module.joints] == [1, 2, 3, 1, 2, 3]


def test_torque_loop_rate_leaves_room_for_the_step_budget():
    p = load_params()
    tl = p.joint_module.torque_loop
    assert tl.rate_hz >= 4 * p.controller.rate_hz
    # 4000 Cortex-M4F instructions at 168 MHz in at most half of the period.
    assert tl.step_budget_instructions / tl.cpu_hz <= 0.5 / tl.rate_hz


def test_calibration_change_changes_the_digest(tmp_path: Path):
    path = tmp_path / "params.toml"
    path.write_text(_sub(r"^dahl_tc = 0.84 ", "dahl_tc = 0.85 ")(DEFAULT_TEXT))
    assert load_params(path).digest != load_params().digest
