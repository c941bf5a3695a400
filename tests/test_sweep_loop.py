"""The compiled study loop (validation/sweep_loop.py) against the Python closed loop
(validation/closed_loop.py), and the parametric plant against models built from changed
parameter files.

Tolerances: the compiled loop runs the same operations in the same order as CasADi's virtual
machine (no FMA contraction); measured, it reproduces the Python loop bit for bit, with the
file's parameters and with changed ones. The tolerances leave room for another compiler or
CasADi folding the theta entries in another order: 1e-10 N m on the efforts (which are ~1 N m;
a wrong theta entry moves them by 1e-3 or more) and 1e-11 rad on the configuration over
1.5 s.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from modeling import build_model, load_params
from modeling.assembly import start_configuration
from modeling.model import nominal_friction
from modeling.parametric import build_parametric_plant, theta_values
from modeling.params import parse_params
from validation.closed_loop import ClosedLoop, ClosedLoopCase
from validation.sweep_loop import StudyLoop

ROOT = Path(__file__).resolve().parents[1]
DURATION = 1.5
TAU_TOL = 1e-10
Q_TOL = 1e-11


def changed_params() -> object:
    """Every kind of dynamic parameter moved away from the file's value."""
    raw = tomllib.loads((ROOT / "params/default.toml").read_text())
    raw = copy.deepcopy(raw)
    raw["environment"]["water_density"] = 1025.0
    v = raw["vehicle"]
    v["mass"] = 36.0
    v["center_of_gravity"] = [0.01, -0.005, 0.004]
    v["inertia"] = [[0.9, 0.02, 0.0], [0.02, 1.3, 0.01], [0.0, 0.01, 1.5]]
    v["displaced_volume"] = 0.0355
    v["added_mass"] = [12.0, 9.0, 30.0, 0.35, 0.2, 0.3]
    v["linear_damping"] = [20.0, 3.0, 30.0, 0.5, 1.5, 0.4]
    v["quadratic_damping"] = [100.0, 300.0, 250.0, 2.5, 1.0, 3.0]
    j = raw["arms"]["working"]["joints"][1]
    j["link_mass"] = 2.6
    j["link_com"] = [0.05, 0.004, -0.003]
    j["link_drag_coefficient"] = 1.6
    j["link_added_mass_coefficient"] = 0.7
    j["link_radius"] = 0.06
    c = raw["arms"]["clamping"]["joints"][0]
    c["link_displaced_volume"] = 0.0025
    c["link_center_of_buoyancy"] = [0.2, 0.01, 0.0]
    raw["valve"]["viscous_friction"] = 3.5  # the Coulomb part sets the RK4 substeps: kept
    return parse_params(raw, "changed")


@pytest.fixture(scope="module")
def nominal():
    return build_model(load_params(ROOT / "params/default.toml"))


@pytest.fixture(scope="module")
def compiled(nominal, tmp_path_factory):
    import os
    os.environ["UVMS_CACHE_DIR"] = str(tmp_path_factory.mktemp("cache"))
    try:
        return StudyLoop.build(nominal, duration=DURATION)
    finally:
        del os.environ["UVMS_CACHE_DIR"]


def test_parametric_plant_equals_rebuilt_models(nominal):
    """theta of a changed file gives the forward dynamics of the model built from that file."""
    changed = changed_params()
    ref = build_model(changed, check=False)
    pp = build_parametric_plant(nominal.params)
    rng = np.random.default_rng(3)
    q = start_configuration(nominal)
    for model, th in ((nominal, theta_values(nominal.params)), (ref, theta_values(changed))):
        for _ in range(4):
            qd, tau, fd = rng.normal(size=3) * 0.2, rng.normal(size=12), rng.normal(size=6) * 5
            fr = nominal_friction(model.params)
            want, want_qdot = model.eval("constrained_forward_dynamics", q, qd, tau, fd, fr)
            got, got_qdot = (np.array(x).ravel() for x in pp.forward(q, qd, tau, fd, fr, th))
            assert np.max(np.abs(got - want)) <= 1e-12 * max(1.0, np.max(np.abs(want)))
            assert np.max(np.abs(got_qdot - want_qdot)) <= 1e-14
            assert np.allclose(np.array(pp.M_hat(q, th)), model.eval("M_hat", q), rtol=1e-13,
                               atol=1e-15)
    # A changed theta does change the dynamics (the comparison above can fail).
    qd, tau = np.array([0.1, -0.2, 0.1]), np.linspace(-1.0, 1.0, 12)
    fr = nominal_friction(nominal.params)
    a = np.array(pp.forward(q, qd, tau, np.zeros(6), fr, theta_values(changed))[0])
    b = nominal.eval("constrained_forward_dynamics", q, qd, tau, np.zeros(6), fr)[0]
    assert np.max(np.abs(a.ravel() - b)) > 1e-3


def _compare(run, ref) -> None:
    assert run.tau.shape == ref.tau_r.shape
    assert np.max(np.abs(run.tau - ref.tau_r)) <= TAU_TOL
    assert np.max(np.abs(run.q - ref.q_all)) <= Q_TOL
    assert np.max(np.abs(run.q_d - ref.q_all_d)) <= Q_TOL
    assert np.max(np.abs(run.residual - ref.residual)) <= 1e-13


def test_compiled_loop_reproduces_python_loop(nominal, compiled):
    p = nominal.params
    fr = nominal_friction(p)
    run = compiled.run(theta_values(p), "non-cooperative", np.zeros(6), np.zeros(6), fr,
                       p.controller.kp, p.controller.kd, p.weights)
    ref = ClosedLoop(nominal).run(ClosedLoopCase("nc", mode="non-cooperative",
                                                 duration=DURATION))
    _compare(run, ref)
    assert np.max(np.abs(run.tau[:, :6])) == 0.0  # the vehicle's thrust is off


def test_compiled_loop_with_changed_parameters_and_disturbance(nominal, compiled):
    """Runtime theta, friction, disturbance and gains against the Python loop of a model built
    from the changed file."""
    changed = changed_params()
    ref_model = build_model(changed)
    assert ClosedLoop(ref_model).substeps == compiled.substeps
    f = np.array([12.0, -9.0, 0.0, 0.0, 0.0, 0.0])
    kp, kd = np.array([250.0, 320.0, 280.0]), np.array([18.0, 22.0, 15.0])
    ref = ClosedLoop(ref_model).run(ClosedLoopCase(
        "vc", mode="vehicle-compensation", disturbance=f, compensate=True, kp=kp, kd=kd,
        duration=DURATION))
    run = compiled.run(theta_values(changed), "vehicle-compensation", f, f,
                       nominal_friction(changed), kp, kd, changed.weights)
    _compare(run, ref)
    # The nominal theta gives another run: the comparison above sees the parameters.
    other = compiled.run(theta_values(nominal.params), "vehicle-compensation", f, f,
                         nominal_friction(changed), kp, kd, changed.weights)
    assert np.max(np.abs(other.tau - ref.tau_r)) > 1e-3


def scaled_params() -> object:
    """Dynamic parameters moved the way a study's scale factors move them: every entry that
    is 0 in the file (products of inertia, CG and CB off the axes, ...) stays 0."""
    raw = copy.deepcopy(tomllib.loads((ROOT / "params/default.toml").read_text()))
    v = raw["vehicle"]
    v["mass"] = 33.0
    v["inertia"] = (1.2 * np.array(v["inertia"])).tolist()
    v["added_mass"] = (1.3 * np.array(v["added_mass"])).tolist()
    v["linear_damping"] = (0.7 * np.array(v["linear_damping"])).tolist()
    v["quadratic_damping"] = (1.5 * np.array(v["quadratic_damping"])).tolist()
    v["center_of_buoyancy"][2] = -0.03
    for j in raw["arms"]["working"]["joints"] + raw["arms"]["clamping"]["joints"]:
        j["link_mass"] *= 1.1
        j["link_displaced_volume"] *= 0.98
    raw["arms"]["working"]["joints"][2]["link_drag_coefficient"] = 1.5
    raw["valve"]["viscous_friction"] = 3.0
    return parse_params(raw, "scaled")


def test_loop_with_the_files_zeros_compiled_in(nominal, tmp_path, monkeypatch):
    """The study's loop compiles the theta entries that are 0 in the file as 0 (and merges
    common subexpressions): against the Python loop of the nominal model and of a model built
    from a file with scaled dynamics, at the same tolerances; a theta that is not 0 there
    (a CG off the axis) is refused, not run on wrong dynamics."""
    monkeypatch.setenv("UVMS_CACHE_DIR", str(tmp_path))
    zeros = np.flatnonzero(theta_values(nominal.params) == 0)
    assert len(zeros) > 50  # products of inertia, first moments off the axes, ...
    loop = StudyLoop.build(nominal, duration=DURATION, zeros=zeros)
    scaled = scaled_params()
    ref_model = build_model(scaled)
    assert ClosedLoop(ref_model).substeps == loop.substeps
    assert loop.accepts(theta_values(scaled))
    ref = ClosedLoop(ref_model).run(ClosedLoopCase("c", mode="cooperative",
                                                   duration=DURATION))
    run = loop.run(theta_values(scaled), "cooperative", np.zeros(6), np.zeros(6),
                   nominal_friction(scaled), scaled.controller.kp, scaled.controller.kd,
                   scaled.weights)
    _compare(run, ref)
    p = nominal.params
    ref = ClosedLoop(nominal).run(ClosedLoopCase("nc", mode="non-cooperative",
                                                 duration=DURATION))
    run = loop.run(theta_values(p), "non-cooperative", np.zeros(6), np.zeros(6),
                   nominal_friction(p), p.controller.kp, p.controller.kd, p.weights)
    _compare(run, ref)
    changed = theta_values(changed_params())  # CG, products of inertia: not 0
    assert not loop.accepts(changed)
    with pytest.raises(ValueError, match="not 0 where this loop has compiled it as 0"):
        loop.run(changed, "cooperative", np.zeros(6), np.zeros(6), nominal_friction(p),
                 p.controller.kp, p.controller.kd, p.weights)
