"""What a designer reads of a study (docs/sweep.md): per joint and thruster axis the
distribution of the peak effort in every mode, the probability that cooperation lowers each
joint's peak, the sample that needs the most joint torque, and a one-at-a-time ("tornado")
chart of the peak-torque change per joint against each uncertain field.

``uvms sweep`` writes ``summary.json``, the figures and ``report.html`` into its output
directory; ``out/report.html`` (``uvms report``) shows every study under ``out/sweep/`` made with
the report's parameter file in its section 7 (``sweep_section_html``), and ``uvms sweep``
refreshes that section when it writes into a report's ``sweep/`` directory.
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from .result_files import atomic_write_text
from .sweep_study import Study

SWEEP_BEGIN = "<!-- uvms sweep: begin -->"
SWEEP_END = "<!-- uvms sweep: end -->"
# (with cooperation, without): the pairs of modes compared where a study has both.
COOPERATION_PAIRS = (("cooperative", "non-cooperative"),
                     ("cooperative-compensation", "vehicle-compensation"),
                     ("cooperative-compensation", "non-cooperative"))
FIGURES = {
    "sweep_peak_distribution": "Distribution of the peak |effort| over the samples, per "
                               "joint (N m) and vehicle axis (N, N m), by mode",
    "sweep_cooperation": "Probability that cooperation lowers each joint's peak torque, and "
                         "the median relative change",
    "sweep_tornado": "One at a time: change of each joint's peak torque when one uncertain "
                     "field goes to its low or high value (others at the file's value)",
}
EPS_EFFORT = 1e-9  # an actuator whose peak stays below this in every run carries nothing


def _actuators(rows: list[dict[str, Any]]) -> list[str]:
    for r in rows:
        if r["status"] == "ok":
            return [k[5:] for k in r if k.startswith("peak_")]
    return []


def _ok(rows: list[dict[str, Any]], case: str) -> dict[int, dict[str, Any]]:
    return {r["sample"]: r for r in rows if r["case"] == case and r["status"] == "ok"}


def _stats(x: np.ndarray) -> dict[str, float]:
    return {"mean": float(np.mean(x)), "p05": float(np.percentile(x, 5)),
            "median": float(np.median(x)), "p95": float(np.percentile(x, 95)),
            "max": float(np.max(x))}


def joint_names(actuators: list[str]) -> list[str]:
    from .scenarios import VEHICLE_AXES

    return [a for a in actuators if a not in VEHICLE_AXES]


def analyse(study: Study, samples: list[dict[str, Any]],
            sens: list[dict[str, Any]]) -> dict[str, Any]:
    acts = _actuators(samples) or _actuators(sens)
    joints = joint_names(acts)
    cols = [u.column for u in study.uncertain]
    out: dict[str, Any] = {"study": study.name, "scenario": study.scenario,
                           "modes": list(study.modes), "samples": study.samples,
                           "seed": study.seed, "actuators": acts, "joints": joints}
    invalid: dict[str, int] = {}
    for r in samples:
        if r["status"] != "ok":
            invalid[r["reason"]] = invalid.get(r["reason"], 0) + 1
    out["invalid"] = {"rows": sum(invalid.values()),
                      "reasons": dict(sorted(invalid.items(), key=lambda kv: -kv[1]))}
    dist: dict[str, Any] = {}
    worst: dict[str, Any] = {}
    for case in study.modes:
        ok = _ok(samples, case)
        if not ok:
            continue
        dist[case] = {"valid": len(ok), **{a: _stats(np.array([r[f"peak_{a}"]
                                                               for r in ok.values()]))
                                           for a in acts}}
        best = max(ok.values(), key=lambda r: max(r[f"peak_{j}"] for j in joints))
        joint = max(joints, key=lambda j: best[f"peak_{j}"])
        worst[case] = {"sample": best["sample"], "joint": joint,
                       "peak": best[f"peak_{joint}"],
                       "peaks": {j: best[f"peak_{j}"] for j in joints},
                       "values": {c: best[c] for c in cols}}
    out["peak_distribution"] = dist
    out["worst_sample"] = worst
    coop = []
    for with_, without in COOPERATION_PAIRS:
        if with_ in study.modes and without in study.modes:
            a, b = _ok(samples, with_), _ok(samples, without)
            both = sorted(set(a) & set(b))
            if not both:
                continue
            per: dict[str, Any] = {}
            for j in joints:
                x = np.array([a[i][f"peak_{j}"] for i in both])
                y = np.array([b[i][f"peak_{j}"] for i in both])
                if np.max(np.abs(np.concatenate([x, y]))) < EPS_EFFORT:
                    continue
                rel = (x - y) / np.maximum(y, EPS_EFFORT)
                per[j] = {"p_lower": float(np.mean(x < y)),
                          "median_change": float(np.median(rel)),
                          "p05_change": float(np.percentile(rel, 5)),
                          "p95_change": float(np.percentile(rel, 95))}
            coop.append({"with": with_, "without": without, "samples": len(both),
                         "joints": per})
            break  # the first pair present is the comparison
    out["cooperation"] = coop
    tornado: dict[str, Any] = {}
    for case in study.modes:
        nom = next((r for r in sens if r["kind"] == "nominal" and r["case"] == case
                    and r["status"] == "ok"), None)
        if nom is None:
            continue
        per_field: dict[str, Any] = {}
        for u in study.uncertain:
            side = {}
            for kind in ("low", "high"):
                r = next((r for r in sens if r["kind"] == kind and r["varied"] == u.field
                          and r["case"] == case), None)
                if r is None or r["status"] != "ok":
                    side[kind] = {"invalid": r["reason"] if r else "missing"}
                else:
                    side[kind] = {"value": r[u.column],
                                  **{j: r[f"peak_{j}"] - nom[f"peak_{j}"] for j in joints}}
            per_field[u.field] = side
        tornado[case] = {"nominal": {j: nom[f"peak_{j}"] for j in joints}, "fields": per_field}
    out["tornado"] = tornado
    out["tornado_quantiles"] = list(study.tornado_quantiles)
    return out


# --------------------------------------------------------------------------- figures


def _live(summary: dict[str, Any], names: list[str]) -> list[str]:
    dist = summary["peak_distribution"]
    return [a for a in names if any(d[a]["max"] > EPS_EFFORT for d in dist.values())]


def figure_distribution(summary: dict[str, Any], samples: list[dict[str, Any]]) -> Any:
    import matplotlib.pyplot as plt

    joints = _live(summary, summary["joints"])
    axes_v = _live(summary, [a for a in summary["actuators"] if a not in summary["joints"]])
    modes = [m for m in summary["modes"] if m in summary["peak_distribution"]]
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.2), width_ratios=[max(1, len(joints)),
                                                                     max(1, len(axes_v))])
    for ax, names, unit in ((axs[0], joints, "peak |torque| (N m)"),
                            (axs[1], axes_v, "peak |thrust| (N, N m)")):
        width = 0.8 / max(1, len(modes))
        for k, m in enumerate(modes):
            ok = _ok(samples, m)
            data = [[r[f"peak_{a}"] for r in ok.values()] for a in names]
            pos = np.arange(len(names)) + (k - (len(modes) - 1) / 2) * width
            if names:
                bp = ax.boxplot(data, positions=pos, widths=width * 0.9, whis=(5, 95),
                                patch_artist=True, showfliers=True,
                                flierprops={"markersize": 2})
                for patch in bp["boxes"]:
                    patch.set_facecolor(f"C{k}")
                    patch.set_alpha(0.6)
            ax.plot([], [], color=f"C{k}", lw=6, alpha=0.6, label=m)
        ax.set_xticks(np.arange(len(names)), names)
        ax.set_ylabel(unit)
        ax.grid(axis="y", alpha=0.3)
    axs[0].legend(fontsize=8)
    axs[0].set_title("joints (box 25-75 %, whiskers 5-95 %)")
    axs[1].set_title("vehicle axes")
    fig.tight_layout()
    return fig


def figure_cooperation(summary: dict[str, Any]) -> Any:
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
    if summary["cooperation"]:
        c = summary["cooperation"][0]
        names = list(c["joints"])
        p = [c["joints"][j]["p_lower"] for j in names]
        med = [100 * c["joints"][j]["median_change"] for j in names]
        lo = [100 * c["joints"][j]["p05_change"] for j in names]
        hi = [100 * c["joints"][j]["p95_change"] for j in names]
        axs[0].bar(names, p, color="C2")
        axs[0].set_ylim(0, 1)
        axs[0].axhline(0.5, color="k", lw=0.8, ls=":")
        axs[0].set_ylabel(f"P(peak {c['with']} < {c['without']})")
        x = np.arange(len(names))
        axs[1].bar(x, med, color="C0")
        axs[1].errorbar(x, med, yerr=[np.subtract(med, lo), np.subtract(hi, med)], fmt="none",
                        ecolor="k", capsize=3)
        axs[1].set_xticks(x, names)
        axs[1].axhline(0, color="k", lw=0.8)
        axs[1].set_ylabel("peak change with cooperation (%)\nmedian, bars 5-95 %")
        fig.suptitle(f"{c['samples']} samples valid in both modes", fontsize=9)
    fig.tight_layout()
    return fig


def figure_tornado(summary: dict[str, Any]) -> Any:
    import matplotlib.pyplot as plt

    modes = list(summary["tornado"])
    case = next((m for m in ("cooperative", "cooperative-compensation") if m in modes),
                modes[0] if modes else None)
    joints = _live(summary, summary["joints"])
    ncol = max(1, min(3, len(joints)))
    nrow = max(1, -(-len(joints) // ncol))
    fig, axs = plt.subplots(nrow, ncol, figsize=(5 * ncol, 0.6 + 0.45 * nrow
                                                 * max(3, len(summary["tornado"].get(case, {})
                                                              .get("fields", {})))),
                            squeeze=False)
    if case is not None:
        t = summary["tornado"][case]
        for ax, j in zip(axs.ravel(), joints, strict=False):
            rows = []
            for f, side in t["fields"].items():
                lo = side["low"].get(j, np.nan)
                hi = side["high"].get(j, np.nan)
                rows.append((f, lo, hi, np.nanmax(np.abs([lo, hi, 0.0]))))
            rows.sort(key=lambda r: r[3])
            y = np.arange(len(rows))
            ax.barh(y, [r[1] for r in rows], color="C0", label="low")
            ax.barh(y, [r[2] for r in rows], color="C3", alpha=0.7, label="high")
            ax.set_yticks(y, [r[0] for r in rows], fontsize=7)
            ax.axvline(0, color="k", lw=0.8)
            ax.set_title(f"{j}: nominal peak {t['nominal'][j]:.3g} N m", fontsize=9)
            ax.set_xlabel("peak torque change (N m)", fontsize=8)
        axs.ravel()[0].legend(fontsize=7)
        fig.suptitle(f"one at a time, mode {case}; low/high = the "
                     f"{summary['tornado_quantiles'][0]:g} / "
                     f"{summary['tornado_quantiles'][1]:g} quantiles", fontsize=9)
    for ax in axs.ravel()[len(joints):]:
        ax.axis("off")
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- html


def _f(x: Any, d: int = 3) -> str:
    return f"{x:.{d}g}" if isinstance(x, (int, float)) else html.escape(str(x))


def section_html(summary: dict[str, Any], figure_dir: str) -> str:
    """The body of a study's section: tables and figures (paths relative to the page)."""
    s = summary
    e = html.escape
    parts = [f"<h3>Study {e(s['study'])}: {s['samples']} samples of {e(s['scenario'])}, modes "
             f"{e(', '.join(s['modes']))} (seed {s['seed']})</h3>\n"]
    inv = s["invalid"]
    parts.append(f"<p>{inv['rows']} invalid sample rows"
                 + ("" if not inv["rows"] else ": " + "; ".join(
                     f"{n} x {e(r)}" for r, n in list(inv["reasons"].items())[:5]))
                 + ". How to read this section: docs/sweep.md.</p>\n")
    for stem in FIGURES:
        cap = e(FIGURES[stem])
        parts.append(f'<figure id="{stem}_{e(s["study"])}"><img src="{e(figure_dir)}/'
                     f'{stem}.png" alt="{cap}"><figcaption>{cap}</figcaption></figure>\n')
    joints = [j for j in s["joints"] if any(d[j]["max"] > EPS_EFFORT
                                            for d in s["peak_distribution"].values())]
    head = "".join(f"<th>{e(j)}</th>" for j in joints)
    rows = ""
    for case, d in s["peak_distribution"].items():
        rows += (f"<tr><td>{e(case)}</td><td>median</td>"
                 + "".join(f"<td>{_f(d[j]['median'])}</td>" for j in joints) + "</tr>\n")
        rows += ("<tr><td></td><td>95 %</td>"
                 + "".join(f"<td>{_f(d[j]['p95'])}</td>" for j in joints) + "</tr>\n")
        rows += ("<tr><td></td><td>max</td>"
                 + "".join(f"<td>{_f(d[j]['max'])}</td>" for j in joints) + "</tr>\n")
    parts.append("<table>\n<caption>peak |joint torque| over the samples (N m)</caption>\n"
                 f"<tr><th>mode</th><th></th>{head}</tr>\n{rows}</table>\n")
    for c in s["cooperation"]:
        cells = "".join(f"<td>{_f(c['joints'][j]['p_lower'], 2)}</td>" if j in c["joints"]
                        else "<td>-</td>" for j in joints)
        med = "".join(f"<td>{100 * c['joints'][j]['median_change']:+.0f} %</td>"
                      if j in c["joints"] else "<td>-</td>" for j in joints)
        parts.append(f"<table>\n<caption>{e(c['with'])} vs {e(c['without'])} "
                     f"({c['samples']} samples)</caption>\n<tr><th></th>{head}</tr>\n"
                     f"<tr><td>P(lower peak)</td>{cells}</tr>\n<tr><td>median change</td>"
                     f"{med}</tr>\n</table>\n")
    for case, w in s["worst_sample"].items():
        vals = ", ".join(f"{e(k)} = {_f(v, 4)}" for k, v in w["values"].items())
        parts.append(f"<p>Most torque, {e(case)}: sample {w['sample']} needs "
                     f"{w['peak']:.3g} N m at {e(w['joint'])} ({vals}).</p>\n")
    return "".join(parts)


def _figures(summary: dict[str, Any], samples: list[dict[str, Any]], fig_dir: Path
             ) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    out = []
    for stem, fig in (("sweep_peak_distribution", figure_distribution(summary, samples)),
                      ("sweep_cooperation", figure_cooperation(summary)),
                      ("sweep_tornado", figure_tornado(summary))):
        p = fig_dir / f"{stem}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        out.append(p)
    return out


def write_sweep_report(study: Study, samples: list[dict[str, Any]],
                       sens: list[dict[str, Any]], out: Path) -> list[Path]:
    """summary.json, figures/ and report.html of a study in ``out``; refreshes section 7 of
    the report whose sweep/ directory ``out`` is in."""
    from modeling.params import parse_params

    summary = analyse(study, samples, sens)
    summary["params_sha256"] = parse_params(study.raw_params, str(study.params_path)).digest
    written = _figures(summary, samples, out / "figures")
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, default=float) + "\n")
    page = ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>uvms sweep {html.escape(study.name)}</title>\n</head>\n<body>\n"
            f"<h1>Parameter study {html.escape(study.name)}</h1>\n"
            + section_html(summary, "figures") + "</body>\n</html>\n")
    atomic_write_text(out / "report.html", page)
    written += [out / "summary.json", out / "report.html"]
    if out.resolve().parent.name == "sweep":
        refreshed = refresh_sweep_section(out.resolve().parent.parent)
        if refreshed is not None:
            written.append(refreshed)
    return written


def _studies(out_dir: Path) -> list[tuple[Path, dict[str, Any]]]:
    root = out_dir / "sweep"
    found = []
    for js in sorted(root.glob("*/summary.json")) if root.is_dir() else []:
        try:
            s = json.loads(js.read_text())
            s["peak_distribution"], s["study"], s["joints"]
        except (ValueError, KeyError, TypeError):
            continue  # not a study summary
        found.append((js.parent, s))
    return found


def sweep_section_html(out_dir: Path, params_sha256: str) -> str:
    """Section 7 of report.html: the studies under out_dir/sweep/ made with the report's
    parameter file."""
    parts = [SWEEP_BEGIN, "\n<h2>7. Parameter studies (uvms sweep)</h2>\n"]
    studies = _studies(out_dir)
    shown = [(d, s) for d, s in studies if s.get("params_sha256") == params_sha256]
    for d, s in studies:
        if (d, s) not in shown:
            parts.append(f'<p class="note">{html.escape(d.name)}: made with other parameters, '
                         "not shown.</p>\n")
    if not shown:
        parts.append('<p class="note">No study in this output directory: <code>uvms sweep '
                     "params/studies/estimates.toml</code> (writes out/sweep/estimates/) adds "
                     "it here; <code>uvms report</code> does not run it (minutes).</p>\n")
    for d, s in shown:
        parts.append(section_html(s, (d / "figures").relative_to(out_dir).as_posix()))
    parts.append(SWEEP_END + "\n")
    return "".join(parts)


def refresh_sweep_section(out_dir: Path) -> Path | None:
    """Replace section 7 of out_dir/report.html; None when there is none to replace."""
    from .report import PARAMS_META

    path = out_dir / "report.html"
    if not path.is_file():
        return None
    text = path.read_text()
    i, j = text.find(SWEEP_BEGIN), text.find(SWEEP_END)
    m = re.search(rf'<meta name="{PARAMS_META}" content="([0-9a-f]+)">', text)
    if i < 0 or j < i or m is None:
        return None
    atomic_write_text(path, text[:i] + sweep_section_html(out_dir, m.group(1))
                      + text[j + len(SWEEP_END) + 1:])
    return path
