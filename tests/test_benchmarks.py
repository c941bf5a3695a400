"""The benchmark scripts keep working (they are not timed here: the figures are theirs to
print, see docs/codegen.md and docs/fmu.md).

The default suite runs each script once in its shortest form and checks that it completes,
prints every row and, for the FMU benchmark, that the FMUs and the Python reference give the
same trajectory (its exit status); for the sweep benchmark, that every figure line is printed
once with well-formed numbers and the run counts of the study. ``pytest -m bench -s`` runs
them in full and shows the figures.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from codegen.kernels import KERNELS

ROOT = Path(__file__).resolve().parent.parent


def _run(script: str, *args: str, timeout: float = 900) -> str:
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / script), *args],
                       capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    assert r.returncode == 0, f"{script} failed ({r.returncode}):\n{r.stdout}\n{r.stderr[-4000:]}"
    return r.stdout


def _check_codegen(out: str) -> None:
    rows = {line.split()[0] for line in out.splitlines() if line.strip()}
    assert {k.name for k in KERNELS} <= rows
    for text in ("Controller step", "CasADi VM (map)", "numpy prototype",
                 "Cortex-M4F float controller", "Headroom of the controller kernel",
                 "as generated, gcc -O2", "no sin/cos", "best what-if",
                 "Regeneration after a parameter change"):
        assert text in out, text
    # The what-if division rewrite computes the same controller (to the double tolerance of
    # tests/test_codegen.py), so its timing is a fair what-if.
    diff = re.search(r"shared reciprocals vs as generated: max relative difference (\S+)", out)
    assert diff and float(diff.group(1)) < 1e-12, diff


def _check_fmu(out: str) -> None:
    for text in ("Python reference", "fmpy master, FMI 2.0: total", "C master",
                 "max |dq| 0.0e+00", "targets, fmpy master"):
        assert text in out, text


NUMBER = r"(\d+(?:\.\d+)?)"


def _check_sweep(out: str, samples: int, ratio_samples: int) -> dict[str, float]:
    """Every line bench_sweep.py prints, with its figures parsed as numbers (finite, the run
    counts those of the study: 47 one-at-a-time jobs and the samples, 2 modes each)."""
    pats = {
        "case": rf"^\S+ s valve turn, compiled study loop: median {NUMBER} s wall, {NUMBER} s "
                rf"CPU \(\d+ runs\)$",
        "full": rf"^{samples} samples x 2 modes \(\+ one-at-a-time\): (\d+) runs in {NUMBER} s "
                rf"wall \({NUMBER} min\) on the default cluster \((\d+) workers; setup {NUMBER} "
                rf"s, compute {NUMBER} s; CPU inside the tasks {NUMBER} s per run\)$",
        "one": rf"^{ratio_samples} samples x 2 modes on 1 worker\(s\): compute {NUMBER} s "
               rf"\((\d+) runs, \d+ tasks; CPU inside the tasks {NUMBER} s per run\)$",
        "two": rf"^{ratio_samples} samples x 2 modes on 2 worker\(s\): compute {NUMBER} s "
               rf"\((\d+) runs, \d+ tasks; CPU inside the tasks {NUMBER} s per run\)$",
        "ratio": rf"^2 workers vs 1 worker: {NUMBER}x faster$",
    }
    lines = out.splitlines()
    got: dict[str, tuple[float, ...]] = {}
    for key, pat in pats.items():
        hits = [m for line in lines if (m := re.match(pat, line))]
        assert len(hits) == 1, f"{key}: {pat!r} not printed once in:\n{out}"
        got[key] = tuple(float(g) for g in hits[0].groups())
    assert all(math.isfinite(v) and v >= 0 for vals in got.values() for v in vals)
    jobs = 1 + 2 * 23  # the nominal run, low and high of the 23 fields of estimates.toml
    assert got["full"][0] == 2 * (jobs + samples)
    assert got["one"][1] == got["two"][1] == 2 * (jobs + ratio_samples)
    wall, cpu = got["case"]
    assert 0 < wall < 60 and 0 < cpu < 60
    assert abs(got["full"][2] - got["full"][1] / 60) < 0.01  # min and s agree
    assert got["full"][1] >= got["full"][5]  # compute within the wall time
    assert 0 < got["full"][6] < 60 and got["ratio"][0] > 0
    assert abs(got["ratio"][0] - got["one"][0] / got["two"][0]) < 0.01 + 0.01 * got["ratio"][0]
    return {k: v[0] for k, v in got.items()}


@pytest.mark.slow
def test_bench_sweep_runs(tmp_path):
    """scripts/bench_sweep.py end to end in its smallest form: 1 s of the turn, 2 samples
    (plus the 94 one-at-a-time runs) on the default cluster and on 1 and 2 workers."""
    env = {**os.environ, "UVMS_CACHE_DIR": str(tmp_path / "cache")}
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_sweep.py"),
                        "--samples", "2", "--ratio-samples", "1", "--duration", "1",
                        "--case-runs", "2"], capture_output=True, text=True, timeout=600,
                       cwd=ROOT, env=env)
    assert r.returncode == 0, f"bench_sweep.py failed ({r.returncode}):\n{r.stdout}\n" \
                              f"{r.stderr[-4000:]}"
    _check_sweep(r.stdout, 2, 1)


@pytest.mark.bench
def test_bench_sweep_full():
    """The figures of docs/sweep.md (about 15 min on the idle machine)."""
    out = _run("bench_sweep.py", timeout=3600)
    print(out)
    _check_sweep(out, 1000, 100)


@pytest.mark.slow
def test_bench_codegen_runs():
    _check_codegen(_run("bench_codegen.py", "--quick"))


@pytest.mark.slow
def test_bench_fmu_runs(tmp_path):
    _check_fmu(_run("bench_fmu.py", "--fmu-dir", str(tmp_path / "fmu"), "--repeat", "1"))


@pytest.mark.bench
def test_bench_codegen_full():
    out = _run("bench_codegen.py")
    print(out)
    _check_codegen(out)


@pytest.mark.bench
def test_bench_fmu_full(tmp_path):
    out = _run("bench_fmu.py", "--fmu-dir", str(tmp_path / "fmu"), "--repeat", "7")
    print(out)
    _check_fmu(out)
