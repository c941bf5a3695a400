"""The float backend's generated ``uvmsf_sincos`` (codegen/templates/math.h.j2, one definition
in generated_c/float/uvmsf_math.h for every kernel) against numpy's double sin and cos: the
helper is taken from the committed header, compiled on the host and evaluated on random
arguments over its whole reduced range, on the floats next to multiples of pi/2 (where
the reduction cancels) and on the arguments it hands to libm.

Tolerance: 2 ulp of the exact value rounded to float, except where |sin| or |cos| is below
2^-5 (next to a multiple of pi/2), where the error is bounded by 2 ulp of 2^-5 (the error of
the reduced argument, absolute); libm's own sinf is within 1 ulp. On the Cortex-M4F the same
code runs inside the kernels, checked against CasADi under QEMU by the firmware vectors
(tests/test_vehicle_vectors, float C vs CasADi at 1e-4 of each output's maximum).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
SOURCE = REPO / "generated_c" / "float" / "uvmsf_math.h"
LIMIT = np.float32(8192.0)  # |x| above: libm

PROGRAM = r"""
#include <math.h>
#include <stdio.h>
#include <string.h>
%(helper)s
int main(void)
{
    float x;
    while (fread(&x, sizeof x, 1, stdin) == 1) {
        float s, c;
        uvmsf_sincos(x, &s, &c);
        fwrite(&s, sizeof s, 1, stdout);
        fwrite(&c, sizeof c, 1, stdout);
    }
    return 0;
}
"""


def helper_source() -> str:
    text = SOURCE.read_text()
    m = re.search(r"^static inline void uvmsf_sincos\(.*?^}\n", text, re.S | re.M)
    assert m, f"{SOURCE.name} has no uvmsf_sincos"
    return m.group(0)


def test_one_definition_for_every_kernel():
    """The kernels that pair sin and cos include the header; none defines its own copy."""
    users = []
    for c in sorted(SOURCE.parent.glob("*.c")):
        text = c.read_text()
        assert "static inline void uvmsf_sincos" not in text, c.name
        if "uvmsf_sincos(" in text:
            assert '#include "uvmsf_math.h"' in text, c.name
            users.append(c.name)
    assert len(users) >= 5, users


def arguments() -> np.ndarray:
    rng = np.random.default_rng(12)
    wide = rng.uniform(-LIMIT, LIMIT, 200_000)
    near = rng.uniform(-7.0, 7.0, 200_000)  # joint, attitude and valve angles live here
    tiny = rng.choice([-1.0, 1.0], 20_000) * 10.0 ** rng.uniform(-30, 0, 20_000)
    k = np.arange(-5215, 5216)
    centres = np.float32(k * (np.pi / 2))  # the floats next to every multiple of pi/2 in range
    cuts = np.concatenate([centres, np.nextafter(centres, np.float32(np.inf)),
                           np.nextafter(centres, np.float32(-np.inf))])
    edges = np.array([0.0, -0.0, LIMIT, -LIMIT, np.nextafter(LIMIT, np.float32(np.inf)), 1e5,
                      -3e7, 3.4e38, np.inf, -np.inf, np.nan, 1e-45], dtype=np.float32)
    return np.concatenate([wide, near, tiny, cuts, edges]).astype(np.float32)


def run(cmd: list[str], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    out = subprocess.run(cmd, input=x.tobytes(), capture_output=True, check=True).stdout
    sc = np.frombuffer(out, dtype=np.float32).reshape(-1, 2)
    assert len(sc) == len(x)
    return sc[:, 0], sc[:, 1]


def ulp_errors(got: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """|got - exact| in ulp of max(|exact|, 2^-5) rounded to float."""
    scale = np.spacing(np.maximum(np.abs(exact), 2.0 ** -5).astype(np.float32)).astype(float)
    return np.abs(got.astype(float) - exact) / scale


def check(s: np.ndarray, c: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    xd = x.astype(float)
    finite = np.isfinite(xd)
    assert np.all(np.isnan(s[~finite])) and np.all(np.isnan(c[~finite]))
    es = ulp_errors(s[finite], np.sin(xd[finite]))
    ec = ulp_errors(c[finite], np.cos(xd[finite]))
    assert es.max() <= 2.0, f"sin: {es.max():.2f} ulp at x = {x[finite][es.argmax()]!r}"
    assert ec.max() <= 2.0, f"cos: {ec.max():.2f} ulp at x = {x[finite][ec.argmax()]!r}"
    # exact values at 0 (the trajectory starts at rest; the sign of a zero sine is not kept)
    z = np.flatnonzero(x == 0)
    assert np.all(s[z] == 0) and np.all(c[z] == 1)
    return float(es.max()), float(ec.max())


@pytest.fixture(scope="module")
def program(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("sincos")
    src = d / "sincos.c"
    src.write_text(PROGRAM % {"helper": helper_source()})
    return src


def test_host(program: Path) -> None:
    exe = program.with_suffix("")
    subprocess.run(["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror",
                    "-Wdouble-promotion", str(program), "-o", str(exe), "-lm"], check=True)
    x = arguments()
    es, ec = check(*run([str(exe)], x), x)
    print(f"host: sin {es:.2f} ulp, cos {ec:.2f} ulp")

