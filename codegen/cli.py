"""``uvms generate``: build the model and write (or check) generated_c/.

Wired into the ``uvms`` command by ``uvms/cli.py`` through ``add_generate_parser``; also
runnable on its own as ``python -m codegen``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from modeling.params import DEFAULT_PARAMS_PATH, ParameterError, load_params

# Same as codegen.generate.DEFAULT_OUT; the generator (casadi, jinja2) is imported only when the
# command runs, so that registering the sub-command costs nothing.
DEFAULT_OUT = Path(__file__).resolve().parent.parent / "generated_c"


def add_generate_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``generate`` on an argparse sub-parser set (as uvms/cli.py does)."""
    p = subparsers.add_parser(
        "generate", help="generate the C code (generated_c/) from the model",
        description="Build the model from the parameter file and write dependency-free C in "
                    "double and single precision, headers and manifest.json.")
    p.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH, metavar="FILE",
                   help=f"parameter file (default: {DEFAULT_PARAMS_PATH.name} in params/)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                   help="output directory (default: generated_c/ at the repository root)")
    p.add_argument("--check", action="store_true",
                   help="regenerate into a temporary directory and fail (exit 1) if DIR differs")
    p.set_defaults(func=cmd_generate)
    return p


def cmd_generate(args: argparse.Namespace) -> int:
    """Handler of ``uvms generate``; ParameterError propagates (uvms main: exit 2). An output
    directory that cannot take the tree is exit 2 with a one-line error (checked before the
    model is built, and again before anything is written)."""
    from modeling.model import build_model

    from .generate import (
        OutputError,
        check_output_dir,
        compare_trees,
        generate_files,
        log_stderr,
        write_tree,
    )

    t0 = time.perf_counter()
    out: Path = args.out
    try:
        if not args.check:
            check_output_dir(out)
        params = load_params(args.params)
        log_stderr(f"building the model from {params.source} ...")
        model = build_model(params)
        log_stderr(f"model built in {model.build_seconds:.2f} s")
        files = generate_files(model, log=log_stderr)
        if args.check:
            with tempfile.TemporaryDirectory(prefix="uvms-generate-") as tmp:
                write_tree(files, Path(tmp))
                diff = compare_trees(Path(tmp), out)
            print(diff.summary(str(out), _rerun_command(args)),
                  file=sys.stderr if diff.clean else sys.stdout)
            log_stderr(f"check done in {time.perf_counter() - t0:.2f} s")
            return 0 if diff.clean else 1
        written, removed = write_tree(files, out)
    except OutputError as exc:
        print(f"uvms generate: error: {exc}", file=sys.stderr)
        return 2
    log_stderr(f"{len(files)} files in {out}: {len(written)} written, "
               f"{len(files) - len(written)} unchanged, {len(removed)} stale removed "
               f"({time.perf_counter() - t0:.2f} s)")
    return 0


def _rerun_command(args: argparse.Namespace) -> str:
    """The ``uvms generate`` command that repairs the checked tree."""
    cmd = ["uvms generate"]
    if Path(args.params).resolve() != DEFAULT_PARAMS_PATH.resolve():
        cmd += ["--params", str(args.params)]
    if Path(args.out).resolve() != DEFAULT_OUT.resolve():
        cmd += ["--out", str(args.out)]
    return " ".join(cmd)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m codegen")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_generate_parser(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ParameterError as exc:
        for problem in exc.problems:
            print(f"uvms: error: {exc.source}: {problem}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
