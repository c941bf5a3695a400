"""Running a study on Dask (dask.distributed): a LocalCluster on this machine, or the cluster
of a given scheduler. The client builds and compiles the loop of the study's geometry once,
sends the study to every worker once (scatter), submits the jobs in chunks and collects the
rows by job: a chunk lost with a killed worker is run again by the scheduler (retries), and a
job's rows are taken once, so a study never loses or duplicates a sample.
"""

from __future__ import annotations

import hashlib
import logging
import os
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np

from modeling.model import build_model
from modeling.parametric import theta_values
from modeling.params import ParameterError, UVMSParams, parse_params
from modeling.plant import plant_substeps

from .sweep_eval import Job, StudySpec, evaluate_chunk
from .sweep_loop import LOOP_FUNCTIONS, LOOP_NAME, build_loop_functions, ticks
from .sweep_study import Study, apply, draw

RETRIES = 3  # a chunk is run again this often when its worker dies


def make_jobs(study: Study, samples: bool = True) -> list[Job]:
    """The nominal run, the low and high of every field (one at a time), then the samples
    (``samples``)."""
    jobs = [Job(id=-1, kind="nominal", values={})]
    lo, hi = study.tornado_quantiles
    for j, u in enumerate(study.uncertain):
        jobs.append(Job(id=-2 - 2 * j, kind="low", values={j: u.quantile(lo)}, varied=j))
        jobs.append(Job(id=-3 - 2 * j, kind="high", values={j: u.quantile(hi)}, varied=j))
    for i, vals in enumerate(draw(study) if samples else []):
        jobs.append(Job(id=i, kind="sample", values=dict(enumerate(vals))))
    return jobs


def chunks(jobs: list[Job], workers: int, size: int | None) -> list[list[Job]]:
    """About eight tasks per worker and at most 5 jobs each (progress, load balance, little
    work lost with a killed worker)."""
    n = size or max(1, min(5, len(jobs) // (8 * max(1, workers))))
    return [jobs[i:i + n] for i in range(0, len(jobs), n)]


@dataclass
class StudyRun:
    rows: list[dict[str, Any]]  # sorted by job, then mode
    seconds: float
    setup_seconds: float  # model, loop, compilation in the client
    compute_seconds: float  # from the first task submitted to the last result
    workers: int
    tasks: int
    duplicates: int  # rows of a job received again (a retried chunk) and not kept
    task_cpu_seconds: float = 0.0  # CPU time inside the tasks received (workers' processes)


def study_zeros(study: Study, params: UVMSParams) -> tuple[int, ...]:
    """The theta entries the study's loop compiles as 0: those that are 0 in the nominal file
    (products of inertia, a CG on an axis, ...) and stay 0 in every one-at-a-time job, so a
    study of the CG still gets the other zeros. Only a speed-up: a sample that is not 0 in
    one of them runs the general loop (sweep_eval.Context.loop)."""
    zero = theta_values(params) == 0
    for job in make_jobs(study, samples=False):
        if job.kind in ("low", "high"):
            try:
                theta = theta_values(parse_params(apply(study, job.values), "one-at-a-time"))
            except ParameterError:  # refused: recorded when the job runs
                continue
            zero &= theta == 0
    return tuple(int(k) for k in np.flatnonzero(zero))


def prepare(study: Study) -> StudySpec:
    """Check the nominal file (every model check), compile the loop of its geometry."""
    from codegen.sweep_build import c_source, library

    params = parse_params(study.raw_params, str(study.params_path))
    model = build_model(params)
    if study.duration is not None and study.duration > params.task.duration + 1e-9:
        raise ParameterError([f"duration: {study.duration:g} s is longer than the task "
                              f"({params.task.duration:g} s)"], study.source)
    n = ticks(model, study.duration)
    substeps = plant_substeps(model, params.controller.rate_hz)
    zeros = study_zeros(study, params)
    lf = build_loop_functions(model, n, substeps, zeros)
    source = c_source([lf.loop, lf.trajectory], LOOP_NAME)
    library(source, LOOP_NAME)  # compiled here once: local workers find it in the cache
    assert LOOP_FUNCTIONS
    key = hashlib.sha256(source.encode() + repr(study).encode()).hexdigest()[:16]
    return StudySpec(study=study, source=source, n=n, substeps=substeps, key=key, zeros=zeros)


class Progress:
    """Progress of a study on ``stream``: one line rewritten in place on a terminal; plain
    lines (every 10 % and at the end) otherwise."""

    def __init__(self, total: int, stream: TextIO | None = None) -> None:
        self.total, self.out = total, stream or sys.stderr
        self.t0 = time.perf_counter()
        self.tty = self.out.isatty()
        self.next = 0.0

    def __call__(self, done: int) -> None:
        frac = done / self.total if self.total else 1.0
        el = time.perf_counter() - self.t0
        left = el / frac * (1 - frac) if frac > 0 else float("nan")
        text = (f"uvms sweep: {done}/{self.total} runs ({100 * frac:.0f} %), {el:.0f} s"
                + (f", about {left:.0f} s left" if 0 < frac < 1 else ""))
        if self.tty:
            print("\r" + text, end="\n" if done >= self.total else "", file=self.out,
                  flush=True)
        elif frac >= self.next - 1e-12 or done >= self.total:
            print(text, file=self.out, flush=True)
            while self.next <= frac + 1e-12:
                self.next += 0.1


def run_study(study: Study, workers: int | None = None, scheduler: str | None = None,
              chunk_size: int | None = None, stream: TextIO | None = None,
              on_task: Callable[[int], None] | None = None) -> StudyRun:
    """Run every job of ``study``; ``on_task(done_tasks)`` after each finished task."""
    from dask.distributed import Client, LocalCluster, as_completed

    t0 = time.perf_counter()
    spec = prepare(study)
    jobs = make_jobs(study)
    setup = time.perf_counter() - t0
    cluster = None
    if scheduler is None:
        n_workers = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0",  # any free port: no clash
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        client = Client(scheduler, timeout=30)
    try:
        n_workers = len(client.scheduler_info().get("workers", {})) or 1
        spec_f = client.scatter(spec, broadcast=True, hash=False)
        parts = chunks(jobs, n_workers, chunk_size)
        t_submit = time.perf_counter()
        token = uuid.uuid4().hex[:8]
        futures = [client.submit(evaluate_chunk, spec_f, part, key=f"uvms-sweep-{token}-{i}",
                                 retries=RETRIES, pure=False) for i, part in enumerate(parts)]
        total = len(jobs) * len(study.modes)
        progress = Progress(total, stream)
        progress(0)
        by_job: dict[int, list[dict[str, Any]]] = {}
        duplicates = 0
        results = as_completed(futures, with_results=True)
        task_cpu = 0.0
        for done_tasks, (_, (rows, _secs, cpu)) in enumerate(results, start=1):
            task_cpu += cpu
            received: dict[int, list[dict[str, Any]]] = {}
            for r in rows:
                received.setdefault(r["job"], []).append(r)
            for jid, rs in received.items():
                if jid in by_job:  # a chunk run twice: its first rows are kept
                    duplicates += len(rs)
                else:
                    by_job[jid] = rs
            progress(sum(len(v) for v in by_job.values()))
            if on_task is not None:
                on_task(done_tasks)
        compute = time.perf_counter() - t_submit
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    order = {j.id: k for k, j in enumerate(jobs)}
    missing = [j.id for j in jobs if not by_job.get(j.id)]
    if missing:
        raise RuntimeError(f"uvms sweep: {len(missing)} jobs came back without rows "
                           f"(first: {missing[:5]})")
    rows = [r for jid in sorted(by_job, key=order.__getitem__) for r in by_job[jid]]
    return StudyRun(rows=rows, seconds=time.perf_counter() - t0, setup_seconds=setup,
                    compute_seconds=compute, workers=n_workers, tasks=len(futures),
                    task_cpu_seconds=task_cpu,
                    duplicates=duplicates)
