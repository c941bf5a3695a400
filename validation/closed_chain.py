"""Independent closed-chain simulation of the UVMS with Pinocchio (DESIGN.md 4, rung 2).

The open tree (vehicle free-flyer, both arms, massless valve joint) comes from
``validation.pinocchio_tree``; its mass matrix (CRBA) and nonlinear effects (RNEA at zero
acceleration) are Pinocchio's. The loop is closed by two welds written as equality
constraints on the WORLD spatial twists of frames:

* working-arm tool frame {E} welded to the valve rim grip frame (6 rows):
  J_E v - J_G v = 0,
* clamp tool frame welded to the pipe at the origin of {O} (6 rows): J_C v = 0.

At the acceleration level (WORLD spatial accelerations are the time derivatives of WORLD
twists): A a + gamma = 0 with gamma = dJ v from a zero-acceleration forward-kinematics pass.
The 12 rows have rank 10 in the planar default geometry (the clamp's roll/pitch rows repeat
what the working-arm weld already enforces), so the multipliers are not unique but the motion
is. The dynamics are solved in the null space of A (no multipliers): with an SVD
A = U S V^T of numerical rank r, N = V[:, r:] and a particular a_p = -A^+ gamma,

    a = a_p + N y,   (N^T M N) y = N^T (tau - b - M a_p).

Nothing here uses the CasADi model: the integrated state is (eta with Fossen Euler angles,
joint angles incl. the valve, pinocchio velocity v = [nu; q_w_dot; q_c_dot; q_v_dot]).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from modeling.params import UVMSParams

from .pinocchio_tree import UVMSTree, build_tree, eta_dot, mass_matrix, q_r_to_pin

TorqueLaw = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
RANK_TOLERANCE = 1e-9  # singular values below this fraction of the largest are dropped
WORLD = pin.ReferenceFrame.WORLD


@dataclass(frozen=True)
class ClosedChainTrajectory:
    t: np.ndarray  # (N,)
    q_all: np.ndarray  # (N, 13): [eta, q_w, q_c, q_v] (not projected)
    v: np.ndarray  # (N, 13): [nu, q_w_dot, q_c_dot, q_v_dot]
    weld_error: np.ndarray  # (N, 2): |log6| of the valve weld and of the clamp weld
    velocity_residual: np.ndarray  # (N,): max |A v|
    rank: np.ndarray  # (N,): numerical rank of A

    @property
    def q_u(self) -> np.ndarray:
        return self.q_all[:, 6:9]


class ClosedChainSimulator:
    """Numpy/Pinocchio closed-loop dynamics of the UVMS, hydrodynamics off."""

    def __init__(self, params: UVMSParams, valve_centre: np.ndarray,
                 valve_base_rotation: np.ndarray, clamp_rotation: np.ndarray) -> None:
        self.params = params
        self.tree: UVMSTree = build_tree(params, valve_centre=valve_centre,
                                         valve_base_rotation=valve_base_rotation,
                                         clamp_rotation=clamp_rotation)
        self.n_w = params.n_w
        self.n_c = params.n_c
        self.nv = self.tree.nv
        self.n_r = self.nv - 1
        self.u = list(range(6, 6 + self.n_w))  # independent joints (working arm)
        assert self.tree.valve_grip_frame is not None and self.tree.pipe_frame is not None

    # ------------------------------------------------------------------ kinematics
    def pin_q(self, q_all: np.ndarray) -> np.ndarray:
        return q_r_to_pin(q_all)

    def constraints(self, q_all: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (12 x nv) and gamma = dA v (12): WORLD twist welds and their bias accelerations."""
        m, d, t = self.tree.model, self.tree.data, self.tree
        q = self.pin_q(q_all)
        pin.computeJointJacobians(m, d, q)
        pin.forwardKinematics(m, d, q, v, np.zeros(self.nv))
        pin.updateFramePlacements(m, d)

        def jac(f: int) -> np.ndarray:
            return np.array(pin.getFrameJacobian(m, d, f, WORLD))

        def acc(f: int) -> np.ndarray:
            return np.array(pin.getFrameAcceleration(m, d, f, WORLD).vector)

        fE, fG, fC = t.working_tool_frame, t.valve_grip_frame, t.clamp_tool_frame
        assert fG is not None
        A = np.vstack([jac(fE) - jac(fG), jac(fC)])
        gamma = np.concatenate([acc(fE) - acc(fG), acc(fC)])
        return A, gamma

    def weld_errors(self, q_all: np.ndarray) -> np.ndarray:
        """|log6| of the relative pose of each weld (0 when the loop is closed)."""
        m, d, t = self.tree.model, self.tree.data, self.tree
        pin.framesForwardKinematics(m, d, self.pin_q(q_all))
        assert t.valve_grip_frame is not None and t.pipe_frame is not None
        e1 = pin.log6(d.oMf[t.valve_grip_frame].actInv(d.oMf[t.working_tool_frame])).vector
        e2 = pin.log6(d.oMf[t.pipe_frame].actInv(d.oMf[t.clamp_tool_frame])).vector
        return np.array([np.linalg.norm(e1), np.linalg.norm(e2)])

    @staticmethod
    def null_space(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        U, sv, Vt = np.linalg.svd(A)
        r = int(np.count_nonzero(sv > RANK_TOLERANCE * sv[0]))
        return U[:, :r], sv[:r], Vt[:r].T, Vt[r:].T, r

    def consistent_velocity(self, q_all: np.ndarray, q_u_dot: np.ndarray) -> np.ndarray:
        """The v with A v = 0 whose working-joint rates are q_u_dot."""
        A, _ = self.constraints(q_all, np.zeros(self.nv))
        N = self.null_space(A)[3]
        coeff = np.linalg.solve(N[self.u, :], q_u_dot)
        return N @ coeff

    # ------------------------------------------------------------------ dynamics
    def generalized_force(self, tau_r: np.ndarray, q_v_dot: float,
                          friction: np.ndarray) -> np.ndarray:
        """Pinocchio generalized force: body wrench on the free-flyer (local frame = nu),
        joint torques, and the valve's resisting friction (smoothed Coulomb + viscous)."""
        tau = np.zeros(self.nv)
        tau[:self.n_r] = tau_r
        coulomb, viscous, speed = friction
        tau[-1] = -(coulomb * np.tanh(q_v_dot / speed) + viscous * q_v_dot)
        return tau

    def acceleration(self, q_all: np.ndarray, v: np.ndarray, tau: np.ndarray
                     ) -> tuple[np.ndarray, int]:
        m, d = self.tree.model, self.tree.data
        A, gamma = self.constraints(q_all, v)
        q = self.pin_q(q_all)
        M = mass_matrix(self.tree, q)
        b = np.array(pin.rnea(m, d, q, v, np.zeros(self.nv)))  # C v + g
        U_r, S_r, V_r, N, r = self.null_space(A)
        a_p = -V_r @ ((U_r.T @ gamma) / S_r)
        y = np.linalg.solve(N.T @ M @ N, N.T @ (tau - b - M @ a_p))
        return a_p + N @ y, r

    def rhs(self, t: float, x: np.ndarray, law: TorqueLaw, friction: np.ndarray
            ) -> np.ndarray:
        n = self.nv
        q_all, v = x[:n], x[n:]
        tau_r = np.asarray(law(t, q_all, v[self.u]), dtype=float)
        a, _ = self.acceleration(q_all, v, self.generalized_force(tau_r, v[-1], friction))
        return np.concatenate([eta_dot(q_all[:6], v[:6]), v[6:], a])

    def simulate(self, q_all0: np.ndarray, q_u_dot0: np.ndarray, t_end: float,
                 law: TorqueLaw, friction: np.ndarray | None = None, samples: int = 101,
                 rtol: float = 1e-12, atol: float = 1e-12) -> ClosedChainTrajectory:
        fr = np.array([0.0, 0.0, 1.0]) if friction is None else np.asarray(friction, float)
        v0 = self.consistent_velocity(q_all0, np.asarray(q_u_dot0, float))
        x0 = np.concatenate([q_all0, v0])
        t_eval = np.linspace(0.0, t_end, samples)
        sol = solve_ivp(self.rhs, (0.0, t_end), x0, method="DOP853", t_eval=t_eval,
                        rtol=rtol, atol=atol, args=(law, fr))
        if not sol.success:
            raise RuntimeError(f"closed-chain integration failed: {sol.message}")
        n = self.nv
        q_out, v_out = sol.y[:n].T, sol.y[n:].T
        welds = np.array([self.weld_errors(q) for q in q_out])
        vres, ranks = [], []
        for q, v in zip(q_out, v_out, strict=True):
            A, _ = self.constraints(q, v)
            vres.append(float(np.max(np.abs(A @ v))))
            ranks.append(self.null_space(A)[4])
        return ClosedChainTrajectory(t=sol.t, q_all=q_out, v=v_out, weld_error=welds,
                                     velocity_residual=np.array(vres), rank=np.array(ranks))
