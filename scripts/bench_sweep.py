"""Benchmark of the parameter studies (issue 15; docs/sweep.md): prints

* the 30 s valve turn in the compiled study loop (the study's loop: the file's zero theta
  entries compiled as 0): median wall and CPU time of --case-runs runs (7);
* the default study params/studies/estimates.toml (1000 samples x 2 modes, plus the 47
  one-at-a-time jobs) on the default LocalCluster (one worker per core): wall time, and the
  CPU time inside the tasks per run (robust to other load, unlike the wall time);
* the same study cut to --ratio-samples samples on 1 and on 2 workers, one after the other in
  this run, each from an empty loop cache: the compute phase (first task to last result) and
  their ratio.

    .venv/bin/python scripts/bench_sweep.py [--out out/sweep/estimates] [--skip-full]
        [--samples N] [--ratio-samples N] [--case-runs N] [--duration S]

With --out the full study's tables, figures and report are written there (what README
discusses). Run it on an otherwise idle machine: other load on the 2 cores shows directly.
--samples, --duration (the first S seconds of the turn) and small counts make a smoke test of
the script (tests/test_benchmarks.py), not a figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def case_time(runs: int = 7, duration: float | None = None) -> tuple[float, float]:
    import numpy as np

    from modeling import build_model, load_params
    from modeling.model import nominal_friction
    from modeling.parametric import theta_values
    from validation.sweep_loop import StudyLoop

    p = load_params(ROOT / "params/default.toml")
    theta = theta_values(p)
    loop = StudyLoop.build(build_model(p), duration=duration, zeros=np.flatnonzero(theta == 0))
    args = (theta, "cooperative", np.zeros(6), np.zeros(6), nominal_friction(p),
            p.controller.kp, p.controller.kd, p.weights)
    loop.run(*args)
    wall, cpu = [], []
    for _ in range(runs):
        t, c = time.perf_counter(), time.process_time()
        loop.run(*args)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--skip-full", action="store_true", help="no 1000-sample study")
    ap.add_argument("--samples", type=int, default=None,
                    help="samples of the full study (default: the study's 1000)")
    ap.add_argument("--ratio-samples", type=int, default=100)
    ap.add_argument("--case-runs", type=int, default=7)
    ap.add_argument("--duration", type=float, default=None,
                    help="the first seconds of the turn only (smoke test; default: 30 s)")
    args = ap.parse_args()

    from validation.sweep_run import run_study
    from validation.sweep_study import load_study

    study = load_study(ROOT / "params/studies/estimates.toml", ROOT / "params/default.toml")
    study = dataclasses.replace(study, duration=args.duration,
                                samples=args.samples or study.samples)
    length = args.duration or 30.0
    wall, cpu = case_time(args.case_runs, args.duration)
    print(f"{length:g} s valve turn, compiled study loop: median {wall:.3f} s wall, "
          f"{cpu:.3f} s CPU ({args.case_runs} runs)", flush=True)
    if not args.skip_full:
        run = run_study(study)
        print(f"{study.samples} samples x {len(study.modes)} modes (+ one-at-a-time): "
              f"{len(run.rows)} runs in {run.seconds:.1f} s wall ({run.seconds / 60:.2f} min) "
              f"on the default cluster ({run.workers} workers; setup {run.setup_seconds:.1f} s,"
              f" compute {run.compute_seconds:.1f} s; CPU inside the tasks "
              f"{run.task_cpu_seconds / len(run.rows):.3f} s per run)", flush=True)
        if args.out is not None:
            from validation.sweep_report import write_sweep_report
            from validation.sweep_results import tables, write_table

            samples, sens = tables(study, run.rows)
            write_table(samples, args.out / "samples.parquet")
            write_table(sens, args.out / "sensitivity.parquet")
            for p in write_sweep_report(study, samples, sens, args.out):
                print(f"  wrote {p}")
    small = dataclasses.replace(study, samples=args.ratio_samples)
    times = {}
    for n in (1, 2):
        # Each run from an empty loop cache: both compile the study's loop (setup, not timed)
        # and its extra-substep loops (timed); with a shared cache the second run would find
        # the first one's loops and skip that work.
        with tempfile.TemporaryDirectory(prefix="uvms-bench-cache-") as fresh:
            old, os.environ["UVMS_CACHE_DIR"] = os.environ.get("UVMS_CACHE_DIR"), fresh
            try:
                run = run_study(small, workers=n)
            finally:
                if old is None:
                    del os.environ["UVMS_CACHE_DIR"]
                else:
                    os.environ["UVMS_CACHE_DIR"] = old
        times[n] = run.compute_seconds
        print(f"{small.samples} samples x {len(small.modes)} modes on {n} worker(s): compute "
              f"{run.compute_seconds:.1f} s ({len(run.rows)} runs, {run.tasks} tasks; CPU "
              f"inside the tasks {run.task_cpu_seconds / len(run.rows):.3f} s per run)",
              flush=True)
    print(f"2 workers vs 1 worker: {times[1] / times[2]:.2f}x faster", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
