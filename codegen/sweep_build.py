"""Compile CasADi Functions to a shared library with CasADi's own C code generator and gcc,
cached by the hash of the generated source (the parameter studies' closed loop,
validation/sweep_loop.py). Nothing here writes into generated_c/: the libraries live in a
cache directory, ``$UVMS_CACHE_DIR`` or ``~/.cache/uvms``, under ``sweep/``.

Flags: -O3 -march=native for speed (the library is built on the host that runs it), and
-ffp-contract=off so that no fused multiply-add changes the rounding: the compiled loop then
computes the same operations in the same order as CasADi's virtual machine (the Python
reference), and every host gives the same table.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

CFLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-shared", "-fPIC")


def cache_dir() -> Path:
    root = os.environ.get("UVMS_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "uvms"
    return base / "sweep"


def c_source(functions: Sequence[ca.Function], name: str) -> str:
    """The C of ``functions`` in one translation unit (CasADi's code generator)."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        return (Path(tmp) / f"{name}.c").read_text()


def source_key(source: str) -> str:
    h = hashlib.sha256(source.encode())
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()[:16]


def library(source: str, name: str, compiler: str = "gcc") -> Path:
    """Path of the compiled library of ``source``, compiling it on first use. Concurrent
    callers (Dask workers) each compile into a temporary file and rename it into place, so a
    half-written library is never loaded."""
    out = cache_dir() / f"{name}_{source_key(source)}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        src = Path(tmp) / f"{name}.c"
        src.write_text(source)
        lib = Path(tmp) / "lib.so"
        proc = subprocess.run([compiler, *CFLAGS, "-o", str(lib), str(src), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{compiler} failed on the sweep loop ({proc.returncode}): "
                               f"{proc.stderr.strip()[:2000]}")
        os.replace(lib, out)
    return out


def load(source: str, name: str, functions: Sequence[str],
         keep: bool = True) -> dict[str, ca.Function]:
    """The named Functions of ``source``'s compiled library (ca.external). Without ``keep``
    the library leaves the cache once loaded (a one-off loop: a rebuilt sample's geometry)."""
    path = library(source, name)
    out = {f: ca.external(f, str(path)) for f in functions}
    if not keep:
        path.unlink(missing_ok=True)  # mapped already: the loaded code stays valid
    return out
