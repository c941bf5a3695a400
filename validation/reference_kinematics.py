"""Independent numpy reference of the closed-loop UVMS kinematics (DESIGN.md 4, rung 1).

Nothing here comes from the symbolic model: rotations, the arm forward kinematics (4x4
homogeneous transforms), the scene, the closure g, the closure solver (scipy root finder) and
every Jacobian (central finite differences) are written from the conventions documented in
``modeling/kinematics.py`` and ``params/default.toml``. Only the parameter dataclasses and
their loader are shared with ``modeling``.

Conventions (DESIGN.md 2.1-2.3):

* q_all = [x y z phi theta psi, q_w (n_w), q_c (n_c), q_v]; q_u = q_w.
* Euler angles are Fossen's zyx: R = Rz(psi) Ry(theta) Rx(phi).
* Arm chain: joint 1 sits at ``mount_position`` rotated by ``mount_rpy``; joint i > 1 sits at
  the end of link i-1. Each joint frame is then rotated by its ``origin_rpy`` and by q_i about
  its ``axis``; link i runs ``link_length * link_direction`` in joint frame i. The tool frame is
  at the end of the last link, rotated by ``tool_rpy``.
* Scene: the clamping arm's grip is the origin of {O}; the working arm's end effector {E}
  sits on the valve rim at radius ``wheel_radius`` on the x axis of the rotating valve frame,
  rotated by ``grip_rpy``; the valve frame is R_V0 Rz(q_v) about the valve centre.
* g = [eta_w - eta (angles wrapped); clamp point in {O}; -(yaw error of the clamp frame)]
  (10 equations; the clamp holds a point and a heading).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from modeling.params import Arm, UVMSParams, load_params

from .rotations import (
    axis_rotation,
    homogeneous,
    inverse_homogeneous,
    rot_z,
    rpy_from_rotation,
    vee,
    wrap,
)
from .rotations import rpy_matrix as rpy_rotation

__all__ = [
    "ClosureError",
    "ReferenceJacobians",
    "ReferenceKinematics",
    "ReferenceScene",
    "axis_rotation",
    "load_params",
    "rpy_from_rotation",
    "rpy_rotation",
    "wrap",
]

CLOSURE_TOL = 1e-14  # max |g| accepted from the reference closure solver (m / rad)
FD_STEP_G = 1e-5  # central-difference step for G = dg/dq_all
FD_STEP_LAMBDA = 1e-5  # central-difference step in q_u for the re-solved closure


class ClosureError(RuntimeError):
    """The reference root finder did not close the loop."""


# --------------------------------------------------------------------------- arms


def arm_tool_transform(arm: Arm, q: np.ndarray) -> np.ndarray:
    """T_B,tool of one arm at joint angles ``q`` (4x4, in the vehicle body frame)."""
    T = homogeneous(rpy_rotation(arm.mount_rpy), arm.mount_position)
    for i, joint in enumerate(arm.joints):
        if i > 0:  # joint i sits at the end of link i-1
            T = T @ homogeneous(np.eye(3), arm.joints[i - 1].link_length
                                * np.asarray(arm.joints[i - 1].link_direction))
        T = T @ homogeneous(rpy_rotation(joint.origin_rpy), np.zeros(3))
        T = T @ homogeneous(axis_rotation(joint.axis, float(q[i])), np.zeros(3))
    last = arm.joints[-1]
    T = T @ homogeneous(np.eye(3), last.link_length * np.asarray(last.link_direction))
    return T @ homogeneous(rpy_rotation(arm.tool_rpy), np.zeros(3))


# --------------------------------------------------------------------------- scene


@dataclass(frozen=True)
class ReferenceScene:
    valve_centre: np.ndarray
    valve_base_rotation: np.ndarray  # R_OV at q_v = 0
    clamp_rotation: np.ndarray  # orientation of the clamp frame in {O} (origin at {O})
    start_q_all: np.ndarray


def rim_transform(params: UVMSParams) -> np.ndarray:
    """T_VE: {E} on the rim at radius r on the valve frame's x axis, rotated by grip_rpy."""
    return homogeneous(rpy_rotation(params.valve.grip_rpy),
                       np.array([params.valve.wheel_radius, 0.0, 0.0]))


def derive_reference_scene(params: UVMSParams) -> ReferenceScene:
    """Place pipe grip and valve so the loop closes exactly at the start posture.

    Stated ``vehicle_position`` / ``valve.centre`` values, if present, are used as given (the
    model checks them against the derived ones within its own tolerance).
    """
    st = params.start
    T_BC = arm_tool_transform(params.clamping, st.q_c)
    R_OB = rpy_rotation(st.vehicle_rpy)
    # Clamp grip at the origin of {O}: p_OB + R_OB p_BC = 0.
    p_OB = -R_OB @ T_BC[:3, 3]
    if st.vehicle_position is not None:
        p_OB = np.asarray(st.vehicle_position, dtype=float)
    T_OB = homogeneous(R_OB, p_OB)
    T_OE = T_OB @ arm_tool_transform(params.working, st.q_w)
    T_OV = T_OE @ inverse_homogeneous(rim_transform(params))  # valve frame at q_v0
    centre = T_OV[:3, 3].copy()
    if params.valve.centre is not None:
        centre = np.asarray(params.valve.centre, dtype=float)
    R_V0 = T_OV[:3, :3] @ rot_z(st.q_v).T
    q_all = np.concatenate([p_OB, st.vehicle_rpy, st.q_w, st.q_c, [st.q_v]])
    return ReferenceScene(valve_centre=centre, valve_base_rotation=R_V0,
                          clamp_rotation=R_OB @ T_BC[:3, :3], start_q_all=q_all)


# --------------------------------------------------------------------------- closure


@dataclass(frozen=True)
class ReferenceJacobians:
    """Finite-difference Jacobians at one closed configuration."""

    q_all: np.ndarray
    G: np.ndarray  # dg/dq_all (10 x n_all)
    Lambda: np.ndarray  # dq_all/dq_u (n_all x n_u)
    Gamma: np.ndarray  # active rows of Lambda (n_r x n_u)
    J_f: np.ndarray  # valve row (1 x n_u)
    J_b: np.ndarray  # vehicle body twist [v; omega] per unit q_u_dot (6 x n_u)
    F: np.ndarray  # [J_b; joint rows of Lambda]


class ReferenceKinematics:
    """Closed-loop kinematics of the UVMS computed with plain numpy and scipy."""

    def __init__(self, params: UVMSParams) -> None:
        self.params = params
        self.scene = derive_reference_scene(params)
        self.n_w = len(params.working.joints)
        self.n_c = len(params.clamping.joints)
        self.n_all = 6 + self.n_w + self.n_c + 1
        self.n_r = self.n_all - 1
        self.i_v = self.n_all - 1
        self.independent = np.arange(6, 6 + self.n_w)
        self.dependent = np.array([*range(6), *range(6 + self.n_w, self.n_all)])
        self._T_VE = rim_transform(params)

    # ----------------------------------------------------------------- poses

    def split(self, q_all: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        q = np.asarray(q_all, dtype=float)
        n_w = self.n_w
        return q[0:6], q[6:6 + n_w], q[6 + n_w:6 + n_w + self.n_c], float(q[self.i_v])

    def vehicle_via_working_arm(self, q_w: np.ndarray, q_v: float) -> np.ndarray:
        """T_OB reached back from the valve grip through the working arm."""
        sc = self.scene
        T_OV = homogeneous(sc.valve_base_rotation @ rot_z(q_v), sc.valve_centre)
        T_OE = T_OV @ self._T_VE
        return T_OE @ inverse_homogeneous(arm_tool_transform(self.params.working, q_w))

    def clamp_pose(self, eta: np.ndarray, q_c: np.ndarray) -> np.ndarray:
        """T_OC of the clamp frame given the vehicle pose eta."""
        T_OB = homogeneous(rpy_rotation(eta[3:6]), eta[0:3])
        return T_OB @ arm_tool_transform(self.params.clamping, q_c)

    def g(self, q_all: np.ndarray) -> np.ndarray:
        """Closure residual with the equation order of modeling.kinematics (10 entries):
        the working arm gives the full vehicle pose; the clamp point must sit at the origin of
        {O} (with the model's sign: vehicle origin reached through the clamp minus p) and the
        clamp frame must keep its start heading."""
        eta, q_w, q_c, q_v = self.split(q_all)
        T_w = self.vehicle_via_working_arm(q_w, q_v)
        T_c = self.clamp_pose(eta, q_c)
        R0 = self.scene.clamp_rotation
        yaw_error = wrap(np.arctan2(T_c[1, 0], T_c[0, 0]) - np.arctan2(R0[1, 0], R0[0, 0]))
        return np.concatenate([
            T_w[:3, 3] - eta[0:3],
            wrap(rpy_from_rotation(T_w[:3, :3]) - eta[3:6]),
            -T_c[:3, 3],
            [-yaw_error],
        ])

    def G(self, q_all: np.ndarray, h: float = FD_STEP_G) -> np.ndarray:
        """dg/dq_all by central differences."""
        q0 = np.asarray(q_all, dtype=float)
        out = np.empty((10, self.n_all))
        for i in range(self.n_all):
            e = np.zeros(self.n_all)
            e[i] = h
            # The angle rows are wrapped; their difference is small, so wrap it again.
            out[:, i] = self._dg(self.g(q0 + e), self.g(q0 - e)) / (2.0 * h)
        return out

    @staticmethod
    def _dg(g_plus: np.ndarray, g_minus: np.ndarray) -> np.ndarray:
        d = g_plus - g_minus
        d[3:6] = wrap(d[3:6])
        d[9] = wrap(d[9])
        return d

    def _G_dep(self, q_all: np.ndarray, h: float = FD_STEP_G) -> np.ndarray:
        q0 = np.asarray(q_all, dtype=float)
        out = np.empty((10, len(self.dependent)))
        for k, i in enumerate(self.dependent):
            e = np.zeros(self.n_all)
            e[i] = h
            out[:, k] = self._dg(self.g(q0 + e), self.g(q0 - e)) / (2.0 * h)
        return out

    def solve_closure(self, q_u: np.ndarray, guess: np.ndarray,
                      tol: float = CLOSURE_TOL) -> np.ndarray:
        """Dependent coordinates closing the loop for ``q_u``, near ``guess``; returns q_all.

        MINPACK's hybrid Powell method (scipy ``root``) with a finite-difference Jacobian, then
        a few Newton steps to polish the residual below ``tol``.
        """
        q = np.array(guess, dtype=float)
        q[self.independent] = q_u
        dep = self.dependent

        def residual(x: np.ndarray) -> np.ndarray:
            qq = q.copy()
            qq[dep] = x
            return self.g(qq)

        def jac(x: np.ndarray) -> np.ndarray:
            qq = q.copy()
            qq[dep] = x
            return self._G_dep(qq)

        sol = root(residual, q[dep], jac=jac, method="hybr", tol=1e-15)
        q[dep] = sol.x
        r = self.g(q)
        for _ in range(5):
            if np.max(np.abs(r)) <= tol:
                break
            q[dep] -= np.linalg.solve(self._G_dep(q), r)
            r = self.g(q)
        if np.max(np.abs(r)) > tol:
            raise ClosureError(f"reference closure did not converge: max|g| = "
                               f"{np.max(np.abs(r)):.3g} ({sol.message})")
        return q

    # ----------------------------------------------------------------- Jacobians

    def jacobians(self, q_all: np.ndarray, h: float = FD_STEP_LAMBDA,
                  h_g: float = FD_STEP_G) -> ReferenceJacobians:
        """All finite-difference Jacobians at a closed configuration ``q_all``.

        Lambda: re-solve the closure at q_u +- h e_i. J_b: body twist of the vehicle from the
        same re-solved poses, v = R^T dp/dt and omega = vee(R^T dR/dt) (no Euler-rate matrix).
        """
        q0 = np.asarray(q_all, dtype=float)
        q_u0 = q0[self.independent]
        n_u = self.n_w
        R0 = rpy_rotation(q0[3:6])
        Lam = np.empty((self.n_all, n_u))
        J_b = np.empty((6, n_u))
        for i in range(n_u):
            e = np.zeros(n_u)
            e[i] = h
            qp = self.solve_closure(q_u0 + e, q0)
            qm = self.solve_closure(q_u0 - e, q0)
            d = qp - qm
            d[3:] = wrap(d[3:])  # every entry past the position is an angle
            Lam[:, i] = d / (2.0 * h)
            dR = (rpy_rotation(qp[3:6]) - rpy_rotation(qm[3:6])) / (2.0 * h)
            J_b[0:3, i] = R0.T @ (qp[0:3] - qm[0:3]) / (2.0 * h)
            J_b[3:6, i] = vee(R0.T @ dR)
        Gamma = Lam[:self.n_r, :]
        J_f = Lam[self.i_v:self.i_v + 1, :]
        F = np.vstack([J_b, Lam[6:self.n_r, :]])
        return ReferenceJacobians(q_all=q0, G=self.G(q0, h_g), Lambda=Lam, Gamma=Gamma,
                                  J_f=J_f, J_b=J_b, F=F)
