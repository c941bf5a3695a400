"""The closed loop of validation/closed_loop.py as one CasADi Function, for parameter studies.

Per 500 Hz tick exactly what ``ClosedLoop.run`` does for a constant disturbance: trajectory
step, cooperative controller, ``substeps`` RK4 steps of the constrained plant with the efforts
held, and projection onto g = 0 (Newton on G_v with q_u fixed, skipped once max |g| < 1e-13 as
in ``modeling.assembly.assemble``). The plant is ``modeling.parametric``'s: the lumped dynamic
parameters theta are an input, so one compiled loop serves every sample that keeps the
geometry. The ticks are a ``mapaccum`` over one MX step that calls the SX Functions, so the
compiled code holds each Function once (a few seconds of gcc, not minutes). The SX Functions
are built with common subexpressions merged, and a study's loop has the theta entries that
are 0 throughout the study compiled as 0 (``zeros``): both leave every operation that remains
as it was (measured: the results equal those of the plain loop bit for bit; tested against the
Python loop at the tolerances of tests/test_sweep_loop.py).

loop(q0, q_d, q_u_dot_d, theta, f_true, f_est, friction, kp, kd, weights, mode, dt) ->
    (tau (n_r x n), q (n_all x n), residual (1 x n), projected (1 x n))

with n = ticks + 1 as in the Python loop (the last tick only evaluates the controller);
residual[k] is max |g| before the projection at tick k, projected[k] after it (0 at tick 0).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from codegen.sweep_build import c_source, load
from modeling.assembly import ASSEMBLY_TOLERANCE, start_configuration
from modeling.controller import MODES, build_controller_functions
from modeling.model import UVMSModel
from modeling.parametric import ParametricPlant, build_parametric_plant
from modeling.plant import plant_substeps

NEWTON_ITERATIONS = 3  # the drift of one period (<= 4e-14) needs at most one


def _cse(f: ca.Function) -> ca.Function:
    """``f`` (an SX Function) with common subexpressions merged: the same operations on the
    same operands, each computed once, so the values are bit for bit those of ``f``."""
    args = f.sx_in()
    return ca.Function(f.name(), args, f.call(args), f.name_in(), f.name_out(), {"cse": True})


def specialised_forward(pp: ParametricPlant, zeros: Sequence[int] = ()) -> ca.Function:
    """pp.forward with the theta entries ``zeros`` compiled as 0 (theta keeps its size; those
    entries are ignored), common subexpressions merged. For the entries of an inertia, a first
    moment or a damping coefficient that are zero in every sample (products of inertia, a CG
    on the axis): CasADi drops the products with a constant 0 and the sums with them, so the
    other operations are those of pp.forward with a 0 there, in the same order."""
    args = pp.forward.sx_in()
    theta = ca.SX(args[-1])
    for k in zeros:
        theta[int(k)] = 0.0
    return ca.Function("sweep_forward", args, pp.forward.call([*args[:-1], theta]),
                       pp.forward.name_in(), pp.forward.name_out(), {"cse": True})


def _plant_step(pp: ParametricPlant, substeps: int, zeros: Sequence[int] = ()) -> ca.Function:
    """modeling.plant.plant_step_function with theta: the same RK4 substeps."""
    forward = specialised_forward(pp, zeros)
    lay = pp.layout
    q = ca.MX.sym("q_all", lay.n_all)
    qd = ca.MX.sym("q_u_dot", lay.n_w)
    tau = ca.MX.sym("tau_r", lay.n_r)
    fd = ca.MX.sym("f_d", 6)
    fr = ca.MX.sym("valve_friction", 3)
    theta = ca.MX.sym("theta", pp.theta.size)
    dt = ca.MX.sym("dt")
    h = dt / substeps

    def f(x_q: ca.MX, x_qd: ca.MX) -> tuple[ca.MX, ca.MX]:
        acc, q_dot = forward(x_q, x_qd, tau, fd, fr, theta)
        return q_dot, acc

    x_q, x_qd = q, qd
    for _ in range(substeps):
        a1, b1 = f(x_q, x_qd)
        a2, b2 = f(x_q + h / 2 * a1, x_qd + h / 2 * b1)
        a3, b3 = f(x_q + h / 2 * a2, x_qd + h / 2 * b2)
        a4, b4 = f(x_q + h * a3, x_qd + h * b3)
        x_q = x_q + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        x_qd = x_qd + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
    return ca.Function("sweep_plant_step", [q, qd, tau, fd, fr, theta, dt], [x_q, x_qd])


def _newton_step(model: UVMSModel) -> ca.Function:
    """One Newton step on G_v for the dependent joints, as modeling.assembly.assemble (which
    also backtracks; from one period's drift the full step always decreases |g|)."""
    lay = model.layout
    q = ca.SX.sym("q_all", lay.n_all)
    g = ca.SX.sym("g", model["closure"].size1_out(0))
    moved = ca.SX(q)
    moved[lay.dependent] = q[lay.dependent] - ca.solve(model["G_v"](q), g)
    return _cse(ca.Function("sweep_newton_step", [q, g], [moved]))


def _projection(model: UVMSModel) -> ca.Function:
    """(q projected, max |g| before, max |g| after): Newton steps while max |g| >= 1e-13
    (a short-circuit conditional: the step is not evaluated once the loop is closed, as in
    assemble, which returns at once)."""
    q = ca.MX.sym("q_all", model.layout.n_all)
    closure, newton = _cse(model["closure"]), _newton_step(model)
    g = closure(q)
    before = ca.mmax(ca.fabs(g))
    x = q
    for i in range(NEWTON_ITERATIONS):
        if i > 0:
            g = closure(x)
        x = ca.if_else(ca.mmax(ca.fabs(g)) < ASSEMBLY_TOLERANCE, x, newton(x, g), True)
    return ca.Function("sweep_projection", [q], [x, before, ca.mmax(ca.fabs(closure(x)))])


@dataclass
class LoopFunctions:
    trajectory: ca.Function  # (q0, dt) -> (q_d (n_all x n), q_u_dot_d (n_u x n))
    loop: ca.Function  # see the module doc
    n: int  # ticks recorded (duration * rate + 1)
    substeps: int
    theta_size: int
    zeros: tuple[int, ...]  # theta entries compiled as 0


def _trajectory_function(model: UVMSModel, traj: ca.Function, n: int) -> ca.Function:
    """The desired trajectory of every tick: it depends on the geometry and the task only,
    so a study computes it once per geometry instead of once per run (a tenth of the work of
    a tick). Column k holds q_all_d and q_u_dot_d at t_k = k dt, as the Python loop's
    trajectory_step(q_d, t_k, dt) gives them."""
    lay = model.layout
    na = lay.n_all
    MX = ca.MX
    x, dt = MX.sym("x", na + 1), MX.sym("dt")  # q_d, k
    q_next, rate = traj(x[0:na], x[na] * dt, dt)  # k * dt as in the Python loop
    step = ca.Function("sweep_trajectory_tick", [x, dt], [ca.vertcat(q_next, x[na] + 1),
                                                          x[0:na], rate])
    acc = step.mapaccum("sweep_trajectory_ticks", n - 1)
    q0, dt0 = MX.sym("q0", na), MX.sym("dt")
    xs, q_ds, rates = acc(ca.vertcat(q0, 0), ca.repmat(dt0, 1, n - 1))
    x_end = xs[:, n - 2]  # mapaccum returns every state after a tick
    _, rate_end = traj(x_end[0:na], x_end[na] * dt0, dt0)
    return ca.Function("uvms_sweep_trajectory", [q0, dt0],
                       [ca.horzcat(q_ds, x_end[0:na]), ca.horzcat(rates, rate_end)],
                       ["q0", "dt"], ["q_d", "q_u_dot_d"])


def build_loop_functions(model: UVMSModel, n: int, substeps: int,
                         zeros: Sequence[int] = ()) -> LoopFunctions:
    """The whole run as Functions over n ticks (see the module doc). ``model`` gives the
    geometry and the controller; its dynamic constants are not used (theta is), except that
    the theta entries ``zeros`` are compiled as 0 (a loop for the samples where they are 0)."""
    pp = build_parametric_plant(model.params, model.options)
    lay = model.layout
    ctrl_f = build_controller_functions(model)
    traj, ctrl = ctrl_f["trajectory_step"], _cse(ctrl_f["cooperative_controller"])
    plant = _plant_step(pp, substeps, zeros)
    proj = _projection(model)

    MX = ca.MX
    na, nw = lay.n_all, lay.n_w
    x = MX.sym("x", na + nw)  # q, q_u_dot
    q_d, qud_d = MX.sym("q_d", na), MX.sym("q_u_dot_d", nw)
    theta = MX.sym("theta", pp.theta.size)
    f_true, f_est = MX.sym("f_true", 6), MX.sym("f_est", 6)
    fr = MX.sym("valve_friction", 3)
    kp, kd = MX.sym("kp", nw), MX.sym("kd", nw)
    w = MX.sym("weights", lay.n_r)
    mode, dt = MX.sym("mode"), MX.sym("dt")
    q, qd = x[0:na], x[na:]
    tau = ctrl(q, qd, q_d, qud_d, f_est, kp, kd, w, mode)[0]
    q1, qd1 = plant(q, qd, tau, f_true, fr, theta, dt)
    q2, res, after = proj(q1)
    consts = [theta, f_true, f_est, fr, kp, kd, w, mode, dt]
    step = ca.Function("sweep_tick", [x, q_d, qud_d, *consts],
                       [ca.vertcat(q2, qd1), tau, q, res, after])
    acc = step.mapaccum("sweep_ticks", n - 1)

    q0 = MX.sym("q0", na)
    q_ds, quds = MX.sym("q_d", na, n), MX.sym("q_u_dot_d", nw, n)
    c = [MX.sym(s.name(), s.sparsity()) for s in consts]
    xs, taus, qs, ress, afters = acc(ca.vertcat(q0, MX.zeros(nw)), q_ds[:, :n - 1],
                                        quds[:, :n - 1], *[ca.repmat(ci, 1, n - 1) for ci in c])
    _, _, fe_, _, kp_, kd_, w_, mode_, _ = c
    qe, qde = xs[0:na, n - 2], xs[na:, n - 2]
    tau_end = ctrl(qe, qde, q_ds[:, n - 1], quds[:, n - 1], fe_, kp_, kd_, w_, mode_)[0]
    fn = ca.Function("uvms_sweep_loop", [q0, q_ds, quds, *c],
                     [ca.horzcat(taus, tau_end), ca.horzcat(qs, qe),
                      ca.horzcat(0, ress), ca.horzcat(0, afters)],
                     ["q0", "q_d", "q_u_dot_d", "theta", "f_true", "f_est", "valve_friction",
                      "kp", "kd", "weights", "mode", "dt"],
                     ["tau", "q", "residual", "projected"])
    return LoopFunctions(trajectory=_trajectory_function(model, traj, n), loop=fn, n=n,
                         substeps=substeps, theta_size=pp.theta.size,
                         zeros=tuple(int(k) for k in zeros))


LOOP_NAME = "uvms_sweep_loop"
LOOP_FUNCTIONS = ("uvms_sweep_loop", "uvms_sweep_trajectory")


def ticks(model: UVMSModel, duration: float | None = None) -> int:
    """Ticks the Python loop records: duration * rate + 1."""
    p = model.params
    return round((p.task.duration if duration is None else duration) * p.controller.rate_hz) + 1


@dataclass
class LoopRun:
    tau: np.ndarray  # (n, n_r)
    q: np.ndarray  # (n, n_all)
    q_d: np.ndarray  # (n, n_all)
    residual: np.ndarray  # (n,) max |g| before the projection
    projected: np.ndarray  # (n,) max |g| after it


class StudyLoop:
    """The loop of one geometry, compiled (``compiled``) or in CasADi's virtual machine.

    ``source`` is the C (build it once, e.g. in a study's client, and load it anywhere with
    ``from_source``). ``zeros``: the theta entries compiled as 0 (``run`` refuses a theta that
    is not 0 there)."""

    def __init__(self, model: UVMSModel, functions: dict[str, ca.Function], n: int,
                 substeps: int, source: str | None = None,
                 zeros: Sequence[int] = ()) -> None:
        self.model = model
        self.n = n
        self.substeps = substeps
        self.source = source
        self.zeros = np.array(sorted(int(k) for k in zeros), dtype=int)
        self.loop = functions["uvms_sweep_loop"]
        self.dt = 1.0 / model.params.controller.rate_hz
        self.q0 = start_configuration(model)
        q_d, qud_d = functions["uvms_sweep_trajectory"](self.q0, self.dt)
        self.q_d, self.qud_d = np.array(q_d), np.array(qud_d)
        # The trajectory inputs as the loop reads them (column-major nonzeros), once.
        self._q_d_flat = np.ascontiguousarray(self.q_d.ravel(order="F"))
        self._qud_d_flat = np.ascontiguousarray(self.qud_d.ravel(order="F"))
        self._n_r = self.loop.size1_out(0)
        # One FunctionBuffer per loop: creating one allocates the loop's work memory (tens of
        # ms for 15 000 ticks); a lock keeps concurrent callers of one loop apart.
        self._buffer: tuple[Any, Any] | None = None
        self._lock = threading.Lock()

    @classmethod
    def build(cls, model: UVMSModel, substeps: int | None = None,
              duration: float | None = None, compiled: bool = True,
              keep: bool = True, zeros: Sequence[int] = ()) -> StudyLoop:
        n = ticks(model, duration)
        s = plant_substeps(model, model.params.controller.rate_hz) if substeps is None \
            else substeps
        lf = build_loop_functions(model, n, s, zeros)
        if not compiled:
            return cls(model, {"uvms_sweep_loop": lf.loop,
                               "uvms_sweep_trajectory": lf.trajectory}, n, s, zeros=zeros)
        source = c_source([lf.loop, lf.trajectory], LOOP_NAME)
        return cls(model, load(source, LOOP_NAME, LOOP_FUNCTIONS, keep), n, s, source, zeros)

    @classmethod
    def from_source(cls, model: UVMSModel, source: str, n: int, substeps: int,
                    zeros: Sequence[int] = ()) -> StudyLoop:
        return cls(model, load(source, LOOP_NAME, LOOP_FUNCTIONS), n, substeps, source, zeros)

    def accepts(self, theta: np.ndarray) -> bool:
        """Whether ``theta`` is 0 in every entry this loop has compiled as 0."""
        return not np.any(np.asarray(theta, float)[self.zeros])

    def run(self, theta: np.ndarray, mode: str, f_true: np.ndarray, f_est: np.ndarray,
            friction: np.ndarray, kp: np.ndarray, kd: np.ndarray,
            weights: np.ndarray) -> LoopRun:
        """One run. The arrays go to the loop as buffers (FunctionBuffer: no conversion to
        and from DM, which cost about 20 ms of a 30 s run)."""
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r} (known: {', '.join(MODES)})")
        if not self.accepts(theta):
            raise ValueError("theta is not 0 where this loop has compiled it as 0 (entries "
                             f"{[int(k) for k in self.zeros if theta[k] != 0][:5]})")
        args = [self.q0, self._q_d_flat, self._qud_d_flat, theta, f_true, f_est, friction, kp,
                kd, weights, float(MODES[mode]), self.dt]
        bufs = [np.ascontiguousarray(np.asarray(a, dtype=float).ravel(order="F")) for a in args]
        for i, b in enumerate(bufs):
            if b.size != self.loop.nnz_in(i):
                raise ValueError(f"{self.loop.name_in(i)}: {b.size} values, the loop takes "
                                 f"{self.loop.nnz_in(i)}")
        n, n_r, n_all = self.n, self._n_r, self.q0.size
        tau, q, res, after = np.empty(n * n_r), np.empty(n * n_all), np.empty(n), np.empty(n)
        with self._lock:
            if self._buffer is None:
                self._buffer = self.loop.buffer()
            buf, evaluate = self._buffer
            for i, b in enumerate(bufs):
                buf.set_arg(i, memoryview(b))
            for i, r in enumerate((tau, q, res, after)):
                buf.set_res(i, memoryview(r))
            evaluate()
            ret = buf.ret()
        if ret != 0:
            raise RuntimeError(f"the compiled loop returned {ret}")
        # Column-major (n_r x n) is row-major (n x n_r): the transposes without a copy.
        return LoopRun(tau=tau.reshape(n, n_r), q=q.reshape(n, n_all), q_d=self.q_d.T,
                       residual=res, projected=after)
