"""The study files shipped in params/studies/ load and run: each with one sample and the first
0.2 s of its scenario on a local Dask cluster (every one-at-a-time job included), down to its
tables and report, so a study file that no longer matches the parameter file, the scenario or
the report fails here. Their full runs are discussed in docs/sweep.md."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pytest

from validation.sweep_study import load_study

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "params" / "default.toml"
STUDIES = sorted((ROOT / "params" / "studies").glob("*.toml"))


def test_the_shipped_studies_are_these():
    assert [p.name for p in STUDIES] == ["current.toml", "estimates.toml", "mounts.toml"]


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_shipped_study_runs(path, sweep_cache, tmp_path):
    from validation.sweep_report import write_sweep_report
    from validation.sweep_results import tables, write_table
    from validation.sweep_run import run_study

    study = load_study(path, PARAMS)
    assert study.name == path.stem and study.samples >= 20
    small = dataclasses.replace(study, samples=1, duration=0.2)
    with open(os.devnull, "w") as quiet:
        run = run_study(small, workers=2, stream=quiet)
    samples, sens = tables(small, run.rows)
    n_modes = len(study.modes)
    assert len(samples) == n_modes
    assert len(sens) == n_modes * (1 + 2 * len(study.uncertain))
    for r in samples + sens:
        assert r["status"] == "ok", (r["case"], r["reason"])
        assert r["valve_error_max_deg"] >= 0.0 and r["residual_max"] < 1e-8
    want = "compiled" if study.runtime_only else "rebuilt"
    assert {r["evaluation"] for r in samples} == {want}
    assert {r["evaluation"] for r in sens if r["kind"] != "nominal"} == {want}
    write_table(samples, tmp_path / "samples.csv")
    written = write_sweep_report(small, samples, sens, tmp_path)
    assert (tmp_path / "report.html").is_file() and all(p.exists() for p in written)
