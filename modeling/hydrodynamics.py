"""Hydrodynamic and hydrostatic terms of one body (DESIGN.md 2.4).

Vehicle: Fossen's diagonal added mass at the body origin, linear plus quadratic damping.
Links: slender cylinders by strip theory (added mass normal to the axis, Morison drag on the
normal velocity), buoyancy at the centre of buoyancy. The fluid is at rest; the disturbance
enters as an external wrench.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

SX = ca.SX

# |u| is smoothed as sqrt(u.u + eps^2): keeps drag differentiable at rest for code generation
# and stays dissipative (force . velocity <= 0). The same eps serves as 1e-3 rad/s for the
# angular rates of the hull. Measured effect (tests/test_dynamics_pinocchio.py): about 3e-3
# relative in the generalized link drag at the slow valve-task speeds, where link points near
# the joints move at well under 3 cm/s; 2e-4 at 1 m/s.
SPEED_SMOOTHING = 1e-3  # m/s
GAUSS_POINTS = 4  # exact for the added-mass polynomial, < 1e-3 error on the drag integrand


def cylinder_added_mass(length: float, radius: float, direction: np.ndarray, rho: float,
                        coefficient: float) -> np.ndarray:
    """6x6 strip-theory added mass of a cylinder from the frame origin along ``direction``.

    Each strip of length ds at p = s d carries added mass m_a ds = C_a rho pi r^2 ds for the
    velocity normal to the axis; integrating [I, -S(p)]^T m_a P [I, -S(p)] over s in [0, L]:
      M_A = m_a [[L P, -L^2/2 S(d)], [L^2/2 S(d), L^3/3 P]],  P = I - d d^T.
    """
    d = np.asarray(direction, dtype=float)
    P = np.eye(3) - np.outer(d, d)
    S = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
    m_a = coefficient * rho * np.pi * radius**2
    L = length
    return m_a * np.block([[L * P, -(L**2 / 2) * S], [(L**2 / 2) * S, (L**3 / 3) * P]])


def smooth_abs(x: SX) -> SX:
    return ca.sqrt(x * x + SPEED_SMOOTHING**2)


def cylinder_drag_wrench(V: SX, length: float, radius: float, direction: np.ndarray, rho: float,
                         cd: float) -> SX:
    """Morison strip drag of a cylinder moving with body twist V in still water.

    Force per unit length: -1/2 rho C_d (2 r) |u_n| u_n on the normal velocity u_n; returns the
    resulting wrench about the frame origin (Gauss-Legendre along the axis).
    """
    return cylinder_drag_wrench_k(V, length, direction, 0.5 * rho * cd * 2.0 * radius)


def cylinder_drag_wrench_k(V: SX, length: float, direction: np.ndarray, k: float | SX) -> SX:
    """cylinder_drag_wrench with its coefficient k = rho C_d r (force per unit length per
    squared normal speed) given directly: a number, or a symbol when the drag is a runtime
    input of the parametric model (modeling/parametric.py)."""
    d = ca.DM(np.asarray(direction, dtype=float))
    v, w = V[0:3], V[3:6]
    nodes, weights = np.polynomial.legendre.leggauss(GAUSS_POINTS)
    wrench = SX.zeros(6)
    for x, wt in zip(nodes, weights, strict=True):
        s = 0.5 * length * (x + 1.0)
        p = s * d
        u = v + ca.cross(w, p)
        u_n = u - ca.dot(u, d) * d
        f = -k * ca.sqrt(ca.dot(u_n, u_n) + SPEED_SMOOTHING**2) * u_n
        wrench += 0.5 * length * wt * ca.vertcat(f, ca.cross(p, f))
    return wrench


def vehicle_damping_force(nu: SX, linear: np.ndarray | SX, quadratic: np.ndarray | SX) -> SX:
    """Fossen's D(nu) nu with diagonal linear and quadratic terms (LHS sign: resists motion).
    The coefficients are numbers, or symbols in the parametric model."""
    lin = linear if isinstance(linear, SX) else ca.DM(linear)
    quad = quadratic if isinstance(quadratic, SX) else ca.DM(quadratic)
    return lin * nu + quad * smooth_abs(nu) * nu
