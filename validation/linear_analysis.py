"""Linear analysis of the cooperative closed loop with python-control (DESIGN.md 2.6).

The paper argues stability with V = 1/2 q_u_dot^T M_hat q_u_dot + 1/2 e^T K_P e. This module
checks it numerically: it linearises the closed loop at points along the valve task and
computes the closed-loop eigenvalues, continuous and, because the controller runs at a fixed
rate with zero-order hold, discrete.

What is linearised
------------------
* Plant: the constrained dynamics M_hat q_u_ddot + n_hat = F^T tau_r + J_b^T f_d -
  J_f^T tau_valve in the state x = [q_u - q_u*, q_u_dot], with the dependent joints following
  q_u on the constraint manifold (dq_all/dq_u = Lambda). Jacobians are CasADi's, of
  ``model["constrained_forward_dynamics"]``; inputs tau_r (12 actuators) and f_d (6).
* Operating point: a point q* of the nominal task path (``modeling.assembly.task_path``) with
  the desired motion at rest there (q_u_d = q_u*, q_u_dot_d = 0). n_hat(q*, 0) = F^T g(q*)
  vanishes for the default (horizontal) working plane, so this is an equilibrium; the
  residual acceleration is reported. Frozen at the cruise velocity instead, the quadratic
  drag adds slope 2 d_q |v| and the margins become slightly more negative (slide: -0.41
  instead of -0.35 1/s at 45 deg for the defaults), so rest is the conservative choice.
* Hydrodynamic damping is included. The model smooths |x| as sqrt(x^2 + eps^2)
  (``modeling.hydrodynamics.SPEED_SMOOTHING``), so a quadratic term d_q |x| x has slope
  d_q eps (about 1e-3 of d_q) at rest: in practice only the linear hull damping acts.
* Valve friction T_c tanh(q_v_dot / w) + c_v q_v_dot: at rest its slope is T_c / w + c_v
  (1000 N m s/rad for the defaults, "stick"), a very stiff damper on the valve direction; at
  the task speed the tanh is saturated and only c_v remains ("slide"). Both are analysed;
  "off" removes friction altogether (used to show where the analysis fails).
* Controller: ``cooperative_controller`` composed with the plant; its Jacobian gives a static
  gain tau_r = K_tau x. Because F^T (F^T)^#_W = I, the closed loop seen by q_u is
  M_hat dq_ddot = -K_P dq - K_D dq_dot (+ plant terms) in every mode and for any weights: the
  weights and the mode move torque between actuators but do not change the eigenvalues.
* Discrete loop: the plant is discretised exactly for a zero-order hold at the controller
  period (``control.sample_system``, ZOH) and closed with the sampled gain (no computation
  delay, as in ``validation.closed_loop``). The light modes of M_hat set a limit: a velocity
  gain K_D on an inertia m held for T is unstable when K_D T / m > 2, so
  K_D < 2 lambda_min(M_hat) / T roughly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import control as ct
import numpy as np

from modeling.assembly import assemble, task_path
from modeling.controller import MODES, build_controller_functions
from modeling.model import UVMSModel, nominal_friction
from modeling.plant import plant_step_function, plant_substeps

from .scenarios import actuator_names

FRICTION_CASES = ("stick", "slide", "off")
TASK_POINTS = 7
# The K_D sweep of the report (N m s/rad, the same value on W1..W3).
KD_SWEEP = (2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 55.0, 60.0, 65.0, 70.0, 75.0, 80.0)
EQUILIBRIUM_TOLERANCE = 1e-9  # max |q_u_ddot| at the operating point (rad/s^2)


def friction_vector(model: UVMSModel, case: str) -> np.ndarray:
    """Valve friction parameters [coulomb, viscous, smoothing speed] for a linearisation case.

    stick: the file's friction (Coulomb slope T_c / w at rest); slide: viscous part only (the
    slope while the valve turns, where tanh is saturated); off: no friction.
    """
    fr = nominal_friction(model.params)
    if case == "stick":
        return fr
    if case == "slide":
        return np.array([0.0, fr[1], fr[2]])
    if case == "off":
        return np.array([0.0, 0.0, fr[2]])
    raise ValueError(f"unknown friction case {case!r} (known: {', '.join(FRICTION_CASES)})")


def friction_slope(friction: np.ndarray) -> float:
    """d tau_valve / d q_v_dot at rest (N m s/rad)."""
    return float(friction[0] / friction[2] + friction[1])


@dataclass(frozen=True)
class PointAnalysis:
    """Closed-loop eigenvalues at one task point for one set of gains."""

    q_v_deg: float
    kp: np.ndarray
    kd: np.ndarray
    friction: str
    poles_c: np.ndarray  # continuous closed-loop eigenvalues (1/s)
    poles_d: np.ndarray  # discrete (ZOH) closed-loop eigenvalues
    dt: float
    wn: np.ndarray  # natural frequencies of poles_c (rad/s)
    zeta: np.ndarray  # damping ratios of poles_c
    m_hat_eigenvalues: np.ndarray  # eigenvalues of M_hat (kg m^2 in joint coordinates)
    equilibrium_residual: float  # max |q_u_ddot| at the operating point with zero error
    valve_compliance: float  # J_f K_P^-1 J_f^T (rad per N m): static valve error per torque
    friction_slope: float  # d tau_valve / d q_v_dot at rest in this friction case

    @property
    def margin(self) -> float:
        """Largest real part of the continuous eigenvalues (negative: stable)."""
        return float(np.max(self.poles_c.real))

    @property
    def spectral_radius(self) -> float:
        """Largest modulus of the discrete eigenvalues (below 1: stable)."""
        return float(np.max(np.abs(self.poles_d)))

    @property
    def discrete_rate(self) -> float:
        """ln(spectral radius) / T: the discrete margin as an equivalent decay rate (1/s)."""
        return float(np.log(self.spectral_radius) / self.dt)

    @property
    def least_damping_ratio(self) -> float:
        return float(np.min(self.zeta))

    @property
    def creep_rate_estimate(self) -> float:
        """-1 / (J_f K_P^-1 J_f^T * friction slope): the first-order pole of the P spring
        (seen at the valve) against the friction damper; nan without friction."""
        if self.friction_slope <= 0:
            return float("nan")
        return float(-1.0 / (self.valve_compliance * self.friction_slope))

    @property
    def kd_limit_estimate(self) -> float:
        """2 lambda_min(M_hat) / T: the sampled velocity-loop limit of the lightest mode."""
        return float(2.0 * np.min(self.m_hat_eigenvalues) / self.dt)


@dataclass
class TaskAnalysis:
    """Eigenvalue margins at every analysed point of the valve task."""

    friction: str
    points: list[PointAnalysis]

    @property
    def worst_margin(self) -> float:
        return max(p.margin for p in self.points)

    @property
    def worst_spectral_radius(self) -> float:
        return max(p.spectral_radius for p in self.points)

    @property
    def stable(self) -> bool:
        return self.worst_margin < 0 and self.worst_spectral_radius < 1


@dataclass
class KdSweep:
    """Worst margin over the task for each K_D (same value on every joint), per friction case."""

    kd: np.ndarray
    friction: str
    margin: np.ndarray  # worst continuous max real part over the task
    spectral_radius: np.ndarray  # worst discrete spectral radius over the task
    kd_limit: float  # largest K_D with a stable discrete loop at every task point
    kd_limit_estimate: float  # min over the task of 2 lambda_min(M_hat) / T


@dataclass(frozen=True)
class CrossCheck:
    """Nonlinear closed loop (500 Hz controller, RK4 plant, projection) versus the discrete
    linear model, from the same small perturbation of q_u at a task point."""

    q_v_deg: float
    friction: str
    perturbation: float  # rad on every independent joint
    t: np.ndarray
    x_nonlinear: np.ndarray  # (N, 6) [dq_u, q_u_dot]
    x_linear: np.ndarray  # (N, 6)
    spectral_radius: float

    @property
    def relative_error(self) -> float:
        """max |x_nonlinear - x_linear| / max |x_linear| over the run."""
        return float(np.max(np.abs(self.x_nonlinear - self.x_linear))
                     / np.max(np.abs(self.x_linear)))

    @property
    def decay_nonlinear(self) -> float:
        """Mean decay rate (1/s) of |dq_u| over the second half of the run (envelope)."""
        return _decay_rate(self.t, self.x_nonlinear)

    @property
    def decay_linear(self) -> float:
        return _decay_rate(self.t, self.x_linear)


def _decay_rate(t: np.ndarray, x: np.ndarray) -> float:
    """Decay of the running maximum of ||x||, compared between the first and the last
    quarter of the run (robust to oscillation)."""
    n = len(t)
    q = max(1, n // 4)
    a = float(np.max(np.linalg.norm(x[:q], axis=1)))
    b = float(np.max(np.linalg.norm(x[-q:], axis=1)))
    return float(np.log(b / a) / (t[-q] - t[0]))


class ClosedLoopLinearisation:
    """CasADi Jacobians of plant and controller, built once per model."""

    def __init__(self, model: UVMSModel, ctrl: dict[str, ca.Function] | None = None) -> None:
        self.model = model
        lay = model.layout
        self.ctrl = ctrl or build_controller_functions(model)
        SX = ca.SX
        q = SX.sym("q_all", lay.n_all)
        qd = SX.sym("q_u_dot", lay.n_w)
        tau = SX.sym("tau_r", lay.n_r)
        fd = SX.sym("f_d", 6)
        fr = SX.sym("valve_friction", 3)
        q_des = SX.sym("q_all_d", lay.n_all)
        kp = SX.sym("kp", lay.n_w)
        kd = SX.sym("kd", lay.n_w)
        w = SX.sym("weights", lay.n_r)
        mode = SX.sym("mode")
        acc, _ = model["constrained_forward_dynamics"](q, qd, tau, fd, fr)
        Lam = model["Lambda"](q)  # tangent of the constraint manifold: dq_all / dq_u
        tau_c, _ = self.ctrl["cooperative_controller"](q, qd, q_des, SX.zeros(lay.n_w),
                                                       SX.zeros(6), kp, kd, w, mode)
        self.jacobians = ca.Function(
            "closed_loop_jacobians", [q, qd, tau, fd, fr, q_des, kp, kd, w, mode],
            [ca.jacobian(acc, q) @ Lam, ca.jacobian(acc, qd), ca.jacobian(acc, tau),
             ca.jacobian(acc, fd), ca.jacobian(tau_c, q) @ Lam, ca.jacobian(tau_c, qd), acc],
            ["q_all", "q_u_dot", "tau_r", "f_d", "valve_friction", "q_all_d", "kp", "kd",
             "weights", "mode"],
            ["A_q", "A_qd", "B_tau", "B_f", "K_q", "K_qd", "q_u_ddot"])
        n = lay.n_w
        joints = [j.name for j in model.params.working.joints]
        self.state_names = [f"dq_{j}" for j in joints] + [f"dq_{j}_dot" for j in joints]
        self.tau_names = [f"tau_{a}" for a in actuator_names(model)]
        self.fd_names = [f"f_d_{a}" for a in ("X", "Y", "Z", "K", "M", "N")]
        self._n = n

    def _evaluate(self, q_all: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                  friction: np.ndarray, weights: np.ndarray, mode: str
                  ) -> tuple[np.ndarray, ...]:
        lay = self.model.layout
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r} (known: {', '.join(MODES)})")
        out = self.jacobians(q_all, np.zeros(lay.n_w), np.zeros(lay.n_r), np.zeros(6),
                             friction, q_all, kp, kd, weights, float(MODES[mode]))
        return tuple(np.array(o) for o in out)

    def systems(self, q_all: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                friction: np.ndarray, weights: np.ndarray | None = None,
                mode: str = "cooperative") -> tuple[ct.StateSpace, ct.StateSpace, float]:
        """Linear plant (inputs tau_r and f_d, outputs the state and the valve angle) and the
        static controller gain, as python-control systems; plus the equilibrium residual."""
        n = self._n
        w = self.model.params.weights if weights is None else np.asarray(weights, float)
        A_q, A_qd, B_tau, B_f, K_q, K_qd, acc = self._evaluate(
            q_all, np.asarray(kp, float), np.asarray(kd, float), friction, w, mode)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [A_q, A_qd]])
        B = np.block([[np.zeros((n, B_tau.shape[1] + 6))], [B_tau, B_f]])
        J_f = np.atleast_2d(self.model.eval("J_f", q_all))
        C = np.vstack([np.eye(2 * n), np.hstack([J_f, np.zeros((1, n))])])
        plant = ct.ss(A, B, C, 0, inputs=[*self.tau_names, *self.fd_names],
                      outputs=[*self.state_names, "dq_v"], states=self.state_names,
                      name="plant")
        gain = np.hstack([K_q, K_qd])
        controller = ct.ss([], [], [], gain, inputs=self.state_names, outputs=self.tau_names,
                           name="controller")
        return plant, controller, float(np.max(np.abs(acc)))

    def closed_loop(self, q_all: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                    friction: np.ndarray, dt: float | None = None,
                    weights: np.ndarray | None = None, mode: str = "cooperative"
                    ) -> ct.StateSpace:
        """Closed loop from the disturbance wrench f_d to [state; dq_v]; discrete (ZOH at
        ``dt``) if dt is given."""
        plant, controller, _ = self.systems(q_all, kp, kd, friction, weights, mode)
        return self._close(plant, controller, dt)

    def _close(self, plant: ct.StateSpace, controller: ct.StateSpace,
               dt: float | None) -> ct.StateSpace:
        """Close tau_r = K_tau x around the plant (positive feedback: K_tau carries the minus
        signs of the PD law); the closed loop keeps the f_d inputs and the plant's outputs."""
        n_tau, n_x = len(self.tau_names), len(self.state_names)
        if dt is not None:
            plant = ct.sample_system(plant, dt, method="zoh", name="plant_d")
        # Static gain from every plant output to every plant input: tau rows only.
        gain = np.zeros((plant.ninputs, plant.noutputs))
        gain[:n_tau, :n_x] = controller.D
        loop = ct.feedback(plant, ct.ss([], [], [], gain, dt=plant.dt), sign=1)
        return ct.ss(loop.A, loop.B[:, n_tau:], loop.C, loop.D[:, n_tau:], dt=plant.dt,
                     inputs=self.fd_names, outputs=plant.output_labels,
                     states=self.state_names, name="closed_loop")

    def analyse(self, q_all: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                friction: str = "stick", weights: np.ndarray | None = None,
                mode: str = "cooperative", dt: float | None = None) -> PointAnalysis:
        p = self.model.params
        T = 1.0 / p.controller.rate_hz if dt is None else dt
        plant, controller, residual = self.systems(
            q_all, kp, kd, friction_vector(self.model, friction), weights, mode)
        cl_c = self._close(plant, controller, None)
        cl_d = self._close(plant, controller, T)
        wn, zeta, poles_c = ct.damp(cl_c, doprint=False)
        m_hat = np.linalg.eigvalsh(self.model.eval("M_hat", q_all))
        lay = self.model.layout
        J_f = np.ravel(self.model.eval("J_f", q_all))
        fr = friction_vector(self.model, friction)
        return PointAnalysis(
            q_v_deg=float(np.rad2deg(q_all[lay.i_v])), kp=np.asarray(kp, float),
            kd=np.asarray(kd, float), friction=friction, poles_c=np.asarray(poles_c),
            poles_d=np.asarray(ct.poles(cl_d)), dt=T, wn=np.asarray(wn),
            zeta=np.asarray(zeta), m_hat_eigenvalues=m_hat, equilibrium_residual=residual,
            valve_compliance=float(J_f @ (J_f / np.asarray(kp, float))),
            friction_slope=friction_slope(fr))


@dataclass
class LinearAnalysis:
    """Everything the report shows: margins along the task for the default gains (per
    friction case), the K_D sweep and the nonlinear cross-check."""

    kp: np.ndarray
    kd: np.ndarray
    dt: float
    task: dict[str, TaskAnalysis] = field(default_factory=dict)
    sweeps: dict[str, KdSweep] = field(default_factory=dict)
    cross_checks: list[CrossCheck] = field(default_factory=list)


def task_points(model: UVMSModel, points: int = TASK_POINTS) -> np.ndarray:
    """Configurations along the nominal valve turn (equally spaced in the valve angle)."""
    return task_path(model, points).q_all


def analyse_task(lin: ClosedLoopLinearisation, q_points: np.ndarray,
                 kp: np.ndarray | None = None, kd: np.ndarray | None = None,
                 friction: str = "stick", weights: np.ndarray | None = None,
                 mode: str = "cooperative") -> TaskAnalysis:
    c = lin.model.params.controller
    kp = c.kp if kp is None else np.asarray(kp, float)
    kd = c.kd if kd is None else np.asarray(kd, float)
    return TaskAnalysis(friction=friction, points=[
        lin.analyse(q, kp, kd, friction, weights, mode) for q in q_points])


def kd_limit(lin: ClosedLoopLinearisation, q_points: np.ndarray, friction: str,
             kp: np.ndarray | None = None, lo: float = 1.0, hi: float = 400.0,
             tol: float = 0.05) -> float:
    """Largest K_D (uniform) with discrete spectral radius < 1 at every point (bisection;
    assumes stable at ``lo``, returns ``hi`` if still stable there)."""
    kp = lin.model.params.controller.kp if kp is None else np.asarray(kp, float)
    n = lin.model.layout.n_w

    def stable(kd: float) -> bool:
        return all(lin.analyse(q, kp, np.full(n, kd), friction).spectral_radius < 1
                   for q in q_points)

    if stable(hi):
        return hi
    if not stable(lo):
        return float("nan")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def kd_sweep(lin: ClosedLoopLinearisation, q_points: np.ndarray, friction: str,
             kd_values: Sequence[float] = KD_SWEEP, kp: np.ndarray | None = None) -> KdSweep:
    n = lin.model.layout.n_w
    margins, radii = [], []
    estimate = np.inf
    for kd in kd_values:
        ta = analyse_task(lin, q_points, kp=kp, kd=np.full(n, kd), friction=friction)
        margins.append(ta.worst_margin)
        radii.append(ta.worst_spectral_radius)
        estimate = min(estimate, min(p.kd_limit_estimate for p in ta.points))
    return KdSweep(kd=np.asarray(kd_values, float), friction=friction,
                   margin=np.array(margins), spectral_radius=np.array(radii),
                   kd_limit=kd_limit(lin, q_points, friction, kp=kp),
                   kd_limit_estimate=float(estimate))


def perturbation_check(lin: ClosedLoopLinearisation, q_star: np.ndarray, friction: str,
                       perturbation: float, duration: float = 1.0,
                       kp: np.ndarray | None = None, kd: np.ndarray | None = None,
                       mode: str = "cooperative", substeps: int | None = None
                       ) -> CrossCheck:
    """Release the closed loop from q_u = q_u* + perturbation (q_u_dot = 0) with the desired
    motion at rest at q*, and run it like ``validation.closed_loop``: the controller at the
    controller rate with zero-order hold, RK4 substeps of the nonlinear constrained plant, and
    projection onto g = 0 every period (``substeps`` None: as many as validation.closed_loop
    uses, ``plant_substeps``). The same start is propagated with the discrete linear closed
    loop."""
    model = lin.model
    p, lay = model.params, model.layout
    kp = p.controller.kp if kp is None else np.asarray(kp, float)
    kd = p.controller.kd if kd is None else np.asarray(kd, float)
    dt = 1.0 / p.controller.rate_hz
    fr = friction_vector(model, friction)
    ctrl = lin.ctrl["cooperative_controller"]
    if substeps is None:
        substeps = plant_substeps(model, p.controller.rate_hz)
    step = plant_step_function(model, substeps)
    n_steps = round(duration / dt)
    iu = lay.independent
    q = assemble(model, q_star[iu] + perturbation, q_star)
    qd = np.zeros(lay.n_w)
    mode_v = float(MODES[mode])
    x_nl = np.empty((n_steps + 1, 2 * lay.n_w))
    for k in range(n_steps + 1):
        x_nl[k] = np.concatenate([q[iu] - q_star[iu], qd])
        if k == n_steps:
            break
        tau, _ = ctrl(q, qd, q_star, np.zeros(lay.n_w), np.zeros(6), kp, kd, p.weights, mode_v)
        q_next, qd_next = step(q, qd, tau, np.zeros(6), fr, dt)
        qd = np.asarray(qd_next).ravel()
        q = assemble(model, np.asarray(q_next).ravel()[iu], np.asarray(q_next).ravel())
    cl_d = lin.closed_loop(q_star, kp, kd, fr, dt=dt, mode=mode)
    Phi = np.asarray(cl_d.A)
    # interconnect keeps the plant state first: [dq_u, q_u_dot].
    x_lin = np.empty_like(x_nl)
    x_lin[0] = x_nl[0]
    for k in range(n_steps):
        x_lin[k + 1] = Phi @ x_lin[k]
    return CrossCheck(q_v_deg=float(np.rad2deg(q_star[lay.i_v])), friction=friction,
                      perturbation=perturbation, t=np.arange(n_steps + 1) * dt,
                      x_nonlinear=x_nl, x_linear=x_lin,
                      spectral_radius=float(np.max(np.abs(np.linalg.eigvals(Phi)))))


def run_linear_analysis(model: UVMSModel, points: int = TASK_POINTS,
                        kd_values: Sequence[float] = KD_SWEEP,
                        frictions: Sequence[str] = ("stick", "slide"),
                        cross_check: bool = True,
                        lin: ClosedLoopLinearisation | None = None) -> LinearAnalysis:
    lin = lin or ClosedLoopLinearisation(model)
    c = model.params.controller
    q_points = task_points(model, points)
    out = LinearAnalysis(kp=c.kp, kd=c.kd, dt=1.0 / c.rate_hz)
    for fr in frictions:
        out.task[fr] = analyse_task(lin, q_points, friction=fr)
        out.sweeps[fr] = kd_sweep(lin, q_points, fr, kd_values)
    if cross_check:
        mid = q_points[len(q_points) // 2]
        out.cross_checks.append(perturbation_check(lin, mid, "slide", 1e-4, duration=1.0))
        out.cross_checks.append(perturbation_check(lin, mid, "stick", 1e-7, duration=1.0))
    return out


def analysis_summary(a: LinearAnalysis) -> dict[str, object]:
    """JSON-friendly numbers of a LinearAnalysis."""
    def point(p: PointAnalysis) -> dict[str, object]:
        return {"q_v_deg": p.q_v_deg, "max_real_part": p.margin,
                "spectral_radius": p.spectral_radius, "discrete_rate": p.discrete_rate,
                "least_damping_ratio": p.least_damping_ratio,
                "lambda_min_M_hat": float(np.min(p.m_hat_eigenvalues)),
                "valve_compliance_rad_per_Nm": p.valve_compliance,
                "equilibrium_residual": p.equilibrium_residual}
    return {
        "kp": [float(x) for x in a.kp], "kd": [float(x) for x in a.kd], "dt": a.dt,
        "task": {fr: {"worst_max_real_part": ta.worst_margin,
                      "worst_spectral_radius": ta.worst_spectral_radius,
                      "points": [point(p) for p in ta.points]} for fr, ta in a.task.items()},
        "kd_sweep": {fr: {"kd": [float(x) for x in s.kd],
                          "worst_max_real_part": [float(x) for x in s.margin],
                          "worst_spectral_radius": [float(x) for x in s.spectral_radius],
                          "kd_limit": s.kd_limit, "kd_limit_estimate": s.kd_limit_estimate}
                     for fr, s in a.sweeps.items()},
        "cross_checks": [{"q_v_deg": c.q_v_deg, "friction": c.friction,
                          "perturbation_rad": c.perturbation,
                          "relative_error": c.relative_error,
                          "decay_nonlinear": c.decay_nonlinear,
                          "decay_linear": c.decay_linear} for c in a.cross_checks],
    }
