"""Build and run the generated C: compilers, flags, the verification harness.

Used by the tests (tests/test_codegen*.py), the benchmark (scripts/bench_codegen.py) and, later,
validation/. The harness (templates/harness.c.j2) is rendered from a tree's manifest.json, so it
needs no model; it talks to Python through packed double arrays on stdin/stdout.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import jinja2
import numpy as np

from .emitter import PRECISIONS, Precision
from .generate import TEMPLATES

WARNINGS = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror")
FLOAT_WARNINGS = ("-Wdouble-promotion",)
CORTEX_M4F = ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard")
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer")


class ToolMissingError(RuntimeError):
    """A compiler or binutils program the checks need is not installed."""


def tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise ToolMissingError(f"{name} not found on PATH; run scripts/setup.sh --test (installs "
                          "gcc, clang, gcc-arm-none-eabi, libnewlib-arm-none-eabi, valgrind)")
    return path


def precision(name: str) -> Precision:
    return next(p for p in PRECISIONS if p.name == name)


def warning_flags(p: Precision) -> tuple[str, ...]:
    return WARNINGS + (FLOAT_WARNINGS if p.name == "float" else ())


def jobs() -> int:
    return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class CompileResult:
    source: Path
    obj: Path
    returncode: int
    output: str


def compile_objects(sources: Sequence[Path], compiler: str, flags: Sequence[str], outdir: Path,
                    suffix: str = ".o") -> list[CompileResult]:
    """Compile each source to ``outdir/<stem><suffix>`` in parallel (one job per core)."""
    outdir = outdir.resolve()
    outdir.mkdir(parents=True, exist_ok=True)
    exe = tool(compiler)

    def one(src: Path) -> CompileResult:
        obj = outdir / (src.stem + suffix)
        r = subprocess.run([exe, *flags, "-c", str(src.resolve()), "-o", str(obj)],
                           capture_output=True, text=True, cwd=outdir)
        return CompileResult(src, obj, r.returncode, r.stdout + r.stderr)

    # Biggest first, so the long compiles do not end up last on one core.
    order = sorted(sources, key=lambda s: -s.stat().st_size)
    with ThreadPoolExecutor(jobs()) as pool:
        results = list(pool.map(one, order))
    return sorted(results, key=lambda r: r.source.name)


def failures(results: Sequence[CompileResult]) -> str:
    bad = [r for r in results if r.returncode != 0 or r.output.strip()]
    return "\n".join(f"{r.source.name}:\n{r.output[:2000]}" for r in bad)


def sources(tree: Path, p: Precision) -> list[Path]:
    return sorted((tree / p.name).glob(f"{p.prefix}_*.c"))


def load_manifest(tree: Path) -> dict:
    return json.loads((tree / "manifest.json").read_text())


def functions_in(manifest: dict, precision_name: str) -> dict[str, dict]:
    """The manifest's functions generated in that precision (name -> info)."""
    return {n: i for n, i in manifest["functions"].items()
            if precision_name in i.get("precisions", ("double", "float"))}


def render_harness(tree: Path, p: Precision) -> str:
    man = load_manifest(tree)
    kernels = []
    for name, info in functions_in(man, p.name).items():
        kernels.append({
            "name": name, "inputs": info["inputs"], "outputs": info["outputs"],
            "n_in": sum(int(np.prod(x["shape"])) for x in info["inputs"]),
            "n_out": sum(int(np.prod(x["shape"])) for x in info["outputs"]),
        })
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             undefined=jinja2.StrictUndefined, trim_blocks=True,
                             lstrip_blocks=True, keep_trailing_newline=True)
    return env.get_template("harness.c.j2").render(p=p, kernels=kernels)


@dataclass
class Harness:
    exe: Path
    precision: Precision
    manifest: dict

    def sizes(self, fn: str) -> tuple[int, int]:
        info = self.manifest["functions"][fn]
        n_in = sum(int(np.prod(x["shape"])) for x in info["inputs"])
        n_out = sum(int(np.prod(x["shape"])) for x in info["outputs"])
        return n_in, n_out

    def eval(self, fn: str, X: np.ndarray, env: dict[str, str] | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate ``fn`` at the rows of X (packed inputs); returns (status, packed outputs)."""
        n_in, n_out = self.sizes(fn)
        X = np.ascontiguousarray(X, dtype=np.float64).reshape(-1, n_in)
        r = subprocess.run([str(self.exe), "eval", fn, str(len(X))], input=X.tobytes(),
                           capture_output=True, env=env)
        if r.returncode != 0:
            raise RuntimeError(f"harness {self.exe.name} eval {fn} failed ({r.returncode}):\n"
                               + r.stderr.decode(errors="replace")[-4000:])
        Y = np.frombuffer(r.stdout, dtype=np.float64).reshape(len(X), n_out + 1)
        return Y[:, 0].astype(int), Y[:, 1:]

    def bench(self, fn: str, X: np.ndarray, calls: int, repeats: int) -> list[float]:
        """ns per call of each repeat (``calls`` calls cycling over the rows of X)."""
        n_in, _ = self.sizes(fn)
        X = np.ascontiguousarray(X, dtype=np.float64).reshape(-1, n_in)
        r = subprocess.run([str(self.exe), "bench", fn, str(len(X)), str(calls), str(repeats)],
                           input=X.tobytes(), capture_output=True, check=True)
        return [float(x) for x in r.stdout.decode().split()]

    def nulls(self) -> dict[str, int]:
        r = subprocess.run([str(self.exe), "nulls"], capture_output=True, text=True, check=True)
        return {a: int(b) for a, b in (line.split() for line in r.stdout.splitlines())}


def build_harness(tree: Path, p: Precision, build: Path, compiler: str = "gcc",
                  flags: Sequence[str] = ("-O2",), objects: Sequence[Path] | None = None,
                  name: str | None = None) -> Harness:
    """Compile the harness for precision ``p`` of ``tree`` and link it with the generated
    objects (compiled here with ``flags`` unless ``objects`` are given)."""
    tree, build = tree.resolve(), build.resolve()
    build.mkdir(parents=True, exist_ok=True)
    name = name or f"harness_{p.name}_{compiler}"
    src = build / f"{name}.c"
    src.write_text(render_harness(tree, p))
    inc = ["-I", str(tree / p.name)]
    if objects is None:
        res = compile_objects(sources(tree, p), compiler, [*flags, *inc], build / f"{name}.obj")
        bad = [r for r in res if r.returncode != 0]
        if bad:
            raise RuntimeError(failures(bad))
        objects = [r.obj for r in res]
    exe = build / name
    r = subprocess.run([tool(compiler), "-std=c99", *flags, *inc, str(src),
                        *map(str, objects), "-lm", "-o", str(exe)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"linking {name} failed:\n{r.stdout}{r.stderr}")
    return Harness(exe, p, load_manifest(tree))
