"""Constrained forward dynamics of the CasADi model (modeling.plant.simulate, Cheng et al.
projection onto q_u) vs an independent closed-chain simulation (validation/closed_chain.py:
Pinocchio CRBA/RNEA of the open tree, frame welds as equality constraints, null-space
solution), hydrodynamics off (DESIGN.md 4, rung 2).

Asserted tolerance on q_u(t) (and on every coordinate of q_all(t)) over 1 s: 1e-9 rad.
Why: the two models agree to round-off at the level of M, C zeta + g (~1e-15 relative, see
test_dynamics_pinocchio.py) and of the constraint kinematics, so what is left is the global
error of the two DOP853 integrations: the plant runs at its default rtol = 1e-10, atol = 1e-12
(this simulator at 1e-12) over a 1 s horizon with |q| ~ 1 rad, i.e. an expected difference of
order 1e-11 to 1e-10 (measured: 4.4e-12 rad without, 1.8e-12 rad with valve friction).
1e-9 leaves a margin of ~10x over the expected integration error and is far below the 1e-5 rad
target of the brief, which would be too coarse to see small modelling errors: in this very
run, perturbing the reference alone by +1 % of W2's mass moves q_u by 1.4e-4 rad, by +1 mm of
W2's CoM by 3.4e-5 rad, and by +1 % of W2's yaw inertia by only 5.8e-6 rad.
"""

from __future__ import annotations

import copy
import tomllib

import numpy as np
import pinocchio as pin
import pytest

from modeling import ModelOptions, build_model, load_params
from modeling.assembly import start_configuration
from modeling.model import UVMSModel, nominal_friction
from modeling.params import DEFAULT_PARAMS_PATH, parse_params
from modeling.plant import simulate
from validation.closed_chain import ClosedChainSimulator

Q_TOL = 1e-9  # rad (and m for the vehicle position), q_u and all of q_all
QD_TOL = 1e-8  # rad/s, q_u_dot
CONSTRAINT_TOL = 1e-11  # weld pose error (|log6|) and |A v| of the reference simulation
ENERGY_TOL = 1e-10  # relative to the initial kinetic energy, torque-free reference run
Q_U_DOT0 = np.array([0.15, -0.10, 0.20])  # rad/s
T_END = 1.0
NO_FRICTION = np.array([0.0, 0.0, 1.0])

TWO_PI = 2.0 * np.pi
JOINT_AMPLITUDE = np.array([1.0, 0.8, 0.6, 1.0, 0.9, 0.5])  # N m
JOINT_FREQUENCY = 0.5 + 0.2 * np.arange(6)  # Hz
JOINT_PHASE = 0.3 * np.arange(6)  # rad
JOINT_DAMPING = 0.5  # N m s/rad on the working joints: exercises the state input of the law


def torque_law(t: float, q_all: np.ndarray, q_u_dot: np.ndarray) -> np.ndarray:
    """Smooth actuator vector tau_r: a small body wrench on the vehicle (N, N m, body frame),
    ~1 N m sinusoids on all joints, plus light damping on the working joints."""
    tau = np.zeros(12)
    tau[0:6] = [3.0 * np.sin(TWO_PI * 0.7 * t), 2.0 * np.cos(TWO_PI * 0.9 * t) - 2.0,
                1.5 * np.sin(TWO_PI * 1.1 * t), 0.3 * np.sin(TWO_PI * 0.6 * t),
                0.3 * np.sin(TWO_PI * 1.3 * t), 0.5 * np.sin(TWO_PI * 0.8 * t)]
    tau[6:12] = JOINT_AMPLITUDE * np.sin(TWO_PI * JOINT_FREQUENCY * t + JOINT_PHASE)
    tau[6:9] -= JOINT_DAMPING * np.asarray(q_u_dot)
    return tau


def zero_law(t: float, q_all: np.ndarray, q_u_dot: np.ndarray) -> np.ndarray:
    return np.zeros(12)


@pytest.fixture(scope="module")
def model() -> UVMSModel:
    return build_model(load_params(),
                       ModelOptions(added_mass=False, damping=False, buoyancy=False))


@pytest.fixture(scope="module")
def sim(model: UVMSModel) -> ClosedChainSimulator:
    sc = model.scene
    return ClosedChainSimulator(model.params, sc.valve_centre, sc.valve_base_rotation,
                                sc.clamp_rotation)


@pytest.fixture(scope="module")
def q0(model: UVMSModel) -> np.ndarray:
    return start_configuration(model)


def test_same_constraint_manifold_at_start(model: UVMSModel, sim: ClosedChainSimulator,
                                           q0: np.ndarray) -> None:
    """The start configuration closes both welds; A has rank 10 (two redundant clamp rows);
    the CasADi model's admissible velocities [F; J_f] q_u_dot satisfy the welds and span the
    same 3-dimensional space."""
    welds = sim.weld_errors(q0)
    A, _ = sim.constraints(q0, np.zeros(sim.nv))
    rank = sim.null_space(A)[4]
    FJ = np.vstack([model.eval("F", q0), np.atleast_2d(model.eval("J_f", q0))])
    res = float(np.max(np.abs(A @ FJ)))
    print(f"\n[closed-chain] start: weld errors {welds}, rank(A) = {rank}, "
          f"max|A [F; J_f]| = {res:.3e}, singular values of [F; J_f]: "
          f"{np.linalg.svd(FJ, compute_uv=False)}")
    assert np.max(welds) <= 1e-12
    assert rank == sim.nv - 3
    assert res <= 1e-12
    assert np.linalg.matrix_rank(FJ, tol=1e-9) == 3


@pytest.mark.parametrize("friction", [NO_FRICTION, nominal_friction(load_params())],
                         ids=["no-valve-friction", "nominal-valve-friction"])
def test_plant_matches_closed_chain(model: UVMSModel, sim: ClosedChainSimulator,
                                    q0: np.ndarray, friction: np.ndarray) -> None:
    """Same start, same torques, same valve friction (0 or applied on both sides): q_u(t),
    q_all(t) and q_u_dot(t) over 1 s at 101 samples."""
    plant = simulate(model, q0, Q_U_DOT0, T_END, tau_r=torque_law, friction=friction)
    ref = sim.simulate(q0, Q_U_DOT0, T_END, torque_law, friction=friction)
    assert np.allclose(plant.t, ref.t, rtol=0, atol=1e-15)
    e_qu = float(np.max(np.abs(plant.q_all[:, 6:9] - ref.q_u)))
    e_q = float(np.max(np.abs(plant.q_all - ref.q_all)))
    e_qd = float(np.max(np.abs(plant.q_u_dot - ref.v[:, 6:9])))
    travel = float(np.max(np.abs(ref.q_u - ref.q_u[0])))
    print(f"\n[closed-chain] friction {friction.tolist()}: q_u travel {travel:.3f} rad, "
          f"q_v_dot in [{ref.v[:, -1].min():.3f}, {ref.v[:, -1].max():.3f}] rad/s")
    print(f"[closed-chain] max |q_u diff| {e_qu:.3e} rad, max |q_all diff| {e_q:.3e}, "
          f"max |q_u_dot diff| {e_qd:.3e} rad/s (asserted {Q_TOL:g}, {Q_TOL:g}, {QD_TOL:g})")
    print(f"[closed-chain] reference: max weld error {ref.weld_error.max():.3e}, max |A v| "
          f"{ref.velocity_residual.max():.3e}, rank(A) {sorted(set(ref.rank.tolist()))}; "
          f"plant: max |g| before projection {plant.residual_before_projection.max():.3e}")
    assert travel > 0.1  # the run really moves the loop
    assert e_qu <= Q_TOL
    assert e_q <= Q_TOL
    assert e_qd <= QD_TOL
    assert ref.weld_error.max() <= CONSTRAINT_TOL
    assert ref.velocity_residual.max() <= CONSTRAINT_TOL


def test_reference_conserves_energy(sim: ClosedChainSimulator, q0: np.ndarray) -> None:
    """Self-check of the reference: torque-free, frictionless, the welds do no work, so
    pinocchio's kinetic + potential energy stays constant."""
    ref = sim.simulate(q0, Q_U_DOT0, T_END, zero_law)
    m, d = sim.tree.model, sim.tree.data
    E, K = [], []
    for q_all, v in zip(ref.q_all, ref.v, strict=True):
        q = sim.pin_q(q_all)
        K.append(pin.computeKineticEnergy(m, d, q, v))
        E.append(K[-1] + pin.computePotentialEnergy(m, d, q))
    drift = float(np.max(np.abs(np.array(E) - E[0]))) / K[0]
    print(f"\n[closed-chain] torque-free energy drift {drift:.3e} of K0 = {K[0]:.4f} J "
          f"(asserted {ENERGY_TOL:g})")
    assert drift <= ENERGY_TOL


def test_tolerance_resolves_small_model_errors(model: UVMSModel, sim: ClosedChainSimulator,
                                               q0: np.ndarray) -> None:
    """Power of the comparison: a reference with W2's yaw inertia raised by 1 % (the smallest of
    the perturbations quoted in the module docstring) must differ from the plant by far more
    than Q_TOL, so the asserted tolerance would catch such a modelling error."""
    raw = tomllib.loads(DEFAULT_PARAMS_PATH.read_text(encoding="utf-8"))
    bad = copy.deepcopy(raw)
    bad["arms"]["working"]["joints"][1]["link_inertia"][2][2] *= 1.01
    sc = model.scene
    wrong = ClosedChainSimulator(parse_params(bad, "W2-Izz+1%"), sc.valve_centre,
                                 sc.valve_base_rotation, sc.clamp_rotation)
    plant = simulate(model, q0, Q_U_DOT0, T_END, tau_r=torque_law, friction=NO_FRICTION)
    ref = wrong.simulate(q0, Q_U_DOT0, T_END, torque_law, friction=NO_FRICTION)
    e_qu = float(np.max(np.abs(plant.q_all[:, 6:9] - ref.q_u)))
    print(f"\n[closed-chain] reference with W2 Izz +1 %: max |q_u diff| {e_qu:.3e} rad "
          f"(must exceed 1e3 * {Q_TOL:g})")
    assert e_qu > 1e3 * Q_TOL
