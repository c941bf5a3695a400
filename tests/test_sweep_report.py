"""The designer's summary of a study (validation/sweep_report.py) on a hand-made table whose
answers are known: distributions, P(cooperation lowers a joint's peak), the worst sample,
the one-at-a-time changes, invalid rows counted by reason; the section of report.html."""

from __future__ import annotations

import json
from pathlib import Path

from modeling.params import load_params
from validation.sweep_report import (
    SWEEP_BEGIN,
    SWEEP_END,
    analyse,
    refresh_sweep_section,
    sweep_section_html,
    write_sweep_report,
)
from validation.sweep_study import parse_study

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "params" / "default.toml"
JOINTS = ("W1", "W2", "W3", "C1", "C2", "C3")
AXES = ("X", "Y", "Z", "K", "M", "N")


def study():
    raw = {"name": "hand", "scenario": "valve-turn", "samples": 4, "seed": 1,
           "uncertain": [{"field": "vehicle.mass", "distribution": "uniform", "low": 25.0,
                          "high": 35.0},
                         {"field": "valve.coulomb_friction", "distribution": "uniform",
                          "low": 1.0, "high": 3.0}]}
    return parse_study(raw, "hand.toml", ROOT, PARAMS)


def row(sample, case, w1, w2, thrust=0.0, **extra):
    peaks = {f"peak_{a}": (thrust if a == "Y" else 0.0) for a in AXES}
    peaks.update({f"peak_{j}": 0.0 for j in JOINTS})
    peaks.update(peak_W1=w1, peak_W2=w2)
    return {"sample": sample, "case": case, "status": "ok", "reason": "",
            "evaluation": "compiled", "substeps": 2, "vehicle.mass": 30.0 + sample,
            "valve.coulomb_friction": 2.0, **peaks, "valve_error_max_deg": 0.1,
            "valve_error_rms_deg": 0.05, "residual_max": 1e-14, **extra}


def tables():
    nc, co = "non-cooperative", "cooperative"
    samples = [row(0, nc, 1.0, 2.0), row(0, co, 0.5, 1.0, 0.3),
               row(1, nc, 1.0, 2.0), row(1, co, 1.5, 1.5, 0.3),
               row(2, nc, 1.0, 4.0), row(2, co, 0.8, 3.9, 0.3),
               row(3, nc, 1.0, 2.0), row(3, co, 1.2, 1.0, 0.3)]
    bad = {k: None for k in samples[0] if k.startswith("peak_") or k.startswith("valve_e")}
    samples += [{**samples[0], **bad, "sample": 4, "case": c, "status": "invalid",
                 "reason": "controller.kd: unstable", "residual_max": None} for c in (nc, co)]
    sens = []
    for kind, varied, w2 in (("nominal", "", 2.0), ("low", "vehicle.mass", 1.9),
                             ("high", "vehicle.mass", 2.2), ("low", "valve.coulomb_friction",
                                                             1.0),
                             ("high", "valve.coulomb_friction", 3.5)):
        for c in (nc, co):
            r = row(0, c, 1.0, w2 if c == co else 9.0)
            del r["sample"]
            sens.append({"kind": kind, "varied": varied, **r})
    return samples, sens


def test_analysis_of_a_known_table():
    s = analyse(study(), *tables())
    coop = s["cooperation"][0]
    assert (coop["with"], coop["without"], coop["samples"]) == ("cooperative",
                                                                "non-cooperative", 4)
    assert coop["joints"]["W1"]["p_lower"] == 0.5  # samples 0 and 2 of 4
    assert coop["joints"]["W2"]["p_lower"] == 1.0
    assert abs(coop["joints"]["W2"]["median_change"] - (-0.5 - 0.25) / 2) < 1e-12
    assert set(coop["joints"]) == {"W1", "W2"}  # joints that carry nothing are left out
    worst = s["worst_sample"]
    assert worst["non-cooperative"]["sample"] == 2 and worst["non-cooperative"]["joint"] == "W2"
    assert worst["cooperative"] == {**worst["cooperative"], "sample": 2, "peak": 3.9}
    assert s["peak_distribution"]["cooperative"]["valid"] == 4
    assert s["peak_distribution"]["cooperative"]["W1"]["max"] == 1.5
    assert s["invalid"] == {"rows": 2, "reasons": {"controller.kd: unstable": 2}}
    t = s["tornado"]["cooperative"]["fields"]
    assert abs(t["vehicle.mass"]["low"]["W2"] - (-0.1)) < 1e-12
    assert abs(t["valve.coulomb_friction"]["high"]["W2"] - 1.5) < 1e-12


def test_section_in_the_report(tmp_path):
    st = study()
    samples, sens = tables()
    out = tmp_path / "sweep" / "hand"
    digest = load_params(PARAMS).digest
    # A report of the same parameters, written before the study.
    (tmp_path / "report.html").write_text(
        f'<html><head><meta name="uvms-params-sha256" content="{digest}"></head><body>'
        f"{sweep_section_html(tmp_path, digest)}</body></html>\n")
    assert "No study in this output directory" in (tmp_path / "report.html").read_text()
    written = write_sweep_report(st, samples, sens, out)
    for stem in ("sweep_peak_distribution", "sweep_cooperation", "sweep_tornado"):
        assert (out / "figures" / f"{stem}.png").stat().st_size > 10_000
    assert tmp_path / "report.html" in written  # refreshed
    html = (tmp_path / "report.html").read_text()
    assert html.count(SWEEP_BEGIN) == 1 and html.count(SWEEP_END) == 1
    assert "Study hand: 4 samples of valve-turn" in html
    assert 'src="sweep/hand/figures/sweep_tornado.png"' in html
    assert "Most torque, cooperative: sample 2 needs 3.9 N m at W2" in html
    assert json.loads((out / "summary.json").read_text())["params_sha256"] == digest
    # Another parameter file's report does not show the study.
    assert "made with other parameters" in sweep_section_html(tmp_path, "0" * 64)
    assert refresh_sweep_section(tmp_path / "nowhere") is None
