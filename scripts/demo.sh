#!/usr/bin/env bash
# The README's main job: a simulated run with the estimator on defaults, writing run.mcap and
# printing its summary.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/bootstrap.sh"
export VIRTUAL_ENV="${VIBROGYRO_VENV:-$root/.venv}"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV"
exec vibrogyro run "${@:---out=run.mcap}"
