#!/usr/bin/env bash
# Main job on the shipped default parameters: set up, build the model and print its summary,
# (re)generate the C in generated_c/ (byte-identical for unchanged parameters),
# run both closed-loop scenarios and write the report (out/report.html, out/figures/,
# out/summary.md, out/valve-turn/, out/disturbance/).
# Extra arguments go to both commands (e.g. --params FILE).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
cd "$ROOT"
.venv/bin/uvms model "$@"
.venv/bin/uvms generate "$@"
.venv/bin/uvms report --out out "$@"
