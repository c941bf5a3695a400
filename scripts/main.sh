#!/usr/bin/env bash
# Main job on the shipped default parameters: set up, build the model, print its summary.
# Extra arguments go to `uvms model` (e.g. --params FILE, --json).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
cd "$ROOT"
exec .venv/bin/uvms model "$@"
