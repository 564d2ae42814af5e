#!/usr/bin/env bash
# Regenerate the committed MCAP fixtures with the project's own pipeline (vibrogyro run:
# profile_node -> sim_node -> estimator_node + recorder_node over loopback DDS).
#   test/data/regenerate.sh [MODE ...]     (default: every mode; the venv in $VIRTUAL_ENV,
#   else $VIBROGYRO_VENV, else .venv)
# Each fixture is written to a temporary file and moved into place only when the run and
# its analysis succeeded. Review the diff of test/data/*.summary.json afterwards: it shows
# how the estimates moved.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
# shellcheck source=/dev/null
source "$root/scripts/ros_env.sh"
py="${VIRTUAL_ENV:-${VIBROGYRO_VENV:-$root/.venv}}/bin/python"
# simulated seconds per mode (empty = the mode's own duration); keep each file < 1 MB
declare -A duration=([rate]=1.5 [angle]=1.5 [forced]=2.5 [identify]= [ftr]=2.0 [whole_angle]=2.0)
modes=("$@")
[ ${#modes[@]} -eq 0 ] && modes=(rate angle forced identify ftr whole_angle)
cd "$here"
for mode in "${modes[@]}"; do
  dur="${duration[$mode]}"
  tmp="$mode.tmp.mcap"
  rm -f "$tmp"
  for attempt in 1 2 3; do
    "$py" -m vibrogyro_ros.cli.main run --mode "$mode" ${dur:+--duration "$dur"} --out "$tmp" \
      --json > "$mode.run.json.tmp"
    # the recording must hold every imu the run itself saw (a lagging recorder loses its tail)
    if "$py" - "$tmp" "$mode.run.json.tmp" <<'PY'
import json, sys
from vibrogyro_ros.mcap_io.reader import scan
rec = {t.rsplit("/", 1)[-1]: i.count for t, i in scan(sys.argv[1]).topics.items()}
run = json.load(open(sys.argv[2]))
ok = rec.get("imu", 0) == run["imu_messages"] and rec.get("mass_state_batch", 0) == run["batches"]
sys.exit(0 if ok else 1)
PY
    then break; fi
    echo "$mode: recording incomplete (attempt $attempt), running again" >&2
    [ "$attempt" = 3 ] && exit 1
  done
  mv "$tmp" "$mode.mcap"
  # the run's log directory is this machine's temporary path: not part of a fixture
  "$py" -c 'import json, sys; p = sys.argv[1]; s = json.load(open(p)); s.pop("logs", None); json.dump(s, open(sys.argv[2], "w"), indent=2); open(sys.argv[2], "a").write("\n")' \
    "$mode.run.json.tmp" "$mode.run.json"
  rm -f "$mode.run.json.tmp"
  "$py" -m vibrogyro_ros.cli.main analyze "$mode.mcap" --json > "$mode.summary.json"
  echo "$mode: $(stat -c %s "$mode.mcap") bytes"
done
