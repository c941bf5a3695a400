"""Reference results in the FMI cross-check layout (validation/fmu_reference/): computed in Python
from the CasADi model, reproduced by fmpy simulating each FMU with the settings of _ref.opt."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.util import read_csv, read_ref_opt_file, validate_result

from codegen.fmu import MODEL_NAMES
from codegen.fmu.build import DEFAULT_GENERATED
from modeling import build_model, load_params
from validation.cosim import (
    FMI_CHOICES,
    ME_OUTPUT_INTERVAL,
    REFERENCE_ROOT,
    REFERENCE_TOLERANCE,
    controller_reference,
    ensure_fmus,
    plant_reference_cs,
    plant_reference_input,
    plant_reference_me,
    reference_dir,
    simulate_reference,
    zero_round_off_columns,
)

GENERATED = DEFAULT_GENERATED
CASES = [(v, k, n) for v in FMI_CHOICES for k in ("cs", "me") for n in MODEL_NAMES]
STALE = "stale reference: regenerate with `.venv/bin/python -m validation.cosim " \
        "--write-references`"


@pytest.fixture(scope="module")
def model():
    return build_model(load_params())


@pytest.fixture(scope="module")
def fmus(model, tmp_path_factory):
    return ensure_fmus(model, tmp_path_factory.getbasetemp() / "uvms-out" / "fmu", FMI_CHOICES,
                       generated=GENERATED)


def _max_diff(res: np.ndarray, ref: np.ndarray) -> float:
    assert len(res) == len(ref)
    assert np.allclose(res["time"], ref["time"], rtol=0, atol=1e-12)
    return max(float(np.max(np.abs(res[c] - ref[c]))) for c in ref.dtype.names[1:])


@pytest.mark.parametrize(("version", "kind", "name"), CASES)
def test_layout_is_complete(version, kind, name):
    d = reference_dir(version, kind, name)
    assert (d / f"{name}_ref.csv").is_file()
    opts = read_ref_opt_file(str(d / f"{name}_ref.opt"))
    assert opts["StopTime"] > opts["StartTime"]
    assert (d / f"{name}_in.csv").is_file() == (name == "UVMSPlant")
    assert load_params().digest in (REFERENCE_ROOT / "README.md").read_text(), STALE


@pytest.mark.parametrize(("version", "kind", "name"), CASES)
def test_fmpy_reproduces_the_reference(fmus, version, kind, name):
    res, ref = simulate_reference(fmus[version][name], reference_dir(version, kind, name))
    tol = REFERENCE_TOLERANCE["cs"] if kind == "cs" else REFERENCE_TOLERANCE["me"][name]
    assert _max_diff(res, ref) <= tol
    assert validate_result(res, ref) == 0  # fmpy's band check of the cross-check tools


def test_references_are_current(model):
    """The stored references are what the Python model gives now (same for both FMI
    versions)."""
    dt = 1.0 / model.params.controller.rate_hz
    fresh = {("UVMSPlant", "cs"): plant_reference_cs(model),
             ("UVMSController", "cs"): controller_reference(model, dt),
             ("UVMSController", "me"): controller_reference(model, ME_OUTPUT_INTERVAL)}
    for (name, kind), ref in fresh.items():
        for v in FMI_CHOICES:
            stored = read_csv(str(reference_dir(v, kind, name) / f"{name}_ref.csv"))
            assert _max_diff(stored, zero_round_off_columns(ref)) == 0.0, STALE
    inp = read_csv(str(reference_dir("2.0", "cs", "UVMSPlant") / "UVMSPlant_in.csv"))
    assert np.array_equal(inp, plant_reference_input(model)), STALE


@pytest.mark.slow
def test_model_exchange_plant_reference_is_current(model):
    ref = plant_reference_me(model)
    stored = read_csv(str(reference_dir("3.0", "me", "UVMSPlant") / "UVMSPlant_ref.csv"))
    assert _max_diff(stored, ref) <= 1e-9, STALE  # DOP853 at rtol 1e-11: deterministic
