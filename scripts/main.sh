#!/usr/bin/env bash
# Main job on the shipped default parameters: set up, build the model and print its summary,
# (re)generate the C in generated_c/ (byte-identical for unchanged parameters),
# run both closed-loop scenarios and write the report, build the FMUs (FMI 2/3, CS+ME) and
# check the FMU co-simulation against the Python closed loop (out/report.html, out/figures/,
# out/summary.md, out/valve-turn/, out/disturbance/).
# Extra arguments go to every uvms command below (e.g. --params FILE).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
cd "$ROOT"
.venv/bin/uvms model "$@"
.venv/bin/uvms generate "$@"
.venv/bin/uvms report --out out "$@"
.venv/bin/uvms fmu --out out/fmu "$@"
.venv/bin/uvms cosim --scenario valve-turn --out out "$@"
.venv/bin/uvms cosim --scenario disturbance --out out "$@"
