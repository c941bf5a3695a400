"""Study files of ``uvms sweep`` (docs/sweep.md): strict loading, the samples, and how a
sample changes the parameter file.

A study names a scenario and its cases ("modes"), the uncertain fields of the parameter file
with their distributions, the number of samples and a seed. Every problem is reported at once,
one line each, naming the key (a ParameterError, exit status 2 in the command). The samples
are drawn here, in the client, from one numpy Generator seeded with the study's seed, sample by
sample: the same study gives the same samples whatever the cluster.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from modeling.params import ParameterError, show

from .scenario_names import SCENARIO_NAMES

# Cases of each scenario the compiled loop runs: (controller mode, disturbance acts,
# the controller is given it). The observer cases and the "resisting" direction (derived from
# the model) are not in the study loop.
STUDY_CASES: dict[str, dict[str, tuple[str, bool, bool]]] = {
    "valve-turn": {"non-cooperative": ("non-cooperative", False, False),
                   "cooperative": ("cooperative", False, False)},
    "disturbance": {"no-compensation": ("cooperative", True, False),
                    "vehicle-compensation": ("vehicle-compensation", True, True),
                    "cooperative-compensation": ("cooperative", True, True),
                    "non-cooperative": ("non-cooperative", True, False)},
}
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"),
                 "lognormal": ("median", "sigma"), "list": ("values",)}
TOP_KEYS = {"name", "scenario", "modes", "params", "samples", "seed", "duration",
            "tornado_quantiles", "uncertain"}
UNCERTAIN_KEYS = {"field", "distribution", "scale", *(k for v in DISTRIBUTIONS.values()
                                                      for k in v)}
MAX_SAMPLES = 1_000_000

# Which fields the compiled loop takes at run time (the rest needs a rebuilt model per sample;
# docs/sweep.md). Paths without indices; "*" is any arm.
RUNTIME_FIELDS = {
    "environment.gravity", "environment.water_density",
    *(f"vehicle.{k}" for k in ("mass", "inertia", "center_of_gravity", "center_of_buoyancy",
                               "displaced_volume", "added_mass", "linear_damping",
                               "quadratic_damping")),
    *(f"arms.*.joints.{k}" for k in ("link_mass", "link_com", "link_inertia",
                                     "link_displaced_volume", "link_center_of_buoyancy",
                                     "link_radius", "link_drag_coefficient",
                                     "link_added_mass_coefficient")),
    "valve.coulomb_friction", "valve.viscous_friction", "valve.friction_smoothing_speed",
    "disturbance.force", "disturbance.direction_deg",
    "controller.kp", "controller.kd",
    "actuators.vehicle_weights", "actuators.joint_weight",
}
# Sections the closed loop of a study never reads: a study of them would only repeat the run.
NO_EFFECT = ("thrusters", "joint_module", "observer", "actuators.vehicle_capacity",
             "actuators.joint_capacity", "schema_version")

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


@dataclass(frozen=True)
class Uncertain:
    field: str  # as written, e.g. "arms.working.joints[1].link_mass" or "vehicle.inertia[0][0]"
    distribution: str
    args: dict[str, Any]
    scale: bool  # the value multiplies the file's value (every element of a vector field)
    kind: str  # "runtime" or "rebuild"
    nominal: Any  # the file's value of the field

    @property
    def column(self) -> str:
        return f"{self.field} (x)" if self.scale else self.field

    def quantile(self, u: float) -> float | Any:
        """The value at probability u of the distribution (the tornado's low and high):
        for a list, its smallest (u < 0.5) or largest value."""
        a = self.args
        if self.distribution == "uniform":
            return a["low"] + u * (a["high"] - a["low"])
        if self.distribution == "normal":
            return a["mean"] + a["std"] * _normal_ppf(u)
        if self.distribution == "lognormal":
            return a["median"] * math.exp(a["sigma"] * _normal_ppf(u))
        vals = a["values"]
        if all(isinstance(v, (int, float)) for v in vals):
            return min(vals) if u < 0.5 else max(vals)
        return vals[0] if u < 0.5 else vals[-1]


def _normal_ppf(u: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(u))


@dataclass(frozen=True)
class Study:
    source: str
    name: str
    scenario: str
    modes: tuple[str, ...]
    params_path: Path
    raw_params: dict[str, Any]
    samples: int
    seed: int
    duration: float | None
    tornado_quantiles: tuple[float, float]
    uncertain: tuple[Uncertain, ...] = field(default_factory=tuple)

    @property
    def runtime_only(self) -> bool:
        return all(u.kind == "runtime" for u in self.uncertain)


def split_field(path: str) -> list[str | int] | None:
    """'arms.working.joints[1].link_mass' -> ['arms', 'working', 'joints', 1, 'link_mass']."""
    out: list[str | int] = []
    for part in path.split("."):
        m = _PART.match(part)
        if not m:
            return None
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return out


def _generic(keys: list[str | int]) -> str:
    """Field path without indices, arms as '*' (the RUNTIME_FIELDS form)."""
    names = [k for k in keys if isinstance(k, str)]
    if len(names) >= 3 and names[0] == "arms":
        names[1] = "*"
    return ".".join(names)


def resolve(raw: dict[str, Any], keys: list[str | int]) -> tuple[Any, str]:
    """The value at ``keys`` in the raw parameter dict, or (None, why)."""
    node: Any = raw
    walked = ""
    for k in keys:
        if isinstance(k, int):
            if not isinstance(node, list):
                return None, f"{walked or 'the file'} is not a list, cannot index [{k}]"
            if k >= len(node):
                return None, f"{walked}[{k}]: index out of range (it has {len(node)})"
            node = node[k]
            walked += f"[{k}]"
        else:
            if not isinstance(node, dict):
                return None, f"{walked} is not a table"
            if k not in node:
                known = ", ".join(sorted(str(x) for x in node)) or "nothing"
                return None, f"no field {k!r} in {walked or 'the file'} (it has: {known})"
            node = node[k]
            walked += ("." if walked else "") + k
    return node, ""


def field_kind(keys: list[str | int]) -> str:
    """'runtime', 'rebuild' or 'none' (docs/sweep.md)."""
    g = _generic(keys)
    if g in RUNTIME_FIELDS:
        return "runtime"
    if any(g == n or g.startswith(n + ".") for n in NO_EFFECT):
        return "none"
    return "rebuild"


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _numeric_leaves(v: Any) -> bool:
    if isinstance(v, list):
        return len(v) > 0 and all(_numeric_leaves(x) for x in v)
    return _number(v)


def _same_shape(a: Any, b: Any) -> bool:
    if isinstance(a, list) or isinstance(b, list):
        return (isinstance(a, list) and isinstance(b, list) and len(a) == len(b)
                and all(_same_shape(x, y) for x, y in zip(a, b, strict=True)))
    return _number(a) and _number(b)


def _uncertain(i: int, u: Any, raw: dict[str, Any], problems: list[str]) -> Uncertain | None:
    where = f"uncertain[{i}]"
    if not isinstance(u, dict):
        problems.append(f"{where}: must be a table ([[uncertain]]), got {show(u)}")
        return None
    for k in sorted(set(u) - UNCERTAIN_KEYS):
        problems.append(f"{where}.{k}: unknown key (known: {', '.join(sorted(UNCERTAIN_KEYS))})")
    n0 = len(problems)
    path = u.get("field")
    if not isinstance(path, str) or not path:
        problems.append(f"{where}.field: must name a field of the parameter file, e.g. "
                        f"\"vehicle.mass\", got {show(path)}")
        return None
    keys = split_field(path)
    if keys is None:
        problems.append(f"{where}.field: {path!r} is not a field path (dotted names with "
                        "[index], e.g. arms.working.joints[1].link_mass)")
        return None
    nominal, why = resolve(raw, keys)
    if why:
        problems.append(f"{where}.field: {path!r}: {why}")
        return None
    kind = field_kind(keys)
    if kind == "none":
        problems.append(f"{where}.field: {path!r} does not enter the closed loop of a study "
                        "(thrusters, joint modules, observer and capacities are not simulated "
                        "here)")
        return None
    if not _numeric_leaves(nominal):
        problems.append(f"{where}.field: {path!r} is not numeric (its value is "
                        f"{show(nominal)}); only numbers and numeric vectors can be varied")
        return None
    dist = u.get("distribution")
    if dist not in DISTRIBUTIONS:
        problems.append(f"{where}.distribution: must be one of {', '.join(DISTRIBUTIONS)}, "
                        f"got {show(dist)}")
        return None
    scale = u.get("scale", False)
    if not isinstance(scale, bool):
        problems.append(f"{where}.scale: must be true or false, got {show(scale)}")
        scale = False
    wanted = DISTRIBUTIONS[dist]
    for k in sorted(set(u) & (UNCERTAIN_KEYS - {"field", "distribution", "scale"})):
        if k not in wanted:
            problems.append(f"{where}.{k}: not a parameter of {dist} (it takes "
                            f"{', '.join(wanted)})")
    args: dict[str, Any] = {}
    for k in wanted:
        if k not in u:
            problems.append(f"{where}.{k}: missing ({dist} takes {', '.join(wanted)})")
            continue
        args[k] = u[k]
    if len(problems) > n0:
        return None
    vector = isinstance(nominal, list)
    if dist == "list":
        vals = args["values"]
        if not isinstance(vals, list) or not vals:
            problems.append(f"{where}.values: must be a non-empty list, got {show(vals)}")
            return None
        for j, v in enumerate(vals):
            ok = _number(v) if (scale or not vector) else _same_shape(v, nominal)
            if not ok:
                shape = "a number" if (scale or not vector) else f"shaped like {show(nominal)}"
                problems.append(f"{where}.values[{j}]: must be {shape}, got {show(v)}")
    else:
        for k in wanted:
            if not _number(args[k]):
                problems.append(f"{where}.{k}: must be a finite number, got {show(args[k])}")
        if len(problems) > n0:
            return None
        if vector and not scale:
            problems.append(f"{where}.field: {path!r} is a vector; pick one element "
                            f"({path}[0]) or set scale = true to multiply all of it")
        if dist == "uniform" and not args["low"] < args["high"]:
            problems.append(f"{where}: uniform needs low < high, got {args['low']} and "
                            f"{args['high']}")
        if dist == "normal" and not args["std"] > 0:
            problems.append(f"{where}.std: must be positive, got {args['std']}")
        if dist == "lognormal":
            if not args["median"] > 0:
                problems.append(f"{where}.median: must be positive, got {args['median']}")
            if not args["sigma"] > 0:
                problems.append(f"{where}.sigma: must be positive, got {args['sigma']}")
    if len(problems) > n0:
        return None
    return Uncertain(field=path, distribution=dist, args=args, scale=scale, kind=kind,
                     nominal=copy.deepcopy(nominal))


def parse_study(raw: dict[str, Any], source: str, base: Path,
                default_params: Path) -> Study:
    """A Study from the TOML dict ``raw`` (relative paths from ``base``)."""
    problems: list[str] = []
    for k in sorted(set(raw) - TOP_KEYS):
        problems.append(f"{k}: unknown key (known: {', '.join(sorted(TOP_KEYS))})")
    name = raw.get("name", Path(source).stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", name):
        problems.append(f"name: must be 1-64 letters, digits, '_', '.', '-', got {show(name)}")
    scenario = raw.get("scenario")
    if scenario not in STUDY_CASES:
        problems.append(f"scenario: must be one of {', '.join(STUDY_CASES)}, got "
                        f"{show(scenario)}")
    modes = raw.get("modes")
    if scenario in STUDY_CASES:
        known = STUDY_CASES[scenario]
        if modes is None:
            modes = list(known)[:2] if scenario == "valve-turn" else list(known)[:3]
        if not isinstance(modes, list) or not modes or not all(isinstance(m, str)
                                                               for m in modes):
            problems.append(f"modes: must be a non-empty list of case names, got {show(modes)}")
        else:
            for m in modes:
                if m not in known:
                    other = [s for s in SCENARIO_NAMES if s != scenario]
                    problems.append(f"modes: {m!r} is not a case of {scenario} in a study "
                                    f"(known: {', '.join(known)}; observer cases and other "
                                    f"scenarios ({', '.join(other)}) are not in the "
                                    "compiled loop)")
            if len(set(modes)) != len(modes):
                problems.append(f"modes: listed twice: {show(modes)}")
    samples = raw.get("samples")
    if not (isinstance(samples, int) and not isinstance(samples, bool)
            and 1 <= samples <= MAX_SAMPLES):
        problems.append(f"samples: must be an integer in 1..{MAX_SAMPLES}, got {show(samples)}")
    seed = raw.get("seed")
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        problems.append(f"seed: must be an integer >= 0 (the same seed gives the same samples),"
                        f" got {show(seed)}")
    duration = raw.get("duration")
    if duration is not None and not (_number(duration) and duration > 0):
        problems.append(f"duration: must be a positive number of seconds, got {show(duration)}")
    tq = raw.get("tornado_quantiles", [0.1, 0.9])
    if not (isinstance(tq, list) and len(tq) == 2 and all(_number(x) for x in tq)
            and 0 < tq[0] < 0.5 < tq[1] < 1):
        problems.append(f"tornado_quantiles: must be [low, high] with 0 < low < 0.5 < high < 1,"
                        f" got {show(tq)}")
        tq = [0.1, 0.9]
    ppath = raw.get("params")
    if ppath is None:
        params_path = default_params
    elif isinstance(ppath, str) and ppath:
        params_path = (base / ppath).resolve()
    else:
        problems.append(f"params: must be a path to a parameter file, got {show(ppath)}")
        params_path = default_params
    raw_params: dict[str, Any] = {}
    try:
        raw_params = tomllib.loads(params_path.read_text())
    except OSError as exc:
        problems.append(f"params: cannot read {params_path}: {exc.strerror or exc}")
    except tomllib.TOMLDecodeError as exc:
        problems.append(f"params: {params_path} is not TOML: {exc}")
    unc = raw.get("uncertain", [])
    parsed: list[Uncertain] = []
    if not isinstance(unc, list) or not unc:
        problems.append("uncertain: list at least one [[uncertain]] field")
    elif raw_params:
        for i, u in enumerate(unc):
            x = _uncertain(i, u, raw_params, problems)
            if x is not None:
                parsed.append(x)
        fields = [u.field for u in parsed]
        for f in sorted({f for f in fields if fields.count(f) > 1}):
            problems.append(f"uncertain: field {f!r} is listed more than once")
        nested = [(a, b) for a in fields for b in fields
                  if a != b and (b.startswith(a + ".") or b.startswith(a + "["))]
        for a, b in nested:
            problems.append(f"uncertain: {b!r} lies inside {a!r}; vary one or the other")
    if problems:
        raise ParameterError(problems, source)
    return Study(source=source, name=name, scenario=scenario, modes=tuple(modes),
                 params_path=params_path, raw_params=raw_params, samples=samples, seed=seed,
                 duration=None if duration is None else float(duration),
                 tornado_quantiles=(float(tq[0]), float(tq[1])), uncertain=tuple(parsed))


def load_study(path: Path, default_params: Path) -> Study:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ParameterError([f"cannot read the study file: {exc.strerror or exc}"],
                             str(path)) from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError([f"not a TOML file: {exc}"], str(path)) from None
    return parse_study(raw, str(path), Path(path).resolve().parent, default_params)


# --------------------------------------------------------------------------- samples


def draw(study: Study) -> list[list[Any]]:
    """values[i][j]: sample i's value of uncertain field j (or its factor with scale).

    Drawn sample by sample, field by field in file order, from one Generator seeded with the
    study's seed: sample i does not depend on the number of samples, so a study extended to
    more samples keeps its first ones."""
    rng = np.random.default_rng(study.seed)
    out: list[list[Any]] = []
    for _ in range(study.samples):
        row: list[Any] = []
        for u in study.uncertain:
            a = u.args
            if u.distribution == "uniform":
                row.append(float(rng.uniform(a["low"], a["high"])))
            elif u.distribution == "normal":
                row.append(float(rng.normal(a["mean"], a["std"])))
            elif u.distribution == "lognormal":
                row.append(float(a["median"] * np.exp(a["sigma"] * rng.standard_normal())))
            else:
                row.append(copy.deepcopy(a["values"][int(rng.integers(0, len(a["values"])))]))
        out.append(row)
    return out


def _scaled(nominal: Any, factor: float) -> Any:
    if isinstance(nominal, list):
        return [_scaled(x, factor) for x in nominal]
    return nominal * factor


def apply(study: Study, values: list[Any] | dict[int, Any]) -> dict[str, Any]:
    """The raw parameter dict with the given uncertain values (by index) set."""
    raw = copy.deepcopy(study.raw_params)
    items = values.items() if isinstance(values, dict) else enumerate(values)
    for j, v in items:
        u = study.uncertain[j]
        keys = split_field(u.field)
        assert keys is not None
        node: Any = raw
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = _scaled(u.nominal, v) if u.scale else v
    return raw
