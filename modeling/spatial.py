"""Symbolic rigid-body algebra on CasADi SX.

Conventions: twists and wrenches are [linear; angular] (Fossen, Pinocchio), rotations are
3x3 matrices, Euler angles are Fossen's zyx (R = Rz(psi) Ry(theta) Rx(phi)).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

SX = ca.SX


def skew(v: SX) -> SX:
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


def rot_x(a: SX | float) -> SX:
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def rot_y(a: SX | float) -> SX:
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def rot_z(a: SX | float) -> SX:
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def rpy_matrix(rpy: SX | np.ndarray) -> SX:
    """Fossen zyx: R = Rz(psi) Ry(theta) Rx(phi)."""
    return rot_z(rpy[2]) @ rot_y(rpy[1]) @ rot_x(rpy[0])


def snap_rotation(R: np.ndarray, tol: float = 1e-14) -> np.ndarray:
    """R with entries within tol of 0 or +-1 made exact.

    Constant frames such as rpy = [pi, 0, 0] evaluate to entries like 1.2e-16; left in, each
    one costs symbolic multiplications in every expression through that frame (and in the
    generated C), for a rotation that differs from the exact one by 1e-16 rad.
    """
    R = np.array(R, dtype=float)
    R[np.abs(R) < tol] = 0.0
    unit = np.abs(np.abs(R) - 1.0) < tol
    R[unit] = np.sign(R[unit])
    return R


def constant_rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """Numeric zyx rotation, evaluated once so constant frames do not cost symbolic work."""
    return snap_rotation(np.array(ca.DM(rpy_matrix(ca.DM(rpy)))))


def axis_angle(axis: np.ndarray, q: SX) -> SX:
    """Rotation about a constant unit axis: rot_x/y/z (or its transpose) for a signed
    coordinate axis, else Rodrigues' c I + s [k]x + (1 - c) k k^T (no 1 - (1 - cos q) terms
    on the diagonal, which CasADi would not simplify)."""
    k = np.asarray(axis, dtype=float)
    for i, rot in enumerate((rot_x, rot_y, rot_z)):
        e = np.zeros(3)
        e[i] = 1.0
        for sign in (1.0, -1.0):
            if np.array_equal(k, sign * e):
                return rot(q) if sign > 0 else rot(q).T
    c, s = ca.cos(q), ca.sin(q)
    kd = ca.DM(k)
    return c * ca.DM.eye(3) + s * skew(kd) + (1 - c) * ca.DM(np.outer(k, k))


def rpy_from_matrix(R: SX) -> SX:
    """Fossen zyx angles [phi, theta, psi] of a rotation matrix (|theta| < 90 deg)."""
    phi = ca.atan2(R[2, 1], R[2, 2])
    theta = -ca.asin(R[2, 0])
    psi = ca.atan2(R[1, 0], R[0, 0])
    return ca.vertcat(phi, theta, psi)


def wrap_angle(a: SX) -> SX:
    """Angle difference mapped to (-pi, pi]; smooth, with unit derivative, away from +-pi."""
    return ca.atan2(ca.sin(a), ca.cos(a))


def euler_rate_matrix(rpy: SX) -> SX:
    """T(Theta) with Theta_dot = T(Theta) omega_body (Fossen 2011, eq. 2.41)."""
    phi, theta = rpy[0], rpy[1]
    sp, cp, ct, tt = ca.sin(phi), ca.cos(phi), ca.cos(theta), ca.tan(theta)
    return ca.vertcat(
        ca.horzcat(1, sp * tt, cp * tt),
        ca.horzcat(0, cp, -sp),
        ca.horzcat(0, sp / ct, cp / ct),
    )


def euler_rate_matrix_inverse(rpy: SX) -> SX:
    """T(Theta)^-1: omega_body = T^-1 Theta_dot, singular only at theta = +-90 deg."""
    phi, theta = rpy[0], rpy[1]
    sp, cp, st, ct = ca.sin(phi), ca.cos(phi), ca.sin(theta), ca.cos(theta)
    return ca.vertcat(
        ca.horzcat(1, 0, -st),
        ca.horzcat(0, cp, ct * sp),
        ca.horzcat(0, -sp, ct * cp),
    )


def inverse_adjoint(R: SX, p: SX) -> SX:
    """6x6 map of a parent-frame twist to the child frame, child pose (R, p) in the parent."""
    Rt = R.T
    return ca.vertcat(ca.horzcat(Rt, -Rt @ skew(p)), ca.horzcat(SX.zeros(3, 3), Rt))


def gyroscopic_wrench(V: SX, h: SX) -> SX:
    """-ad_V^T h = [w x p; w x l + v x p] for twist V = [v; w] and momentum h = [p; l].

    The body-frame Newton-Euler (and Kirchhoff, for added mass) equations read
    wrench = M V_dot + gyroscopic_wrench(V, M V).
    """
    v, w = V[0:3], V[3:6]
    p, l = h[0:3], h[3:6]
    return ca.vertcat(ca.cross(w, p), ca.cross(w, l) + ca.cross(v, p))


def spatial_inertia(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """6x6 rigid-body inertia about the frame origin (Fossen's M_RB form)."""
    c = np.asarray(com, dtype=float)
    S = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    I_o = inertia_com - mass * S @ S
    return np.block([[mass * np.eye(3), -mass * S], [mass * S, I_o]])
