"""The C emitter on its own: literals, every supported operation, chunking (codegen.emitter).

Each generated file is compiled with the warning flags of the product checks; the results are
compared with CasADi's virtual machine.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from codegen import emitter as emi
from codegen import generate as gen
from codegen import harness as har
from codegen.kernels import KernelSpec
from modeling.model import build_model
from modeling.params import load_params


@pytest.fixture(scope="module")
def model():
    return build_model(load_params(), check=False)


def test_double_literals_round_trip_exactly():
    rng = np.random.default_rng(0)
    values = [0.1, 1.0, -0.0, 5e-324, 1.7976931348623157e308, math.pi, 1.2246467991473532e-16,
              *rng.normal(0, 1e3, 200), *np.exp(rng.uniform(-700, 700, 200))]
    for v in values:
        s = emi.DOUBLE.literal(v)
        assert any(c in s for c in ".e"), s  # a C floating constant, never an int
        assert float(s) == v and math.copysign(1, float(s)) == math.copysign(1, v)


def test_float_literals_are_exact_float_constants():
    rng = np.random.default_rng(1)
    for v in [0.1, 1.0, -0.0, 0.70710678118654757, 1e-40, 3.0e38, *rng.normal(0, 10, 300)]:
        s = emi.FLOAT.literal(v)
        assert s.endswith("f") and any(c in s for c in ".e"), s
        assert np.float32(float(s[:-1])) == np.float32(v)  # exactly the nearest float
    assert emi.FLOAT.literal(float("inf")) == "((float)INFINITY)"
    assert emi.FLOAT.literal(float("nan")) == "((float)NAN)"
    with pytest.raises(emi.CodegenError, match="overflows"):
        emi.FLOAT.literal(1e39)


def _all_ops() -> ca.Function:
    x = ca.SX.sym("x", 4)
    a, b, c, d = x[0], x[1], x[2], x[3]
    e = [a + b, a - b, a * b, a / b, -a, ca.exp(a), ca.log(c), c**a, c**3.5, ca.sqrt(c),
         a**2, 2 * a, ca.sin(a), ca.cos(a), ca.tan(a), ca.asin(d), ca.acos(d), ca.atan(a),
         a < b, a <= b, a == b, a != b, ca.logic_not(a), ca.logic_and(a, b),
         ca.logic_or(a, b), ca.floor(a), ca.ceil(a), ca.fmod(a, b), ca.fabs(a), ca.sign(a),
         ca.copysign(a, b), ca.if_else(a < b, c, 0), ca.erf(a), ca.fmin(a, b), ca.fmax(a, b),
         1 / a, ca.sinh(a), ca.cosh(a), ca.tanh(a), ca.asinh(a), ca.acosh(c + 1), ca.atanh(d),
         ca.atan2(a, b), ca.log1p(c), ca.expm1(a), ca.hypot(a, b), ca.remainder(a, b)]
    return ca.Function("ops", [x], [ca.vertcat(*e)], ["q_all"], ["ops"])


def _tree(model, tmp: Path, name: str, f: ca.Function, chunk_size: int | None = None) -> Path:
    m = dataclasses.replace(model, functions={**model.functions, name: f})
    kernels, skipped = gen.build_kernels(m, [KernelSpec(name, f"test kernel {name}",
                                                      chunk_size=chunk_size)])
    gen.write_tree(gen.render(m, kernels, skipped), tmp)
    return tmp


def _harness(tree: Path, prec: str, build: Path) -> har.Harness:
    p = har.precision(prec)
    res = har.compile_objects(har.sources(tree, p), "gcc",
                            ["-O2", *har.warning_flags(p), "-I", str(tree / p.name)],
                            build / f"obj_{prec}")
    assert not har.failures(res), har.failures(res)
    return har.build_harness(tree, p, build, objects=[r.obj for r in res])


def test_every_supported_operation_matches_casadi(model, tmp_path):
    f = _all_ops()
    used = {f.instruction_id(k) for k in range(f.n_instructions())}
    emitted = set(emi._LIBM1) | set(emi._LIBM2) | set(emi._INFIX) | set(emi._COMPARE)
    assert emitted <= used, sorted(emi.OP_NAMES[o] for o in emitted - used)
    tree = _tree(model, tmp_path / "tree", "ops", f)
    rng = np.random.default_rng(2)
    n = 400
    # a, b anywhere (b away from 0), c > 0, |d| < 1; a few exact ties for the comparisons.
    X = np.column_stack([rng.normal(0, 2, n), rng.normal(0, 2, n) + 0.1,
                         rng.uniform(0.05, 3, n), rng.uniform(-0.95, 0.95, n)])
    X[:20, 1] = X[:20, 0]
    X[20:30, 0] = 0.0  # 1/a = inf: must be flagged
    for prec, tol in (("double", 1e-15), ("float", 2e-6)):
        h = _harness(tree, prec, tmp_path / "build")
        Xp = X.astype(np.float32).astype(float) if prec == "float" else X
        st, Y = h.eval("ops", Xp)
        ref = np.array(f.map(n)(ca.DM(Xp.T))).T
        assert (st[20:30] == 5).all() and (Y[20:30] == 0).all()  # UVMS_ERR_NONFINITE_OUTPUT
        ok = np.ones(n, bool)
        ok[20:30] = False
        assert (st[ok] == 0).all()
        Y, ref = Y[ok], ref[ok]
        err = np.abs(Y - ref) / np.maximum(1.0, np.abs(ref))
        worst = np.unravel_index(np.argmax(err), err.shape)
        assert err.max() <= tol, f"{prec}: op row {worst[1]} err {err.max():.3g}"


def test_unsupported_operation_is_an_error(model, tmp_path):
    x = ca.SX.sym("x")
    f = ca.Function("bad", [x], [ca.erfinv(x)], ["q_all"], ["bad"])
    with pytest.raises(emi.CodegenError, match="ERFINV"):
        _tree(model, tmp_path, "bad", f)


def test_chunking_does_not_change_results(model, tmp_path):
    """The closure emitted as one function and in chunks of 1, 7 and 50 instructions (values
    crossing chunk boundaries go through w) gives bit-identical results."""
    f = model.functions["closure"]
    rng = np.random.default_rng(3)
    X = model.scene.start_q_all + rng.normal(0, 0.3, (50, 13))
    results = {}
    for cs in (1, 7, 50, 100000):
        tree = _tree(model, tmp_path / f"t{cs}", "closure", f, chunk_size=cs)
        chunks = (tree / "double" / "uvms_closure.c").read_text().count("_eval_")
        assert (chunks > 4) == (cs < 1000)
        h = har.build_harness(tree, har.precision("double"), tmp_path / f"b{cs}")
        st, Y = h.eval("closure", X)
        assert (st == 0).all()
        results[cs] = Y
    for cs, Y in results.items():
        np.testing.assert_array_equal(Y, results[100000], err_msg=f"chunk size {cs}")
    ref = np.array(f.map(len(X))(ca.DM(X.T))).T
    np.testing.assert_array_equal(results[1][:, :10], ref)


@pytest.mark.parametrize(("name", "chunk_size"), [("closure", 7), ("closure", 50), ("F", 250),
                                                  ("cooperative_controller", 600)])
def test_work_vector_is_the_peak_of_live_crossing_values(model, name, chunk_size):
    """Values that cross a chunk boundary hold a slot of w from the chunk that defines them to
    the last chunk that reads them; two values share a slot only when those chunk ranges do not
    overlap, and the work size (<FN>_SZ_W) is the peak number of such values, not more."""
    if name == "cooperative_controller":
        from modeling.controller import build_controller_functions

        f = build_controller_functions(model)[name]
    else:
        f = model.functions[name]
    plan = emi.plan_chunks(f, chunk_size=chunk_size)
    chunk_of = {v: c for c, g in enumerate(plan.groups) for v in g}
    last = {}
    for c, g in enumerate(plan.groups):
        for v in g:
            if plan.vals[v].op != ca.OP_INPUT:
                for a in plan.vals[v].args:
                    last[a] = c
    span = {v: (chunk_of[v], last[v]) for v in plan.w_index}
    assert all(b > a for a, b in span.values())  # only values that do cross a boundary
    by_slot: dict[int, list[tuple[int, int]]] = {}
    for v, slot in plan.w_index.items():
        by_slot.setdefault(slot, []).append(span[v])
    for slot, spans in by_slot.items():
        spans.sort()
        assert all(b1 < a2 for (_, b1), (a2, _) in itertools.pairwise(spans)), slot
    peak = max(sum(a <= c <= b for a, b in span.values()) for c in range(len(plan.groups)))
    assert plan.n_w == peak == len(by_slot) > 0
