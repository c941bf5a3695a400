"""Free-floating UVMS dynamics (paper eq. 5-7, DESIGN.md 2.4):

    M(q) zeta_dot + C(q, zeta) zeta + D(q, zeta) zeta + g(q) = tau_r,
    zeta = [nu; q_w_dot; q_c_dot],

assembled body by body with Kane's projection: each body b has a body-frame twist
V_b = J_b(q) zeta, a 6x6 inertia M_b = M_RB,b + M_A,b (Kirchhoff form, so added mass gets its
Coriolis terms for free) and contributes J_b^T (M_b a_b + gyro(V_b, M_b V_b)) plus its
damping and restoring wrenches. Works for any arm layout in the parameter file.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import hydrodynamics as hd
from . import spatial as sp
from .kinematics import Layout, arm_chain
from .params import UVMSParams

SX = ca.SX


@dataclass(frozen=True)
class ModelOptions:
    """Switches for the hydrodynamic parts (all on for the physical model)."""

    added_mass: bool = True
    damping: bool = True  # vehicle damping and link Morison drag
    buoyancy: bool = True


@dataclass
class Body:
    name: str
    J: SX  # body Jacobian, 6 x n_r (maps zeta to the body twist)
    R_O: SX  # orientation in {O}
    p_O: SX  # origin position in {O}
    M_rb: np.ndarray
    M_a: np.ndarray
    mass: float
    com: np.ndarray
    volume: float
    cob: np.ndarray


@dataclass(frozen=True)
class BodySymbols:
    """Symbols that replace one body's constants in the parametric model
    (modeling/parametric.py): the dynamic parameters become runtime inputs."""

    inertia: SX  # 6x6 M_RB + M_A in the body frame
    weight: SX  # (m - rho V) g: net weight (N)
    moment: SX  # (m c - rho V c_B) g: first moment of the net weight (N m)
    drag: SX | None  # rho C_d r of a link's Morison drag (None for the vehicle)


@dataclass(frozen=True)
class DynamicSymbols:
    bodies: list[BodySymbols]  # vehicle, working arm links, clamping arm links
    linear_damping: SX  # (6) vehicle
    quadratic_damping: SX  # (6) vehicle


@dataclass
class DynamicsSX:
    q_r: SX
    zeta: SX
    M_rb: SX
    M_a: SX
    C_rb: SX  # C_RB(q, zeta) zeta
    C_a: SX  # C_A(q, zeta) zeta
    D: SX  # D(q, zeta) zeta
    g_gravity: SX
    g_buoyancy: SX
    potential: SX
    bodies: list[Body]
    # The same M and bias assembled with each body's M_RB + M_A and gravity + buoyancy summed
    # before the projection J^T (.) J: one congruence per body instead of two, about a quarter
    # fewer operations in the constrained dynamics; the split terms above serve the tests.
    M_total: SX
    bias_total: SX
    # Per body: 6x6 inertia M_RB + M_A and the body-frame bias wrench (M_b a_bias + gyroscopic
    # - restoring - link drag), so that bias_total = sum J_b^T w_b + [vehicle damping; 0].
    # The constrained dynamics projects them with the reduced Jacobians J_b F directly.
    body_inertias: list[np.ndarray]  # SX in the parametric build
    body_wrenches: list[SX]
    vehicle_damping: SX

    @property
    def M(self) -> SX:
        return self.M_total

    @property
    def restoring(self) -> SX:
        return self.g_gravity + self.g_buoyancy

    @property
    def bias(self) -> SX:
        """C(q, zeta) zeta + D(q, zeta) zeta + g(q)."""
        return self.bias_total


def _bodies(params: UVMSParams, lay: Layout, q_r: SX, opts: ModelOptions) -> list[Body]:
    rho = params.water_density
    eta = q_r[0:6]
    R_OB = sp.rpy_matrix(eta[3:6])
    p_OB = eta[0:3]
    ve = params.vehicle
    bodies = [Body(
        name="vehicle", J=ca.horzcat(SX.eye(6), SX.zeros(6, lay.n_r - 6)), R_O=R_OB, p_O=p_OB,
        M_rb=sp.spatial_inertia(ve.mass, ve.center_of_gravity, ve.inertia),
        M_a=np.diag(ve.added_mass) if opts.added_mass else np.zeros((6, 6)),
        mass=ve.mass, com=ve.center_of_gravity, volume=ve.displaced_volume,
        cob=ve.center_of_buoyancy)]
    for arm, sl in ((params.working, lay.q_w), (params.clamping, lay.q_c)):
        q = q_r[sl]
        frames = arm_chain(arm, q)[0]
        J_parent = bodies[0].J
        for fr, jp in zip(frames, arm.joints, strict=True):
            col = SX.zeros(6, lay.n_r)
            col[3:6, sl.start + fr.index] = ca.DM(jp.axis)
            J = sp.inverse_adjoint(fr.R_rel, fr.p_rel) @ J_parent + col
            M_a = (hd.cylinder_added_mass(jp.link_length, jp.link_radius, jp.link_direction, rho,
                                          jp.link_added_mass_coefficient)
                   if opts.added_mass else np.zeros((6, 6)))
            bodies.append(Body(
                name=jp.name, J=J, R_O=R_OB @ fr.R, p_O=p_OB + R_OB @ fr.p,
                M_rb=sp.spatial_inertia(jp.link_mass, jp.link_com, jp.link_inertia), M_a=M_a,
                mass=jp.link_mass, com=jp.link_com, volume=jp.link_displaced_volume,
                cob=jp.link_center_of_buoyancy))
            J_parent = J
    return bodies


def build_dynamics(params: UVMSParams, opts: ModelOptions = ModelOptions(),
                   symbols: DynamicSymbols | None = None) -> DynamicsSX:
    """The dynamics with the parameter file's constants, or, with ``symbols``, with the
    inertias, net weights, link drag and hull damping of the constrained dynamics
    (body_inertias, body_wrenches, vehicle_damping) as symbols; the split terms (M_rb, C_a,
    g_gravity, ...) keep the file's numbers either way."""
    lay = Layout(params.n_w, params.n_c)
    q_r = SX.sym("q_r", lay.n_r)
    zeta = SX.sym("zeta", lay.n_r)
    q_joints, qd_joints = q_r[6:], zeta[6:]
    bodies = _bodies(params, lay, q_r, opts)
    rho, grav = params.water_density, params.gravity
    down = ca.DM([0.0, 0.0, 1.0])  # NED: gravity points along +z of {O}

    M_rb = SX.zeros(lay.n_r, lay.n_r)
    M_a = SX.zeros(lay.n_r, lay.n_r)
    C_rb = SX.zeros(lay.n_r)
    C_a = SX.zeros(lay.n_r)
    D = SX.zeros(lay.n_r)
    g_grav = SX.zeros(lay.n_r)
    g_buoy = SX.zeros(lay.n_r)
    potential = SX.zeros(1)
    M_total = SX.zeros(lay.n_r, lay.n_r)
    inertias: list[np.ndarray] = []
    wrenches: list[SX] = []
    for i_body, b in enumerate(bodies):
        V = b.J @ zeta
        # Body-frame acceleration at zeta_dot = 0: J depends on the joint angles only.
        a_bias = ca.jtimes(V, q_joints, qd_joints)
        Jt = b.J.T
        M_b = ca.DM(b.M_rb + (b.M_a if opts.added_mass else 0.0))
        M_total += Jt @ M_b @ b.J
        f_w = (b.mass - (rho * b.volume if opts.buoyancy else 0.0)) * grav * (b.R_O.T @ down)
        m_w = ca.cross(ca.DM(b.mass * b.com - (rho * b.volume * b.cob if opts.buoyancy
                                               else 0.0)) * grav, b.R_O.T @ down)
        if symbols is None:
            inertias.append(np.array(M_b))
        else:
            s = symbols.bodies[i_body]
            M_b = s.inertia
            f_w = s.weight * (b.R_O.T @ down)
            m_w = ca.cross(s.moment, b.R_O.T @ down)
            inertias.append(M_b)
        wrenches.append(M_b @ a_bias + sp.gyroscopic_wrench(V, M_b @ V) - ca.vertcat(f_w, m_w))
        M_rb += Jt @ ca.DM(b.M_rb) @ b.J
        C_rb += Jt @ (ca.DM(b.M_rb) @ a_bias + sp.gyroscopic_wrench(V, ca.DM(b.M_rb) @ V))
        if opts.added_mass:
            M_a += Jt @ ca.DM(b.M_a) @ b.J
            C_a += Jt @ (ca.DM(b.M_a) @ a_bias + sp.gyroscopic_wrench(V, ca.DM(b.M_a) @ V))
        f_g = b.mass * grav * (b.R_O.T @ down)
        g_grav -= Jt @ ca.vertcat(f_g, ca.cross(ca.DM(b.com), f_g))
        potential -= b.mass * grav * (b.p_O + b.R_O @ ca.DM(b.com))[2]
        if opts.buoyancy:
            f_b = -rho * b.volume * grav * (b.R_O.T @ down)
            g_buoy -= Jt @ ca.vertcat(f_b, ca.cross(ca.DM(b.cob), f_b))
            potential += rho * b.volume * grav * (b.p_O + b.R_O @ ca.DM(b.cob))[2]
    vehicle_damping = SX.zeros(6)
    if opts.damping:
        ve = params.vehicle
        vehicle_damping = hd.vehicle_damping_force(
            zeta[0:6], ve.linear_damping if symbols is None else symbols.linear_damping,
            ve.quadratic_damping if symbols is None else symbols.quadratic_damping)
        D += ca.vertcat(vehicle_damping, SX.zeros(lay.n_r - 6))
        joints = [*params.working.joints, *params.clamping.joints]
        for i, (b, jp) in enumerate(zip(bodies[1:], joints, strict=True)):
            w = hd.cylinder_drag_wrench(b.J @ zeta, jp.link_length, jp.link_radius,
                                        jp.link_direction, rho, jp.link_drag_coefficient)
            D -= b.J.T @ w
            if symbols is not None:
                k_drag = symbols.bodies[i + 1].drag
                assert k_drag is not None
                w = hd.cylinder_drag_wrench_k(b.J @ zeta, jp.link_length, jp.link_direction,
                                              k_drag)
            wrenches[i + 1] = wrenches[i + 1] - w
    bias_total = ca.vertcat(vehicle_damping, SX.zeros(lay.n_r - 6))
    for b, w in zip(bodies, wrenches, strict=True):
        bias_total += b.J.T @ w
    return DynamicsSX(q_r=q_r, zeta=zeta, M_rb=M_rb, M_a=M_a, C_rb=C_rb, C_a=C_a, D=D,
                      g_gravity=g_grav, g_buoyancy=g_buoy, potential=potential, bodies=bodies,
                      M_total=M_total, bias_total=bias_total, body_inertias=inertias,
                      body_wrenches=wrenches, vehicle_damping=vehicle_damping)
