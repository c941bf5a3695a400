"""The tables of a study: ``samples.parquet`` (or ``.csv``), one row per sample and mode, and
``sensitivity.parquet``, the nominal run and the one-at-a-time low and high runs of every
uncertain field. Columns (docs/sweep.md): sample, case, status, reason, evaluation,
substeps, one column per uncertain field (its value, or its factor for ``scale`` fields,
named "FIELD (x)"), peak_<actuator> (N, N m), valve_error_max_deg, valve_error_rms_deg,
residual_max. Invalid rows keep their sample values and leave the results empty.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from .sweep_study import Study

BASE_COLUMNS = ("sample", "case", "status", "reason", "evaluation", "substeps")
SENSITIVITY_COLUMNS = ("kind", "varied", "case", "status", "reason", "evaluation", "substeps")


def _cell(v: Any) -> Any:
    if isinstance(v, (list, tuple)):
        return json.dumps(v)
    if hasattr(v, "item"):
        return v.item()
    return v


def result_columns(rows: list[dict[str, Any]]) -> list[str]:
    """peak_* in actuator order, then the valve and residual figures (the order of the first
    valid row)."""
    for r in rows:
        if r["status"] == "ok":
            return [k for k in r if k.startswith("peak_")] + [
                "valve_error_max_deg", "valve_error_rms_deg", "residual_max"]
    return []


def tables(study: Study, rows: list[dict[str, Any]]) -> tuple[list[dict[str, Any]],
                                                             list[dict[str, Any]]]:
    """(samples, sensitivity) as lists of flat rows with the same columns each."""
    res = result_columns(rows)
    cols = [u.column for u in study.uncertain]
    samples, sens = [], []
    for r in rows:
        vals = {c: (_cell(r["values"][j]) if j in r["values"] else None)
                for j, c in enumerate(cols)}
        out = {k: r.get(k) for k in res}
        if r["kind"] == "sample":
            samples.append({"sample": r["job"], **{k: r[k] for k in BASE_COLUMNS[1:]}, **vals,
                            **out})
        else:
            sens.append({**{k: r[k] for k in SENSITIVITY_COLUMNS}, **vals, **out})
    return samples, sens


def write_table(rows: list[dict[str, Any]], path: Path) -> Path:
    """Parquet (pyarrow) for .parquet, else CSV."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.Table.from_pylist(rows), tmp)
    else:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else [])
            w.writeheader()
            for r in rows:
                w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    tmp.replace(path)
    return path


def read_table(path: Path) -> list[dict[str, Any]]:
    """Rows of a table written by write_table (CSV cells come back as text)."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pylist()
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))
