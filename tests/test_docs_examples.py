"""The Python examples of the docs run as written (docs/python_api.md)."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from codegen.generate import REPO_ROOT

DOCS = ["docs/python_api.md"]


def _blocks(rel: str) -> list[str]:
    text = (REPO_ROOT / rel).read_text()
    return re.findall(r"^```python\n(.*?)^```", text, re.M | re.S)


@pytest.mark.parametrize("rel", DOCS)
def test_python_examples_run(rel: str, tmp_path) -> None:
    """Each block runs in a fresh interpreter from another directory (what a user does after
    installing the package), exits 0 and prints what the page says it prints."""
    blocks = _blocks(rel)
    assert blocks, f"{rel} has no python example"
    for i, code in enumerate(blocks):
        script = tmp_path / f"example_{i}.py"
        script.write_text(code)
        res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                             cwd=tmp_path, timeout=600)
        assert res.returncode == 0, f"{rel} block {i}:\n{res.stdout}\n{res.stderr}"
        assert "files generated" in res.stdout and "valve error after 0.5 s" in res.stdout
        g = float(re.search(r"max \|g\| at the start: (\S+)", res.stdout).group(1))
        assert g < 1e-12
        err = float(re.search(r"valve error after 0.5 s: (\S+) rad", res.stdout).group(1))
        assert err < 1e-2
