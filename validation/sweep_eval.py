"""One job of a study, where it runs (a Dask worker): the sample's parameter file, its checks,
the runs of every mode, one row each. Nothing is dropped: a sample whose file is refused,
whose loop cannot be followed or whose run diverges gets rows with status "invalid" and the
reason.

How a sample is evaluated (docs/sweep.md):

* only runtime fields changed (masses, inertias, volumes, added mass, damping, link drag,
  valve friction, disturbance, gains, weights): theta and the runtime inputs go into the
  loop compiled once for the study's geometry; the model's checks that depend on these
  (M_hat finite and positive definite, the sampled-loop K_D limit, the RK4 substeps of the
  sticking valve) run on the parametric M_hat along the nominal task path. A sample needing
  more substeps than the study's loop gets a loop of its own (compiled once per count);
* a geometric field changed: the model is rebuilt from the sample's file with every check of
  ``build_model``, and its loop is compiled for that sample alone (and removed from the cache
  once loaded).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from modeling.assembly import (
    ASSEMBLY_TOLERANCE,
    TaskPath,
    check_finite_model,
    check_sampled_loop,
    task_path,
)
from modeling.model import UVMSModel, build_model, nominal_friction
from modeling.parametric import ParametricPlant, build_parametric_plant, theta_values
from modeling.params import ParameterError, UVMSParams, parse_params
from modeling.plant import plant_substeps

from .closed_loop import DRIFT_LIMIT
from .scenarios import actuator_names
from .sweep_loop import LoopRun, StudyLoop
from .sweep_study import STUDY_CASES, Study, apply

PROJECTION_LIMIT = 1e3 * ASSEMBLY_TOLERANCE  # as modeling.assembly.assemble accepts


@dataclass(frozen=True)
class Job:
    id: int  # sample index, or -1 nominal, or -2 - 2j / -3 - 2j the low / high of field j
    kind: str  # "sample", "nominal", "low", "high"
    values: dict[int, Any]  # uncertain field index -> value
    varied: int = -1  # the field of a low/high job


@dataclass(frozen=True)
class StudySpec:
    """Everything a worker needs, sent once per worker."""

    study: Study
    source: str  # C of the loop of the study's geometry
    n: int
    substeps: int
    key: str  # identifies the spec in a worker's cache
    zeros: tuple[int, ...] = ()  # theta entries compiled as 0 in source (sweep_run.study_zeros)


@dataclass
class Context:
    spec: StudySpec
    model: UVMSModel
    path: TaskPath
    plant: ParametricPlant
    names: list[str]
    loops: dict[tuple[int, bool], StudyLoop] = field(default_factory=dict)
    _j_f: dict[bytes, np.ndarray] = field(default_factory=dict)
    _path_m_hat: ca.Function | None = None

    @property
    def path_m_hat(self) -> ca.Function:
        """M_hat(q, theta) mapped over the task path's points (columns of q)."""
        if self._path_m_hat is None:
            self._path_m_hat = self.plant.M_hat.map(len(self.path.q_all))
        return self._path_m_hat

    def j_f(self, q: np.ndarray) -> np.ndarray:
        """The nominal model's J_f at q (geometry only), kept per point."""
        key = q.tobytes()
        if key not in self._j_f:
            self._j_f[key] = np.asarray(self.model.eval("J_f", q))
        return self._j_f[key].copy()

    def loop(self, substeps: int, theta: np.ndarray) -> StudyLoop:
        """The loop for ``substeps`` and ``theta``: the study's loop (its zero
        theta entries compiled as 0) when theta is 0 there too, else the general one. Built,
        compiled and its source kept in the cache by the study's key on first use (any
        worker), then loaded from there (no rebuild)."""
        zeros = self.spec.zeros
        special = not np.any(np.asarray(theta, float)[list(zeros)]) if zeros else True
        key = (substeps, special)
        if key not in self.loops:
            from codegen.sweep_build import cache_dir

            z = zeros if special else ()
            kept = cache_dir() / f"source_{self.spec.key}_{substeps}_{'z' if special else 'g'}.c"
            if kept.is_file():
                loop = StudyLoop.from_source(self.model, kept.read_text(), self.spec.n,
                                             substeps, z)
            else:
                loop = StudyLoop.build(self.model, substeps, self.spec.study.duration, zeros=z)
                assert loop.source is not None
                kept.parent.mkdir(parents=True, exist_ok=True)
                tmp = kept.with_name(f"{kept.name}.{os.getpid()}.tmp")
                tmp.write_text(loop.source)
                os.replace(tmp, kept)  # whole or absent for the other workers
            self.loops[key] = loop
        return self.loops[key]


# Per worker process: the contexts of the studies it has seen (model, loop library).
_CONTEXTS: dict[str, Context] = {}


def context(spec: StudySpec) -> Context:
    ctx = _CONTEXTS.get(spec.key)
    if ctx is None:
        params = parse_params(spec.study.raw_params, str(spec.study.params_path))
        model = build_model(params, check=False)  # the client has checked it
        ctx = Context(spec=spec, model=model, path=task_path(model),
                      plant=build_parametric_plant(params), names=actuator_names(model))
        ctx.loops[(spec.substeps, True)] = StudyLoop.from_source(model, spec.source, spec.n,
                                                                 spec.substeps, spec.zeros)
        _CONTEXTS.clear()  # one study at a time per worker
        _CONTEXTS[spec.key] = ctx
    return ctx


class SampleModel:
    """The nominal model's kinematics with a sample's dynamics (parametric plant at theta):
    what modeling.assembly's checks and modeling.plant.plant_substeps read of a model.

    The checks read M_hat at the task path's points several times (check_finite_model,
    check_sampled_loop, plant_substeps twice) and J_f there: M_hat is evaluated once for the
    whole path (one mapped call, the same operations per point) and kept; J_f depends on the
    geometry only and is kept in the context."""

    def __init__(self, ctx: Context, params: UVMSParams, theta: np.ndarray) -> None:
        self.ctx, self.params, self.theta = ctx, params, theta
        self.layout = ctx.model.layout
        self._m_hat: dict[bytes, np.ndarray] | None = None

    def _path_m_hat(self) -> dict[bytes, np.ndarray]:
        if self._m_hat is None:
            qs = self.ctx.path.q_all
            out = np.array(self.ctx.path_m_hat(qs.T, self.theta))  # (n_w, n_w * points)
            n = out.shape[0]
            self._m_hat = {q.tobytes(): out[:, k * n:(k + 1) * n] for k, q in enumerate(qs)}
        return self._m_hat

    def eval(self, name: str, *args: object) -> Any:
        pp = self.ctx.plant
        if name == "M_hat":
            q = np.asarray(args[0], float)
            kept = self._path_m_hat().get(q.tobytes())
            return kept.copy() if kept is not None else np.array(pp.M_hat(q, self.theta))
        if name == "constrained_forward_dynamics":
            out = pp.forward(*args, self.theta)
            return tuple(np.array(o).ravel() for o in out)
        if name == "J_f":
            return self.ctx.j_f(np.asarray(args[0], float))
        return self.ctx.model.eval(name, *args)


def case_inputs(study: Study, case: str, params: UVMSParams) -> tuple[str, np.ndarray,
                                                                       np.ndarray]:
    mode, acts, compensate = STUDY_CASES[study.scenario][case]
    f = params.disturbance.wrench if acts else np.zeros(6)
    return mode, f, (f if compensate else np.zeros(6))


def summarize(run: LoopRun, names: list[str], dt: float) -> tuple[dict[str, Any], str]:
    """(values, reason): peak |effort| per actuator, valve error; reason '' when valid."""
    row: dict[str, Any] = {}
    finite = np.isfinite(run.tau).all(axis=1) & np.isfinite(run.q).all(axis=1)
    if not finite.all():
        k = int(np.argmin(finite))
        return row, f"diverged at t = {k * dt:.4g} s (efforts or state not finite)"
    peaks = np.max(np.abs(run.tau), axis=0)
    for name, v in zip(names, peaks, strict=True):
        row[f"peak_{name}"] = float(v)
    err = np.degrees(run.q_d[:, -1] - run.q[:, -1])
    row["valve_error_max_deg"] = float(np.max(np.abs(err)))
    row["valve_error_rms_deg"] = float(np.sqrt(np.mean(err**2)))
    row["residual_max"] = float(np.max(run.residual))
    if row["residual_max"] > DRIFT_LIMIT:
        return row, (f"the loop drifts open: max |g| = {row['residual_max']:.3g} before the "
                     f"projection (limit {DRIFT_LIMIT:g})")
    worst = float(np.max(run.projected))
    if worst > PROJECTION_LIMIT:
        return row, f"the projection does not close the loop (max |g| = {worst:.3g})"
    return row, ""


def _rows(job: Job, study: Study, reason: str, evaluation: str, substeps: int | None,
          per_case: dict[str, tuple[dict[str, Any], str]] | None) -> list[dict[str, Any]]:
    out = []
    for case in study.modes:
        values, why = per_case[case] if per_case else ({}, reason)
        out.append({"job": job.id, "kind": job.kind,
                    "varied": study.uncertain[job.varied].field if job.varied >= 0 else "",
                    "case": case, "status": "invalid" if why else "ok", "reason": why,
                    "evaluation": evaluation, "substeps": substeps, "values": job.values,
                    **values})
    return out


def evaluate(spec: StudySpec, job: Job) -> list[dict[str, Any]]:
    """The rows of one job (one per mode)."""
    study = spec.study
    ctx = context(spec)
    try:
        params = parse_params(apply(study, job.values), f"sample {job.id}")
    except ParameterError as exc:
        return _rows(job, study, "parameter file refused: " + "; ".join(exc.problems),
                     "none", None, None)
    theta = theta_values(params)
    changed = {study.uncertain[j].kind for j in job.values}
    try:
        if "rebuild" in changed:
            evaluation = "rebuilt"
            model = build_model(params)  # every geometry check of the model
            # Compiled for this sample alone (build ~5 s + gcc ~6 s, then 0.2-0.4 s per mode)
            # beats CasADi's virtual machine (~10 s per 30 s run); not kept in the cache.
            loop = StudyLoop.build(model, duration=study.duration, keep=False,
                                   zeros=np.flatnonzero(theta == 0))
            names = actuator_names(model)
        else:
            evaluation = "compiled"
            sm = SampleModel(ctx, params, theta)
            check_finite_model(sm, ctx.path)  # type: ignore[arg-type]
            check_sampled_loop(sm, ctx.path)  # type: ignore[arg-type]
            loop = ctx.loop(plant_substeps(sm, params.controller.rate_hz,  # type: ignore[arg-type]
                                           ctx.path), theta)
            names = ctx.names
    except ParameterError as exc:
        return _rows(job, study, "; ".join(exc.problems), "none", None, None)
    per_case: dict[str, tuple[dict[str, Any], str]] = {}
    for case in study.modes:
        mode, f_true, f_est = case_inputs(study, case, params)
        try:
            run = loop.run(theta, mode, f_true, f_est, nominal_friction(params),
                           params.controller.kp, params.controller.kd, params.weights)
        except RuntimeError as exc:  # a failing evaluation of the loop: recorded
            per_case[case] = ({}, f"the loop failed: {str(exc).splitlines()[0][:200]}")
            continue
        per_case[case] = summarize(run, names, loop.dt)
    return _rows(job, study, "", evaluation, loop.substeps, per_case)


def evaluate_chunk(spec: StudySpec, jobs: list[Job]) -> tuple[list[dict[str, Any]], float,
                                                              float]:
    """Rows of several jobs, the wall seconds and the CPU seconds of this process they took
    (a Dask task; the CPU time is the benchmark's per-run figure, robust to other load)."""
    t0, c0 = time.perf_counter(), time.process_time()
    rows: list[dict[str, Any]] = []
    for job in jobs:
        rows += evaluate(spec, job)
    return rows, time.perf_counter() - t0, time.process_time() - c0
