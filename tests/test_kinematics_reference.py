"""Verification rung 1 (DESIGN.md 4): CasADi kinematics vs the independent numpy reference.

The reference (validation/reference_kinematics.py) has its own forward kinematics, closes the
loop with a scipy root finder and gets every Jacobian by central finite differences; J_b is
taken from the body twist of the re-solved vehicle pose, so it does not share Fossen's
Euler-rate matrix with the model.

Tolerances (never loosened to make a run pass):
* scene and closure residual g: 1e-12 absolute (same closed-form math, round-off only);
* G, Lambda, Gamma, J_f, J_b, F: 1e-6 relative, max|A_model - A_ref| / max|A_ref| per
  configuration (central differences with h = 1e-5 reach ~3e-10; see the printed errors);
* structured Lambda vs the dense P [I; -G_v^-1 G_u] and G Lambda = 0: 1e-10 relative
  (both are exact formulas evaluated in double precision).

Run with ``pytest -s`` to see the measured maxima.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from modeling.assembly import task_path
from modeling.model import UVMSModel, build_model
from modeling.params import UVMSParams, load_params
from validation.reference_kinematics import ReferenceJacobians, ReferenceKinematics

SEED = 20220531
N_CLOSED = 120  # closed configurations along and around the task (default parameters)
N_CLOSED_TILTED = 40  # closed configurations of the tilted (non-planar) variant
N_UNCLOSED = 300  # random unclosed configurations for the residual check
Q_U_PERTURBATION = 0.1  # rad, uniform perturbation of q_u around a task sample
JACOBIAN_RTOL = 1e-6
EXACT_ATOL = 1e-12
FORMULA_RTOL = 1e-10
TILTED_RPY_DEG = (8.0, -6.0, 15.0)  # start vehicle attitude of the non-planar variant

QUANTITIES: dict[str, Callable[[ReferenceJacobians], np.ndarray]] = {
    "constraint_jacobian": lambda r: r.G,
    "Lambda": lambda r: r.Lambda,
    "Gamma": lambda r: r.Gamma,
    "J_f": lambda r: r.J_f,
    "J_b": lambda r: r.J_b,
    "F": lambda r: r.F,
}


@dataclasses.dataclass
class Case:
    """A model, its reference and closed configurations with reference Jacobians."""

    name: str
    model: UVMSModel
    ref: ReferenceKinematics
    task_q_all: np.ndarray
    closed: list[ReferenceJacobians]


def _report(label: str, value: float, limit: float) -> None:
    print(f"\n[kinematics-reference] {label}: max error {value:.3e} (limit {limit:.0e})")


def _matrix(model: UVMSModel, name: str, q: np.ndarray) -> np.ndarray:
    return np.atleast_2d(np.asarray(model.eval(name, q), dtype=float))


def _tilted_params(params: UVMSParams) -> UVMSParams:
    """Same geometry with the start posture rolled, pitched and yawed: the whole loop is
    tilted in {O}, so phi and theta vary along the task and the Euler-rate map matters."""
    start = dataclasses.replace(params.start, vehicle_rpy=np.deg2rad(TILTED_RPY_DEG))
    return dataclasses.replace(params, start=start)


def _make_case(name: str, params: UVMSParams, n_closed: int,
               rng: np.random.Generator) -> Case:
    model = build_model(params)
    ref = ReferenceKinematics(params)
    path = task_path(model).q_all
    closed = []
    for k in rng.integers(0, len(path), size=n_closed):
        guess = path[k]
        q_u = guess[ref.independent] + rng.uniform(-Q_U_PERTURBATION, Q_U_PERTURBATION,
                                                   ref.n_w)
        q = ref.solve_closure(q_u, guess)
        closed.append(ref.jacobians(q))
    return Case(name=name, model=model, ref=ref, task_q_all=path, closed=closed)


def _rng(stream: int) -> np.random.Generator:
    """Fixed seed; one stream per use so results do not depend on test selection."""
    return np.random.default_rng((SEED, stream))


@pytest.fixture(scope="module")
def default_case() -> Case:
    return _make_case("default", load_params(), N_CLOSED, _rng(0))


@pytest.fixture(scope="module")
def tilted_case() -> Case:
    return _make_case("tilted", _tilted_params(load_params()), N_CLOSED_TILTED, _rng(1))


@pytest.fixture(scope="module", params=["default", "tilted"])
def case(request: pytest.FixtureRequest) -> Case:
    return request.getfixturevalue(f"{request.param}_case")


# --------------------------------------------------------------------------- exact checks


def test_scene_matches(case: Case) -> None:
    worst = 0.0
    for field in ("valve_centre", "valve_base_rotation", "clamp_rotation", "start_q_all"):
        err = float(np.max(np.abs(getattr(case.ref.scene, field)
                                  - getattr(case.model.scene, field))))
        _report(f"{case.name} scene.{field}", err, EXACT_ATOL)
        worst = max(worst, err)
    assert worst <= EXACT_ATOL


def test_reference_closes_the_loop(case: Case) -> None:
    """The reference closure solution is also closed for the CasADi model."""
    err = max(float(np.max(np.abs(case.model.eval("closure", r.q_all)))) for r in case.closed)
    _report(f"{case.name} model |g| at reference-closed configurations", err, EXACT_ATOL)
    assert err <= EXACT_ATOL


def test_closure_residual_matches(case: Case) -> None:
    """g_ref == model closure at random configurations that do not close the loop."""
    rng = _rng(2 if case.name == "default" else 3)
    path = case.task_q_all
    n = N_UNCLOSED
    q = path[rng.integers(0, len(path), size=n)].copy()
    q[:, 0:3] += rng.uniform(-0.2, 0.2, (n, 3))
    q[:, 3:] += rng.uniform(-0.5, 0.5, (n, q.shape[1] - 3))
    err = 0.0
    size = 0.0
    for qi in q:
        g_ref = case.ref.g(qi)
        err = max(err, float(np.max(np.abs(case.model.eval("closure", qi) - g_ref))))
        size = max(size, float(np.max(np.abs(g_ref))))
    _report(f"{case.name} closure g (unclosed, max|g| = {size:.2f})", err, EXACT_ATOL)
    assert size > 0.1  # the configurations really are far from closed
    assert err <= EXACT_ATOL


# --------------------------------------------------------------------------- FD Jacobians


@pytest.mark.parametrize("name", list(QUANTITIES))
def test_jacobian_matches_finite_differences(case: Case, name: str) -> None:
    worst = 0.0
    for r in case.closed:
        A_ref = QUANTITIES[name](r)
        A = _matrix(case.model, name, r.q_all)
        assert A.shape == A_ref.shape, f"{name}: shape {A.shape} vs reference {A_ref.shape}"
        worst = max(worst, float(np.max(np.abs(A - A_ref)) / np.max(np.abs(A_ref))))
    _report(f"{case.name} {name} vs FD ({len(case.closed)} configs, relative)", worst,
            JACOBIAN_RTOL)
    assert worst <= JACOBIAN_RTOL


# --------------------------------------------------------------------------- model identities


def test_structured_lambda_equals_dense_formula(case: Case) -> None:
    model, ref = case.model, case.ref
    worst = 0.0
    for r in case.closed:
        q = r.q_all
        dense = np.zeros((ref.n_all, ref.n_w))
        dense[ref.independent] = np.eye(ref.n_w)
        dense[ref.dependent] = -np.linalg.solve(_matrix(model, "G_v", q),
                                                _matrix(model, "G_u", q))
        lam = _matrix(model, "Lambda", q)
        worst = max(worst, float(np.max(np.abs(lam - dense)) / np.max(np.abs(dense))))
    _report(f"{case.name} structured Lambda vs P[I; -G_v^-1 G_u] (relative)", worst,
            FORMULA_RTOL)
    assert worst <= FORMULA_RTOL


def test_lambda_spans_constraint_null_space(case: Case) -> None:
    worst = 0.0
    for r in case.closed:
        G = _matrix(case.model, "constraint_jacobian", r.q_all)
        lam = _matrix(case.model, "Lambda", r.q_all)
        worst = max(worst, float(np.max(np.abs(G @ lam))
                                 / (np.max(np.abs(G)) * np.max(np.abs(lam)))))
    _report(f"{case.name} |G Lambda| (relative to |G| |Lambda|)", worst, FORMULA_RTOL)
    assert worst <= FORMULA_RTOL


def test_tilted_variant_is_not_planar(tilted_case: Case) -> None:
    """Guard: the tilted case must exercise roll/pitch, or the J_b check there is moot."""
    q = np.array([r.q_all for r in tilted_case.closed])
    spread = float(np.ptp(q[:, 3]) + np.ptp(q[:, 4]))
    print(f"\n[kinematics-reference] tilted: roll+pitch spread {np.rad2deg(spread):.2f} deg")
    assert spread > np.deg2rad(1.0)
