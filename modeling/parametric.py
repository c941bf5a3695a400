"""The constrained plant with its dynamic parameters as runtime inputs (parameter studies).

The generated C and ``build_model`` bake every parameter into the expressions as constants.
For a study that varies masses, volumes, added mass, damping or link drag, rebuilding and
recompiling per sample is far too slow, so here the constrained dynamics are built once per
geometry with a vector ``theta`` of lumped dynamic parameters as an input:

* per body (vehicle, then the working and the clamping arm's links): the 21 entries of the
  upper triangle of its 6x6 inertia M_RB + M_A (row by row), the net weight (m - rho V) g
  and the first moment of the net weight (m c - rho V c_B) g (3);
* per link: the Morison drag coefficient rho C_d r;
* the hull's linear and quadratic damping (6 + 6).

``theta_values(params)`` computes theta from a parameter file with the model's own body
constants (``modeling.dynamics._bodies``), so every field that enters these (vehicle mass,
inertia, CG, CB, volume, added mass, damping; link mass, CoM, inertia, volume, CoB, radius, C_d,
C_a; water density, gravity) is a runtime input. Geometry (lengths, axes, mounts, the start
posture, the valve, the task) shapes the kinematics and stays baked in: it needs a new build.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import dynamics as dyn
from .kinematics import Layout, build_kinematics, derive_scene
from .model import constrained_dynamics_exprs
from .params import UVMSParams

SX = ca.SX
N_INERTIA = 21  # upper triangle of a symmetric 6x6


def _triu_index() -> list[tuple[int, int]]:
    return [(i, j) for i in range(6) for j in range(i, 6)]


@dataclass(frozen=True)
class ThetaLayout:
    n_bodies: int  # 1 + links

    @property
    def per_body(self) -> int:
        return N_INERTIA + 1 + 3

    @property
    def drag_start(self) -> int:
        return self.n_bodies * self.per_body

    @property
    def damping_start(self) -> int:
        return self.drag_start + self.n_bodies - 1

    @property
    def size(self) -> int:
        return self.damping_start + 12

    def names(self, body_names: list[str]) -> list[str]:
        out = []
        for b in body_names:
            out += [f"{b}.M[{i}][{j}]" for i, j in _triu_index()]
            out += [f"{b}.net_weight", *(f"{b}.net_moment[{i}]" for i in range(3))]
        out += [f"{b}.drag" for b in body_names[1:]]
        out += [f"vehicle.linear_damping[{i}]" for i in range(6)]
        out += [f"vehicle.quadratic_damping[{i}]" for i in range(6)]
        return out


def theta_layout(params: UVMSParams) -> ThetaLayout:
    return ThetaLayout(1 + params.n_w + params.n_c)


def theta_values(params: UVMSParams, opts: dyn.ModelOptions | None = None) -> np.ndarray:
    """theta of a parameter file, from the same body constants the model is built from."""
    opts = opts or dyn.ModelOptions()
    lay = Layout(params.n_w, params.n_c)
    bodies = dyn._bodies(params, lay, SX.sym("q_r", lay.n_r), opts)
    rho, g = params.water_density, params.gravity
    out: list[float] = []
    for b in bodies:
        M = b.M_rb + (b.M_a if opts.added_mass else 0.0)
        out += [float(M[i, j]) for i, j in _triu_index()]
        vol = b.volume if opts.buoyancy else 0.0
        out.append((b.mass - rho * vol) * g)
        out += list((b.mass * b.com - rho * vol * b.cob) * g)
    joints = [*params.working.joints, *params.clamping.joints]
    damping = opts.damping
    out += [rho * j.link_drag_coefficient * j.link_radius if damping else 0.0 for j in joints]
    ve = params.vehicle
    out += list(ve.linear_damping if damping else np.zeros(6))
    out += list(ve.quadratic_damping if damping else np.zeros(6))
    return np.array(out, dtype=float)


def _symbols(tl: ThetaLayout, theta: SX) -> dyn.DynamicSymbols:
    bodies = []
    for b in range(tl.n_bodies):
        base = b * tl.per_body
        M = SX.zeros(6, 6)
        for k, (i, j) in enumerate(_triu_index()):
            M[i, j] = theta[base + k]
            M[j, i] = theta[base + k]
        drag = None if b == 0 else theta[tl.drag_start + b - 1]
        bodies.append(dyn.BodySymbols(inertia=M, weight=theta[base + N_INERTIA],
                                      moment=theta[base + N_INERTIA + 1:base + tl.per_body],
                                      drag=drag))
    d0 = tl.damping_start
    return dyn.DynamicSymbols(bodies=bodies, linear_damping=theta[d0:d0 + 6],
                              quadratic_damping=theta[d0 + 6:d0 + 12])


@dataclass
class ParametricPlant:
    """forward(q_all, q_u_dot, tau_r, f_d, valve_friction, theta) -> (q_u_ddot, q_all_dot);
    M_hat(q_all, theta). Geometry from ``params``; theta_values(params) reproduces them."""

    params: UVMSParams
    layout: Layout
    theta: ThetaLayout
    forward: ca.Function
    M_hat: ca.Function


def build_parametric_plant(params: UVMSParams,
                           opts: dyn.ModelOptions | None = None) -> ParametricPlant:
    opts = opts or dyn.ModelOptions()
    tl = theta_layout(params)
    theta = SX.sym("theta", tl.size)
    scene = derive_scene(params)
    kin = build_kinematics(params, scene)
    d = dyn.build_dynamics(params, opts, _symbols(tl, theta))
    lay = kin.layout
    q_u_dot = SX.sym("q_u_dot", lay.n_w)
    tau_r = SX.sym("tau_r", lay.n_r)
    f_d = SX.sym("f_d", 6)
    friction = SX.sym("valve_friction", 3)
    M_hat, _, q_u_ddot, q_all_dot = constrained_dynamics_exprs(d, kin, q_u_dot, tau_r, f_d,
                                                               friction)
    q = kin.q_all
    fwd = ca.Function("parametric_forward_dynamics",
                      [q, q_u_dot, tau_r, f_d, friction, theta], [q_u_ddot, q_all_dot],
                      ["q_all", "q_u_dot", "tau_r", "f_d", "valve_friction", "theta"],
                      ["q_u_ddot", "q_all_dot"])
    mh = ca.Function("parametric_M_hat", [q, theta], [M_hat], ["q_all", "theta"], ["M_hat"])
    return ParametricPlant(params=params, layout=lay, theta=tl, forward=fwd, M_hat=mh)
