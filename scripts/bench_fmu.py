#!/usr/bin/env python3
"""Benchmark: the 30 s cooperative valve turn through the FMUs vs the Python reference, in one run.

    .venv/bin/python scripts/bench_fmu.py [--fmu-dir DIR] [--fmi 2.0|3.0] [--repeat N]

Runs, for the same case (validation.scenarios "valve-turn" / "cooperative", full duration):

1. the Python reference, validation.closed_loop.ClosedLoop (CasADi Functions per period);
2. the FMU co-simulation with the fmpy-driven master of ``uvms cosim``
   (validation.cosim.run_cosim): loop time and total time (extraction, instantiation and
   initialisation included);
3. the same two co-simulation FMUs under a minimal C master (dlopen, FMI 2.0 API, the same
   Gauss-Seidel order), which shows what the FMUs cost without Python in the loop.

It checks that all three give the same trajectory, then prints the times and the ratios against
the targets (FMU co-simulation >= 20x faster than the Python reference, >= 100x faster than
real time). The FMUs are reused from DIR (default out/fmu) when their tokens match, else built.
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from codegen.fmu.build import fmi_headers_dir  # noqa: E402
from modeling.model import build_model, nominal_friction  # noqa: E402
from modeling.params import load_params  # noqa: E402
from modeling.summary import joint_names  # noqa: E402
from validation.closed_loop import ClosedLoop  # noqa: E402
from validation.cosim import compare, ensure_fmus, run_cosim  # noqa: E402
from validation.scenarios import scenario_cases  # noqa: E402

TARGET_VS_PYTHON = 20.0
TARGET_VS_REAL_TIME = 100.0

C_MASTER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...)
{
    (void)e;
    (void)c;
    if (s > fmi2Warning) printf("%s: %s\n", n, m);
}

typedef struct {
    void *lib; fmi2Component c;
    fmi2InstantiateTYPE *inst; fmi2FreeInstanceTYPE *free_;
    fmi2SetupExperimentTYPE *setup; fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_; fmi2GetRealTYPE *get; fmi2SetRealTYPE *set;
    fmi2DoStepTYPE *step;
} F;

static int load(F *f, const char *so, const char *guid, const char *name,
                fmi2CallbackFunctions *cb)
{
    f->lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) return 1;
    f->inst = (fmi2InstantiateTYPE *)dlsym(f->lib, "fmi2Instantiate");
    f->free_ = (fmi2FreeInstanceTYPE *)dlsym(f->lib, "fmi2FreeInstance");
    f->setup = (fmi2SetupExperimentTYPE *)dlsym(f->lib, "fmi2SetupExperiment");
    f->enter = (fmi2EnterInitializationModeTYPE *)dlsym(f->lib, "fmi2EnterInitializationMode");
    f->exit_ = (fmi2ExitInitializationModeTYPE *)dlsym(f->lib, "fmi2ExitInitializationMode");
    f->get = (fmi2GetRealTYPE *)dlsym(f->lib, "fmi2GetReal");
    f->set = (fmi2SetRealTYPE *)dlsym(f->lib, "fmi2SetReal");
    f->step = (fmi2DoStepTYPE *)dlsym(f->lib, "fmi2DoStep");
    f->c = f->inst(name, fmi2CoSimulation, guid, "", cb, 0, 0);
    return f->c == NULL;
}

int main(int argc, char **argv)
{
    static const fmi2ValueReference PY[NY + 1] = PLANT_Y, CY[NY] = CTRL_Y, CT[NU] = CTRL_TAU,
                                     PT[NU] = PLANT_TAU, PAR[NPAR] = PLANT_PAR;
    static const double PARV[NPAR] = PLANT_PAR_VALUES;
    double y[NY + 1], u[NU], dt = 1.0 / RATE, t0s, qv_end = 0.0;
    long n = NSTEPS, k;
    struct timespec a, b;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    F p, c;
    if (argc < 5 || load(&p, argv[1], argv[2], "plant", &cb) ||
        load(&c, argv[3], argv[4], "controller", &cb)) {
        puts("load failed");
        return 2;
    }
    clock_gettime(CLOCK_MONOTONIC, &a);
    if (p.set(p.c, PAR, NPAR, PARV) || p.setup(p.c, 0, 0, 0, 0, 0) || p.enter(p.c) ||
        p.exit_(p.c))
        return 1;
    if (p.get(p.c, PY, NY + 1, y) || c.set(c.c, CY, NY, y)) return 1;
    if (c.setup(c.c, 0, 0, 0, 0, 0) || c.enter(c.c) || c.exit_(c.c)) return 1;
    for (k = 0; k < n; ++k) {
        double t = k * dt;
        if (k > 0 && (p.get(p.c, PY, NY + 1, y) || c.set(c.c, CY, NY, y))) return 1;
        if (c.get(c.c, CT, NU, u)) return 1;
        if (k == n - 1) break;
        if (p.set(p.c, PT, NU, u) || p.step(p.c, t, dt, 1) || c.step(c.c, t, dt, 1)) {
            printf("step %ld failed\n", k);
            return 1;
        }
    }
    qv_end = y[IV];
    clock_gettime(CLOCK_MONOTONIC, &b);
    t0s = (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
    printf("%.9f %.17g\n", t0s, qv_end);
    p.free_(p.c);
    c.free_(c.c);
    return 0;
}
"""


def c_master(model, fmus, n_steps: int, tmp: Path) -> tuple[float, float]:
    """(seconds for initialisation + loop, final valve angle) of the C master (FMI 2.0)."""
    from fmpy import extract, read_model_description

    names = joint_names(model)
    lay = model.layout
    indep = [names[i] for i in lay.independent]
    acts = [*("X", "Y", "Z", "K", "M", "N"), *names[6:lay.n_r]]
    md, so = {}, {}
    for n in ("UVMSPlant", "UVMSController"):
        md[n] = read_model_description(str(fmus["2.0"][n]))
        d = Path(extract(str(fmus["2.0"][n]), unzipdir=str(tmp / n)))
        so[n] = d / "binaries" / "linux64" / f"{n}.so"
    vr = {n: {v.name: v.valueReference for v in md[n].modelVariables} for n in md}
    y = [*(f"q.{x}" for x in names), *(f"qd.{x}" for x in indep)]
    par = dict(zip(("valve_friction.coulomb", "valve_friction.viscous",
                    "valve_friction.smoothing_speed"), nominal_friction(model.params),
                   strict=True))

    def arr(vals: list) -> str:
        return "{" + ", ".join(str(v) for v in vals) + "}"

    defs = {
        "NY": len(y), "NU": len(acts), "NPAR": len(par), "NSTEPS": n_steps,
        "RATE": repr(float(model.params.controller.rate_hz)), "IV": lay.i_v,
        "PLANT_Y": arr([vr["UVMSPlant"][x] for x in [*y, "constraint_residual"]]),
        "CTRL_Y": arr([vr["UVMSController"][x] for x in y]),
        "CTRL_TAU": arr([vr["UVMSController"][f"tau.{a}"] for a in acts]),
        "PLANT_TAU": arr([vr["UVMSPlant"][f"tau.{a}"] for a in acts]),
        "PLANT_PAR": arr([vr["UVMSPlant"][x] for x in par]),
        "PLANT_PAR_VALUES": arr([repr(float(v)) for v in par.values()]),
    }
    src = tmp / "master.c"
    src.write_text("".join(f"#define {k} {v}\n" for k, v in defs.items()) + C_MASTER)
    exe = tmp / "master"
    subprocess.run(["cc", "-std=c99", "-O2", "-D_POSIX_C_SOURCE=199309L",
                    f"-I{fmi_headers_dir()}", str(src), "-o", str(exe), "-ldl"], check=True)
    out = subprocess.run([str(exe), str(so["UVMSPlant"]), md["UVMSPlant"].guid,
                          str(so["UVMSController"]), md["UVMSController"].guid],
                         capture_output=True, text=True, check=True).stdout.split()
    return float(out[0]), float(out[1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", type=Path, default=None, metavar="FILE")
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "out" / "fmu", metavar="DIR")
    ap.add_argument("--fmi", choices=("2.0", "3.0"), default="2.0",
                    help="FMI version of the fmpy-driven co-simulation (default 2.0)")
    ap.add_argument("--repeat", type=int, default=5,
                    help="repetitions of the FMU runs; the median is reported, with the range "
                         "(default 5)")
    args = ap.parse_args(argv)

    model = build_model(load_params(args.params))
    p = model.params
    case = next(c for c in scenario_cases(model, "valve-turn") if c.name == "cooperative")
    case = dataclasses.replace(case, duration=float(p.task.duration))
    duration = float(p.task.duration)
    n = round(duration * p.controller.rate_hz) + 1
    fmus = ensure_fmus(model, args.fmu_dir, sorted({"2.0", args.fmi}),
                       log=lambda m: print(f"  {m}", file=sys.stderr))

    print(f"cooperative valve turn: {duration:g} s at {p.controller.rate_hz:g} Hz "
          f"({n - 1} periods), {ClosedLoop.__module__} vs FMUs")
    t0 = time.perf_counter()
    loop = ClosedLoop(model)
    t_setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = loop.run(case)
    t_py = time.perf_counter() - t0

    loops, totals, res = [], [], None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = run_cosim(model, fmus[args.fmi]["UVMSPlant"], fmus[args.fmi]["UVMSController"],
                        case, args.fmi)
        totals.append(time.perf_counter() - t0)
        loops.append(res.wall_seconds)
    cmp = compare(model, ref, res)

    with tempfile.TemporaryDirectory(prefix="uvms-bench-") as tmp:
        runs = [c_master(model, fmus, n, Path(tmp) / f"r{i}") for i in range(args.repeat)]
    c_times = [t for t, _ in runs]
    qv_c = runs[0][1]
    best_loop, best_total, t_c = (float(np.median(x)) for x in (loops, totals, c_times))
    spread = {"loop": loops, "total": totals, "C": c_times}

    def line(label: str, seconds: float, key: str) -> str:
        lo, hi = min(spread[key]), max(spread[key])
        return (f"  {label:<52} {seconds:8.3f} s   {t_py / seconds:6.1f}x Python   "
                f"{duration / seconds:6.1f}x real time   (range {lo:.3f}-{hi:.3f} s)")

    print(f"  {'Python reference (ClosedLoop.run; Functions built in ' + f'{t_setup:.2f} s)':<52}"
          f" {t_py:8.3f} s")
    print(f"  FMU runs: median of {args.repeat}")
    print(line(f"FMU co-simulation, fmpy master, FMI {args.fmi}: loop", best_loop, "loop"))
    print(line(f"FMU co-simulation, fmpy master, FMI {args.fmi}: total", best_total, "total"))
    print(line("FMU co-simulation, C master, FMI 2.0 (init + loop)", t_c, "C"))
    print(f"  same trajectory: max |dq| {cmp.max_diff['q_all']:.1e}, max |dtau| "
          f"{cmp.max_diff['tau_r']:.1e} (fmpy master), |d valve| "
          f"{abs(qv_c - ref.q_v[-1]):.1e} rad at the end (C master)")
    ok = cmp.passed and abs(qv_c - ref.q_v[-1]) <= 1e-9
    for label, seconds in (("fmpy master (total)", best_total), ("C master", t_c)):
        vs_py, vs_rt = t_py / seconds, duration / seconds
        print(f"  targets, {label}: >= {TARGET_VS_PYTHON:g}x Python: "
              f"{'met' if vs_py >= TARGET_VS_PYTHON else 'MISSED'} ({vs_py:.1f}x); "
              f">= {TARGET_VS_REAL_TIME:g}x real time: "
              f"{'met' if vs_rt >= TARGET_VS_REAL_TIME else 'MISSED'} ({vs_rt:.1f}x)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
