"""The UVMS model: every symbolic quantity as a named CasADi Function.

This is the single source of truth that the controller, the code generator, the FMUs and
the firmware consume. ``build_model`` validates the geometry (closure at the start posture,
conditioning of G_v along the valve task) before returning.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import dynamics as dyn
from .kinematics import KinematicsSX, Layout, Scene, arm_chain, build_kinematics, derive_scene
from .params import UVMSParams

SX = ca.SX


@dataclass
class UVMSModel:
    params: UVMSParams
    options: dyn.ModelOptions
    layout: Layout
    scene: Scene
    functions: dict[str, ca.Function] = field(default_factory=dict)
    build_seconds: float = 0.0
    # The nominal valve-task path found by the geometry check (modeling.assembly.TaskPath;
    # None when the model was built without checks).
    task: object | None = None

    def __getitem__(self, name: str) -> ca.Function:
        return self.functions[name]

    def eval(self, name: str, *args: object) -> np.ndarray | tuple[np.ndarray, ...]:
        """Evaluate a Function numerically and return numpy arrays (vectors flattened).

        A ``valve_friction`` argument must be [T_c >= 0, b >= 0, w > 0] (N m, N m s/rad,
        rad/s), the domain the generated C enforces too: w = 0 would divide by zero in
        tanh(q_v_dot / w) and come back as NaN rather than as an error."""
        f = self.functions[name]
        for i in range(min(f.n_in(), len(args))):
            if f.name_in(i) == "valve_friction":
                check_valve_friction(args[i], f"{name}: valve_friction")
        out = f(*args)
        outs = out if isinstance(out, tuple) else (out,)
        conv = tuple(_np(o) for o in outs)
        return conv[0] if len(conv) == 1 else conv

    def op_counts(self) -> dict[str, int]:
        return {n: int(f.n_instructions()) for n, f in self.functions.items()}


def _np(x: ca.DM) -> np.ndarray:
    """Column vectors become 1-D arrays and 1x1 results 0-D arrays; matrices stay 2-D."""
    a = np.array(x)
    if a.shape == (1, 1):
        return a.reshape(())
    return a.ravel() if a.ndim == 2 and a.shape[1] == 1 else a


def _transform(R: SX, p: SX) -> SX:
    return ca.vertcat(ca.horzcat(R, p), ca.horzcat(SX.zeros(1, 3), SX.ones(1, 1)))


def check_valve_friction(friction: object, what: str = "valve_friction") -> None:
    """ValueError unless friction is a finite [T_c >= 0, b >= 0, w > 0]."""
    v = np.asarray(friction, dtype=float).ravel()
    if v.shape != (3,) or not np.isfinite(v).all() or v[0] < 0 or v[1] < 0 or not v[2] > 0:
        raise ValueError(f"{what} must be finite [coulomb >= 0 N m, viscous >= 0 N m s/rad, "
                         f"smoothing_speed > 0 rad/s], got {v.tolist()}")


def valve_friction_torque(q_v_dot: SX, friction: SX) -> SX:
    """Resisting torque of the valve: smoothed Coulomb plus viscous.

    friction = [coulomb (N m), viscous (N m s/rad), smoothing speed (rad/s)].
    """
    return friction[0] * ca.tanh(q_v_dot / friction[2]) + friction[1] * q_v_dot


def _kinematic_functions(k: KinematicsSX, params: UVMSParams) -> dict[str, ca.Function]:
    lay = k.layout
    q = k.q_all
    G_u = k.G[:, lay.independent]
    G_v = k.G[:, lay.dependent]
    q_w = SX.sym("q_w", lay.n_w)
    q_c = SX.sym("q_c", lay.n_c)
    _, R_E, p_E = arm_chain(params.working, q_w)
    _, R_C, p_C = arm_chain(params.clamping, q_c)
    f = {}
    f["working_arm_fk"] = ca.Function("working_arm_fk", [q_w], [_transform(R_E, p_E)],
                                      ["q_w"], ["T_BE"])
    f["clamping_arm_fk"] = ca.Function("clamping_arm_fk", [q_c], [_transform(R_C, p_C)],
                                       ["q_c"], ["T_BC"])
    for name, expr in (("closure", k.g), ("constraint_jacobian", k.G), ("G_u", G_u),
                       ("G_v", G_v), ("Lambda", k.Lambda), ("Gamma", k.Gamma), ("J_f", k.J_f),
                       ("J_b", k.J_b), ("F", k.F)):
        f[name] = ca.Function(name, [q], [expr], ["q_all"], [name])
    f["vehicle_pose_via_working_arm"] = ca.Function(
        "vehicle_pose_via_working_arm", [q], [k.eta_w], ["q_all"], ["eta_w"])
    f["vehicle_pose_via_clamping_arm"] = ca.Function(
        "vehicle_pose_via_clamping_arm", [q], [k.eta_c], ["q_all"], ["eta_c"])
    return f


def _dynamic_functions(d: dyn.DynamicsSX, k: KinematicsSX) -> dict[str, ca.Function]:
    lay = k.layout
    q_r, zeta = d.q_r, d.zeta
    f: dict[str, ca.Function] = {}
    for name, expr in (("mass_matrix", d.M), ("mass_matrix_rigid", d.M_rb),
                       ("added_mass_matrix", d.M_a)):
        f[name] = ca.Function(name, [q_r], [expr], ["q_r"], ["M"])
    for name, expr in (("coriolis_rigid", d.C_rb), ("coriolis_added", d.C_a),
                       ("damping", d.D), ("bias_forces", d.bias)):
        f[name] = ca.Function(name, [q_r, zeta], [expr], ["q_r", "zeta"], [name])
    for name, expr in (("gravity", d.g_gravity), ("buoyancy", d.g_buoyancy),
                       ("restoring", d.restoring)):
        f[name] = ca.Function(name, [q_r], [expr], ["q_r"], [name])
    kinetic = 0.5 * ca.dot(zeta, d.M @ zeta)
    f["energy"] = ca.Function("energy", [q_r, zeta], [kinetic, d.potential],
                              ["q_r", "zeta"], ["kinetic", "potential"])

    q_u_dot = SX.sym("q_u_dot", lay.n_w)
    tau_r = SX.sym("tau_r", lay.n_r)
    f_d = SX.sym("f_d", 6)
    friction = SX.sym("valve_friction", 3)
    M_hat, n_hat, q_u_ddot, q_all_dot = constrained_dynamics_exprs(d, k, q_u_dot, tau_r, f_d,
                                                                   friction)
    q_all = k.q_all
    f["M_hat"] = ca.Function("M_hat", [q_all], [M_hat], ["q_all"], ["M_hat"])
    f["n_hat"] = ca.Function("n_hat", [q_all, q_u_dot], [n_hat], ["q_all", "q_u_dot"],
                             ["n_hat"])
    q_v_dot_sym = SX.sym("q_v_dot")
    f["valve_friction"] = ca.Function(
        "valve_friction", [q_v_dot_sym, friction],
        [valve_friction_torque(q_v_dot_sym, friction)], ["q_v_dot", "valve_friction"],
        ["tau_valve"])
    f["constrained_forward_dynamics"] = ca.Function(
        "constrained_forward_dynamics", [q_all, q_u_dot, tau_r, f_d, friction],
        [q_u_ddot, q_all_dot],
        ["q_all", "q_u_dot", "tau_r", "f_d", "valve_friction"], ["q_u_ddot", "q_all_dot"])
    return f


def constrained_dynamics_exprs(d: dyn.DynamicsSX, k: KinematicsSX, q_u_dot: SX, tau_r: SX,
                               f_d: SX, friction: SX) -> tuple[SX, SX, SX, SX]:
    """(M_hat, n_hat, q_u_ddot, q_all_dot) of the constrained dynamics in k.q_all and the given
    symbols (Cheng et al. 2003; DESIGN.md 2.4)."""
    lay = k.layout
    q_r, zeta = d.q_r, d.zeta
    q_all, F, J_f, J_b = k.q_all, k.F, k.J_f, k.J_b
    q_r_of_all = q_all[0:lay.n_r]
    zeta_c = F @ q_u_dot
    q_all_dot = k.Lambda @ q_u_dot
    zeta_dot_bias = ca.jtimes(zeta_c, q_all, q_all_dot)  # F_dot q_u_dot
    # M_hat = F^T M F and n_hat = F^T (M F_dot q_u_dot + bias), body by body with the reduced
    # Jacobians J_b F (6 x n_u): the 12 x 12 M is never formed (about 40 % fewer operations).
    def at_all(e: SX) -> SX:
        return ca.substitute(ca.substitute(e, zeta, zeta_c), q_r, q_r_of_all)

    M_hat = SX.zeros(lay.n_w, lay.n_w)
    n_hat = F[0:6, :].T @ at_all(d.vehicle_damping)
    for body, M_b, w_b in zip(d.bodies, d.body_inertias, d.body_wrenches, strict=True):
        J_body = at_all(body.J)
        JF = J_body @ F
        M_c = M_b if isinstance(M_b, SX) else ca.DM(M_b)  # SX: the parametric model
        M_hat += JF.T @ (M_c @ JF)
        n_hat += JF.T @ (M_c @ (J_body @ zeta_dot_bias) + at_all(w_b))
    # Exactly symmetric: the lower triangle is the upper one (fewer operations, too).
    M_hat = ca.triu(M_hat) + ca.triu(M_hat, False).T
    q_v_dot = J_f @ q_u_dot
    tau_valve = valve_friction_torque(q_v_dot, friction)
    generalized = F.T @ tau_r + J_b.T @ f_d - J_f.T @ tau_valve
    q_u_ddot = ca.solve(M_hat, generalized - n_hat)
    return M_hat, n_hat, q_u_ddot, q_all_dot


def build_model(params: UVMSParams, options: dyn.ModelOptions | None = None,
                check: bool = True) -> UVMSModel:
    """Build every Function from validated parameters.

    With ``check`` the geometry is validated along the valve task (see
    ``modeling.assembly.check_geometry``); a ParameterError names the failing field.
    """
    t0 = time.perf_counter()
    opts = options or dyn.ModelOptions()
    scene = derive_scene(params)
    kin = build_kinematics(params, scene)
    dynamics = dyn.build_dynamics(params, opts)
    model = UVMSModel(params=params, options=opts, layout=kin.layout, scene=scene)
    model.functions.update(_kinematic_functions(kin, params))
    model.functions.update(_dynamic_functions(dynamics, kin))
    if check:
        from .assembly import check_geometry

        model.task = check_geometry(model)
    model.build_seconds = time.perf_counter() - t0
    return model


def nominal_friction(params: UVMSParams) -> np.ndarray:
    v = params.valve
    return np.array([v.coulomb_friction, v.viscous_friction, v.friction_smoothing_speed])
