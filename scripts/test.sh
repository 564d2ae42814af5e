#!/usr/bin/env bash
# The README's test command: set up the venv if needed, then lint, type-check and run every test.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/bootstrap.sh"
export VIRTUAL_ENV="${VIBROGYRO_VENV:-$root/.venv}"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV"
cd "$root"
ruff check .
ruff format --check .
mypy
python -m pytest "$@"
