"""Human-readable summary of a built model (what ``uvms model`` prints)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assembly import g_v_conditions, task_path
from .model import UVMSModel

VEHICLE_COORDS = ("x", "y", "z", "phi", "theta", "psi")


@dataclass(frozen=True)
class ModelSummary:
    source: str
    digest: str
    dof: int
    independent: list[str]
    active: list[str]
    all_joints: list[str]
    g_v_condition_min: float
    g_v_condition_max: float
    g_v_condition_worst_valve_deg: float
    build_seconds: float
    op_counts: dict[str, int]


def joint_names(model: UVMSModel) -> list[str]:
    p = model.params
    return [*VEHICLE_COORDS, *(j.name for j in p.working.joints),
            *(j.name for j in p.clamping.joints), "valve"]


def summarize(model: UVMSModel) -> ModelSummary:
    names = joint_names(model)
    lay = model.layout
    path = task_path(model)
    conds = g_v_conditions(model, path)
    worst = int(np.argmax(conds))
    return ModelSummary(
        source=model.params.source, digest=model.params.digest, dof=len(lay.independent),
        independent=[names[i] for i in lay.independent],
        active=[names[i] for i in lay.active], all_joints=names,
        g_v_condition_min=float(conds.min()), g_v_condition_max=float(conds.max()),
        g_v_condition_worst_valve_deg=float(np.rad2deg(path.q_v[worst])),
        build_seconds=model.build_seconds, op_counts=model.op_counts())


def format_summary(s: ModelSummary) -> str:
    lines = [
        f"UVMS model from {s.source}",
        f"  parameter hash   {s.digest[:16]}",
        f"  build time       {s.build_seconds:.2f} s (symbolic model + geometry checks)",
        f"  DOF              {s.dof}",
        f"  independent q_u  {' '.join(s.independent)}  ({len(s.independent)})",
        f"  active q_r       {' '.join(s.active)}  ({len(s.active)})",
        f"  all q_all        {' '.join(s.all_joints)}  ({len(s.all_joints)})",
        f"  cond(G_v) along the valve task: min {s.g_v_condition_min:.2f}, "
        f"max {s.g_v_condition_max:.2f} (at valve {s.g_v_condition_worst_valve_deg:.1f} deg)",
        "  CasADi operations per Function:",
    ]
    width = max(len(n) for n in s.op_counts)
    lines += [f"    {n:<{width}}  {c:>7d}" for n, c in s.op_counts.items()]
    return "\n".join(lines)
