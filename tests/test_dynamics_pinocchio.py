"""Rigid-body and hydrodynamic terms of the CasADi model vs independent references
(DESIGN.md 4, rung 2).

Rigid-body M, C zeta and g come from Pinocchio on the same tree (validation/pinocchio_tree.py).
Hydrodynamic terms come from textbook formulas written here in numpy: Fossen's C_RB(nu) and
C_A(nu) (Fossen 2011, Thm 3.2 / eq. 6.43-6.44), Fossen's diagonal damping, strip theory for the
link added mass (kinetic energy of the entrained fluid strip by strip) and Morison drag,
evaluated with Pinocchio body velocities and LOCAL body Jacobians.

Tolerances: unless stated otherwise, an error is "relative" = max|model - reference| divided
by max|reference| over the compared array at that sample (infinity norms); the asserted
bound and the worst value over all samples are printed (pytest -s).
"""

from __future__ import annotations

import copy
from functools import lru_cache
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from modeling import ModelOptions, build_model
from modeling.assembly import assemble, min_velocity_direction, start_configuration
from modeling.model import UVMSModel
from modeling.params import DEFAULT_PARAMS_PATH, UVMSParams, parse_params
from validation.pinocchio_tree import (
    UVMSTree,
    build_tree,
    mass_matrix,
    q_r_dot,
    q_r_to_pin,
)
from validation.rotations import skew

N_SAMPLES = 60
SEED = 20240611
REL_TOL = 1e-9  # rigid-body terms vs pinocchio, relative to the max norm
HYDRO_TOL = 1e-12  # hydrodynamic terms vs the same formula (same smoothing/quadrature)
MORISON_TOL = 1e-10  # link drag vs own 4-point strip sum
SPEED_SMOOTHING = 1e-3  # m/s, the model's sqrt(x^2 + eps^2) (modeling/hydrodynamics.py)
MODEL_GAUSS_POINTS = 4

HYDRO_OFF = ModelOptions(added_mass=False, damping=False, buoyancy=False)


# --------------------------------------------------------------------------- helpers


def _raw() -> dict[str, Any]:
    import tomllib

    return tomllib.loads(DEFAULT_PARAMS_PATH.read_text(encoding="utf-8"))


def _links(raw: dict[str, Any]) -> list[dict[str, Any]]:
    return [*raw["arms"]["working"]["joints"], *raw["arms"]["clamping"]["joints"]]


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    scale = float(np.max(np.abs(b)))
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) / max(scale, 1e-300)


def abs_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


def spatial_inertia_np(m: float, r_g: np.ndarray, I_g: np.ndarray) -> np.ndarray:
    """Fossen's M_RB about the body origin for a CG at r_g (Fossen 2011, eq. 3.44)."""
    S = skew(r_g)
    return np.block([[m * np.eye(3), -m * S], [m * S, I_g - m * S @ S]])


def fossen_coriolis(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) of Fossen's skew-symmetric parametrisation for a symmetric 6x6 M
    (Fossen 2011, Thm 3.2 for M_RB and eq. 6.43 for M_A); returns the matrix."""
    M11, M12, M21, M22 = M[:3, :3], M[:3, 3:], M[3:, :3], M[3:, 3:]
    n1, n2 = nu[:3], nu[3:]
    a = M11 @ n1 + M12 @ n2
    b = M21 @ n1 + M22 @ n2
    return np.block([[np.zeros((3, 3)), -skew(a)], [-skew(a), -skew(b)]])


def local_jacobians(tree: UVMSTree, q: np.ndarray) -> list[np.ndarray]:
    """LOCAL body Jacobians of the vehicle and every link (maps v = zeta to the body twist)."""
    pin.computeJointJacobians(tree.model, tree.data, q)
    return [np.array(pin.getJointJacobian(tree.model, tree.data, j, pin.ReferenceFrame.LOCAL))
            for j in [tree.vehicle_joint, *tree.link_joints]]


@lru_cache(maxsize=8)
def gauss_legendre(points: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights on [-1, 1] (cached: leggauss(400) is an eigenvalue problem)."""
    return np.polynomial.legendre.leggauss(points)


def strip_added_mass(L: float, r: float, d: np.ndarray, rho: float, ca: float,
                     points: int = 8) -> np.ndarray:
    """Link added mass by strip integration of the fluid kinetic energy.

    A strip at p = s d moves with u = v + w x p = [I, -S(p)] V; the fluid it entrains has
    kinetic energy 1/2 m_a |P u|^2 ds with m_a = Ca rho pi r^2 and P = I - d d^T, so
    M_A = int_0^L [I, -S(p)]^T m_a P [I, -S(p)] ds (Gauss-Legendre; the integrand is
    quadratic in s, so 8 points are exact to round-off).
    """
    d = d / np.linalg.norm(d)
    P = np.eye(3) - np.outer(d, d)
    m_a = ca * rho * np.pi * r**2
    x, w = gauss_legendre(points)
    out = np.zeros((6, 6))
    for xi, wi in zip(x, w, strict=True):
        s = 0.5 * L * (xi + 1.0)
        B = np.hstack([np.eye(3), -skew(s * d)])
        out += 0.5 * L * wi * (B.T @ (m_a * P) @ B)
    return out


def morison_wrench(V: np.ndarray, L: float, r: float, d: np.ndarray, rho: float, cd: float,
                   points: int, eps: float | None) -> np.ndarray:
    """Morison strip drag wrench about the link frame origin: per unit length
    f = -1/2 rho Cd (2r) |u_n| u_n with u_n the velocity normal to the axis; |u_n| smoothed as
    sqrt(|u_n|^2 + eps^2) when eps is given, exact otherwise. Gauss-Legendre in s."""
    d = d / np.linalg.norm(d)
    v, w = V[:3], V[3:]
    x, wt = gauss_legendre(points)
    s = 0.5 * L * (x + 1.0)
    p = s[:, None] * d[None, :]
    u = v[None, :] + np.cross(w[None, :], p)
    u_n = u - (u @ d)[:, None] * d[None, :]
    speed2 = np.sum(u_n * u_n, axis=1)
    speed = np.sqrt(speed2 + eps**2) if eps is not None else np.sqrt(speed2)
    f = -0.5 * rho * cd * 2.0 * r * speed[:, None] * u_n
    m = np.cross(p, f)
    wl = 0.5 * L * wt
    return np.concatenate([wl @ f, wl @ m])


def link_drag(tree: UVMSTree, params: UVMSParams, q: np.ndarray, zeta: np.ndarray,
              points: int, eps: float | None) -> np.ndarray:
    """Generalized link drag (LHS sign): D zeta = -sum_i J_i^T w_i, with the body twists
    data.v[i] (LOCAL) from pinocchio's forward kinematics and LOCAL Jacobians J_i."""
    pin.forwardKinematics(tree.model, tree.data, q, zeta)
    Js = local_jacobians(tree, q)[1:]
    out = np.zeros(tree.nv)
    for jid, J, jp in zip(tree.link_joints, Js, tree.link_params, strict=True):
        V = np.array(tree.data.v[jid].vector)
        np.testing.assert_allclose(V, J @ zeta, rtol=0, atol=1e-12 * (1 + np.abs(V).max()))
        w = morison_wrench(V, jp.link_length, jp.link_radius, np.asarray(jp.link_direction),
                           params.water_density, jp.link_drag_coefficient, points, eps)
        out -= J.T @ w
    return out


def _report(name: str, worst: float, tol: float, kind: str = "relative") -> None:
    print(f"\n[pinocchio] {name}: max {kind} error {worst:.3e} (asserted <= {tol:.4g})")


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def raw() -> dict[str, Any]:
    return _raw()


@pytest.fixture(scope="module")
def params(raw: dict[str, Any]) -> UVMSParams:
    return parse_params(copy.deepcopy(raw), "default.toml")


@pytest.fixture(scope="module")
def model_rigid(params: UVMSParams) -> UVMSModel:
    return build_model(params, HYDRO_OFF)


@pytest.fixture(scope="module")
def tree(params: UVMSParams) -> UVMSTree:
    return build_tree(params)


@pytest.fixture(scope="module")
def samples() -> list[tuple[np.ndarray, np.ndarray]]:
    """(q_r, zeta): |phi|, |theta| < 60 deg, any heading, joints in [-pi, pi]."""
    rng = np.random.default_rng(SEED)
    out = []
    lim = np.deg2rad(60.0)
    for _ in range(N_SAMPLES):
        q_r = np.concatenate([rng.uniform(-1.0, 1.0, 3), rng.uniform(-lim, lim, 2),
                              rng.uniform(-np.pi, np.pi, 1), rng.uniform(-np.pi, np.pi, 6)])
        zeta = rng.uniform(-1.0, 1.0, 12)
        out.append((q_r, zeta))
    return out


@pytest.fixture(scope="module")
def hull_variants(raw: dict[str, Any]) -> tuple[UVMSParams, UVMSParams]:
    """Links without added mass and drag; vehicle CG off the origin. Variant B differs from A
    only in the vehicle's rigid-body data, so model(A) - model(B) isolates the vehicle."""
    a = copy.deepcopy(raw)
    for j in _links(a):
        j["link_added_mass_coefficient"] = 0.0
        j["link_drag_coefficient"] = 0.0
    a["vehicle"]["center_of_gravity"] = [0.012, -0.008, 0.015]
    b = copy.deepcopy(a)
    b["vehicle"]["mass"] = 36.5
    b["vehicle"]["center_of_gravity"] = [-0.02, 0.01, 0.03]
    b["vehicle"]["inertia"] = [[1.1, 0.02, -0.01], [0.02, 1.5, 0.03], [-0.01, 0.03, 1.9]]
    return parse_params(a, "hull-A"), parse_params(b, "hull-B")


@pytest.fixture(scope="module")
def hull_models(hull_variants: tuple[UVMSParams, UVMSParams]) -> tuple[UVMSModel, UVMSModel]:
    opts = ModelOptions(added_mass=True, damping=True, buoyancy=False)
    return build_model(hull_variants[0], opts), build_model(hull_variants[1], opts)


# --------------------------------------------------------------------------- rigid body


def test_mass_matrix_vs_crba(model_rigid: UVMSModel, tree: UVMSTree,
                             samples: list[tuple[np.ndarray, np.ndarray]]) -> None:
    worst = worst_abs = 0.0
    for q_r, _ in samples:
        M = model_rigid.eval("mass_matrix_rigid", q_r)
        M_pin = mass_matrix(tree, q_r_to_pin(q_r))
        worst = max(worst, rel_err(M, M_pin))
        worst_abs = max(worst_abs, abs_err(M, M_pin))
    _report(f"mass_matrix_rigid vs crba ({len(samples)} configs, abs {worst_abs:.3e})", worst,
            REL_TOL)
    assert worst <= REL_TOL


def test_coriolis_plus_gravity_vs_rnea(model_rigid: UVMSModel, tree: UVMSTree,
                                       samples: list[tuple[np.ndarray, np.ndarray]]) -> None:
    worst = worst_abs = 0.0
    for q_r, zeta in samples:
        ours = model_rigid.eval("coriolis_rigid", q_r, zeta) + model_rigid.eval("gravity", q_r)
        ref = pin.rnea(tree.model, tree.data, q_r_to_pin(q_r), zeta, np.zeros(tree.nv))
        worst = max(worst, rel_err(ours, ref))
        worst_abs = max(worst_abs, abs_err(ours, ref))
    _report(f"coriolis_rigid + gravity vs rnea(q, v, 0) (abs {worst_abs:.3e} N/N m)", worst,
            REL_TOL)
    assert worst <= REL_TOL


def test_gravity_vs_generalized_gravity(model_rigid: UVMSModel, tree: UVMSTree,
                                        samples: list[tuple[np.ndarray, np.ndarray]]) -> None:
    worst = worst_abs = 0.0
    for q_r, _ in samples:
        ours = model_rigid.eval("gravity", q_r)
        ref = pin.computeGeneralizedGravity(tree.model, tree.data, q_r_to_pin(q_r))
        worst = max(worst, rel_err(ours, ref))
        worst_abs = max(worst_abs, abs_err(ours, ref))
    _report(f"gravity vs computeGeneralizedGravity (abs {worst_abs:.3e})", worst, REL_TOL)
    assert worst <= REL_TOL


def test_buoyancy_vs_point_mass_tree(params: UVMSParams,
                                     samples: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Buoyancy = minus the generalized gravity of point masses rho*V at the centres of
    buoyancy (the displaced water)."""
    model = build_model(params, ModelOptions(added_mass=False, damping=False, buoyancy=True),
                        check=False)
    tree_b = build_tree(params, kind="buoyancy")
    worst = worst_abs = 0.0
    for q_r, _ in samples:
        ours = model.eval("buoyancy", q_r)
        ref = -pin.computeGeneralizedGravity(tree_b.model, tree_b.data, q_r_to_pin(q_r))
        worst = max(worst, rel_err(ours, ref))
        worst_abs = max(worst_abs, abs_err(ours, ref))
    _report(f"buoyancy vs -g(point masses rho V at CoB) (abs {worst_abs:.3e})", worst, REL_TOL)
    assert worst <= REL_TOL


def test_potential_energy_consistent_with_restoring(
        params: UVMSParams, samples: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """d/dt P(q_r) along zeta equals (gravity + buoyancy) . zeta (LHS-sign generalized
    forces, i.e. minus the generalized force of weight and buoyancy). FD: 4th-order central
    difference along the coordinate rate q_r_dot = [J(eta) nu; joint rates]."""
    model = build_model(params, ModelOptions(added_mass=False, damping=False, buoyancy=True),
                        check=False)

    def pot(q: np.ndarray) -> float:
        return float(np.asarray(model.eval("energy", q, np.zeros(12))[1]).item())

    h = 1e-3
    tol = 1e-8
    worst = 0.0
    for q_r, zeta in samples:
        qd = q_r_dot(q_r, zeta)
        fd = (8.0 * (pot(q_r + h * qd) - pot(q_r - h * qd))
              - (pot(q_r + 2 * h * qd) - pot(q_r - 2 * h * qd))) / (12.0 * h)
        g = model.eval("gravity", q_r) + model.eval("buoyancy", q_r)
        power = float(g @ zeta)
        scale = float(np.abs(model.eval("gravity", q_r)) @ np.abs(zeta))  # gross power scale
        worst = max(worst, abs(fd - power) / scale)
    _report("dP/dt (FD) vs (gravity + buoyancy).zeta, relative to sum|g_i zeta_i|", worst, tol)
    assert worst <= tol


# --------------------------------------------------------------------------- hull terms


def test_hull_added_mass_and_coriolis_fossen(hull_models: tuple[UVMSModel, UVMSModel],
                                             samples: list[tuple[np.ndarray, np.ndarray]]
                                             ) -> None:
    model = hull_models[0]
    A = np.diag(model.params.vehicle.added_mass)
    M_ref = np.zeros((12, 12))
    M_ref[:6, :6] = A
    worst_m = worst_c = worst_joint = 0.0
    for q_r, zeta in samples:
        worst_m = max(worst_m, rel_err(model.eval("added_mass_matrix", q_r), M_ref))
        ours = model.eval("coriolis_added", q_r, zeta)
        ref = fossen_coriolis(A, zeta[:6]) @ zeta[:6]
        worst_c = max(worst_c, rel_err(ours[:6], ref))
        worst_joint = max(worst_joint, float(np.max(np.abs(ours[6:]))))
    _report("added_mass_matrix vs blockdiag(M_A hull, 0)", worst_m, HYDRO_TOL)
    _report("coriolis_added vs Fossen C_A(nu) nu", worst_c, HYDRO_TOL)
    _report("coriolis_added joint rows (hull only)", worst_joint, 1e-12, "absolute")
    assert worst_m <= HYDRO_TOL
    assert worst_c <= HYDRO_TOL
    assert worst_joint <= 1e-12


def test_vehicle_rigid_coriolis_fossen(hull_models: tuple[UVMSModel, UVMSModel],
                                       hull_variants: tuple[UVMSParams, UVMSParams],
                                       samples: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Fossen's C_RB(nu) nu for the vehicle alone.

    (i) Vehicle alone: C_RB is linear in the inertia data and the vehicle body's Jacobian has
    no joint columns, so coriolis_rigid(A) - coriolis_rigid(B) (variants differing only in
    the vehicle's mass, CG and inertia) must equal [C_RB(dM)(nu) nu; 0] with dM from Fossen's
    M_RB formula, at any joint rates.
    (ii) Whole system at rest joints: with q_w_dot = q_c_dot = 0 the UVMS moves as one rigid
    body, so the vehicle rows equal Fossen's C_RB of the composite inertia M_rigid[:6, :6].
    (iii) Sanity of the formula and the frame convention: Fossen vs pinocchio rnea for the
    vehicle-only tree.
    """
    mA, mB = hull_models
    pA, pB = hull_variants
    dM = (spatial_inertia_np(pA.vehicle.mass, pA.vehicle.center_of_gravity, pA.vehicle.inertia)
          - spatial_inertia_np(pB.vehicle.mass, pB.vehicle.center_of_gravity,
                               pB.vehicle.inertia))
    veh = pin.Model()
    jid = veh.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "vehicle")
    ve = pA.vehicle
    veh.appendBodyToJoint(jid, pin.Inertia(ve.mass, ve.center_of_gravity, ve.inertia),
                          pin.SE3.Identity())
    veh.gravity.linear = np.zeros(3)
    vdata = veh.createData()
    M_A_vehicle = spatial_inertia_np(ve.mass, ve.center_of_gravity, ve.inertia)
    w_i = w_i_joint = w_ii = w_iii = 0.0
    for q_r, zeta in samples:
        nu = zeta[:6]
        diff = mA.eval("coriolis_rigid", q_r, zeta) - mB.eval("coriolis_rigid", q_r, zeta)
        ref = fossen_coriolis(dM, nu) @ nu
        w_i = max(w_i, rel_err(diff[:6], ref))
        w_i_joint = max(w_i_joint, float(np.max(np.abs(diff[6:]))) / np.max(np.abs(ref)))
        z0 = np.concatenate([nu, np.zeros(6)])
        Mc = mA.eval("mass_matrix_rigid", q_r)[:6, :6]
        ours = mA.eval("coriolis_rigid", q_r, z0)[:6]
        w_ii = max(w_ii, rel_err(ours, fossen_coriolis(Mc, nu) @ nu))
        pin_ref = pin.rnea(veh, vdata, q_r_to_pin(q_r[:6]), nu, np.zeros(6))
        w_iii = max(w_iii, rel_err(fossen_coriolis(M_A_vehicle, nu) @ nu, pin_ref))
    _report("(i) vehicle-alone C_RB: model(A)-model(B) vs Fossen C_RB(dM) nu", w_i, REL_TOL)
    _report("(i) joint rows of the vehicle-alone difference", w_i_joint, REL_TOL)
    _report("(ii) composite rigid body: vehicle rows vs Fossen C_RB(M[:6,:6]) nu", w_ii,
            REL_TOL)
    _report("(iii) Fossen C_RB vs pinocchio rnea, vehicle-only tree", w_iii, REL_TOL)
    assert max(w_i, w_i_joint, w_ii, w_iii) <= REL_TOL


def test_vehicle_damping_fossen(hull_models: tuple[UVMSModel, UVMSModel],
                                samples: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """D(nu) nu = (D_l + D_q |nu|) nu: the model's smoothed |x| = sqrt(x^2 + eps^2) must match
    the same smoothed formula to round-off; against the exact |x| the difference per axis is
    D_q (sqrt(x^2 + eps^2) - |x|) |x| < D_q eps^2 / 2, which is the asserted absolute bound."""
    model = hull_models[0]
    ve = model.params.vehicle
    Dl, Dq = np.asarray(ve.linear_damping), np.asarray(ve.quadratic_damping)
    eps = SPEED_SMOOTHING
    exact_bound = float(np.max(Dq)) * eps**2 / 2.0
    rng = np.random.default_rng(SEED + 1)
    worst_s = worst_e = worst_joint = 0.0
    cases = [z for _, z in samples]
    # Also slow motions where the smoothing matters (speeds of order eps).
    cases += [rng.uniform(-1.0, 1.0, 12) * 10.0 ** rng.uniform(-4, 0) for _ in range(40)]
    for (q_r, _), zeta in zip(samples * 2, cases, strict=False):
        nu = zeta[:6]
        ours = model.eval("damping", q_r, zeta)
        smooth = (Dl + Dq * np.sqrt(nu**2 + eps**2)) * nu
        exact = (Dl + Dq * np.abs(nu)) * nu
        worst_s = max(worst_s, rel_err(ours[:6], smooth))
        worst_e = max(worst_e, abs_err(ours[:6], exact))
        worst_joint = max(worst_joint, float(np.max(np.abs(ours[6:]))))
    _report("vehicle damping vs smoothed Fossen formula", worst_s, HYDRO_TOL)
    _report("vehicle damping vs exact |nu| formula", worst_e, exact_bound, "absolute (N, N m)")
    _report("damping joint rows (hull only)", worst_joint, 1e-12, "absolute")
    assert worst_s <= HYDRO_TOL
    assert worst_e <= exact_bound * (1.0 + 1e-9) + 1e-12
    assert worst_joint <= 1e-12


# --------------------------------------------------------------------------- link terms


def test_link_added_mass_strip_theory(params: UVMSParams, tree: UVMSTree,
                                      samples: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """added_mass_matrix - hull part = sum_i J_i^T M_A,i J_i (LOCAL Jacobians, strip-integrated
    M_A,i), and coriolis_added = sum_b J_b^T (M_A,b a_b + [w x p; w x l + v x p]) with
    Kirchhoff's equations (p, l = M_A,b V_b), V_b and a_b = d/dt V_b at zeta_dot = 0 from
    pinocchio's forward kinematics (LOCAL)."""
    model = build_model(params, ModelOptions(added_mass=True, damping=False, buoyancy=False),
                        check=False)
    rho = params.water_density
    MA = [np.diag(params.vehicle.added_mass)]
    MA += [strip_added_mass(jp.link_length, jp.link_radius, np.asarray(jp.link_direction), rho,
                            jp.link_added_mass_coefficient) for jp in tree.link_params]
    worst_m = worst_c = 0.0
    zeros = np.zeros(tree.nv)
    for q_r, zeta in samples:
        q = q_r_to_pin(q_r)
        Js = local_jacobians(tree, q)
        M_links = sum(J.T @ Ma @ J for J, Ma in zip(Js[1:], MA[1:], strict=True))
        M_hull = np.zeros((12, 12))
        M_hull[:6, :6] = MA[0]
        worst_m = max(worst_m, rel_err(model.eval("added_mass_matrix", q_r) - M_hull, M_links))
        pin.forwardKinematics(tree.model, tree.data, q, zeta, zeros)
        C = np.zeros(12)
        for jid, J, Ma in zip([tree.vehicle_joint, *tree.link_joints], Js, MA, strict=True):
            V = np.array(tree.data.v[jid].vector)
            a = np.array(tree.data.a[jid].vector)
            h = Ma @ V
            gyro = np.concatenate([np.cross(V[3:], h[:3]),
                                   np.cross(V[3:], h[3:]) + np.cross(V[:3], h[:3])])
            C += J.T @ (Ma @ a + gyro)
        worst_c = max(worst_c, rel_err(model.eval("coriolis_added", q_r, zeta), C))
    _report("link added mass: M_A(model) - hull vs sum J^T M_A,i J (strip)", worst_m, REL_TOL)
    _report("coriolis_added vs Kirchhoff with pinocchio body twists/accelerations", worst_c,
            REL_TOL)
    assert worst_m <= REL_TOL
    assert worst_c <= REL_TOL


@pytest.fixture(scope="module")
def drag_model(raw: dict[str, Any]) -> UVMSModel:
    r = copy.deepcopy(raw)
    r["vehicle"]["linear_damping"] = [0.0] * 6
    r["vehicle"]["quadratic_damping"] = [0.0] * 6
    return build_model(parse_params(r, "links-drag-only"),
                       ModelOptions(added_mass=False, damping=True, buoyancy=False))


def test_link_morison_drag(drag_model: UVMSModel, tree: UVMSTree,
                           samples: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Link drag: the model vs own numpy strip sum with the same 4-point Gauss-Legendre rule and
    smoothing (round-off agreement expected). Random speeds up to ~1 m/s, 1 rad/s."""
    params = drag_model.params
    worst = 0.0
    for q_r, zeta in samples:
        ours = drag_model.eval("damping", q_r, zeta)
        ref = link_drag(tree, params, q_r_to_pin(q_r), zeta, MODEL_GAUSS_POINTS,
                        SPEED_SMOOTHING)
        worst = max(worst, rel_err(ours, ref))
    _report("link Morison drag vs own 4-point strip sum", worst, MORISON_TOL)
    assert worst <= MORISON_TOL


def _task_configurations(model: UVMSModel, n: int) -> list[np.ndarray]:
    """Closed configurations along the nominal valve turn: midpoint steps of the minimum
    actuated-velocity direction in q_v, each re-assembled (cheap stand-in for task_path)."""
    lay = model.layout
    q = start_configuration(model)
    dv = model.params.task.valve_turn / (n - 1)
    out = [q]
    for _ in range(n - 1):
        mid = assemble(model, q[lay.independent] + 0.5 * dv * min_velocity_direction(model, q),
                       q)
        q = assemble(model, q[lay.independent] + dv * min_velocity_direction(model, mid), mid)
        out.append(q)
    return out


def test_link_morison_quadrature_error(drag_model: UVMSModel, tree: UVMSTree,
                                       samples: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Report the error of the model's 4-point rule against a fine 400-point integration, at the
    nominal valve-task speeds (peak valve speed, minimum actuated-velocity motion) and at the
    random (fast) samples. 'quadrature' keeps the smoothing; 'total' uses the exact |u_n|.
    Asserted only loosely (the model file claims < 1e-3 on the integrand; the generalized force
    error is what is reported)."""
    params = drag_model.params
    path = _task_configurations(drag_model, 31)
    peak = params.task.peak_speed
    rows: dict[str, list[float]] = {"task quadrature": [], "task total": [],
                                    "random quadrature": [], "random total": []}
    for q_all in path:
        q_u_dot = min_velocity_direction(drag_model, q_all) * peak
        zeta = drag_model.eval("F", q_all) @ q_u_dot
        q_r = q_all[:12]
        ours = drag_model.eval("damping", q_r, zeta)
        q = q_r_to_pin(q_r)
        fine_s = link_drag(tree, params, q, zeta, 400, SPEED_SMOOTHING)
        fine_e = link_drag(tree, params, q, zeta, 400, None)
        rows["task quadrature"].append(rel_err(ours, fine_s))
        rows["task total"].append(rel_err(ours, fine_e))
    for q_r, zeta in samples:
        q = q_r_to_pin(q_r)
        ours = drag_model.eval("damping", q_r, zeta)
        rows["random quadrature"].append(rel_err(ours, link_drag(tree, params, q, zeta, 400,
                                                                 SPEED_SMOOTHING)))
        rows["random total"].append(rel_err(ours, link_drag(tree, params, q, zeta, 400, None)))
    speeds = [np.max(np.abs(drag_model.eval("F", qa)
                            @ (min_velocity_direction(drag_model, qa) * peak)))
              for qa in path[::10]]
    print(f"\n[pinocchio] task zeta max |component| ~ {max(speeds):.3e} (m/s, rad/s)")
    for k, v in rows.items():
        print(f"[pinocchio] link drag 4-point vs 400-point ({k}): max relative error "
              f"{max(v):.3e}, median {np.median(v):.3e}")
    # Loose sanity bound only (a broken rule gives O(1) errors): 5 % of the max generalized
    # drag force. The measured values are the deliverable.
    assert max(rows["task quadrature"]) < 0.05
    assert max(rows["random quadrature"]) < 0.05
