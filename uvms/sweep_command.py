"""``uvms sweep STUDY.toml``: a parameter study on Dask (docs/sweep.md); registered by
uvms/cli.py, the study machinery is imported when the handler runs."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .defaults import DEFAULT_OUT, DEFAULT_PARAMS

HELP = "run a parameter study (Monte-Carlo and one-at-a-time) on Dask"


def add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help=HELP, description=HELP + "; the study file names the "
                       "scenario, modes, uncertain parameters, samples and seed (docs/sweep.md)")
    p.add_argument("study", type=Path, metavar="STUDY.toml", help="study file")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help=f"output directory (default: {DEFAULT_OUT.as_posix()}/sweep/NAME in the "
                        "current directory, NAME the study's name)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="workers of the local Dask cluster (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on an existing Dask cluster, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--format", choices=("parquet", "csv"), default="parquet",
                   help="table format (default: parquet)")
    p.add_argument("--chunk-size", type=int, default=None, metavar="JOBS",
                   help="jobs per Dask task (default: up to 5, about eight tasks per worker)")
    p.add_argument("--no-report", action="store_true",
                   help="write the tables only (no figures, summary or report.html)")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from modeling.params import ParameterError
    from validation.sweep_results import tables, write_table
    from validation.sweep_run import run_study
    from validation.sweep_study import load_study

    if args.workers is not None and args.workers < 1:
        raise ParameterError([f"--workers: must be at least 1, got {args.workers}"], "uvms sweep")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ParameterError([f"--chunk-size: must be at least 1, got {args.chunk_size}"],
                             "uvms sweep")
    from codegen.outdir import OutputDirError, prepare_output_dir

    study = load_study(args.study, DEFAULT_PARAMS)
    out = args.out if args.out is not None else DEFAULT_OUT / "sweep" / study.name
    try:
        prepare_output_dir(out)  # before minutes of work, not after
    except OutputDirError as exc:
        print(f"uvms: error: {exc}", file=sys.stderr)
        return 2
    print(f"uvms sweep: study {study.name}: {study.samples} samples x {len(study.modes)} modes "
          f"of {study.scenario}, {len(study.uncertain)} uncertain fields "
          f"({'all runtime inputs' if study.runtime_only else 'geometry: rebuilt per sample'})"
          f" on {args.scheduler or 'a local cluster'}", file=sys.stderr, flush=True)
    run = run_study(study, workers=args.workers, scheduler=args.scheduler,
                    chunk_size=args.chunk_size)
    samples, sens = tables(study, run.rows)
    ext = ".parquet" if args.format == "parquet" else ".csv"
    written = [write_table(samples, out / f"samples{ext}"),
               write_table(sens, out / f"sensitivity{ext}")]
    invalid = sum(1 for r in samples if r["status"] != "ok")
    meta = {"study": str(args.study), "name": study.name, "scenario": study.scenario,
            "modes": list(study.modes), "samples": study.samples, "seed": study.seed,
            "params": str(study.params_path), "runs": len(run.rows),
            "invalid_rows": invalid, "seconds": round(run.seconds, 2),
            "setup_seconds": round(run.setup_seconds, 2),
            "compute_seconds": round(run.compute_seconds, 2),
            "task_cpu_seconds": round(run.task_cpu_seconds, 2), "workers": run.workers,
            "tasks": run.tasks, "duplicate_rows_discarded": run.duplicates,
            "uncertain": [{"field": u.field, "distribution": u.distribution, **u.args,
                           "scale": u.scale, "evaluation": u.kind} for u in study.uncertain]}
    (out / "study.json").write_text(json.dumps(meta, indent=2) + "\n")
    written.append(out / "study.json")
    if not args.no_report:
        from validation.sweep_report import write_sweep_report

        written += write_sweep_report(study, samples, sens, out)
    print(f"uvms sweep: {len(run.rows)} runs in {run.seconds:.1f} s on {run.workers} workers; "
          f"{invalid} invalid sample rows (recorded with their reason)", file=sys.stderr)
    for p in written:
        print(p)
    return 0
