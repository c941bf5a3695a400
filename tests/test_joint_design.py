"""Torque-loop design (validation/joint_design.py): the gains in the parameter file (PI and
torque-rate term) are the designed ones and hold the stated margins; the margin and bandwidth
routines agree with python-control; the outer-loop crossover is the closed form for uniform
gains; the issue's 5x outer-crossover rule is not met (strict xfail, with the figures)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from modeling.params import load_params
from validation import joint_design as jd


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def cases(params):
    return jd.design_cases(params)


def _evaluate(params, cases, cal):
    return jd.evaluate(cases, cal.pi_kp, cal.pi_ki, cal.torque_rate_gain,
                       params.joint_module.torque_loop.torque_rate_filter_hz)


def test_file_gains_hold_the_margins_and_bandwidth(params, cases):
    for cal in params.joint_module.joints:
        assert cal.torque_rate_gain > 0.0
        res = _evaluate(params, cases, cal)
        nominal = res[0]
        assert nominal.margins.phase_margin_deg >= jd.MIN_PHASE_MARGIN_DEG, cal.joint
        assert nominal.margins.gain_margin_db >= jd.MIN_GAIN_MARGIN_DB, cal.joint
        assert nominal.bandwidth_hz >= jd.MIN_BANDWIDTH_HZ, cal.joint
        for r in res:
            assert r.spectral_radius < 1.0, r.name
            assert r.margins.phase_margin_deg >= jd.VARIANT_MIN_PHASE_MARGIN_DEG, r.name
            assert r.margins.gain_margin_db >= jd.VARIANT_MIN_GAIN_MARGIN_DB, r.name
            assert r.bandwidth_hz >= jd.MIN_BANDWIDTH_HZ, r.name  # the design's own rule


def test_coupled_outputs_stay_stable_with_the_file_gains(params):
    cal = params.joint_module.joints[0]
    for r in _evaluate(params, jd.coupled_cases(params, (0.064, 30.0)), cal):
        assert r.spectral_radius < 1.0, r.name


def test_closed_loop_matrices_match_python_control_with_the_torque_rate_term(params, cases):
    """The closed loop [plant, I, r, y_prev] against python-control's interconnection of the
    plant, the PI on the error and the filtered backward difference on the measurement: the
    same step response (1e-9 N m)."""
    import control as ct

    cal = params.joint_module.joints[0]
    fr = params.joint_module.torque_loop.torque_rate_filter_hz
    plant = cases[0].plant
    T = plant.T
    Acl, Bcl = jd.closed_loop_matrices(plant, cal.pi_kp, cal.pi_ki, cal.torque_rate_gain, fr)
    Ccl = np.zeros((1, Acl.shape[0]))
    Ccl[0, :plant.A.shape[0]] = plant.C[0]
    n = 3000
    ours = ct.forced_response(ct.ss(Acl, Bcl, Ccl, 0, dt=T), T=np.arange(n) * T,
                              U=np.ones(n)).outputs
    P = ct.ss(plant.A, plant.B[:, :1], plant.C[:1], plant.D[:1, :1], dt=T, inputs=["u"],
              outputs=["y"])
    kp, kiT = cal.pi_kp, cal.pi_ki * T
    pi = ct.tf2io(ct.tf([kp + kiT, -kp], [1.0, -1.0], T), inputs=["e"], outputs=["u_pi"])
    a = math.exp(-2 * math.pi * fr * T)
    k = cal.torque_rate_gain * (1 - a) / T
    rate = ct.tf2io(ct.tf([k, -k], [1.0, -a], T), inputs=["y"], outputs=["u_d"])
    err = ct.summing_junction(inputs=["r", "-y"], output="e", dt=T)
    tot = ct.summing_junction(inputs=["u_pi", "-u_d"], output="u", dt=T)
    loop = ct.interconnect([P, pi, rate, err, tot], inplist=["r"], outlist=["y"], dt=T)
    theirs = ct.forced_response(loop, T=np.arange(n) * T, U=np.ones(n)).outputs
    assert np.max(np.abs(np.ravel(ours) - np.ravel(theirs))) <= 1e-9


@pytest.mark.slow
def test_design_gives_the_gains_in_the_file(params):
    """Both steps of the design (PI alone, then the torque-rate term with the coupled
    requirement) give exactly the file's kp, ki and torque_rate_gain."""
    d = jd.design(params, with_kd=False)
    assert {(c.pi_kp, c.pi_ki, c.torque_rate_gain) for c in params.joint_module.joints} == {
        (d.kp, d.ki, d.kdt)}
    assert d.pi_only == (24.0, 100.0)
    assert all(ok for text, ok in d.requirements() if "5 x" not in text)


@pytest.mark.xfail(strict=True, reason="issue 11's 'torque bandwidth >= 5 x the outer PD "
                   "crossover' is not met: 39.9 Hz against 5 x 49.7 Hz (K_D 20 on the 0.064 kg "
                   "m^2 light mode); lowering K_P/K_D to reach it destabilises the coupled loop "
                   "(docs/joint.md)")
def test_torque_bandwidth_is_five_times_the_outer_crossover(params, cases):
    cal = params.joint_module.joints[0]
    bw = _evaluate(params, cases, cal)[0].bandwidth_hz
    outer = jd.outer_loop(params)
    print(f"torque bandwidth {bw:.1f} Hz, outer crossover {outer.max_crossover_hz:.1f} Hz, "
          f"ratio {bw / outer.max_crossover_hz:.2f}")
    assert bw >= jd.OUTER_BANDWIDTH_RATIO * outer.max_crossover_hz


def test_margins_and_bandwidth_agree_with_python_control(params, cases):
    """PI alone (the torque-rate term's closed loop is checked above)."""
    import control as ct

    cal = params.joint_module.joints[0]
    plant = cases[0].plant
    w = jd.frequencies(plant.T, 6000)
    L = jd.pi_response(cal.pi_kp, cal.pi_ki, plant.T, w) * jd.discrete_response(
        *jd.duty_to_sensed(plant), plant.T, w)
    m = jd.margins(L, w)
    P = ct.ss(plant.A, plant.B[:, :1], plant.C[:1], plant.D[:1, :1], dt=plant.T)
    pi = ct.ss([[1.0]], [[cal.pi_ki * plant.T]], [[1.0]], [[cal.pi_kp + cal.pi_ki * plant.T]],
               dt=plant.T)
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(P * pi)
    assert m.phase_margin_deg == pytest.approx(pm, abs=0.2)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(gm), abs=0.1)
    assert m.crossover_hz == pytest.approx(wgc / (2 * np.pi), rel=0.01)
    assert m.phase_crossover_hz == pytest.approx(wpc / (2 * np.pi), rel=0.01)
    bw, _ = jd.bandwidth_hz(L, w)
    cl = jd.control_closed_loop(plant, cal.pi_kp, cal.pi_ki)
    mag = abs(complex(np.asarray(cl(np.exp(1j * 2 * np.pi * bw * plant.T)))[0, 0]))
    assert mag == pytest.approx(1 / math.sqrt(2), rel=0.01)


def test_outer_crossover_is_the_closed_form_for_uniform_gains():
    """For K_P = kp I, K_D = kd I the crossover of the lightest mode m solves
    m^2 w^4 = kd^2 w^2 + kp^2."""
    M = np.diag([0.0641, 1.07, 30.3])
    kp, kd = 300.0, 20.0
    m = 0.0641
    w = math.sqrt((kd**2 + math.sqrt(kd**4 + 4 * m**2 * kp**2)) / (2 * m**2))
    got = jd.pd_crossover_hz(M, np.full(3, kp), np.full(3, kd))
    assert got == pytest.approx(w / (2 * np.pi), rel=1e-9)
    rot = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    assert jd.pd_crossover_hz(rot @ M @ rot.T, np.full(3, kp), np.full(3, kd)) == (
        pytest.approx(got, rel=1e-9))
