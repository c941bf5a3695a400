#!/usr/bin/env python3
"""Benchmark of the generated C, measured side by side in one run (a script, not a test).

Per function: generated C per call on the host (double and float, gcc -O2, median of repeats),
the same CasADi Function on CasADi's virtual machine batched with f.map(N) (no Python call
overhead), CasADi's own C code generator (double, gcc -O2) for reference, x86-64 instructions
per call (valgrind --tool=callgrind), Cortex-M4F .text/.data/.bss (arm-none-eabi-size) and
maximum stack (-fstack-usage, call graph of the generated code; libm frames not included).
Then the controller step against a numpy implementation, the targets, and the time of a
regeneration after a parameter change (model build + generation + compile).

    .venv/bin/python scripts/bench_codegen.py [--params FILE] [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import casadi as ca
import jinja2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from codegen import emitter as em  # noqa: E402
from codegen import generate as gen  # noqa: E402
from codegen import harness as har  # noqa: E402
from codegen import verify as ver  # noqa: E402
from codegen.fmu.build import specs_for  # noqa: E402
from modeling.model import build_model  # noqa: E402
from modeling.params import DEFAULT_PARAMS_PATH, load_params  # noqa: E402
from modeling.plant import plant_substeps  # noqa: E402

HOST_FLAGS = ("-O2",)
# -std=c99 as in the tests (tests/test_codegen.py): ISO mode also turns off the contraction of
# a * b + c into fused multiply-adds, so the sizes are those of the build whose results the
# float tests check (gnu17's -ffp-contract=fast gives about 17 % smaller code).
M4F_FLAGS = (*har.CORTEX_M4F, "-std=c99", "-O2", "-ffunction-sections", "-fdata-sections")
FIRMWARE = ("trajectory_step", "cooperative_controller")  # what the controller firmware runs
TARGETS = {"vm_ratio": 30.0, "numpy_ratio": 100.0, "text": 48 * 1024, "stack": 1024,
           "regen": 10.0}


def log(msg: str) -> None:
    print(f"[bench] {msg}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- measurements


def c_times(h: har.Harness, name: str, X: np.ndarray, ops: int, quick: bool) -> float:
    """Median ns per call over repeats; about 50 ms per repeat."""
    calls = max(200, int(5e7 / max(ops, 1) / (10 if quick else 1)))
    return float(np.median(h.bench(name, X, calls, 5 if quick else 9)))


def vm_time(f: ca.Function, info: dict, X: np.ndarray, quick: bool) -> float:
    """ns per evaluation of f on CasADi's VM, batched with map (arguments prepared once)."""
    N = int(np.clip(2e6 / max(f.n_instructions(), 1), 20, 5000)) // (4 if quick else 1)
    rows = X[np.arange(N) % len(X)]
    args = [ca.DM(np.concatenate(list(a), axis=1)) for a in ver.unpack_inputs(info, rows)]
    fm = f.map(N)
    fm(*args)
    ts = []
    for _ in range(3 if quick else 7):
        t0 = time.perf_counter()
        fm(*args)
        ts.append((time.perf_counter() - t0) / N * 1e9)
    return float(np.median(ts))


def callgrind(h: har.Harness, fn_symbol: str, name: str, X: np.ndarray) -> float:
    """x86-64 instructions per call of the entry point (its callees and libm included)."""
    vg = har.tool("valgrind")
    counts = []
    for calls in (20, 120):
        r = subprocess.run([vg, "--tool=callgrind", f"--toggle-collect={fn_symbol}",
                            "--callgrind-out-file=/dev/null", str(h.exe), "bench", name,
                            str(len(X)), str(calls), "1"], input=X.tobytes(),
                           capture_output=True, check=True)
        m = re.search(rb"refs:\s+([\d,]+)", r.stderr)
        counts.append(int(m.group(1).replace(b",", b"")))
    return (counts[1] - counts[0]) / 100.0


def m4f_sizes(tree: Path, build: Path) -> dict[str, dict[str, int]]:
    """Per float function: text, data, bss (arm-none-eabi-size) and the deepest stack through
    the generated code (-fcallgraph-info=su: frames of the entry point and its callees)."""
    p = har.precision("float")
    out = build / "m4f"
    res = har.compile_objects(har.sources(tree, p), "arm-none-eabi-gcc",
                              [*M4F_FLAGS, "-fstack-usage", "-fcallgraph-info=su",
                               "-I", str(tree / p.name)], out)
    if har.failures(res):
        raise RuntimeError(har.failures(res))
    size = har.tool("arm-none-eabi-size")
    sizes = {}
    for r in res:
        name = r.source.stem[len(p.prefix) + 1:]
        line = subprocess.run([size, str(r.obj)], capture_output=True, text=True,
                              check=True).stdout.splitlines()[1].split()
        text, data, bss = (int(x) for x in line[:3])
        sizes[name] = {"text": text, "data": data, "bss": bss,
                       "stack": _max_stack(out / (r.source.stem + ".ci"), r.source.stem)}
    return sizes


def _max_stack(ci: Path, entry: str) -> int:
    text = ci.read_text()
    frames: dict[str, int] = {}
    for title, label in re.findall(r'node:\s*\{\s*title:\s*"([^"]+)"\s*label:\s*"([^"]*)"', text):
        m = re.search(r"(\d+) bytes", label)
        frames[title] = int(m.group(1)) if m else 0  # external (libm): not known here
    edges: dict[str, list[str]] = {}
    for a, b in re.findall(r'edge:\s*\{\s*sourcename:\s*"([^"]+)"\s*targetname:\s*"([^"]+)"',
                           text):
        edges.setdefault(a, []).append(b)
    seen: dict[str, int] = {}

    def depth(n: str) -> int:
        if n not in seen:
            seen[n] = 0
            seen[n] = frames.get(n, 0) + max((depth(c) for c in edges.get(n, [])), default=0)
        return seen[n]
    key = next((k for k in frames if k.split(":")[-1] == entry), entry)
    return depth(key)


LINK_MAIN = jinja2.Template("""#include "{{ fn }}.h"
int main(void)
{
    static {{ fn }}_in in;
    static {{ fn }}_out out;
    static {{ fn }}_work work;
    return {{ fn }}(&in, &out, &work);
}
""")


def linked_stack(tree: Path, name: str, build: Path) -> int:
    """Worst-case stack of the float entry point including newlib's libm: link a minimal
    Cortex-M4F image (nosys specs, --gc-sections) and walk the call graph of its disassembly
    (push/vpush/sub sp frames, bl and tail-call b edges)."""
    fn = f"uvmsf_{name}"
    build.mkdir(parents=True, exist_ok=True)
    (build / f"{fn}_main.c").write_text(LINK_MAIN.render(fn=fn))
    elf = build / f"{fn}.elf"
    subprocess.run([har.tool("arm-none-eabi-gcc"), *M4F_FLAGS, "-I",
                    str(tree / "float"), str(build / f"{fn}_main.c"),
                    str(tree / "float" / f"{fn}.c"), "-specs=nosys.specs",
                    "-Wl,--gc-sections", "-lm", "-o", str(elf)], check=True,
                   capture_output=True)
    dis = subprocess.run([har.tool("arm-none-eabi-objdump"), "-d", "--no-show-raw-insn",
                          str(elf)], capture_output=True, text=True, check=True).stdout
    frames: dict[str, int] = {}
    calls: dict[str, set[str]] = {}
    cur = None
    for line in dis.splitlines():
        m = re.match(r"^[0-9a-f]+ <(\S+)>:", line)
        if m:
            cur = m.group(1)
            frames[cur], calls[cur] = 0, set()
            continue
        parts = line.split("\t")
        if cur is None or len(parts) < 2:
            continue
        op, arg = parts[1].strip(), parts[2].strip() if len(parts) > 2 else ""
        regs = re.search(r"\{([^}]*)\}", arg)
        if op in ("push", "push.w", "stmdb") and regs and (op != "stmdb" or "sp!" in arg):
            frames[cur] += 4 * _count_regs(regs.group(1))
        elif op == "vpush" and regs:
            size = 8 if regs.group(1).strip().startswith("d") else 4
            frames[cur] += size * _count_regs(regs.group(1))
        elif op.startswith("sub") and arg.startswith("sp") and (k := re.search(r"#(\d+)", arg)):
            frames[cur] += int(k.group(1))
        elif (op in ("bl", "b", "b.w") and (t := re.search(r"<([^>+]+)>", arg))
              and t.group(1) != cur):
            calls[cur].add(t.group(1))
    memo: dict[str, int] = {}

    def depth(f: str, path: tuple[str, ...] = ()) -> int:
        if f in path:
            return 0
        if f not in memo:
            memo[f] = frames.get(f, 0) + max((depth(c, (*path, f)) for c in calls.get(f, ())),
                                             default=0)
        return memo[f]
    return depth(fn)


def _count_regs(spec: str) -> int:
    n = 0
    for r in spec.split(","):
        r = r.strip()
        if "-" in r:
            a, b = r.split("-")
            n += int(b.strip()[1:]) - int(a.strip()[1:]) + 1
        elif r:
            n += 1
    return n


CASADI_DRIVER = jinja2.Template("""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
typedef double casadi_real;
typedef long long int casadi_int;
{% for f in fns %}
int {{ f.name }}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
    int mem);
{% endfor %}
int main(int argc, char **argv)
{
    static double x[4096], r[4096], w[65536];
    static casadi_int iw[4096];
    const double *arg[64];
    double *res[64];
    long i, calls = atol(argv[2]);
    int rep;
    if (fread(x, sizeof(double), {{ 4096 }}, stdin) == 0) return 2;
{% for f in fns %}
    if (strcmp(argv[1], "{{ f.name }}") == 0) {
{% for off in f.in_offsets %}
        arg[{{ loop.index0 }}] = x + {{ off }};
{% endfor %}
{% for off in f.out_offsets %}
        res[{{ loop.index0 }}] = r + {{ off }};
{% endfor %}
        for (rep = 0; rep < 5; ++rep) {
            struct timespec a, b;
            clock_gettime(CLOCK_MONOTONIC, &a);
            for (i = 0; i < calls; ++i) {{ f.name }}(arg, res, iw, w, 0);
            clock_gettime(CLOCK_MONOTONIC, &b);
            printf("%.3f\\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / calls);
        }
        return 0;
    }
{% endfor %}
    return 3;
}
""")


def casadi_c(functions: dict[str, ca.Function], inputs: dict[str, np.ndarray], build: Path
             ) -> dict[str, float]:
    """ns per call of CasADi's own generated C (double, gcc -O2) for the same Functions."""
    build.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator("casadi_gen.c", {"with_header": False})
    fns = []
    for name, f in functions.items():
        cg.add(f)
        offs, k = [], 0
        for i in range(f.n_in()):
            offs.append(k)
            k += f.sparsity_in(i).nnz()
        outs, k = [], 0
        for i in range(f.n_out()):
            outs.append(k)
            k += f.sparsity_out(i).nnz()
        fns.append({"name": name, "in_offsets": offs, "out_offsets": outs})
    cg.generate(str(build) + "/")
    (build / "driver.c").write_text(CASADI_DRIVER.render(fns=fns))
    exe = build / "casadi_c"
    gcc = har.tool("gcc")
    subprocess.run([gcc, *HOST_FLAGS, "-c", "casadi_gen.c", "-o", "casadi_gen.o"], cwd=build,
                   check=True, capture_output=True)
    subprocess.run([gcc, *HOST_FLAGS, "-std=c99", "driver.c", "casadi_gen.o", "-lm", "-o",
                    str(exe)], cwd=build, check=True, capture_output=True)
    out = {}
    for name, f in functions.items():
        x = np.zeros(4096)
        x[:inputs[name].size] = inputs[name]
        calls = max(200, int(5e7 / max(f.n_instructions(), 1)))
        r = subprocess.run([str(exe), name, str(calls)], input=x.tobytes(),
                           capture_output=True, check=True)
        out[name] = float(np.median([float(v) for v in r.stdout.split()]))
    return out


# --------------------------------------------------------------------------- numpy controller


def numpy_controller_step(kin, lay, q_all, q_u_dot, q_all_d, q_u_dot_d, f_d, kp, kd, weights,
                          mode):
    """The cooperative controller (DESIGN.md 2.6) as a numpy prototype would do it: G by
    central differences of the numpy reference closure (validation.reference_kinematics),
    Lambda = P [I; -G_v^-1 G_u], F through Fossen's J(eta), then the weighted pseudoinverse."""
    G = kin.G(q_all)
    iu, idep = lay.independent, lay.dependent
    Lam = np.zeros((lay.n_all, len(iu)))
    Lam[iu, :] = np.eye(len(iu))
    Lam[idep, :] = -np.linalg.solve(G[:, idep], G[:, iu])
    phi, theta, psi = q_all[3:6]
    cf, sf, ct, st, cp, sp = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                              np.cos(psi), np.sin(psi))
    R = np.array([[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
                  [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
                  [-st, ct * sf, ct * cf]])
    T_inv = np.array([[1.0, 0.0, -st], [0.0, cf, ct * sf], [0.0, -sf, ct * cf]])
    F = np.vstack([R.T @ Lam[0:3], T_inv @ Lam[3:6], Lam[6:lay.n_r]])
    J_b = F[0:6]
    u = kd * (q_u_dot_d - q_u_dot) + kp * (q_all_d[iu] - q_all[iu])
    mask = np.ones(lay.n_r)
    if mode == 1:
        mask[:6] = 0.0
    WF = F * (mask / weights)[:, None]
    P = WF @ np.linalg.inv(F.T @ WF)
    tau_dis = (np.concatenate([-f_d, np.zeros(lay.n_r - 6)]) if mode == 2
               else P @ (J_b.T @ (-f_d)))
    return P @ u + tau_dis, u


# --------------------------------------------------------------------------- headroom


def share_reciprocals(vals: list[em.Value]) -> list[em.Value]:
    """What-if rewrite: every division by a denominator used by two or more divisions becomes
    one reciprocal and multiplies (x / d -> x * (1 / d)). Not used by the generator: it costs
    the bit-for-bit agreement with CasADi (each quotient may differ by 1 ulp)."""
    count = Counter(v.args[1] for v in vals if v.op == ca.OP_DIV)
    shared = {d for d, c in count.items() if c >= 2}
    out: list[em.Value] = []
    new_id: dict[int, int] = {}
    recip: dict[int, int] = {}
    for i, v in enumerate(vals):
        args = v.args if v.op == ca.OP_INPUT else tuple(new_id[a] for a in v.args)
        if v.op == ca.OP_DIV and v.args[1] in shared:
            if args[1] not in recip:
                out.append(em.Value(ca.OP_INV, (args[1],), None, 0.0))
                recip[args[1]] = len(out) - 1
            out.append(em.Value(ca.OP_MUL, (args[0], recip[args[1]]), None, 0.0))
        else:
            out.append(dataclasses.replace(v, args=args))
        new_id[i] = len(out) - 1
    return out


TRIG_CALL = re.compile(r"= (sin|cos)\(")


def _divisions(vals) -> int:
    return sum(1 for v in vals if v.op == ca.OP_DIV)


def headroom(model, k: gen.Kernel, info: dict, X: np.ndarray, work: Path, quick: bool) -> None:
    """How far the controller kernel is from 30x the VM: the same graph built in what-if
    variants (other compilers and flags, a division rewrite, the libm calls removed), each
    timed in the same rounds as the VM so that the ratios share the machine's load."""
    d = har.precision("double")
    chunk = k.spec.chunk_size or gen.CHUNK_SIZE
    recip_vals = share_reciprocals(list(k.plan.vals))
    recip = dataclasses.replace(k, plan=em.plan_values(k.name, recip_vals, chunk))
    trees = {}
    n_calls = 0
    for key, kern in (("base", k), ("recip", recip)):
        for suffix in ("", "_no_trig"):
            tree = work / (key + suffix)
            gen.write_tree(gen.render(model, [kern], {}), tree)
            if suffix:  # timing only: every sin/cos call becomes a multiply
                src = tree / "double" / f"uvms_{k.name}.c"
                text, n_calls = TRIG_CALL.subn("= 0.7 * (", src.read_text())
                src.write_text(text)
            trees[key + suffix] = tree
    n_inv = sum(1 for v in recip_vals if v.op == ca.OP_INV) - sum(
        1 for v in k.plan.vals if v.op == ca.OP_INV)
    n_div = f"{_divisions(k.plan.vals)} divisions -> {_divisions(recip_vals)} + {n_inv} reciprocals"
    native = ("-O3", "-march=native")
    variants = [
        ("as generated, gcc -O2", "base", "gcc", HOST_FLAGS),
        ("as generated, clang -O2", "base", "clang", HOST_FLAGS),
        ("as generated, gcc -O3 -march=native (not portable)", "base", "gcc", native),
        (f"shared reciprocals ({n_div}; not bit-identical), gcc -O2", "recip", "gcc",
         HOST_FLAGS),
        (f"no sin/cos: the {n_calls} calls replaced by a multiply (wrong results), gcc -O2",
         "base_no_trig", "gcc", HOST_FLAGS),
        ("shared reciprocals + no sin/cos, gcc -O3 -march=native", "recip_no_trig", "gcc",
         native),
    ]
    hs = [har.build_harness(trees[t], d, work / "build" / f"{t}_{cc}_{i}", compiler=cc,
                            flags=flags) for i, (_, t, cc, flags) in enumerate(variants)]
    calls = max(200, int(5e6 / k.function.n_instructions()))
    rounds = 3 if quick else 7
    c_ns = np.zeros((rounds, len(variants)))
    vm_ns = np.zeros(rounds)
    for r in range(rounds):
        for i, h in enumerate(hs):
            c_ns[r, i] = np.median(h.bench(k.name, X, calls, 3))
        vm_ns[r] = vm_time(k.original, info, X, True)
    ratio = vm_ns[:, None] / c_ns
    _, y_base = hs[0].eval(k.name, X)
    _, y_recip = hs[3].eval(k.name, X)
    recip_err = float(np.max(np.abs(y_recip - y_base) / np.maximum(1.0, np.abs(y_base))))
    print(f"Headroom of the controller kernel against {TARGETS['vm_ratio']:.0f}x (same graph, "
          f"what-if builds; {rounds} rounds, each timing every build and the VM; median "
          "(min-max)):")
    print(f"  {'CasADi VM (map)':84s} {np.median(vm_ns):7.0f} ns "
          f"({vm_ns.min():.0f}-{vm_ns.max():.0f})")
    for i, (label, *_rest) in enumerate(variants):
        print(f"  {label:84s} {np.median(c_ns[:, i]):7.0f} ns   VM/C {np.median(ratio[:, i]):5.1f}"
              f" ({ratio[:, i].min():.1f}-{ratio[:, i].max():.1f})")
    print(f"  shared reciprocals vs as generated: max relative difference {recip_err:.1e}")
    best = int(np.argmax(np.median(ratio, axis=0)))
    print(f"  best what-if: {variants[best][0]}: {np.median(ratio[:, best]):.1f}x "
          f"(target >= {TARGETS['vm_ratio']:.0f}x; C would need "
          f"{np.median(vm_ns) / TARGETS['vm_ratio']:.0f} ns)")


# --------------------------------------------------------------------------- regeneration


def regeneration(params_path: Path, work: Path) -> dict[str, float]:
    """Change a link length, then time model build, generation and compiles."""
    text = params_path.read_text()
    n = [0]

    def bump(m: re.Match) -> str:
        n[0] += 1
        return m.group(1) + (str(round(float(m.group(2)) + 0.01, 6)) if n[0] == 2
                             else m.group(2))
    work.mkdir(parents=True, exist_ok=True)
    changed = work / "changed.toml"
    changed.write_text(re.sub(r"(link_length\s*=\s*)([0-9.]+)", bump, text))
    t = {}
    t0 = time.perf_counter()
    model = build_model(load_params(changed))
    t["model build (with geometry checks)"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    tree = work / "generated_c"
    gen.write_tree(gen.generate_files(model), tree)
    t["generation (both precisions)"] = time.perf_counter() - t1
    d, f = har.precision("double"), har.precision("float")
    t2 = time.perf_counter()
    fw = [s for s in har.sources(tree, f) if any(s.stem.endswith("_" + k) for k in FIRMWARE)]
    res = har.compile_objects(fw, "arm-none-eabi-gcc", [*M4F_FLAGS, "-I", str(tree / "float")],
                              work / "fw")
    assert not har.failures(res)
    t["compile firmware kernels (M4F float, controller + trajectory)"] = (
        time.perf_counter() - t2)
    t3 = time.perf_counter()
    fmu_kernels = sorted({k for spec in specs_for(model, plant_substeps(
        model, model.params.controller.rate_hz), generated=tree).values() for k in spec.kernels})
    fmu_src = [s for s in har.sources(tree, d) if s.stem[len(d.prefix) + 1:] in fmu_kernels]
    assert len(fmu_src) == len(fmu_kernels), (fmu_kernels, fmu_src)
    res = har.compile_objects(fmu_src, "gcc", [*HOST_FLAGS, "-I", str(tree / "double")],
                              work / "fmu")
    assert not har.failures(res)
    t[f"compile FMU kernels (host double, the {len(fmu_src)} the FMUs link)"] = (
        time.perf_counter() - t3)
    t4 = time.perf_counter()
    rest = [s for s in har.sources(tree, d) if s not in fmu_src]
    res = har.compile_objects(rest, "gcc", [*HOST_FLAGS, "-I", str(tree / "double")],
                              work / "host_rest")
    assert not har.failures(res)
    rest = [s for s in har.sources(tree, f) if s not in fw]
    res = har.compile_objects(rest, "arm-none-eabi-gcc", [*M4F_FLAGS, "-I", str(tree / "float")],
                              work / "fw_rest")
    assert not har.failures(res)
    t["compile every remaining kernel (host double and M4F float)"] = time.perf_counter() - t4
    return t


# --------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH)
    ap.add_argument("--quick", action="store_true", help="fewer repeats (noisier)")
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="uvms-bench-") as tmp:
        work = Path(tmp)
        log(f"building the model from {args.params} and generating the C ...")
        model = build_model(load_params(args.params), check=False)
        kernels, skipped = gen.build_kernels(model)
        tree = work / "generated_c"
        gen.write_tree(gen.render(model, kernels, skipped), tree)
        man = har.load_manifest(tree)
        log("compiling the host harnesses (gcc -O2) ...")
        hs = {p: har.build_harness(tree, har.precision(p), work / "host", flags=HOST_FLAGS)
              for p in ("double", "float")}
        rng = np.random.default_rng(1)
        task_q, closed_q = ver.configurations(model, 16, rng)
        inputs = {k.name: ver.verification_inputs(man["functions"][k.name], model,
                                                  task_q[::10], closed_q, seed=2).X
                  for k in kernels}
        rows = []
        log("timing C, CasADi VM, instruction counts ...")
        casadi_ns = casadi_c({k.name: k.original for k in kernels},
                             {k.name: inputs[k.name][0] for k in kernels}, work / "casadi")
        for k in kernels:
            info = man["functions"][k.name]
            X = inputs[k.name]
            ops = k.function.n_instructions()
            r = {"name": k.name, "ops": ops, "ops_orig": k.original.n_instructions()}
            for p in ("double", "float"):
                r[p] = (c_times(hs[p], k.name, X, ops, args.quick) if p in k.spec.precisions
                        else float("nan"))
            r["vm"] = vm_time(k.original, info, X, args.quick)
            r["casadi_c"] = casadi_ns[k.name]
            r["ir_double"] = callgrind(hs["double"], f"uvms_{k.name}", k.name, X[:4])
            r["ir_float"] = (callgrind(hs["float"], f"uvmsf_{k.name}", k.name, X[:4])
                             if "float" in k.spec.precisions else float("nan"))
            rows.append(r)
            log(f"  {k.name}: C {r['double']:.0f} ns, VM {r['vm']:.0f} ns")
        log("Cortex-M4F sizes and stack ...")
        sizes = m4f_sizes(tree, work)

        hdr = (f"{'function':30s} {'ops':>6s} {'C dbl ns':>9s} {'C flt ns':>9s} "
               f"{'VM ns':>9s} {'VM/C':>6s} {'casadiC':>8s} {'Ir dbl':>7s} {'Ir flt':>7s} "
               f"{'M4F text':>9s} {'data':>5s} {'bss':>4s} {'stack':>6s}")
        print("\nGenerated C vs CasADi (host: gcc -O2, x86-64; Cortex-M4F: arm-none-eabi-gcc "
              "-mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard -O2)")
        print(hdr)
        print("-" * len(hdr))
        for r in rows:
            s = sizes.get(r["name"])  # None: double only (no float, no firmware build)
            m4f = (f"{s['text']:9d} {s['data']:5d} {s['bss']:4d} {s['stack']:6d}" if s else
                   f"{'-':>9s} {'-':>5s} {'-':>4s} {'-':>6s}")
            print(f"{r['name']:30s} {r['ops']:6d} {r['double']:9.0f} {r['float']:9.0f} "
                  f"{r['vm']:9.0f} {r['vm'] / r['double']:6.1f} {r['casadi_c']:8.0f} "
                  f"{r['ir_double']:7.0f} {r['ir_float']:7.0f} {m4f}")
        print("ops: CasADi instructions of the emitted kernel (CSE + singularity indicators); VM: "
              "the model's own Function on CasADi's virtual machine, f.map(N);\ncasadiC: "
              "CasADi's own C generator, same Function, no input/output checks; Ir: x86-64 "
              "instructions per call incl. checks and libm; stack: bytes, generated code only "
              "(newlib libm frames not included); nan / -: generated in double only.")

        # Controller step.
        by = {r["name"]: r for r in rows}
        c = by.get("cooperative_controller")
        print()
        if c is None:
            print("controller: not generated (modeling/controller.py missing)")
        else:
            from validation.reference_kinematics import ReferenceKinematics

            kin = ReferenceKinematics(model.params)
            lay = model.layout
            info = man["functions"]["cooperative_controller"]
            x = inputs["cooperative_controller"][0]
            parts = dict(zip([f["name"] for f in info["inputs"]],
                             np.split(x, np.cumsum([int(np.prod(f["shape"]))
                                                    for f in info["inputs"]])[:-1]),
                             strict=True))
            argv_np = (parts["q_all"], parts["q_u_dot"], parts["q_all_d"], parts["q_u_dot_d"],
                       parts["f_d"], parts["kp"], parts["kd"], parts["weights"],
                       int(parts["mode"][0]))
            tau_np, _ = numpy_controller_step(kin, lay, *argv_np)
            ts = []
            for _ in range(20 if args.quick else 100):
                t0 = time.perf_counter()
                numpy_controller_step(kin, lay, *argv_np)
                ts.append((time.perf_counter() - t0) * 1e9)
            np_ns = float(np.median(ts))
            _, Y = hs["double"].eval("cooperative_controller", x[None, :])
            agree = float(np.max(np.abs(Y[0, :lay.n_r] - tau_np))
                          / max(1.0, np.max(np.abs(tau_np))))
            t = by["trajectory_step"]
            fw_text = sum(sizes[k]["text"] for k in FIRMWARE)
            print("Controller step (cooperative_controller, double C on the host):")
            print(f"  generated C            {c['double']:10.0f} ns   "
                  f"(float {c['float']:.0f} ns)")
            print(f"  CasADi VM (map)        {c['vm']:10.0f} ns   ratio "
                  f"{c['vm'] / c['double']:6.1f}  (target >= {TARGETS['vm_ratio']:.0f})")
            print(f"  CasADi's own C         {c['casadi_c']:10.0f} ns   ratio "
                  f"{c['casadi_c'] / c['double']:6.2f}")
            print(f"  numpy prototype        {np_ns:10.0f} ns   ratio {np_ns / c['double']:6.0f}"
                  f"  (target >= {TARGETS['numpy_ratio']:.0f}); agrees with C to {agree:.1e}")
            per = t["double"] + c["double"]
            print(f"  full control period (trajectory_step + controller): C {per:.0f} ns, VM "
                  f"{t['vm'] + c['vm']:.0f} ns, ratio {(t['vm'] + c['vm']) / per:.1f}")
            s = sizes["cooperative_controller"]
            full = {k: linked_stack(tree, k, work / "link") for k in FIRMWARE}
            print(f"  Cortex-M4F float controller: .text {s['text']} B "
                  f"({s['text'] / 1024:.1f} KiB, target <= 48 KiB); stack {s['stack']} B in "
                  f"the generated code, {full['cooperative_controller']} B worst case with "
                  f"newlib libm (target <= 1024 B)")
            print(f"  with trajectory_step: .text {fw_text} B; trajectory_step stack "
                  f"{sizes['trajectory_step']['stack']} B, {full['trajectory_step']} B with libm")
            print()
            log("headroom of the controller kernel (what-if builds) ...")
            headroom(model, next(k for k in kernels if k.name == "cooperative_controller"),
                     info, inputs["cooperative_controller"], work / "headroom", args.quick)
        print()
        log("regeneration after a parameter change ...")
        t = regeneration(args.params, work / "regen")
        print(f"Regeneration after a parameter change (W2 link + 1 cm), {har.jobs()} compile "
              "jobs:")
        for k, v in t.items():
            print(f"  {k:62s} {v:6.2f} s")
        firmware = sum(v for k, v in t.items() if "remaining" not in k)
        total = sum(t.values())
        print(f"  {'model + generation + firmware and FMU compiles':62s} {firmware:6.2f} s "
              f"(target <= {TARGETS['regen']:.0f} s)")
        print(f"  {'... and every remaining kernel of generated_c/':62s} {total:6.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
