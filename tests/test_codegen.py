"""Generated C (generated_c/) against the CasADi model: compile, cross-compile, accuracy,
status codes, sanitizers, determinism, --check and a parameter change.

Tolerances (docs/codegen.md): double C vs CasADi |c - r| <= 1e-12 max(1, |r|) per entry; float
C vs CasADi |c - r| <= 1e-4 max|r over the valve task| per output. Missing compilers are test
failures, not skips: scripts/setup.sh --test installs them.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from codegen import GENERATOR_VERSION
from codegen import generate as gen
from codegen import harness as har
from codegen import verify as ver
from codegen.kernels import CONTROLLER_MODES, KERNELS, MAX_WEIGHT_RATIO
from modeling.model import build_model
from modeling.params import DEFAULT_PARAMS_PATH, load_params
from uvms import cli as gen_cli

REPO = Path(__file__).resolve().parent.parent
COMMITTED = REPO / "generated_c"
N_RANDOM = 1000  # random configurations per function, on top of the task samples
DOUBLE_TOL = 1e-12
FLOAT_TOL = 1e-4
TOL = gen.NEAR_SINGULAR_TOL
RESIDUALS = {("closure", "closure")}  # outputs that are zero on closed configurations
OK, NULL, NONFINITE_IN, INVALID, NEAR_SINGULAR, NONFINITE_OUT = range(6)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def model():
    return build_model(load_params(), check=False)


@pytest.fixture(scope="module")
def kernels(model):
    ks, skipped = gen.build_kernels(model)
    return {k.name: k for k in ks}, skipped


@pytest.fixture(scope="module")
def tree(tmp_path_factory, model, kernels):
    root = tmp_path_factory.mktemp("gen") / "generated_c"
    gen.write_tree(gen.render(model, list(kernels[0].values()), kernels[1]), root)
    return root


@pytest.fixture(scope="module")
def manifest(tree):
    return har.load_manifest(tree)


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    return tmp_path_factory.mktemp("build")


@pytest.fixture(scope="module")
def compiled(tree, build):
    """(compiler, precision) -> compile results of every generated .c with the warning flags."""
    cache: dict[tuple[str, str], list[har.CompileResult]] = {}

    def get(compiler: str, prec: str) -> list[har.CompileResult]:
        if (compiler, prec) not in cache:
            p = har.precision(prec)
            flags = ["-O2", *har.warning_flags(p), "-I", str(tree / p.name)]
            if compiler == "arm-none-eabi-gcc":
                flags = [*har.CORTEX_M4F, *flags]
            cache[compiler, prec] = har.compile_objects(har.sources(tree, p), compiler, flags,
                                                      build / f"{compiler}_{prec}")
        return cache[compiler, prec]
    return get


@pytest.fixture(scope="module")
def harness(tree, build, compiled):
    """precision -> harness linked with the gcc -O2 objects of the warning check."""
    cache: dict[str, har.Harness] = {}

    def get(prec: str) -> har.Harness:
        if prec not in cache:
            res = compiled("gcc", prec)
            assert not har.failures(res), har.failures(res)
            cache[prec] = har.build_harness(tree, har.precision(prec), build,
                                          objects=[r.obj for r in res])
        return cache[prec]
    return get


@pytest.fixture(scope="module")
def configs(model):
    """(task samples, 1000 random closed configurations near the task, 1000 off-loop
    perturbations of those)."""
    rng = np.random.default_rng(20240613)
    task_q, closed_q = ver.configurations(model, N_RANDOM, rng)
    return task_q, closed_q, ver.perturbed(model, closed_q, rng)


@pytest.fixture(scope="module")
def vectors(manifest, model, configs):
    """name -> task + closed random vectors (the accuracy set of both precisions)."""
    task_q, closed_q, _ = configs
    return {name: ver.verification_inputs(info, model, task_q, closed_q, seed=i)
            for i, (name, info) in enumerate(manifest["functions"].items())}


@pytest.fixture(scope="module")
def wide(manifest, model, configs):
    """name -> off-loop vectors (double accuracy, status codes)."""
    _, _, wide_q = configs
    return {name: ver.verification_inputs(info, model, wide_q[:0], wide_q, seed=100 + i).X
            for i, (name, info) in enumerate(manifest["functions"].items())}


@pytest.fixture(scope="module")
def references(manifest, kernels, vectors, wide):
    """name -> CasADi outputs (kernel Function: results and indicators) at (vectors, wide)."""
    return {name: (ver.reference(kernels[0][name].function, info, vectors[name].X),
                   ver.reference(kernels[0][name].function, info, wide[name]))
            for name, info in manifest["functions"].items()}


def _set(info: dict, X: np.ndarray, field: str, value) -> np.ndarray:
    X = X.copy()
    k = 0
    for x in info["inputs"]:
        n = int(np.prod(x["shape"]))
        if x["name"] == field:
            X[:, k:k + n] = value
        k += n
    return X


def _indicators(info: dict, Y: np.ndarray) -> np.ndarray | None:
    cols = [Y[:, sl] for _, sl, ind in ver.output_slices(info) if ind]
    return np.column_stack(cols) if cols else None


def _results_zero(info: dict, Y: np.ndarray, keep_indicators: bool = False) -> bool:
    for _, sl, ind in ver.output_slices(info):
        if not (ind and keep_indicators) and np.any(Y[:, sl] != 0):
            return False
    return True


# --------------------------------------------------------------------------- the tree


def test_every_kernel_is_generated(kernels):
    ks, skipped = kernels
    assert not skipped, f"not generated: {skipped}"
    assert set(ks) == {s.name for s in KERNELS}


def test_committed_tree_is_current(tree):
    """generated_c/ in the repository is what the generator makes from params/default.toml."""
    diff = gen.compare_trees(tree, COMMITTED)
    assert diff.clean, diff.summary("generated_c/")


def test_banner_in_every_file(tree, model):
    """Every file starts with the banner: the generator version and the parameter hash, not
    the parameter file's name or place (docs/codegen.md)."""
    banner = gen.banner(model.params)
    assert "/work" not in banner and "default.toml" not in banner
    assert model.params.digest in banner and GENERATOR_VERSION in banner
    files = sorted(p for p in tree.rglob("*") if p.is_file())
    # 5 shared files (README, manifest, CMakeLists.txt, status and model headers); joint/: the
    # calibration and plant headers; 3 of the bus protocol (tests/test_protocol.py);
    # float/uvmsf_thrusters.h (the firmware's thruster allocation constants) and
    # float/uvmsf_math.h (the kernels' shared sincos); per precision its umbrella and params
    # headers and a .h/.c per kernel.
    assert len(files) == 5 + 2 + 3 + 1 + 1 + sum(2 + 2 * sum(p in k.precisions for k in KERNELS)
                                                 for p in ("double", "float"))
    for f in files:
        first = f.read_text().splitlines()[0]
        if f.suffix == ".json":
            assert json.loads(f.read_text())["generated"] == banner
        else:
            assert banner in first, f


def test_manifest(manifest, model, kernels, tree):
    import casadi

    assert manifest["params_sha256"] == model.params.digest
    assert manifest["generator_version"] == GENERATOR_VERSION
    assert manifest["casadi_version"] == casadi.__version__
    for name, k in kernels[0].items():
        info = manifest["functions"][name]
        assert info["n_instructions"] == k.function.n_instructions() > 0
        assert info["n_instructions_casadi_function"] == k.original.n_instructions()
        header = (tree / "double" / f"uvms_{name}.h").read_text()
        sz = int(re.search(r"#define UVMS_\w+_SZ_W (\d+)", header).group(1))
        assert info["sz_w"] == sz == k.work_size >= 1  # the C's work size, not CasADi's
    for path, digest in manifest["files"].items():
        import hashlib

        assert hashlib.sha256((tree / path).read_bytes()).hexdigest() == digest


def test_controller_modes_match_the_controller():
    from modeling.controller import MODES

    assert tuple(float(v) for v in sorted(MODES.values())) == CONTROLLER_MODES


# --------------------------------------------------------------------------- compilers


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
@pytest.mark.parametrize("prec", ["double", "float"])
def test_compiles_without_warnings(compiled, compiler, prec):
    """-std=c99 -Wall -Wextra -Wpedantic -Werror (float: -Wdouble-promotion), -O2."""
    res = compiled(compiler, prec)
    assert len(res) == sum(prec in k.precisions for k in KERNELS)
    assert not har.failures(res), har.failures(res)


def test_generated_code_includes_only_math_h(tree):
    for f in tree.rglob("*.[ch]"):
        if f.parent.name == "protocol":
            continue  # cantools' pack/unpack code: its includes are checked in test_protocol.py
        system = set(re.findall(r"#include <([^>]+)>", f.read_text()))
        # joint/: the calibration table has int32_t fields (and nothing that needs libm).
        allowed = {"stdint.h"} if f.parent.name == "joint" else {"math.h"}
        assert system <= allowed, (f, system)
        text = f.read_text()
        assert "malloc" not in text and not re.search(r"^\s*static\s+(?!inline|int|void|const)",
                                                      text, re.M), f


@pytest.mark.parametrize("compiler", ["gcc", "arm-none-eabi-gcc"])
def test_no_mutable_static_state(compiled, compiler):
    """No writable static storage in any generated object (size: .data and .bss are empty), so
    the functions are reentrant with the caller's workspace as their only scratch."""
    size = har.tool("arm-none-eabi-size" if compiler.startswith("arm") else "size")
    precs = ["float"] if compiler.startswith("arm") else ["double", "float"]
    for prec in precs:
        res = compiled(compiler, prec)
        assert not har.failures(res), har.failures(res)
        out = subprocess.run([size, *map(str, (r.obj for r in res))], capture_output=True,
                             text=True, check=True).stdout.splitlines()[1:]
        assert len(out) == len(res)
        for line in out:
            text, data, bss = (int(x) for x in line.split()[:3])
            assert text > 0 and data == 0 and bss == 0, line


def test_fast_math_is_refused(tree, tmp_path):
    """The NaN/Inf checks need IEEE semantics: every generated .c stops the build under
    -ffast-math with a message saying why."""
    for prec in ("double", "float"):
        p = har.precision(prec)
        src = tree / prec / f"{p.prefix}_closure.c"
        r = subprocess.run([har.tool("gcc"), "-std=c99", "-ffast-math", "-I", str(tree / prec),
                            "-c", str(src), "-o", str(tmp_path / f"{prec}.o")],
                           capture_output=True, text=True)
        assert r.returncode != 0 and "needs IEEE semantics" in r.stderr, r.stderr


def test_status_names(tree, tmp_path):
    """uvms_status_name() names every status macro of uvms_status.h (and an unknown code);
    the header compiles on its own with the warning flags."""
    header = (tree / "uvms_status.h").read_text()
    codes = dict((int(v), k) for k, v in re.findall(r"#define (UVMS_(?:OK|ERR_\w+)) (\d+)",
                                                     header))
    assert set(codes) == set(range(6))
    main = tmp_path / "names.c"
    main.write_text('#include <stdio.h>\n#include "uvms_status.h"\nint main(void)\n{\n'
                    '    int s;\n    for (s = -1; s <= 6; ++s) printf("%d %s\\n", s, '
                    'uvms_status_name(s));\n    return 0;\n}\n')
    exe = tmp_path / "names"
    subprocess.run([har.tool("gcc"), *har.WARNINGS, "-I", str(tree), str(main), "-o", str(exe)],
                   check=True)
    out = dict(line.split(" ", 1) for line in subprocess.run(
        [str(exe)], capture_output=True, text=True, check=True).stdout.splitlines())
    for s in range(-1, 7):
        assert out[str(s)] == codes.get(s, "UVMS_UNKNOWN_STATUS"), s


LIBM = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "exp", "log", "pow",
        "fabs", "fmin", "fmax", "floor", "ceil", "fmod", "sinh", "cosh", "tanh", "asinh",
        "acosh", "atanh", "erf", "log1p", "expm1", "hypot", "copysign", "remainder")


def test_cortex_m4f_float_objects_use_no_double(compiled):
    """arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -O2: the
    float objects reference no double helper (__aeabi_d*, __aeabi_f2d, ...) and no double
    libm function, only the f-suffixed ones."""
    res = compiled("arm-none-eabi-gcc", "float")
    assert not har.failures(res), har.failures(res)
    nm = har.tool("arm-none-eabi-nm")
    allowed = {f + "f" for f in LIBM} | {"memset", "memcpy"}
    seen = set()
    for r in res:
        out = subprocess.run([nm, "-u", str(r.obj)], capture_output=True, text=True,
                             check=True).stdout
        undefined = {line.split()[-1] for line in out.splitlines() if line.strip()}
        bad = {s for s in undefined if s.startswith("__aeabi_d") or s in LIBM
               or s.startswith("__aeabi_f2d") or "df" in s or s not in allowed}
        assert not bad, f"{r.obj.name} references {sorted(bad)}"
        seen |= undefined
    assert {"sinf", "cosf"} <= seen  # the check does look at the calls


# --------------------------------------------------------------------------- accuracy


def test_double_matches_casadi(manifest, harness, vectors, wide, references, kernels):
    """Every function at the 91 task samples, 1000 random closed configurations and 1000
    off-loop ones: double C equals the model's CasADi Function to 1e-12 relative (absolute
    below 1); the indicators equal the kernel Function's."""
    h = harness("double")
    report = []
    for name, info in manifest["functions"].items():
        k = kernels[0][name]
        worst = 0.0
        for X, ref, feasible in ((vectors[name].X, references[name][0], True),
                                 (wide[name], references[name][1], False)):
            assert len(X) >= 1000
            st, Y = h.eval(name, X)
            assert np.isfinite(Y).all()
            ok = st == OK
            if feasible:
                assert ok.all(), f"{name}: status {set(st)} near the task"
            else:
                assert ok.mean() > 0.95, f"{name}: only {ok.mean():.1%} of off-loop inputs OK"
                rho = _indicators(info, ref)  # flagged rows really are near singular
                assert ok.all() if rho is None else (rho[~ok].min(axis=1) < TOL).all(), name
            orig = ver.reference(k.original, info, X[ok])  # the unmodified model Function
            n = orig.shape[1]
            err = np.abs(Y[ok, :n] - orig) / np.maximum(1.0, np.abs(orig))
            err_ind = np.abs(Y[ok, n:] - ref[ok, n:])
            worst = max(worst, err.max())
            assert err.max() <= DOUBLE_TOL, f"{name}: double error {err.max():.3g}"
            assert err_ind.size == 0 or err_ind.max() <= DOUBLE_TOL, name
        report.append((name, worst))
    print("\ndouble C vs CasADi (max relative error): " + ", ".join(
        f"{n} {e:.1e}" for n, e in report))


def test_float_matches_casadi(manifest, harness, vectors, wide, references, kernels):
    """float C vs CasADi at the task samples and the random closed configurations: per output,
    max error <= 1e-4 x the output's max-norm over the valve task (the closure residual is
    zero there: it is checked at the off-loop inputs, against their max-norm). Off-loop
    inputs: same status as double except within 2x of the singularity threshold, and nothing
    non-finite."""
    hd, hf = harness("double"), harness("float")
    report = []
    floats = har.functions_in(manifest, "float")
    # Only the FMUs' directional derivatives are double only (codegen/kernels.py says why).
    assert set(manifest["functions"]) - set(floats) == {
        n for n, i in manifest["functions"].items() if i["source"] == "fmu"}
    for name, info in floats.items():
        vec = vectors[name]
        # Results from the unmodified model Function, indicators from the kernel Function.
        orig = ver.reference(kernels[0][name].original, info, vec.X)
        ref = np.hstack([orig, references[name][0][:, orig.shape[1]:]])
        st, Y = hf.eval(name, vec.X)
        assert np.isfinite(Y).all()
        assert (st == OK).all(), f"{name}: float status {set(st)} near the task"
        std, _ = hd.eval(name, wide[name])
        stf, Yf = hf.eval(name, wide[name])
        assert np.isfinite(Yf).all()
        for out, sl, _ind in ver.output_slices(info):
            if (name, out) in RESIDUALS:  # zero on closed configurations: use off-loop ones
                both = (stf == OK) & (std == OK)
                Yo, refo = Yf[both], references[name][1][both]
                scale = np.max(np.abs(refo[:, sl]))
            else:
                Yo, refo = Y, ref
                scale = np.max(np.abs(ref[vec.task][:, sl]))
            assert scale > 0, f"{name}.{out} is zero along the task"
            e = np.max(np.abs(Yo[:, sl] - refo[:, sl])) / scale
            report.append((f"{name}.{out}", e))
            assert e <= FLOAT_TOL, f"{name}.{out}: float error {e:.3g} of the task max-norm"
        rho = _indicators(info, references[name][1])
        if rho is None:
            assert (stf == std).all(), name
        else:
            borderline = (np.abs(np.log(np.maximum(rho, 1e-300) / TOL)) < np.log(2)).any(axis=1)
            assert (stf[~borderline] == std[~borderline]).all(), name
    print("\nfloat C vs CasADi (max error / task max-norm): " + ", ".join(
        f"{n} {e:.1e}" for n, e in report))


# --------------------------------------------------------------------------- status codes


def test_nonfinite_inputs_are_flagged(manifest, harness, vectors):
    """NaN, +Inf, -Inf in any input element: UVMS_ERR_NONFINITE_INPUT, every output zero."""
    for prec in ("double", "float"):
        h = harness(prec)
        for name in har.functions_in(manifest, prec):
            base = vectors[name].X[0]
            rows = []
            for j in range(base.size):
                for bad in (np.nan, np.inf, -np.inf):
                    x = base.copy()
                    x[j] = bad
                    rows.append(x)
            st, Y = h.eval(name, np.array(rows))
            assert (st == NONFINITE_IN).all(), (prec, name)
            assert (Y == 0).all(), (prec, name)


def _singular_configs(model) -> np.ndarray:
    """G_v loses rank when C3 = +-90 deg (the clamp's last link along its joint axis)."""
    q0 = model.scene.start_q_all
    lay = model.layout
    i_c3 = lay.q_c.stop - 1
    out = []
    for d in (0.0, 1e-9, -1e-9, 1e-6, -1e-6, 1e-3, -1e-3, 5e-3):
        for sgn in (1, -1):
            q = q0.copy()
            q[i_c3] = sgn * np.pi / 2 + d
            out.append(q)
    return np.array(out)


def test_near_singular_inputs_are_flagged(manifest, harness, model, kernels):
    """Configurations at and near a singularity of G_v: UVMS_ERR_NEAR_SINGULAR in both
    precisions, results zero, indicators finite and below UVMS_NEAR_SINGULAR_TOL."""
    qs = _singular_configs(model)
    rng = np.random.default_rng(5)
    names = [n for n, i in manifest["functions"].items() if i["singularity_indicators"]]
    assert {"Lambda", "constrained_forward_dynamics", "cooperative_controller",
            "trajectory_step"} <= set(names)
    for name in names:
        info = manifest["functions"][name]
        X = np.array([ver.pack(info, model, q, rng) for q in qs])
        for field in ("q_all", "q_all_d"):
            if any(x["name"] == field for x in info["inputs"]):
                X = _set(info, X, field, qs)
        ref = ver.reference(kernels[0][name].function, info, X)
        for prec in info["precisions"]:
            st, Y = harness(prec).eval(name, X)
            assert (st == NEAR_SINGULAR).all(), (prec, name, st)
            assert _results_zero(info, Y, keep_indicators=True), (prec, name)
            rho = _indicators(info, Y)
            assert np.isfinite(rho).all() and (rho.min(axis=1) < TOL).all(), (prec, name)
        assert (_indicators(info, ref).min(axis=1) < TOL).all()


# Out-of-domain values per input name: every kernel that takes the input must refuse them.
INVALID_BY_INPUT = {
    "valve_friction": [[2.0, 0.5, 0.0], [2.0, 0.5, -1e-3], [-1.0, 0.5, 1e-3], [1.0, -0.5, 1e-3]],
    "dt": [[0.0], [-0.002]],
    "weights": [[1.0] * 11 + [0.0], [-1.0] + [1.0] * 11, [1.0] * 11 + [MAX_WEIGHT_RATIO * 1.001],
                [1.0 / (MAX_WEIGHT_RATIO * 1.001)] + [1.0] * 11],
    "mode": [[3.0], [0.5], [-1.0], [-7.0]],
    "observer_bandwidth": [[0.0], [-5.0]],
}
# Valid values at the edge of a domain: accepted (not UVMS_ERR_INVALID_INPUT).
EDGE_BY_INPUT = {"weights": [[1.0] * 11 + [MAX_WEIGHT_RATIO], [1.0] + [MAX_WEIGHT_RATIO] * 11]}


def _taking(manifest: dict, field: str) -> list[str]:
    return [n for n, i in manifest["functions"].items()
            if any(x["name"] == field for x in i["inputs"])]


def test_invalid_inputs_are_flagged(manifest, harness, vectors):
    """Finite inputs outside their documented domain: UVMS_ERR_INVALID_INPUT, outputs zero, in
    every kernel that takes the input (the FMUs' directional derivatives included)."""
    flagged = {n for n, i in manifest["functions"].items() if i["checks"]}
    assert flagged == {n for f in INVALID_BY_INPUT for n in _taking(manifest, f)}
    assert {"controller_jvp", "plant_dynamics_jvp"} <= flagged
    for field, values in INVALID_BY_INPUT.items():
        for name in _taking(manifest, field):
            info = manifest["functions"][name]
            for prec in info["precisions"]:
                for value in values:
                    X = _set(info, vectors[name].X[:3], field, value)
                    st, Y = harness(prec).eval(name, X)
                    assert (st == INVALID).all(), (prec, name, field, value, st)
                    assert (Y == 0).all()
                for value in EDGE_BY_INPUT.get(field, []):
                    st, _ = harness(prec).eval(name, _set(info, vectors[name].X[:3], field, value))
                    assert (st != INVALID).all(), (prec, name, field, value, st)


def test_kernels_check_an_input_alike():
    """Every kernel that takes an input checks it with the same conditions (issue 16:
    controller_jvp took any mode and negative weights that cooperative_controller refused)."""
    checks: dict[str, set[tuple]] = {}
    for k in KERNELS:
        for field in {c.field for c in k.checks}:
            checks.setdefault(field, set()).add(tuple(c for c in k.checks if c.field == field))
    assert all(len(v) == 1 for v in checks.values()), checks
    assert set(checks) == set(INVALID_BY_INPUT)


def test_overflow_is_flagged_and_nothing_nonfinite_escapes(manifest, harness, vectors):
    """Huge finite inputs: no output is ever NaN or Inf; overflow gives
    UVMS_ERR_NONFINITE_OUTPUT with zero outputs; UVMS_OK only with finite outputs."""
    for prec, big in (("double", 1e200), ("float", 1e30)):
        h = harness(prec)
        for name, info in har.functions_in(manifest, prec).items():
            X = vectors[name].X[:5]
            rows = [X]
            k = 0
            for x in info["inputs"]:
                n = int(np.prod(x["shape"]))
                for sign in (1, -1):
                    Z = X.copy()
                    Z[:, k:k + n] = sign * big
                    rows.append(Z)
                k += n
            st, Y = h.eval(name, np.vstack(rows))
            assert np.isfinite(Y).all(), (prec, name)
            assert set(st) <= {OK, INVALID, NEAR_SINGULAR, NONFINITE_OUT}, (prec, name, set(st))
            bad = st != OK
            assert _results_zero(info, Y[bad], keep_indicators=True)
        # Quadratic in the joint rates: must overflow and be flagged.
        info = manifest["functions"]["n_hat"]
        st, Y = h.eval("n_hat", _set(info, vectors["n_hat"].X[:3], "q_u_dot", big))
        assert (st == NONFINITE_OUT).all() and (Y == 0).all(), (prec, st)


def test_null_arguments(harness):
    for prec in ("double", "float"):
        codes = harness(prec).nulls()
        assert set(codes) == {s.name for s in KERNELS if prec in s.precisions}
        assert set(codes.values()) == {NULL}, codes


# --------------------------------------------------------------------------- sanitizers


def test_asan_ubsan_clean(tree, build, manifest, vectors, harness, model):
    """clang -fsanitize=address,undefined -fno-sanitize-recover=all on the verification
    vectors plus non-finite, singular and huge inputs: no report, same results as -O2 gcc."""
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    rng = np.random.default_rng(9)
    for prec in ("double", "float"):
        san = har.build_harness(tree, har.precision(prec), build / "san", compiler="clang",
                              flags=("-O0", "-gline-tables-only", *har.SANITIZE),
                                name=f"san_{prec}")
        for name, info in har.functions_in(manifest, prec).items():
            X = vectors[name].X
            extra = [X[:2].copy() for _ in range(3)]
            extra[0][:, 0] = np.nan
            extra[1][:, :] *= 1e30
            sing = np.array([ver.pack(info, model, q, rng) for q in _singular_configs(model)[:4]])
            X = np.vstack([X, *extra, sing])
            st, Y = san.eval(name, X, env=env)
            st2, Y2 = harness(prec).eval(name, X)
            np.testing.assert_array_equal(st, st2, err_msg=f"{prec} {name}")
            scale = np.maximum(1.0, np.abs(Y2))
            assert np.max(np.abs(Y - Y2) / scale) <= (1e-12 if prec == "double" else 1e-5)


# --------------------------------------------------------------------------- determinism, CLI


def test_generation_is_deterministic(tree, tmp_path):
    """A fresh process (other hash seed) writes a byte-identical tree."""
    out = tmp_path / "again"
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    r = subprocess.run([sys.executable, "-m", "uvms.cli", "generate", "--out", str(out)],
                       cwd=REPO, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "uvms generate:" in r.stderr and r.stdout == ""  # progress on stderr
    diff = gen.compare_trees(tree, out)
    assert diff.clean, diff.summary(str(out))


def test_check_passes_on_committed_tree_and_fails_on_modified(tmp_path, capsys):
    assert gen_cli.main(["generate", "--check", "--out", str(COMMITTED)]) == 0
    bad = tmp_path / "generated_c"
    shutil.copytree(COMMITTED, bad)
    f = bad / "double" / "uvms_closure.c"
    lines = f.read_text().splitlines(keepends=True)
    lines[40] = "    /* hand edit */\n"
    f.write_text("".join(lines))
    crlf = bad / "double" / "uvms_closure.h"
    crlf.write_bytes(crlf.read_bytes().replace(b"\n", b"\r\n"))
    (bad / "float" / "uvmsf_J_b.h").unlink()
    (bad / "float" / "notes.txt").write_text("x\n")
    banner = (bad / "float" / "uvmsf_J_f.h").read_text().splitlines()[0]
    (bad / "float" / "uvmsf_old.h").write_text(banner + "\n")  # generated, no longer produced
    capsys.readouterr()
    assert gen_cli.main(["generate", "--check", "--out", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "differs: double/uvms_closure.c (first difference at line 41)" in out
    assert "/* hand edit */" in out
    # The banner is not shown: the first difference beyond it is the second line's ending.
    assert "differs: double/uvms_closure.h (first difference at line 2)" in out
    assert "line 2 expected: line ending LF: /**" in out
    assert "line 2 found:    line ending CRLF: /**" in out
    assert "/* generated" not in out
    assert "missing: float/uvmsf_J_b.h" in out and "extra:   float/uvmsf_old.h" in out
    assert "not checked (no banner, not written by uvms codegen): float/notes.txt" in out
    assert f"run `uvms generate --out {bad}` to update" in out
    # Regenerating repairs it: the stale generated file goes, the file without banner stays.
    assert gen_cli.main(["generate", "--out", str(bad)]) == 0
    assert not (bad / "float" / "uvmsf_old.h").exists() and (bad / "float" / "notes.txt").exists()
    assert gen_cli.main(["generate", "--check", "--out", str(bad)]) == 0
    # A generated file whose banner was edited away: --check says why generate will refuse it.
    lost = bad / "double" / "uvms_J_f.h"
    lost.write_text("/* my notes */\n" + lost.read_text().split("\n", 1)[1])
    capsys.readouterr()
    assert gen_cli.main(["generate", "--check", "--out", str(bad)]) == 1
    assert "note: double/uvms_J_f.h has lost its banner" in capsys.readouterr().out
    assert gen_cli.main(["generate", "--out", str(bad)]) == 2


def test_output_directory_errors(tmp_path, capsys):
    """An --out that cannot take the tree is a one-line error (exit 2); files without the
    banner are never overwritten, and nothing outside the generator's directories is removed."""
    a_file = tmp_path / "a_file"
    a_file.write_text("x\n")
    capsys.readouterr()
    assert gen_cli.main(["generate", "--out", str(a_file)]) == 2
    assert f"error: {a_file} exists and is not a directory" in capsys.readouterr().err
    assert gen_cli.main(["generate", "--check", "--out", str(tmp_path / "absent")]) == 1
    assert f"{tmp_path / 'absent'} does not exist" in capsys.readouterr().out
    assert gen_cli.main(["generate", "--check", "--out", str(a_file)]) == 1
    assert f"{a_file} is not a directory: remove it" in capsys.readouterr().out

    mine = tmp_path / "mine"
    (mine / "sub").mkdir(parents=True)
    (mine / "README.md").write_text("my notes\n")
    assert gen_cli.main(["generate", "--out", str(mine)]) == 2
    err = capsys.readouterr().err
    assert "did not write (no banner)" in err and "README.md" in err
    assert (mine / "README.md").read_text() == "my notes\n" and not (mine / "double").exists()

    (mine / "README.md").unlink()
    banner = (COMMITTED / "double" / "uvms_closure.h").read_text().splitlines()[0]
    (mine / "sub" / "kept.h").write_text(banner + "\n")  # not a directory the generator owns
    assert gen_cli.main(["generate", "--out", str(mine)]) == 0
    assert (mine / "sub" / "kept.h").exists()
    diff = gen.compare_trees(COMMITTED, mine)
    assert diff.clean and diff.foreign == ["sub/kept.h"], diff.summary(str(mine))


def test_uvms_command_has_generate():
    """`uvms generate` is wired into uvms/cli.py (uvms.generate_command)."""
    from uvms.cli import build_parser
    from uvms.generate_command import cmd_generate

    args = build_parser().parse_args(["generate", "--check"])
    assert args.func is cmd_generate


# --------------------------------------------------------------------------- parameter change


def test_parameter_change_regenerates(tmp_path, tree, model, capsys):
    """A longer W2 link: the generated C changes, --check fails on the old tree, and the new C
    agrees with the new model."""
    text = DEFAULT_PARAMS_PATH.read_text()
    n = 0

    def bump(m: re.Match) -> str:
        nonlocal n
        n += 1
        return m.group(1) + ("0.27" if n == 2 else m.group(2))

    new_text = re.sub(r"(link_length\s*=\s*)([0-9.]+)", bump, text)
    assert n >= 6 and new_text != text
    params_file = tmp_path / "longer_w2.toml"
    params_file.write_text(new_text)
    new_params = load_params(params_file)
    assert new_params.working.joints[1].link_length == 0.27
    out = tmp_path / "generated_c"
    capsys.readouterr()
    assert gen_cli.main(["generate", "--params", str(params_file), "--out", str(out)]) == 0
    diff = gen.compare_trees(tree, out)
    changed = {d[0] for d in diff.differing}
    assert {"double/uvms_closure.c", "float/uvmsf_cooperative_controller.c", "manifest.json",
            "uvms_model.h"} <= changed
    assert f'UVMS_PARAMS_SHA256 "{new_params.digest}"' in (out / "uvms_model.h").read_text()
    capsys.readouterr()
    assert gen_cli.main(["generate", "--params", str(params_file), "--check",
                         "--out", str(tree)]) == 1
    text = capsys.readouterr().out
    # The changed parameter by name with both values, then the real change in the C.
    assert "1 parameter(s) changed" in text
    assert "arms.working.joints[1].link_length: 0.25 -> 0.27" in text
    assert "differs: float/uvmsf_params.h" in text
    assert re.search(r"expected: #define UVMSF_WORKING_LINK_LENGTHS \{ [^}]*, 0\.27", text)
    assert re.search(r"found: +#define UVMSF_WORKING_LINK_LENGTHS \{ [^}]*, 0\.25f", text)
    assert "/* generated" not in text  # never the banner
    assert re.search(r"\d+ file\(s\) differ, [1-9]\d* in the banner only, 0 missing, 0 extra",
                     text)  # every other file: its banner carries the parameter hash
    # The new C agrees with the new model, and the old C does not.
    new_model = build_model(new_params, check=False)
    ks, _ = gen.build_kernels(new_model, [s for s in KERNELS if s.name in
                                        ("closure", "Lambda", "cooperative_controller")])
    man = har.load_manifest(out)
    new_h = har.build_harness(out, har.precision("double"), tmp_path / "b", compiler="clang",
                            flags=("-O1",))
    rng = np.random.default_rng(11)
    task_q, random_q = ver.configurations(new_model, 200, rng)
    for k in ks:
        info = man["functions"][k.name]
        vec = ver.verification_inputs(info, new_model, task_q, random_q, seed=1)
        st, Y = new_h.eval(k.name, vec.X)
        ok = st == OK
        assert ok[vec.task].all() and ok.mean() > 0.97
        ref = ver.reference(k.original, info, vec.X[ok])
        err = np.abs(Y[ok, :ref.shape[1]] - ref) / np.maximum(1.0, np.abs(ref))
        assert err.max() <= DOUBLE_TOL, (k.name, err.max())
    # Along the new valve task the new closure is zero and the old one is not; the old and the
    # new C give different Jacobians.
    new_task = ver.task_path(new_model).q_all
    _, g_new = new_h.eval("closure", new_task)
    old_h = har.build_harness(tree, har.precision("double"), tmp_path / "old", compiler="clang",
                              flags=("-O1",))
    _, g_old = old_h.eval("closure", new_task)
    assert np.max(np.abs(g_new)) < 1e-9 and np.max(np.abs(g_old)) > 1e-4
    _, L_new = new_h.eval("Lambda", new_task)
    _, L_old = old_h.eval("Lambda", new_task)
    assert np.max(np.abs(L_new - L_old)) > 1e-3


def test_a_renamed_copy_changes_nothing_and_check_shows_a_gain_change(tmp_path, capsys):
    """A copy of the parameter file under another name leaves the tree up to date and
    untouched (mtimes kept); a gain change restamps every file's banner, and `--check` tells
    the files whose content changed from those whose banner alone did."""
    out = tmp_path / "generated_c"
    shutil.copytree(COMMITTED, out)
    old = 1_000_000_000  # 2001: any write afterwards moves the mtime
    for f in out.rglob("*"):
        os.utime(f, (old, old))
    copy = tmp_path / "my_params.toml"
    copy.write_bytes(DEFAULT_PARAMS_PATH.read_bytes())
    capsys.readouterr()
    assert gen_cli.main(["generate", "--check", "--params", str(copy), "--out", str(out)]) == 0
    assert "is up to date" in capsys.readouterr().err
    text = DEFAULT_PARAMS_PATH.read_text()
    gains = re.sub(r"(?m)^kp = \[300\.0, 300\.0, 300\.0\]", "kp = [250.0, 300.0, 300.0]", text)
    assert gains != text
    assert gen_cli.main(["generate", "--params", str(copy), "--out", str(out)]) == 0
    assert all(f.stat().st_mtime == old for f in out.rglob("*") if f.is_file())
    copy.write_text(gains)
    capsys.readouterr()
    assert gen_cli.main(["generate", "--check", "--params", str(copy), "--out", str(out)]) == 1
    captured = capsys.readouterr()
    report = captured.out + captured.err
    real = set(re.findall(r"(?m)^  differs: (\S+) ", report))
    # The gain is a runtime input of the kernels: beyond the banner only its default constant
    # and the files that hold the parameter hash or values change.
    assert real == {"double/uvms_params.h", "float/uvmsf_params.h", "uvms_model.h",
                    "README.md", "manifest.json", "joint/uvms_joint_config.h",
                    "CMakeLists.txt"}, report
    assert "controller.kp: [300.0, 300.0, 300.0] -> [250.0, 300.0, 300.0]" in report
    n_files = sum(1 for f in out.rglob("*") if f.is_file())
    assert f"7 file(s) differ, {n_files - 7} in the banner only" in report
    assert gen_cli.main(["generate", "--params", str(copy), "--out", str(out)]) == 0
    assert all(f.stat().st_mtime != old for f in out.rglob("*") if f.is_file())
