"""Linear analysis of the closed loop (validation/linear_analysis.py): the paper's Lyapunov
argument checked numerically along the task, the sampled-data limits it does not cover, and
the linearisation checked against finite differences and the nonlinear closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from modeling import ModelOptions, build_model, load_params
from modeling.assembly import assemble
from validation.linear_analysis import (
    FRICTION_CASES,
    ClosedLoopLinearisation,
    analyse_task,
    friction_vector,
    kd_limit,
    kd_sweep,
    perturbation_check,
    task_points,
)


@pytest.fixture(scope="module")
def model():
    return build_model(load_params())


@pytest.fixture(scope="module")
def lin(model):
    return ClosedLoopLinearisation(model)


@pytest.fixture(scope="module")
def points(model):
    return task_points(model, 7)


@pytest.fixture(scope="module")
def lossless():
    """No hydrodynamic damping (and, below, no valve friction): only M_hat and the PD."""
    m = build_model(load_params(), ModelOptions(damping=False), check=False)
    return ClosedLoopLinearisation(m)


@pytest.mark.parametrize("friction", ["stick", "slide"])
def test_default_gains_stable_along_the_task(lin, points, friction):
    ta = analyse_task(lin, points, friction=friction)
    assert len(ta.points) == 7
    for p in ta.points:
        assert p.equilibrium_residual < 1e-9, p.q_v_deg  # at rest with e = 0 is an equilibrium
        assert np.all(p.poles_c.real < 0), (p.q_v_deg, p.poles_c)
        assert p.spectral_radius < 1, (p.q_v_deg, p.poles_d)
        # The discrete margin is the continuous one seen through the hold: ln(rho)/T is
        # close to the slowest continuous decay for these well-sampled gains.
        assert p.discrete_rate == pytest.approx(p.margin, rel=0.03, abs=1e-3)
    assert ta.stable


def test_stick_margin_is_the_valve_friction_creep(lin, points):
    """Friction linearised at rest is a damper of T_c/w + c_v on the valve; against the P
    spring seen at the valve, 1 / (J_f K_P^-1 J_f^T), it gives a first-order creep pole that
    is the slowest one in the second half of the task (where the valve is easiest to move)."""
    ta = analyse_task(lin, points, friction="stick")
    late = [p for p in ta.points if p.q_v_deg >= 90.0 - 1e-9]
    assert len(late) == 4
    for p in late:
        assert p.margin == pytest.approx(p.creep_rate_estimate, rel=0.02), p.q_v_deg
    assert np.isnan(analyse_task(lin, points[:1], friction="off").points[0]
                    .creep_rate_estimate)


def test_eigenvalues_do_not_depend_on_mode_or_weights(lin, points):
    """F^T (F^T)^#_W = I: the weights and the mode move torque, not the closed-loop poles."""
    kp, kd = lin.model.params.controller.kp, lin.model.params.controller.kd
    q = points[3]
    ref = np.sort_complex(lin.analyse(q, kp, kd, "slide").poles_c)
    for mode in ("non-cooperative", "vehicle-compensation"):
        other = np.sort_complex(lin.analyse(q, kp, kd, "slide", mode=mode).poles_c)
        np.testing.assert_allclose(other, ref, rtol=1e-9, atol=1e-9)
    flat = np.sort_complex(lin.analyse(q, kp, kd, "slide", weights=np.ones(12)).poles_c)
    np.testing.assert_allclose(flat, ref, rtol=1e-9, atol=1e-9)


def test_jacobians_match_finite_differences_on_the_manifold(lin, points):
    """The CasADi closed-loop A (dq_all/dq_u = Lambda) against central differences of the
    nonlinear closed-loop acceleration with the dependent joints re-assembled."""
    m = lin.model
    p, lay = m.params, m.layout
    fr = friction_vector(m, "slide")
    q0 = points[2]
    plant, ctrl, _ = lin.systems(q0, p.controller.kp, p.controller.kd, fr)
    A = np.asarray(plant.A) + np.asarray(plant.B[:, :12]) @ np.asarray(ctrl.D)
    law = lin.ctrl["cooperative_controller"]
    fwd = m["constrained_forward_dynamics"]

    def acc(dq: np.ndarray, qd: np.ndarray) -> np.ndarray:
        q = assemble(m, q0[lay.independent] + dq, q0)
        tau, _ = law(q, qd, q0, np.zeros(3), np.zeros(6), p.controller.kp, p.controller.kd,
                     p.weights, 0.0)
        return np.asarray(fwd(q, qd, tau, np.zeros(6), fr)[0]).ravel()

    h = 1e-6
    fd = np.empty((3, 6))
    for i in range(6):
        e = np.zeros(6)
        e[i] = h
        fd[:, i] = (acc(e[:3], e[3:]) - acc(-e[:3], -e[3:])) / (2 * h)
    np.testing.assert_allclose(A[3:], fd, rtol=1e-5, atol=1e-5 * np.max(np.abs(fd)))


def test_kd_zero_without_losses_is_marginal_and_the_hold_destabilises_it(lossless, points):
    """Lossless plant, no friction, K_D = 0: M_hat q_ddot = -K_P q has purely imaginary
    eigenvalues (margin 0: the analysis does not call this stable). The zero-order hold adds
    lag: with K_P = k I each mode of M_hat decouples and, sampled, has
    |z| = sqrt(1 + k T^2 / (2 m)), so the lightest mode m = lambda_min(M_hat) grows."""
    m = lossless.model
    k = 300.0
    q = points[0]
    pa = lossless.analyse(q, np.full(3, k), np.zeros(3), "off")
    assert abs(pa.margin) < 1e-9 * np.max(np.abs(pa.poles_c))
    assert pa.spectral_radius > 1
    lam_min = float(np.min(pa.m_hat_eigenvalues))
    T = 1.0 / m.params.controller.rate_hz
    assert pa.spectral_radius == pytest.approx(np.sqrt(1 + k * T**2 / (2 * lam_min)), rel=1e-9)


def test_sampled_stability_window_without_losses(lossless, points):
    """Same decoupled lossless loop with K_D = d I: 1 + tr + det = 4 - 2 d T / m and
    det = 1 - d T / m + k T^2 / (2 m), so the sampled loop is stable exactly for
    k T / 2 < d < 2 lambda_min(M_hat) / T. The bisection of kd_limit must find that edge."""
    m = lossless.model
    k = 300.0
    T = 1.0 / m.params.controller.rate_hz
    q = points[0]
    lam_min = float(np.min(np.linalg.eigvalsh(m.eval("M_hat", q))))
    hi, lo = 2 * lam_min / T, k * T / 2

    def rho(d: float) -> float:
        return lossless.analyse(q, np.full(3, k), np.full(3, d), "off").spectral_radius

    assert rho(0.99 * hi) < 1 < rho(1.01 * hi)
    assert rho(1.01 * lo) < 1 < rho(0.99 * lo)
    limit = kd_limit(lossless, q[None, :], "off", kp=np.full(3, k), tol=1e-3)
    assert limit == pytest.approx(hi, rel=1e-3)


def test_large_kd_destabilises_the_sampled_loop(lin, points):
    """With damping and the sliding valve, raising K_D only damps the continuous loop more,
    but the 500 Hz hold fails at the light mode of M_hat (predicted by 2 lambda_min / T)."""
    sweep = kd_sweep(lin, points, "slide", kd_values=(5.0, 20.0, 40.0, 60.0, 80.0))
    assert np.all(np.diff(sweep.margin) < 0)  # continuous margin grows with K_D
    assert np.all(sweep.margin < 0)
    assert sweep.spectral_radius[-1] > 1  # K_D = 80 is unstable at 500 Hz
    assert np.all(sweep.spectral_radius[:-1] < 1)
    assert sweep.kd_limit == pytest.approx(sweep.kd_limit_estimate, rel=0.05)
    default = float(np.max(lin.model.params.controller.kd))
    assert default < sweep.kd_limit


def test_linearisation_predicts_the_nonlinear_closed_loop(lin, points):
    """Release the nonlinear loop (500 Hz ZOH controller, RK4 plant, projection) from a small
    perturbation and compare with the discrete linear model. Sliding friction: the mismatch
    is the nonlinearity, so it shrinks in proportion to the perturbation. Stick: the tanh is
    linear only for |q_v_dot| << w = 2 mrad/s, so the perturbation is tiny; its stiff mode
    (about -1e3 1/s) needs more RK4 substeps than the simulator's two for 1e-5."""
    q = points[3]
    big = perturbation_check(lin, q, "slide", 1e-4, duration=1.0)
    small = perturbation_check(lin, q, "slide", 1e-5, duration=1.0)
    assert big.relative_error < 1e-3
    assert small.relative_error < 0.2 * big.relative_error
    assert big.decay_nonlinear == pytest.approx(big.decay_linear, rel=1e-3)
    stick = perturbation_check(lin, q, "stick", 1e-7, duration=1.0, substeps=8)
    assert stick.relative_error < 1e-5
    assert stick.decay_nonlinear == pytest.approx(stick.decay_linear, rel=1e-4)


def test_unknown_friction_case(model):
    assert set(FRICTION_CASES) == {"stick", "slide", "off"}
    with pytest.raises(ValueError, match="unknown friction case"):
        friction_vector(model, "sticky")
