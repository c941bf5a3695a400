"""uvms sweep (validation/sweep_*.py): study-file validation, the samples, determinism,
invalid samples recorded with their reason, a real Dask scheduler and workers started as
processes, and a worker killed in the middle of a study. Small studies of 10 s runs, so that
the whole file stays within a minute or so (the loop is compiled once, into a temporary
cache: the sweep_cache fixture of tests/conftest.py)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from modeling.params import ParameterError
from validation.sweep_study import draw, load_study, parse_study

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "params" / "default.toml"
BIN = Path(sys.executable).parent

STUDY = f"""
name = "t"
scenario = "valve-turn"
modes = ["non-cooperative", "cooperative"]
params = "{PARAMS.as_posix()}"
samples = SAMPLES
seed = 3
duration = 10.0

[[uncertain]]
field = "vehicle.mass"
distribution = "list"
values = [30.0, -1.0, 34.0]        # -1: refused by the parameter loader

[[uncertain]]
field = "controller.kd"
distribution = "list"
values = [[20.0, 20.0, 20.0], [20.0, 20.0, 20.0], [90.0, 90.0, 90.0]]  # 90: unstable at 500 Hz

[[uncertain]]
field = "valve.coulomb_friction"
distribution = "list"
values = [1.5, 2.0, 4.0]           # 4 N m: a stiffer valve, a loop with more RK4 substeps
"""


def study_file(tmp: Path, samples: int, name: str = "t") -> Path:
    p = tmp / f"{name}.toml"
    p.write_text(STUDY.replace("SAMPLES", str(samples)).replace('name = "t"',
                                                                f'name = "{name}"'))
    return p


def problems(raw: dict) -> list[str]:
    with pytest.raises(ParameterError) as exc:
        parse_study(raw, "s.toml", ROOT, PARAMS)
    return exc.value.problems


def base() -> dict:
    return {"scenario": "valve-turn", "samples": 4, "seed": 1,
            "uncertain": [{"field": "vehicle.mass", "distribution": "uniform", "low": 25.0,
                           "high": 35.0}]}


def test_study_validation_names_every_problem():
    ok = parse_study(base(), "s.toml", ROOT, PARAMS)
    assert ok.modes == ("non-cooperative", "cooperative") and ok.runtime_only
    cases = [
        ({"sampels": 3}, "sampels: unknown key"),
        ({"scenario": "spin"}, "scenario: must be one of valve-turn, disturbance"),
        ({"modes": ["cooperative", "observer-compensation"]},
         "modes: 'observer-compensation' is not a case of valve-turn"),
        ({"samples": 0}, "samples: must be an integer in 1..1000000"),
        ({"seed": -2}, "seed: must be an integer >= 0"),
        ({"duration": -1}, "duration: must be a positive number"),
        ({"tornado_quantiles": [0.6, 0.9]}, "tornado_quantiles: must be [low, high]"),
        ({"params": "nowhere.toml"}, "params: cannot read"),
    ]
    for change, want in cases:
        got = problems({**base(), **change})
        assert any(p.startswith(want) for p in got), (change, got)
    bad_fields = [
        ({"field": "vehicle.mas", "distribution": "uniform", "low": 1, "high": 2},
         "uncertain[0].field: 'vehicle.mas': no field 'mas' in vehicle (it has: added_mass,"),
        ({"field": "vehicle.added_mass", "distribution": "normal", "mean": 1, "std": 1},
         "uncertain[0].field: 'vehicle.added_mass' is a vector; pick one element"),
        ({"field": "vehicle.added_mass[9]", "distribution": "normal", "mean": 1, "std": 1},
         "uncertain[0].field: 'vehicle.added_mass[9]': vehicle.added_mass[9]: index out of"),
        ({"field": "thrusters.max_forward_thrust", "distribution": "uniform", "low": 1,
          "high": 2}, "uncertain[0].field: 'thrusters.max_forward_thrust' does not enter"),
        ({"field": "arms.working.joints[0].name", "distribution": "list", "values": ["a"]},
         "uncertain[0].field: 'arms.working.joints[0].name' is not numeric"),
        ({"field": "vehicle.mass", "distribution": "uniform", "low": 3, "high": 2},
         "uncertain[0]: uniform needs low < high"),
        ({"field": "vehicle.mass", "distribution": "lognormal", "median": 30, "sigma": 0},
         "uncertain[0].sigma: must be positive"),
        ({"field": "vehicle.mass", "distribution": "normal", "mean": 30},
         "uncertain[0].std: missing (normal takes mean, std)"),
        ({"field": "vehicle.mass", "distribution": "normal", "mean": 30, "std": 1, "low": 2},
         "uncertain[0].low: not a parameter of normal"),
        ({"field": "vehicle.mass", "distribution": "beta", "a": 1},
         "uncertain[0].a: unknown key"),
        ({"field": "vehicle.inertia", "distribution": "list", "values": [[1.0]]},
         "uncertain[0].values[0]: must be shaped like"),
    ]
    for u, want in bad_fields:
        got = problems({**base(), "uncertain": [u]})
        assert any(p.startswith(want) for p in got), (u, got)
    # Several problems at once, one line each.
    got = problems({**base(), "seed": "x", "samples": 2.5, "extra": 1})
    assert len(got) == 3
    twice = problems({**base(), "uncertain": [base()["uncertain"][0]] * 2})
    assert any("listed more than once" in p for p in twice)


def test_study_file_errors_exit_2_with_one_line_each(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('scenario = "valve-turn"\nsamples = -1\nseed = 1\n[[uncertain]]\n'
                   'field = "vehicle.mass"\ndistribution = "uniform"\nlow = 2\nhigh = 1\n')
    r = subprocess.run([str(BIN / "uvms"), "sweep", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines == [f"uvms: error: {bad}: samples: must be an integer in 1..1000000, got -1",
                     f"uvms: error: {bad}: uncertain[0]: uniform needs low < high, got 2 and 1"]


def test_samples_follow_the_seed_and_the_distributions(tmp_path):
    raw = {**base(), "samples": 400, "uncertain": [
        {"field": "vehicle.mass", "distribution": "uniform", "low": 25.0, "high": 35.0},
        {"field": "vehicle.added_mass", "distribution": "lognormal", "median": 1.0,
         "sigma": 0.3, "scale": True},
        {"field": "disturbance.direction_deg", "distribution": "uniform", "low": 0.0,
         "high": 360.0},
        {"field": "valve.coulomb_friction", "distribution": "normal", "mean": 2.0, "std": 0.1},
        {"field": "controller.kp", "distribution": "list",
         "values": [[300.0, 300.0, 300.0], [250.0, 260.0, 270.0]]}]}
    s = parse_study(raw, "s.toml", ROOT, PARAMS)
    a, b = draw(s), draw(s)
    assert a == b
    assert draw(parse_study({**raw, "seed": 2}, "s.toml", ROOT, PARAMS)) != a
    mass = [r[0] for r in a]
    assert min(mass) >= 25.0 and max(mass) <= 35.0 and max(mass) - min(mass) > 9.0
    factor = sorted(r[1] for r in a)
    assert factor[0] > 0 and abs(math.log(factor[200])) < 0.08  # median 1
    assert max(r[2] for r in a) > 350 and min(r[2] for r in a) < 10
    assert {tuple(r[4]) for r in a} == {(300.0, 300.0, 300.0), (250.0, 260.0, 270.0)}


def _run(study, workers: int, chunk: int | None):
    from validation.sweep_results import tables
    from validation.sweep_run import run_study

    with open(os.devnull, "w") as quiet:
        run = run_study(study, workers=workers, chunk_size=chunk, stream=quiet)
    return run, tables(study, run.rows)


@pytest.fixture(scope="module")
def local_run(sweep_cache, tmp_path_factory):
    study = load_study(study_file(tmp_path_factory.mktemp("s"), 8), PARAMS)
    return study, _run(study, 2, None)


def test_invalid_samples_are_recorded_with_their_reason(local_run):
    study, (_, (samples, sens)) = local_run
    assert len(samples) == study.samples * 2  # one row per sample and mode, none dropped
    assert [(r["sample"], r["case"]) for r in samples] == [
        (i, c) for i in range(study.samples) for c in study.modes]
    values = draw(study)
    for r in samples:
        mass, kd, _ = values[r["sample"]]
        assert r["vehicle.mass"] == mass
        if mass < 0:
            assert r["status"] == "invalid"
            assert r["reason"].startswith("parameter file refused: vehicle.mass: must be "
                                          "positive")
            assert r["peak_W1"] is None
        elif kd[0] > 64:
            assert r["status"] == "invalid"
            assert r["reason"].startswith("controller.kd: the 500 Hz sampled loop is unstable")
        else:
            assert r["status"] == "ok" and r["reason"] == "" and r["peak_W3"] > 0.1
            assert r["evaluation"] == "compiled"
            if r["case"] == "non-cooperative":
                assert r["peak_X"] == 0.0
    stiff = [r for r in samples if r["valve.coulomb_friction"] == 4.0 and r["status"] == "ok"]
    assert stiff and all(r["substeps"] > 2 for r in stiff)
    assert {r["substeps"] for r in samples
            if r["valve.coulomb_friction"] == 2.0 and r["status"] == "ok"} == {2}
    kinds = [(r["kind"], r["varied"]) for r in sens]
    assert kinds[:2] == [("nominal", ""), ("nominal", "")]
    assert len(sens) == 2 * (1 + 2 * len(study.uncertain))


def test_same_seed_same_table_whatever_the_cluster(local_run):
    study, (_, tabs) = local_run
    _, again = _run(study, 1, 1)  # one worker, one job per task
    assert again == tabs


def _wait_for(path: Path, timeout: float) -> None:
    t0 = time.monotonic()
    while not path.exists() or not path.read_text().strip():
        if time.monotonic() - t0 > timeout:
            raise TimeoutError(f"{path} did not appear")
        time.sleep(0.2)


def test_real_scheduler_and_workers_and_a_killed_worker(sweep_cache, local_run, tmp_path):
    """`dask scheduler` and two `dask worker` processes on localhost; `uvms sweep --scheduler`
    runs a study; one worker is killed (SIGKILL) after the first finished task: every sample
    and mode comes back exactly once and the table equals the local cluster's."""
    from validation.sweep_results import read_table
    from validation.sweep_study import load_study as load

    env = {**os.environ, "UVMS_CACHE_DIR": str(sweep_cache), "PYTHONPATH": str(ROOT)}
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--scheduler-file", str(sched_file), "--host",
             "127.0.0.1", "--port", "0", "--no-dashboard"], env=env,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        _wait_for(sched_file, 60)
        address = json.loads(sched_file.read_text())["address"]
        workers = [subprocess.Popen(
            [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny",
             "--no-dashboard", "--host", "127.0.0.1"], env=env, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL) for _ in range(2)]
        procs += workers
        from dask.distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        sf = study_file(tmp_path, 24, "k")
        out = tmp_path / "out"
        sweep = subprocess.Popen(
            [str(BIN / "uvms"), "sweep", str(sf), "--scheduler", address, "--out", str(out),
             "--format", "csv", "--chunk-size", "1", "--no-report"], env=env,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(sweep)
        killed_at = None
        for line in sweep.stderr:
            if line.startswith("uvms sweep: ") and " runs (" in line:
                done = int(line.split()[2].split("/")[0])
                if done > 0 and killed_at is None:
                    workers[0].send_signal(signal.SIGKILL)
                    killed_at = done
        sweep.wait(timeout=300)
        assert sweep.returncode == 0
        total = (1 + 2 * 3 + 24) * 2
        assert killed_at is not None and killed_at < total  # killed in the middle
        assert workers[0].wait(timeout=10) == -signal.SIGKILL
        rows = read_table(out / "samples.csv")
        assert sorted((int(r["sample"]), r["case"]) for r in rows) == sorted(
            (i, c) for i in range(24) for c in ("non-cooperative", "cooperative"))
        # The same rows as the local cluster's for the samples both studies share.
        _, (_, (local, _)) = local_run
        study = load(sf, PARAMS)
        assert study.seed == local_run[0].seed
        by = {(int(r["sample"]), r["case"]): r for r in rows}
        for r in local:  # the same seed: the first samples are the same draws
            got = by[(r["sample"], r["case"])]
            assert got["status"] == r["status"] and got["reason"] == r["reason"]
            for k, v in r.items():
                if k.startswith("peak_") and v is not None:
                    assert float(got[k]) == v
        meta = json.loads((out / "study.json").read_text())
        assert meta["runs"] == total and meta["workers"] == 2
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()


def test_a_geometry_sample_is_rebuilt_and_matches_the_python_loop(sweep_cache, tmp_path):
    """A mount position (geometry) is not a runtime input: the sample's model is rebuilt with
    every check and its loop compiled for it; its peaks are those of the Python loop of a model
    built from the same file (0.5 s of the turn)."""
    import numpy as np

    from modeling.model import build_model
    from modeling.params import parse_params
    from validation.closed_loop import ClosedLoop, ClosedLoopCase
    from validation.scenarios import actuator_names
    from validation.sweep_eval import Job, context
    from validation.sweep_eval import evaluate as evaluate_job
    from validation.sweep_run import prepare
    from validation.sweep_study import apply

    raw = {"scenario": "valve-turn", "samples": 1, "seed": 1, "duration": 0.5,
           "params": str(PARAMS),
           "uncertain": [{"field": "arms.working.mount_position[0]", "distribution": "list",
                          "values": [0.23]}]}
    study = parse_study(raw, "g.toml", ROOT, PARAMS)
    assert not study.runtime_only
    spec = prepare(study)
    rows = evaluate_job(spec, Job(id=0, kind="sample", values={0: 0.23}))
    assert [r["evaluation"] for r in rows] == ["rebuilt", "rebuilt"]
    model = build_model(parse_params(apply(study, {0: 0.23}), "g"))
    names = actuator_names(model)
    for r in rows:
        ref = ClosedLoop(model).run(ClosedLoopCase("g", mode=r["case"], duration=0.5))
        want = np.max(np.abs(ref.tau_r), axis=0)
        got = np.array([r[f"peak_{a}"] for a in names])
        assert np.max(np.abs(got - want)) <= 1e-10
    # The nominal geometry gives other peaks: the rebuild is seen.
    nominal = ClosedLoop(context(spec).model).run(ClosedLoopCase("n", mode="cooperative",
                                                                 duration=0.5))
    assert abs(np.max(np.abs(nominal.tau_r[:, 8])) - rows[1]["peak_W3"]) > 1e-4


def test_a_sample_off_the_studys_zeros_gets_the_general_loop(sweep_cache):
    """The study's loop has the theta entries compiled as 0 that are 0 in the file and in every
    one-at-a-time job: a CG moved along y in the study keeps the x entries' zeros only. A
    sample that moves one of the remaining zeros (a CG moved along x, here by hand: the
    study's own x values are 0) runs the general loop (compiled for it once); the peaks of
    each are those of the Python loop of a model built from its file (0.5 s)."""
    import numpy as np

    from modeling.model import build_model
    from modeling.parametric import theta_values
    from modeling.params import parse_params
    from validation.closed_loop import ClosedLoop, ClosedLoopCase
    from validation.scenarios import actuator_names
    from validation.sweep_eval import Job, context
    from validation.sweep_eval import evaluate as evaluate_job
    from validation.sweep_run import prepare
    from validation.sweep_study import apply

    raw = {"scenario": "valve-turn", "samples": 2, "seed": 1, "duration": 0.5,
           "params": str(PARAMS),
           "uncertain": [{"field": "vehicle.center_of_gravity[0]", "distribution": "list",
                          "values": [0.0]},
                         {"field": "vehicle.center_of_gravity[1]", "distribution": "list",
                          "values": [0.0, 0.02]}]}
    study = parse_study(raw, "z.toml", ROOT, PARAMS)
    spec = prepare(study)
    nominal_zeros = set(np.flatnonzero(theta_values(context(spec).model.params) == 0))
    moved_y = theta_values(parse_params(apply(study, {1: 0.02}), "y")) != 0
    assert set(spec.zeros) == {k for k in nominal_zeros if not moved_y[k]}
    assert len(spec.zeros) < len(nominal_zeros)
    names = actuator_names(context(spec).model)
    peaks = []
    for values, general in (({0: 0.0, 1: 0.02}, False), ({0: 0.02, 1: 0.0}, True)):
        rows = evaluate_job(spec, Job(id=0, kind="sample", values=values))
        peaks.append(np.array([rows[1][f"peak_{a}"] for a in names]))
        assert [r["status"] for r in rows] == ["ok", "ok"]
        assert ((spec.substeps, False) in context(spec).loops) == general
        model = build_model(parse_params(apply(study, values), "z"))
        for r in rows:
            ref = ClosedLoop(model).run(ClosedLoopCase("z", mode=r["case"], duration=0.5))
            want = np.max(np.abs(ref.tau_r), axis=0)
            got = np.array([r[f"peak_{a}"] for a in names])
            assert np.max(np.abs(got - want)) <= 1e-10
    assert np.max(np.abs(peaks[1] - peaks[0])) > 1e-4  # the moved CGs are seen
