"""The benchmark scripts keep working (they are not timed here: the figures are theirs to
print, see docs/codegen.md and docs/fmu.md).

The default suite runs each script once in its shortest form and checks that it completes,
prints every row and, for the FMU benchmark, that the FMUs and the Python reference give the
same trajectory (its exit status). ``pytest -m bench -s`` runs both in full and shows the
figures.
"""

from __future__ import annotations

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
