"""The FMUs as files: built from generated_c/ in place, valid for fmpy, simulated by fmpy in every
variant, exporting only the FMI functions and linking only libc/libm, rebuildable from the
sources they carry."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from codegen.fmu import MODEL_NAMES
from codegen.fmu.build import (
    DEFAULT_GENERATED,
    FMUBuildError,
    check_generated,
    fmi_headers_dir,
    render,
    specs_for,
)
from modeling import build_model, load_params
from modeling.params import DEFAULT_PARAMS_PATH
from modeling.params import load_params as load
from modeling.plant import plant_substeps
from validation.cosim import FMI_CHOICES, ensure_fmus

GENERATED = DEFAULT_GENERATED
REPO = Path(__file__).resolve().parent.parent
VARIANTS = [(v, n, k) for v in FMI_CHOICES for n in MODEL_NAMES for k in ("cs", "me")]


@pytest.fixture(scope="module")
def model():
    return build_model(load_params())


@pytest.fixture(scope="module")
def fmus(model, tmp_path_factory):
    return ensure_fmus(model, tmp_path_factory.getbasetemp() / "uvms-out" / "fmu", FMI_CHOICES,
                       generated=GENERATED)


@pytest.mark.parametrize("version", FMI_CHOICES)
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_fmpy_validation_finds_no_problems(fmus, name, version):
    assert validate_fmu(str(fmus[version][name])) == []


@pytest.mark.parametrize(("version", "name", "kind"), VARIANTS)
def test_fmpy_simulates_every_variant(fmus, model, version, name, kind):
    path = str(fmus[version][name])
    md = read_model_description(path)
    stop = 0.4
    if kind == "cs":
        r = simulate_fmu(path, fmi_type="CoSimulation", stop_time=stop,
                         output_interval=float(md.defaultExperiment.stepSize))
    else:
        r = simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", stop_time=stop,
                         output_interval=0.02, relative_tolerance=1e-8)
    assert r["time"][-1] == pytest.approx(stop)
    for col in r.dtype.names:
        assert np.all(np.isfinite(r[col])), col
    if name == "UVMSController":
        # The desired trajectory moves; the efforts answer the tracking error.
        assert r["q_d.valve"][-1] > r["q_d.valve"][0]
        assert np.max(np.abs(r["tau.W1"])) > 0
    else:
        assert np.max(r["constraint_residual"]) < 1e-8


def test_model_exchange_projection_keeps_the_loop_closed(fmus):
    """CVode at a loose tolerance drifts off g = 0; the step events of projection_tolerance
    bring it back (recorded after the events)."""
    path = str(fmus["2.0"]["UVMSPlant"])
    inp = np.array([(0.0, 0.5, 5.0), (3.0, 0.5, 5.0)],
                   dtype=[("time", float), ("tau.W1", float), ("f_ext.X", float)])

    def run(tol: float) -> np.ndarray:
        r = simulate_fmu(path, fmi_type="ModelExchange", stop_time=3.0, input=inp,
                         output_interval=0.05, relative_tolerance=1e-6, record_events=False,
                         start_values={"projection_tolerance": tol},
                         output=["constraint_residual"])
        return r["constraint_residual"]

    assert np.max(run(1.0)) > 1e-7  # no projection: the drift of the integrator
    assert np.max(run(1e-8)) <= 1e-8


@pytest.mark.parametrize("version", FMI_CHOICES)
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_binary_exports_only_fmi_and_links_only_libc_libm(fmus, tmp_path, name, version):
    md = read_model_description(str(fmus[version][name]))
    unzip = Path(extract(str(fmus[version][name]), unzipdir=str(tmp_path / "x")))
    plat = "linux64" if version == "2.0" else "x86_64-linux"
    so = unzip / "binaries" / plat / f"{md.coSimulation.modelIdentifier}.so"
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                         text=True, check=True).stdout
    symbols = [line.split()[-1] for line in out.splitlines() if line.strip()]
    prefix = "fmi2" if version == "2.0" else "fmi3"
    assert symbols and all(s.startswith(prefix) for s in symbols), symbols
    # Every function of the standard's header is there (fmpy requires them too).
    header = (fmi_headers_dir() / f"{prefix}Functions.h").read_text()
    declared = set(re.findall(rf"{prefix.upper()}_Export\s+{prefix}\w+TYPE\s+({prefix}\w+)",
                              header))
    assert declared and declared <= set(symbols), declared - set(symbols)
    libs = subprocess.run(["ldd", str(so)], capture_output=True, text=True,
                          check=True).stdout
    names = {line.split()[0] for line in libs.splitlines() if line.strip()}
    allowed = {"linux-vdso.so.1", "libm.so.6", "libc.so.6"}
    assert {n for n in names if "ld-linux" not in n} <= allowed, names


@pytest.mark.parametrize("version", FMI_CHOICES)
def test_sources_are_exactly_the_generated_files(fmus, model, version):
    """The packaged sources are copies of what was compiled in place: the generated kernels
    byte for byte, the FMI layer, and the rendered variables.h / XML."""
    for name in MODEL_NAMES:
        with zipfile.ZipFile(fmus[version][name]) as zf:
            names = set(zf.namelist())
            spec = specs_for(model, plant_substeps(model, model.params.controller.rate_hz),
                             [name], GENERATED)[name]
            for k in spec.kernels:
                for ext in ("c", "h"):
                    rel = f"double/uvms_{k}.{ext}"
                    assert zf.read(f"sources/{rel}") == (GENERATED / rel).read_bytes()
            assert "sources/fmi2Functions.h" not in names  # the importer's headers are used
            rendered = render(spec, model, version)
            assert zf.read("modelDescription.xml").decode() == rendered["modelDescription.xml"]
            assert zf.read("sources/variables.h").decode() == rendered["sources/variables.h"]
            if version == "3.0":
                assert "sources/buildDescription.xml" in names


def test_repository_holds_no_copies_of_the_generated_code():
    """generated_c/ is the only home of the generated C: no file elsewhere in the repository
    has the content of a generated file, and no FMI header is vendored."""
    generated = {hashlib.sha256(p.read_bytes()).hexdigest(): p.name
                 for p in GENERATED.rglob("*") if p.suffix in (".c", ".h")}
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                            cwd=REPO, capture_output=True, text=True, check=True).stdout
    for rel in listed.splitlines():
        p = REPO / rel
        if Path(rel).parts[0] == "generated_c" or not p.is_file():
            continue
        if p.suffix in (".c", ".h"):
            digest = hashlib.sha256(p.read_bytes()).hexdigest()
            assert digest not in generated, f"{rel} is a copy of {generated[digest]}"
        assert p.name not in ("fmi2Functions.h", "fmi3Functions.h", "fmi3PlatformTypes.h"), rel


@pytest.mark.slow
@pytest.mark.parametrize("version", FMI_CHOICES)
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_fmpy_rebuilds_from_the_packaged_sources(fmus, tmp_path, name, version):
    if shutil.which("cmake") is None:
        pytest.fail("cmake not installed: scripts/setup.sh --test installs it")
    from fmpy.build import build_platform_binary

    path = fmus[version][name]
    unzip = Path(extract(str(path), unzipdir=str(tmp_path / "src")))
    shutil.rmtree(unzip / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzip, tmp_path / "build")
    a = simulate_fmu(str(path), stop_time=0.1)
    b = simulate_fmu(str(unzip), stop_time=0.1)
    for col in a.dtype.names:
        assert np.array_equal(a[col], b[col]), col


def test_stale_generated_code_is_refused(model, tmp_path):
    text = DEFAULT_PARAMS_PATH.read_text().replace("link_length = 0.350", "link_length = 0.351",
                                                   1)
    other = tmp_path / "other.toml"
    other.write_text(text)
    other_model = build_model(load(other))
    with pytest.raises(FMUBuildError, match="uvms generate"):
        check_generated(other_model, GENERATED, ["closure"])
    # A hand-edited kernel is refused as well.
    copy = tmp_path / "gen"
    shutil.copytree(GENERATED, copy)
    k = copy / "double" / "uvms_closure.c"
    k.write_text(k.read_text() + "\n/* edited */\n")
    with pytest.raises(FMUBuildError, match="differs"):
        check_generated(model, copy, ["closure"])


def test_value_references_match_between_xml_and_c(fmus, model):
    for version in FMI_CHOICES:
        for name in MODEL_NAMES:
            md = read_model_description(str(fmus[version][name]))
            with zipfile.ZipFile(fmus[version][name]) as zf:
                table = zf.read("sources/variables.h").decode()
            rows = re.findall(r'^\s+\{"([^"]+)", FMU_TYPE_', table, re.M)
            by_vr = {v.valueReference: v.name for v in md.modelVariables}
            assert {vr: n for vr, n in enumerate(rows) if n != "time" or version == "3.0"} == \
                by_vr


def test_token_names_the_toolchain(model, monkeypatch, tmp_path):
    """The instantiation token changes with anything that changes the build besides the
    sources: the compiler flags, a template, the compiler (uvms cosim reuses FMUs whose token
    matches, so a stale build must not match)."""
    from codegen.fmu import build

    substeps = plant_substeps(model, model.params.controller.rate_hz)

    def tokens() -> dict[str, str]:
        return {n: s.token("2.0") for n, s in specs_for(model, substeps).items()}

    base = tokens()
    assert base == tokens()  # deterministic
    monkeypatch.setattr(build, "CFLAGS", (*build.CFLAGS, "-O0"))
    flags = tokens()
    monkeypatch.undo()
    templates = tmp_path / "templates"
    shutil.copytree(build.TEMPLATES, templates)
    first = sorted(templates.iterdir())[0]
    first.write_text(first.read_text() + "\n")
    monkeypatch.setattr(build, "TEMPLATES", templates)
    template = tokens()
    monkeypatch.undo()
    # The compiler's version line: the same name ("cc" on PATH), two versions.
    versions = []
    for v in ("1.0", "2.0"):
        bindir = tmp_path / f"bin{v}"
        bindir.mkdir()
        (bindir / "cc").write_text(f"#!/bin/sh\necho 'fake cc {v}'\n")
        (bindir / "cc").chmod(0o755)
        monkeypatch.setenv("PATH", f"{bindir}:{os.environ['PATH']}")
        monkeypatch.delenv("CC", raising=False)
        versions.append(tokens())
    monkeypatch.undo()
    assert all(flags[n] != base[n] and template[n] != base[n] for n in base)
    assert all(versions[0][n] != versions[1][n] for n in base), versions


def test_objects_are_compiled_with_hidden_visibility(tmp_path):
    """Second line of defence behind the linker version script: every global symbol of the
    compiled objects (here a generated kernel, with the FMU build's CFLAGS) is HIDDEN, so even
    a binary linked without the script exports nothing but what is marked for export."""
    from codegen.fmu import build

    src = GENERATED / "double" / "uvms_closure.c"
    obj = tmp_path / "closure.o"
    subprocess.run([build.compiler(), *build.CFLAGS, f"-I{GENERATED / 'double'}", "-c",
                    str(src), "-o", str(obj)], check=True)
    table = subprocess.run(["readelf", "-sW", str(obj)], capture_output=True, text=True,
                           check=True).stdout
    defined = [line.split() for line in table.splitlines()
               if " GLOBAL " in line and " UND " not in line]
    assert any(f[-1] == "uvms_closure" for f in defined), table
    assert all(f[5] == "HIDDEN" for f in defined), [f for f in defined if f[5] != "HIDDEN"]
