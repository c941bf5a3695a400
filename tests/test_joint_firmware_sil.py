"""The joint module's software-in-the-loop library (firmware/joint/include/joint/joint_sil.h,
firmware/tools/joint_sil.py) and the imposed-motion plant it runs on
(modeling.joint_module.discrete_imposed_motion_plant)."""

from __future__ import annotations

import numpy as np
import pytest

from firmware.tools import build as fb
from firmware.tools import joint_sil as js
from modeling import joint_module as jmod
from modeling.params import load_params

T_OUTER = 1.0 / 500.0
ERR_COMMAND_TIMEOUT = 1


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def library():
    fb.build("host")
    return js.default_library()


def _simulate(A, B, C, x0, u_seq):
    x, ys = x0.copy(), []
    for u in u_seq:
        ys.append(C @ x)
        x = A @ x + B @ u
    return np.array(ys)


def _duties(n: int) -> np.ndarray:
    k = np.arange(n)
    return 40.0 * np.sin(2 * np.pi * k / 400.0) + 15.0 * (k % 97 < 40)


def test_imposed_motion_at_rest_is_the_locked_plant(params):
    """Limit 1: with the output held (w_o = 0, q_o = 0) the imposed-motion plant is the locked
    plant of the design, state for state."""
    jm = params.joint_module
    imp, lock = jmod.discrete_imposed_motion_plant(jm), jmod.discrete_plant(jm, "locked")
    keep = [imp.states.index(s) for s in lock.states]
    np.testing.assert_allclose(imp.A[np.ix_(keep, keep)], lock.A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(imp.B[keep, 0], lock.B[:, 0], rtol=1e-12, atol=1e-12)
    d = _duties(3000)
    y_imp = _simulate(imp.A, imp.B, imp.C[:1], np.zeros(imp.A.shape[0]),
                      np.column_stack([d, np.zeros_like(d)]))
    y_lock = _simulate(lock.A, lock.B, lock.C[:1], np.zeros(lock.A.shape[0]), d[:, None])
    np.testing.assert_allclose(y_imp, y_lock, rtol=0, atol=1e-10)


def test_imposed_motion_is_the_limit_of_an_infinite_output_inertia(params):
    """Limit 2: the load plant with an output inertia of 1e9 kg m^2 (no spring, no damper,
    no seal), started turning at 0.3 rad/s with the module, keeps turning at that rate whatever
    the module does (its torque changes the rate by < 1e-9 rad/s in 0.3 s); the imposed-motion
    plant with w_o = 0.3 rad/s gives the same sensed torque within 1e-6 N m."""
    jm = params.joint_module
    v0 = 0.3
    imp = jmod.discrete_imposed_motion_plant(jm)
    big = jmod.discrete_plant(jm, "load", 1e9, (0.0, 0.0))
    d = _duties(3000)
    x_big = np.zeros(big.A.shape[0])
    for name in ("w_m", "w_f", "w_o"):
        x_big[big.states.index(name)] = v0
    x_imp = np.zeros(imp.A.shape[0])
    for name in ("w_m", "w_f"):
        x_imp[imp.states.index(name)] = v0
    u_big = np.column_stack([d, np.zeros((d.size, 2))])
    y_big = _simulate(big.A, big.B, big.C[:1], x_big, u_big)
    y_imp = _simulate(imp.A, imp.B, imp.C[:1], x_imp, np.column_stack([d, np.full(d.size, v0)]))
    assert np.abs(y_big).max() > 1.0  # the duties do make torque
    np.testing.assert_allclose(y_imp, y_big, rtol=0, atol=1e-6)


def _run(sil: js.JointModuleSIL, angles, rates, torque: float | None):
    out = []
    for q, w in zip(angles, rates, strict=True):
        if torque is not None:
            sil.torque(torque)
        out.append(sil.period(q, w))
    return out


def test_held_output_matches_the_locked_run_of_the_bare_core(params, library):
    """The module in the SIL with its output held is the bare core on the locked plant
    (firmware.tools.joint_sil.rig_run): the same firmware, the same plant (limit 1), the
    commands through the bus; per outer period the mean delivered torque agrees within 1.5
    ADC counts (where a reading falls on a rounding boundary, the two paths' last float bits
    can round it differently: one count, 9.8 mN m, which through the torque-rate term is a
    7-count duty doublet, so the two loops' dither around the last count can differ by up to
    1.3 counts in a 20-period mean, measured; without that term the bound was one count), and
    reaches 2 N m within 2 %."""
    sil = js.JointModuleSIL(0, params, noise=False, library=library)
    sil.enable()
    n = 1000  # 2 s
    res = _run(sil, np.zeros(n), np.zeros(n), 2.0)
    ref = js.rig_run(np.full(n * 20, 2.0), params, locked=True, library=library)
    ref_mean = ref.output_torque.reshape(n, 20).mean(axis=1)
    sil_t = np.array([r.torque_nm for r in res])
    assert res[-1].state == js.STATE_ENABLED and res[-1].errors == 0
    one_count = abs(params.joint_module.joints[0].torque_gain)
    np.testing.assert_allclose(sil_t, ref_mean, rtol=0, atol=1.5 * one_count)
    # Outside the dither of the last count (the first 0.5 s: the transient) one count holds.
    np.testing.assert_allclose(sil_t[:250], ref_mean[:250], rtol=0, atol=one_count)
    assert sil_t[-1] == pytest.approx(2.0, rel=0.02)


def test_moving_output_sees_the_true_seal_minus_its_estimate(params, library):
    """Output turning at 0.2 rad/s imposed, command 0 N m: with compensation the torque on the
    link is the estimate's error, -(Tc_true - Tc + (b_true - b) w) = -0.129 N m for W1; without,
    the whole true seal, -1.19 N m (both within 0.03 N m, the rate filter's quantisation
    ripple at 2^17 counts/rev)."""
    _, tc_true, b_true = jmod.true_seal(params, "W1")
    cal = params.joint_module.calibration("W1")
    w = 0.2
    n = 1500  # 3 s: the rig-free loop settles; the angle runs 0.6 rad
    got = {}
    for comp in (True, False):
        sil = js.JointModuleSIL(0, params, friction_compensation=comp, noise=False,
                                library=library)
        sil.enable()
        q = w * T_OUTER * np.arange(n)
        res = _run(sil, q, np.full(n, w), 0.0)
        got[comp] = np.mean([r.torque_nm for r in res[-250:]])
        assert res[-1].errors == 0
        assert res[-1].feedback_rate_rad_s == pytest.approx(w, abs=0.02)
        # The feedback carries the angle of the period's last torque-loop period.
        assert res[-1].feedback_angle_rad == pytest.approx(q[-1] + 0.95 * w * T_OUTER, abs=1e-4)
    expect_on = -((tc_true - cal.dahl_tc) + (b_true - cal.viscous_b) * w)
    expect_off = -(tc_true + b_true * w)
    assert got[True] == pytest.approx(expect_on, abs=0.03)
    assert got[False] == pytest.approx(expect_off, abs=0.03)


def test_feedback_every_period_timeout_and_invalid_frames(params, library):
    """One JointFeedback per outer period, a heartbeat every 100 ms; a corrupted frame is
    counted and dropped; without commands the timeout latches after 5 periods and the duty is
    0 from the period after."""
    sil = js.JointModuleSIL("W2", params, library=library)
    sil.enable()
    res = _run(sil, np.zeros(100), np.zeros(100), 1.0)
    ids = [i for r in res for i, _ in r.frames]
    assert ids.count(0x032) == 100  # JointFeedback2
    assert ids.count(0x072) == 2    # JointHeartbeat2, every 100 ms
    assert all(r.feedback_flags & 1 for r in res[1:])  # enabled
    sil.receive(0x022, bytes([0x00, 0x05, 0xE8, 0x03]))  # CRC byte wrong
    sil.receive(0x7F0, b"\x00\x00")
    res = _run(sil, np.zeros(8), np.zeros(8), None)
    c = sil.rx_counters()
    assert c["bad_crc"] == 1 and c["unknown_id"] == 1
    errors = [r.errors for r in res]
    first = errors.index(ERR_COMMAND_TIMEOUT)
    # The last command came at the start of the period before these: 5 outer periods (100
    # torque-loop periods) later, at the start of the 5th period here, the timeout latches.
    assert first == 4
    assert all(r.duty == 0 for r in res[first + 1:])
    assert res[-1].state == js.STATE_FAULT and res[-1].feedback_flags & 2
    sil.clear()
    res = _run(sil, np.zeros(2), np.zeros(2), None)
    assert res[-1].errors == 0 and res[-1].state == js.STATE_DISABLED


def test_bad_arguments_are_refused(params, library):
    with pytest.raises(ValueError):
        js.JointModuleSIL(6, params, library=library)
    sil = js.JointModuleSIL(0, params, library=library)
    with pytest.raises(ValueError):
        sil.torque(float("nan"))  # no frame for a non-finite torque
    with pytest.raises(ValueError):
        sil.hash_word(8, b"\0\0\0\0")
