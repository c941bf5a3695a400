"""Model-level properties: assembly, passivity of the constrained dynamics, structure of the
constrained terms, a non-planar layout, and the `uvms model` command."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from modeling import ModelOptions, build_model, load_params
from modeling.assembly import assemble, start_configuration, task_path
from modeling.params import DEFAULT_PARAMS_PATH, parse_params
from modeling.plant import simulate

# Energy tolerance of the passivity checks, relative to the initial kinetic energy (the
# potential energy has an arbitrary offset, so it is not a fair denominator).
ENERGY_TOLERANCE = 1e-6
NO_FRICTION = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def model(params):
    return build_model(params)


@pytest.fixture(scope="module")
def lossless(params):
    return build_model(params, ModelOptions(damping=False), check=False)


def tilted_params():
    """A non-planar variant: tilted W2 axis, tilted clamp mount and a rolled, pitched vehicle,
    so gravity and buoyancy do work along the motion."""
    raw = tomllib.loads(DEFAULT_PARAMS_PATH.read_text())
    raw = copy.deepcopy(raw)
    raw["arms"]["working"]["joints"][1]["axis"] = [0.0, 0.35, 1.0]
    raw["arms"]["working"]["joints"][2]["origin_rpy_deg"] = [10.0, 0.0, 0.0]
    raw["arms"]["clamping"]["mount_rpy_deg"] = [0.0, 8.0, 0.0]
    raw["start_posture"]["vehicle_rpy_deg"] = [6.0, -4.0, 10.0]
    return parse_params(raw, "<tilted>")


def _kinetic(model, q, qd):
    z = model.eval("F", q) @ qd
    return np.asarray(model.eval("energy", q[: model.layout.n_r], z)[0]).item()


def test_start_configuration_closes_the_loop(model, params):
    q0 = start_configuration(model)
    assert np.max(np.abs(model.eval("closure", q0))) < 1e-13
    assert q0[model.layout.i_v] == pytest.approx(params.start.q_v, abs=1e-15)
    np.testing.assert_allclose(q0[model.layout.q_w], params.start.q_w, atol=1e-15)


def test_assembly_recovers_a_perturbed_configuration(model):
    path = task_path(model)
    rng = np.random.default_rng(3)
    for q in path.q_all[::10]:
        guess = q + rng.normal(scale=0.02, size=q.size)
        guess[model.layout.independent] = q[model.layout.independent]
        back = assemble(model, q[model.layout.independent], guess)
        np.testing.assert_allclose(back, q, atol=1e-10)


def test_task_path_turns_the_valve_by_the_requested_angle(model, params):
    path = task_path(model)
    assert path.q_v[-1] - path.q_v[0] == pytest.approx(params.task.valve_turn, abs=1e-9)
    assert np.all(np.diff(path.q_v) > 0)  # counter-clockwise, monotone


def test_constrained_terms_structure(model):
    rng = np.random.default_rng(5)
    path = task_path(model)
    for q in path.q_all[::15]:
        M_hat = model.eval("M_hat", q)
        assert np.array_equal(M_hat, M_hat.T)  # exactly: the lower triangle is a copy
        assert np.linalg.eigvalsh(M_hat)[0] > 0
        F = model.eval("F", q)
        M = model.eval("mass_matrix", q[: model.layout.n_r])
        np.testing.assert_allclose(M_hat, F.T @ M @ F, rtol=1e-12, atol=1e-12)
        # At rest n_hat is the projected restoring force.
        g = model.eval("restoring", q[: model.layout.n_r])
        np.testing.assert_allclose(model.eval("n_hat", q, np.zeros(3)), F.T @ g, atol=1e-12)
        # The forward dynamics solve M_hat qdd = F^T tau + J_b^T f_d - J_f^T tau_v - n_hat.
        qd, tau, fd = rng.normal(size=3) * 0.1, rng.normal(size=12), rng.normal(size=6)
        fr = np.array([0.3, 0.5, 0.002])
        qdd, _ = model.eval("constrained_forward_dynamics", q, qd, tau, fd, fr)
        tau_v = model.eval("valve_friction", model.eval("J_f", q) @ qd, fr)
        rhs = (F.T @ tau + model.eval("J_b", q).T @ fd
               - np.atleast_2d(model.eval("J_f", q)).T.ravel() * float(tau_v)
               - model.eval("n_hat", q, qd))
        np.testing.assert_allclose(M_hat @ qdd, rhs, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("variant", ["default", "tilted"])
def test_energy_is_conserved_without_dissipation(lossless, variant):
    """Passivity, lossless case: no damping or drag, no friction, no actuation; 10 s."""
    if variant == "default":
        model, horizon = lossless, 10.0
    else:
        # Gravity drives the tilted variant towards a singular posture after ~3 s, so it is
        # checked over 2 s (cond(G_v) stays below 70).
        model = build_model(tilted_params(), ModelOptions(damping=False), check=False)
        horizon = 2.0
    q0 = start_configuration(model)
    qd0 = np.array([0.05, -0.05, 0.1])
    traj = simulate(model, q0, qd0, horizon, friction=NO_FRICTION, samples=201)
    E = traj.energy(model)
    K0 = _kinetic(model, q0, qd0)
    drift = np.max(np.abs(E - E[0])) / K0
    print(f"\n[{variant}] energy drift over {horizon:g} s: {drift:.2e} of the initial "
          f"kinetic energy {K0:.4g} J; max closure residual before projection "
          f"{traj.residual_before_projection.max():.2e}")
    assert drift < ENERGY_TOLERANCE
    moved = np.ptp(traj.q_all[:, model.layout.independent], axis=0)
    assert np.all(moved > 0.02), "the test must exercise real motion"
    if variant == "tilted":
        pot = [np.asarray(model.eval("energy", q[:12], z)[1]).item()
               for q, z in zip(traj.q_all, traj.zeta(model), strict=True)]
        assert np.ptp(pot) > 10 * ENERGY_TOLERANCE * K0, "gravity must do work in this variant"


def test_energy_never_increases_with_dissipation(model):
    q0 = start_configuration(model)
    qd0 = np.array([0.05, -0.05, 0.1])
    traj = simulate(model, q0, qd0, 10.0, samples=201)
    E = traj.energy(model)
    K0 = _kinetic(model, q0, qd0)
    rise = np.max(np.diff(E)) / K0
    print(f"\nlargest energy rise between samples with damping on: {rise:.2e} of K0; "
          f"energy lost: {(E[0] - E[-1]) / K0:.3f} K0")
    assert rise < 1e-9
    assert E[-1] < E[0] - 0.5 * K0  # damping and friction really dissipate


def test_hydrodynamic_switches_change_only_their_terms(params, model):
    dry = build_model(params, ModelOptions(added_mass=False, damping=False, buoyancy=False),
                      check=False)
    q = start_configuration(model)[:12]
    z = np.linspace(-0.2, 0.2, 12)
    np.testing.assert_allclose(dry.eval("added_mass_matrix", q), 0.0)
    np.testing.assert_allclose(dry.eval("damping", q, z), 0.0)
    np.testing.assert_allclose(dry.eval("buoyancy", q), 0.0)
    np.testing.assert_allclose(dry.eval("mass_matrix_rigid", q), model.eval("mass_matrix_rigid", q))
    assert np.abs(model.eval("added_mass_matrix", q)).max() > 1.0
    assert np.abs(model.eval("damping", q, z)).max() > 1.0


def test_uvms_model_command_prints_summary():
    proc = subprocess.run([sys.executable, "-m", "uvms.cli", "model", "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["dof"] == 3
    assert s["independent"] == ["W1", "W2", "W3"]
    assert s["active"] == ["x", "y", "z", "phi", "theta", "psi", "W1", "W2", "W3",
                           "C1", "C2", "C3"]
    assert s["all_joints"][-1] == "valve" and len(s["all_joints"]) == 13
    assert 1.0 <= s["g_v_condition_min"] <= s["g_v_condition_max"] <= 100.0
    for name in ("closure", "constraint_jacobian", "G_u", "G_v", "Lambda", "Gamma", "J_f",
                 "J_b", "mass_matrix", "M_hat", "n_hat", "constrained_forward_dynamics"):
        assert s["op_counts"][name] > 0
    text = subprocess.run([sys.executable, "-m", "uvms.cli", "model"], capture_output=True,
                          text=True, timeout=300)
    assert text.returncode == 0
    assert "cond(G_v) along the valve task" in text.stdout


@pytest.mark.parametrize("axis", [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0],
                                  [0.0, 0.35, 1.0], [0.3, -0.5, 0.8]])
def test_axis_angle_is_the_rotation_about_the_axis(axis):
    import casadi as ca
    from scipy.spatial.transform import Rotation

    from modeling import spatial as sp

    k = np.asarray(axis) / np.linalg.norm(axis)
    q = ca.SX.sym("q")
    f = ca.Function("R", [q], [sp.axis_angle(k, q)])
    for angle in (-2.9, -0.4, 0.0, 0.7, 3.1):
        expected = Rotation.from_rotvec(k * angle).as_matrix()
        assert np.abs(np.array(f(angle)) - expected).max() < 1e-15


def test_constant_frames_are_exact_where_they_should_be():
    from modeling import spatial as sp

    R = sp.constant_rpy_matrix(np.array([np.pi, 0.0, np.pi / 2]))
    assert set(np.unique(R)) <= {-1.0, 0.0, 1.0}  # no 1e-16 entries left to multiply
    assert np.abs(R @ R.T - np.eye(3)).max() == 0.0
    generic = sp.constant_rpy_matrix(np.array([0.3, -0.2, 1.1]))
    c1, s1 = np.cos(0.3), np.sin(0.3)
    assert np.abs(generic[2, 1:] - np.cos(-0.2) * np.array([s1, c1])).max() < 1e-15
    assert np.abs(generic @ generic.T - np.eye(3)).max() < 1e-15


def test_combined_mass_matrix_and_bias_equal_the_split_terms(model):
    """mass_matrix and bias_forces (what the constrained dynamics uses) are assembled with
    M_RB + M_A and gravity + buoyancy summed per body; the split Functions, which the
    Pinocchio and hydrodynamics tests check one by one, must add up to them."""
    rng = np.random.default_rng(7)
    n_r = model.layout.n_r
    worst_m = worst_b = 0.0
    for _ in range(25):
        q_r = rng.uniform(-1.0, 1.0, n_r)
        zeta = rng.uniform(-0.5, 0.5, n_r)
        M = model.eval("mass_matrix", q_r)
        M_split = model.eval("mass_matrix_rigid", q_r) + model.eval("added_mass_matrix", q_r)
        b = model.eval("bias_forces", q_r, zeta)
        b_split = (model.eval("coriolis_rigid", q_r, zeta) + model.eval("coriolis_added", q_r, zeta)
                   + model.eval("damping", q_r, zeta) + model.eval("restoring", q_r))
        worst_m = max(worst_m, np.abs(M - M_split).max() / np.abs(M_split).max())
        worst_b = max(worst_b, np.abs(b - b_split).max() / np.abs(b_split).max())
    assert worst_m < 1e-13 and worst_b < 1e-13, (worst_m, worst_b)


@pytest.mark.parametrize("bad", [[2.0, 2.0, 0.0], [2.0, 2.0, -1e-3], [-1.0, 2.0, 2e-3],
                                 [2.0, -0.5, 2e-3], [2.0, 2.0, np.nan], [2.0, 2.0]])
def test_runtime_valve_friction_outside_its_domain_is_an_error(model, bad):
    q0 = model.scene.start_q_all
    args = (q0, np.zeros(3), np.zeros(model.layout.n_r), np.zeros(6), bad)
    with pytest.raises(ValueError, match="valve_friction"):
        model.eval("constrained_forward_dynamics", *args)
    with pytest.raises(ValueError, match="friction"):
        simulate(model, q0, np.zeros(3), 0.01, friction=bad)
    ok = model.eval("constrained_forward_dynamics", *args[:4], [2.0, 2.0, 2e-3])
    assert np.isfinite(ok[0]).all()
