"""Fixtures shared by several test modules."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="module")
def sweep_cache(tmp_path_factory):
    """A private cache directory ($UVMS_CACHE_DIR) for the parameter studies' compiled loops,
    one per test module: the module's studies share it (the default geometry's loop is built
    once), and no test reads or fills the user's ~/.cache/uvms."""
    d = tmp_path_factory.mktemp("uvms-cache")
    old = os.environ.get("UVMS_CACHE_DIR")
    os.environ["UVMS_CACHE_DIR"] = str(d)
    yield d
    if old is None:
        del os.environ["UVMS_CACHE_DIR"]
    else:
        os.environ["UVMS_CACHE_DIR"] = old
