"""The outer loop coupled with the joint modules (validation/coupled_analysis.py,
validation/coupled_simulation.py; docs/joint.md "Coupling with the outer loop").

The coupled model reduces to the ideal-torque loop of validation/linear_analysis.py with ideal
joints and to joint_design's load condition for one module on an inertia; the margins are the
closed form for a sampled PD on an inertia and agree with python-control; the output impedance
is the back-EMF damper without the PI; the PI-only design is unstable while the valve slides,
the parameter file's (torque-rate term, K_D unchanged) is stable in every case and meets the
stated margins in every nominal case; the nonlinear simulation follows the lifted linear
model."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.optimize import brentq

from modeling import joint_module as jmod
from modeling.model import build_model
from modeling.params import load_params
from validation import coupled_analysis as ca
from validation import joint_design as jd
from validation.linear_analysis import ClosedLoopLinearisation, friction_vector, task_points

T_OUT = 0.002  # the default 500 Hz outer loop


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def model(params):
    return build_model(params, check=False)


@pytest.fixture(scope="module")
def lin(model):
    return ClosedLoopLinearisation(model)


@pytest.fixture(scope="module")
def arms(model, lin):
    """Start, middle and end of the task (45, 90, 135 deg), both valve cases, cooperative."""
    return ca.arm_points(model, 3, lin=lin)


def _inertia(m: float) -> ca.ArmPoint:
    """One joint driving a free inertia m (n_r = 1: the joint is the only actuator)."""
    return ca.ArmPoint(np.zeros((1, 1)), np.zeros((1, 1)), np.array([[1.0 / m]]),
                       np.array([[1.0]]), (0,), ("W1",), np.array([[1.0]]), np.array([[m]]))


def test_ideal_joints_give_the_reference_loop(params, model, lin, arms):
    """Lifting the ideal arm over the 20 torque-loop periods is the 500 Hz zero-order hold of
    linear_analysis, and its closed loop has the same poles (1e-9)."""
    kp, kd = params.controller.kp, params.controller.kd
    steps = round(params.joint_module.torque_loop.rate_hz / params.controller.rate_hz)
    gain = np.hstack([np.diag(kp), np.diag(kd)])
    for arm, q in zip(arms, np.repeat(task_points(model, 3), 2, axis=0), strict=True):
        fs = ca.ideal_fast_system(arm, params.joint_module.torque_loop.period)
        As, Bs = ca.lift(fs, steps)
        mine = np.linalg.eigvals(As - Bs @ arm.distribution @ gain)
        ref = ct.poles(lin.closed_loop(q, kp, kd, friction_vector(model, arm.valve), dt=T_OUT))
        assert np.allclose(np.sort_complex(mine), np.sort_complex(np.asarray(ref)),
                           rtol=0, atol=1e-9), arm.valve


def test_one_module_on_an_inertia_is_joint_designs_load_case(params):
    """A module on a free inertia, outer loop open: the eigenvalues are joint_design's closed
    loop (PI + torque-rate term, written separately) of the sympy 'load' plant (output axis +
    load = the inertia), plus the firmware's rate-filter and encoder-delay states (1e-12)."""
    jm = params.joint_module
    m = 0.2
    fw = ca.JointFirmware.from_params(params, seal_feedforward=False)
    for case in ("stick", "slide"):
        seals = ca.seal_model(params, ["W1"], case)
        fs = ca.fast_system(_inertia(m), jm, seals, fw)
        plant = jmod.discrete_plant(jm, "load", m - jm.output_inertia, seals.true[0])
        assert fw.torque_derivative > 0.0
        Acl, _ = jd.closed_loop_matrices(plant, fw.pi_kp, fw.pi_ki, fw.torque_derivative,
                                         fw.torque_derivative_filter_hz)
        T = jm.torque_loop.period
        extra = [math.exp(-2 * math.pi * fw.velocity_filter_hz * T), 0.0]
        ref = np.concatenate([np.linalg.eigvals(Acl), extra])
        assert np.allclose(np.sort_complex(np.linalg.eigvals(fs.A)), np.sort_complex(ref),
                           rtol=0, atol=1e-12), case


def test_margins_of_a_sampled_pd_on_an_inertia_by_hand():
    """L(z) = [K_P T^2 (z + 1) / 2 + K_D T (z - 1)] / (m (z - 1)^2): the crossover solved
    with brentq, the gain margin at z = -1 is 2 m / (K_D T) (the K_D limit)."""
    m, kp, kd = 0.064, 300.0, 20.0
    fs = ca.ideal_fast_system(_inertia(m), 1e-4)
    As, Bs = ca.lift(fs, 20)
    w = ca.frequencies(T_OUT, 4000)
    L = ca.loop_response(As, Bs, 2, np.array([[kp, kd]]), np.array([[1.0]]), T_OUT, w)[:, 0, 0]
    got = ca.siso_margins(L, w)

    def hand(wv: float) -> complex:
        z = np.exp(1j * wv * T_OUT)
        return (kp * T_OUT**2 * (z + 1) / 2 + kd * T_OUT * (z - 1)) / (m * (z - 1) ** 2)

    wc = brentq(lambda x: abs(hand(x)) - 1.0, 1.0, 0.999 * math.pi / T_OUT)
    pm = 180.0 - abs(math.degrees(np.angle(hand(wc))))
    assert got.phase_margin_deg == pytest.approx(pm, abs=0.01)
    assert got.crossover_hz == pytest.approx(wc / (2 * math.pi), rel=1e-3)
    assert got.gain_margin_db == pytest.approx(20 * math.log10(2 * m / (kd * T_OUT)), abs=1e-6)
    # python-control on the same loop.
    sysL = ct.ss(As, Bs, np.array([[kp, kd]]), 0, dt=T_OUT)
    assert got.phase_margin_deg == pytest.approx(ct.stability_margins(sysL)[1], abs=0.01)
    dm, dgm, dpm = ct.disk_margins(sysL, w)
    assert got.disk_margin == pytest.approx(dm, rel=1e-9)
    assert got.disk_gain_margin_db == pytest.approx(dgm, rel=1e-9)
    assert got.disk_phase_margin_deg == pytest.approx(dpm, rel=1e-9)


def test_output_impedance_is_the_back_emf_damper(params):
    """Without the PI the module resists output motion with N^2 k_t^2 / R + N^2 b_m + b_seal
    (1e-3 relative at 0.01 Hz); the PI's integrator removes all but the viscous seal residue
    b_true - b_hat that the feed-forward leaves (0.01 Hz, 5 %)."""
    jm = params.joint_module
    _, _, b_true = jmod.true_seal(params, "W1")
    b_hat = jm.calibration("W1").viscous_b
    open_loop = ca.JointFirmware(0.0, 0.0, seal_feedforward=False)
    Z = ca.output_impedance(params, open_loop, np.array([0.01]))[0]
    damper = (jm.gear.ratio**2 * jm.motor.torque_constant**2 / jm.motor.terminal_resistance
              + jm.gear.ratio**2 * jm.motor.viscous_friction + b_true)
    assert Z.real == pytest.approx(damper, rel=1e-3)
    # With the PI, at a frequency well below ki/kp (3.6 rad/s = 0.57 Hz):
    Z = ca.output_impedance(params, ca.JointFirmware.from_params(params), np.array([1e-4]))[0]
    assert Z.real == pytest.approx(b_true - b_hat, rel=0.05)


def test_pi_only_design_is_unstable_while_the_valve_slides(params, arms):
    """The finding: with K_P 300, K_D 20 and the PI 24/100 alone the loop at the start of the
    task diverges when valve and seals slide, at the light mode against the joint stiffness
    (50-60 Hz); it is stable with the valve sticking."""
    fw = ca.JointFirmware.from_params(params, **dict(ca.PI_ONLY))
    nominal = ca.hardware_variants(params.joint_module, nominal_only=True)
    start = [a for a in arms if a.q_v_deg == pytest.approx(45.0)]
    cases = ca.lifted_cases(params, start, fw, nominal, ("slide",))
    res = ca.analyse(params, cases, params.controller.kp, params.controller.kd, fw, 1500)
    by_valve = {r.valve: r for r in res.results}
    assert by_valve["slide"].spectral_radius > 1.0
    assert 50.0 <= by_valve["slide"].least_damped_hz <= 60.0
    assert by_valve["slide"].least_damping_ratio < 0.0
    assert by_valve["stick"].spectral_radius < 1.0


@pytest.fixture(scope="module")
def all_arms(model, lin):
    """The 7 task points of the full analysis, both valve cases, both controller modes."""
    return ca.arm_points(model, 7, ca.VALVE_CASES, ca.MODES, lin=lin)


def test_file_design_meets_the_requirement_in_every_nominal_case(params, all_arms):
    """The parameter file's firmware (PI + torque-rate term) with the file's outer gains
    (K_P 300, K_D 20, unchanged): every one of the 56 nominal cases (7 points x valve x seal
    x mode) stable, every mode's phase margin >= 45 deg or the ideal loop's own, gain margin
    >= 6 dB."""
    fw = ca.JointFirmware.from_params(params)
    assert fw.torque_derivative > 0.0
    nominal = ca.hardware_variants(params.joint_module, nominal_only=True)
    res = ca.coupled_margins(params, firmware=fw, arms=all_arms, variants=nominal)
    assert len(res.results) == 56
    assert res.unstable_count == 0
    assert res.requirement_failures() == []
    assert res.worst("gain_margin_db")[0] >= ca.MIN_GAIN_MARGIN_DB
    for ll in ca.locked_loops(params.joint_module, fw):
        assert ll.bandwidth_hz >= jd.MIN_BANDWIDTH_HZ, ll.variant
        assert ll.margins.phase_margin_deg >= jd.VARIANT_MIN_PHASE_MARGIN_DEG, ll.variant


def test_file_design_is_stable_on_every_hardware_variant(params, arms):
    """Start, middle and end of the task, every variant: stable. On the soft gear (0.7 x K1)
    the gain margin of the light mode is 5.2-5.4 dB, below the 6 dB that the nominal cases
    meet (docs/joint.md states it); every other margin holds."""
    fw = ca.JointFirmware.from_params(params)
    res = ca.coupled_margins(params, firmware=fw, arms=arms, n_freq=1500)
    assert res.unstable_count == 0
    fails = res.requirement_failures()
    assert all(ca.WORST_VARIANT.split(",")[0] in f and "mode 0 gain margin" in f for f in fails)
    assert res.worst("gain_margin_db")[0] >= 5.0


def test_analysis_models_the_images_back_emf_default(params):
    """The coupled analysis's firmware is the image's: beta from joint_core.h."""
    import re
    from pathlib import Path

    header = (Path(__file__).resolve().parent.parent / "firmware" / "joint" / "include" / "joint"
              / "joint_core.h").read_text()
    m = re.search(r"#define JOINT_BACK_EMF_FEEDFORWARD_DEFAULT ([0-9.]+)f", header)
    assert m
    assert ca.JointFirmware.from_params(params).back_emf_feedforward == float(m.group(1))


def test_command_delay_takes_phase_at_the_crossover():
    """A command acting d torque-loop periods late costs about w_c d T_f of phase on the
    sampled PD of the hand case (within 1 deg); d = 0 is the plain lift."""
    m, kp, kd, Tf = 0.064, 300.0, 20.0, 1e-4
    fs = ca.ideal_fast_system(_inertia(m), Tf)
    w = ca.frequencies(T_OUT, 3000)
    gain = np.array([[kp, kd]])

    def margins(delay: int) -> ca.LoopMargins:
        As, Bs = ca.lift(fs, 20, delay)
        return ca.siso_margins(ca.loop_response(As, Bs, 2, gain, np.array([[1.0]]), T_OUT, w)
                               [:, 0, 0], w)

    m0, m5 = margins(0), margins(5)
    lag = math.degrees(2 * math.pi * m0.crossover_hz * 5 * Tf)
    assert m0.phase_margin_deg - m5.phase_margin_deg == pytest.approx(lag, abs=1.0)
    with pytest.raises(ValueError):
        ca.lift(fs, 20, 20)


@pytest.mark.slow
def test_nonlinear_simulation_follows_the_lifted_linear_model(params, model, lin):
    """The time-domain loop (RK4 of the CasADi constrained dynamics with the module states,
    firmware in numpy) released from a 1e-7 rad perturbation at 90 deg with the valve and the
    seals sticking (linear options: no quantisation, noise or limits; Dahl as its slope)
    matches the lifted linear model within 1e-3 of the motion over 40 ms."""
    from validation import coupled_simulation as cs

    fw = ca.JointFirmware.from_params(params)
    q_star = task_points(model, 3)[1]
    kp, kd = params.controller.kp, params.controller.kd
    r = cs.CoupledClosedLoop(model).run(kp, kd, fw, 0.04, cs.LINEAR_OPTIONS, hold_at=q_star,
                                        perturbation=1e-7)
    x_nl = np.hstack([r.q_all[:, 6:9] - q_star[6:9], r.q_u_dot])
    arm = ca.arm_points(model, 3, valve_cases=("stick",), lin=lin)[1]
    case = ca.lifted_cases(params, [arm], fw, ca.hardware_variants(params.joint_module, True),
                           ("stick",))[0]
    gain = np.hstack([np.diag(kp), np.diag(kd)])
    n_state = case.As.shape[0]
    Cx = np.zeros((6, n_state))
    Cx[:, :6] = np.eye(6)
    Phi = case.As - case.Bs @ arm.distribution @ gain @ Cx
    # Released from rest: no twist (q_m = q_f = q_o), the encoder's previous angle there.
    X = np.zeros(n_state)
    X[:3] = 1e-7
    nj, ni, nfw = 6, 5, 6
    for j in range(nj):
        o = 6 + ni * j
        X[o + 1] = X[o + 3] = arm.joint_rows[j].sum() * 1e-7
        X[6 + ni * nj + nfw * j + 3] = arm.joint_rows[j].sum() * 1e-7
    x_lin = [X[:6].copy()]
    for _ in range(len(r.t) - 1):
        X = Phi @ X
        x_lin.append(X[:6].copy())
    x_lin = np.array(x_lin)
    assert np.max(np.abs(x_nl - x_lin)) <= 1e-3 * np.max(np.abs(x_lin))


def test_loop_response_methods_agree(params, arms):
    """The analysis's method ("auto": eigen-decomposition, checked) equals a direct solve of
    (zI - As) x = Bs at every frequency of a coupled case (1e-6 relative). The Schur
    back-substitution, the fallback, is within 1e-4 there (measured 4.3e-5 at 0.01 Hz with the
    torque-rate term's dead-beat states: As has a condition number ~1e43), and it handles the
    defective sampled double integrator that the eigen-decomposition gets wrong."""
    fw = ca.JointFirmware.from_params(params)
    case = ca.lifted_cases(params, arms[:1], fw, ca.hardware_variants(params.joint_module, True),
                           ("slide",))[0]
    gain = np.hstack([np.diag(params.controller.kp), np.diag(params.controller.kd)])
    w = ca.frequencies(T_OUT, 400)
    z = np.exp(1j * w * T_OUT)
    right = case.Bs @ case.arm.distribution
    x = np.linalg.solve(z[:, None, None] * np.eye(case.As.shape[0])[None] - case.As[None],
                        right[None])
    direct = gain @ x[:, :case.n_arm, :]
    La = ca.loop_response(case.As, case.Bs, case.n_arm, gain, case.arm.distribution, T_OUT, w)
    Ls = ca.loop_response(case.As, case.Bs, case.n_arm, gain, case.arm.distribution, T_OUT, w,
                          "schur")
    assert np.max(np.abs(La - direct)) <= 1e-6 * np.max(np.abs(direct))
    assert np.max(np.abs(Ls - direct)) <= 1e-4 * np.max(np.abs(direct))
    fs = ca.ideal_fast_system(_inertia(0.064), 1e-4)
    As, Bs = ca.lift(fs, 20)
    k = np.array([[300.0, 20.0]])
    exact = ca.loop_response(As, Bs, 2, k, np.array([[1.0]]), T_OUT, w, "schur")
    auto = ca.loop_response(As, Bs, 2, k, np.array([[1.0]]), T_OUT, w)
    assert np.max(np.abs(auto - exact)) <= 1e-6 * np.max(np.abs(exact))
    with pytest.raises(ValueError):
        ca.loop_response(As, Bs, 2, k, np.array([[1.0]]), T_OUT, w, "lu")
