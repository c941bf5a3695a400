"""Output directories of the commands (generate's FMUs, cosim, report, simulate): created and
checked before a long job starts, so that a bad --out is a one-line error at once rather than a
traceback after minutes of work. Here because codegen/ is the lowest layer that writes files;
validation/ and uvms/ import it from here."""

from __future__ import annotations

from pathlib import Path


class OutputDirError(RuntimeError):
    """An output directory that cannot be created or written."""


def prepare_output_dir(path: Path) -> None:
    """Create ``path`` (and parents) and check that it takes files, or raise OutputDirError with
    a one-line reason."""
    if path.exists() and not path.is_dir():
        raise OutputDirError(f"{path} exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".uvms-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputDirError(f"cannot write to {path}: {exc.strerror or exc}") from None
