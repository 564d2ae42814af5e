#!/usr/bin/env bash
# The README's main job: a simulated run with the estimator on defaults (rate mode), recorded to
# run.mcap; prints the run's summary, then the recording's analysis (errors, Allan terms).
# Extra arguments go to `vibrogyro run` (e.g. --mode angle --duration 10).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/bootstrap.sh"
export VIRTUAL_ENV="${VIBROGYRO_VENV:-$root/.venv}"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV"
out="run.mcap"
vibrogyro run --out "$out" "$@"
echo
echo "recording $out:"
vibrogyro analyze "$out"
