"""What a run's recording holds against what the run produced: ``vibrogyro run --out``'s check.

After the recorder has finished the file, its summary's per-topic message counts (every
channel, 0 included) are compared with the least each topic must hold, known without the
recorder: the batches the estimator received, the decimated ``mass_state`` and
``imu_truth`` outputs of those samples (sample ``k`` when ``k % decimation ==
decimation // 2``), and the ``imu``, ``imu_truth`` and ``/clock`` messages the runner's own
subscriber saw. A topic short of its count is missing messages, and the run fails.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mcap.exceptions import McapError as McapLibError
from mcap.reader import make_reader

from vibrogyro_ros.runner.monitor import Monitor


def recorded_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic from the recording's summary (every channel; {} without one)."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except (OSError, McapLibError, ValueError):
        return {}
    if summary is None or summary.statistics is None:
        return {}
    counts = summary.statistics.channel_message_counts
    return {ch.topic: int(counts.get(cid, 0)) for cid, ch in summary.channels.items()}


def expected_counts(mon: Monitor, summary: dict[str, Any], decimation: int) -> dict[str, int]:
    """The least each topic of a complete recording holds (module docstring)."""
    samples = int(summary["samples"])
    m = max(1, int(decimation))
    outputs = len(range(m // 2, samples, m))
    return {
        "mass_state_batch": int(summary["batches"]),
        "mass_state": outputs,
        "imu_truth": max(outputs, mon.truth_count),
        "imu": mon.imu_count,
        "/clock": mon.clock_count,
    }


def recording_check(
    path: str | Path, mon: Monitor, summary: dict[str, Any], decimation: int
) -> dict[str, Any]:
    """``recorded`` (per topic) and ``recording_missing`` (topic: messages short) of a run."""
    recorded = recorded_counts(path)
    missing: dict[str, int] = {}
    for name, want in expected_counts(mon, summary, decimation).items():
        # recorded names are resolved (``/imu``, ``/gyro/imu``): matched by their last part
        have = [n for t, n in recorded.items() if t == name or t.rsplit("/", 1)[-1] == name]
        got = sum(have) if have else 0
        if want > got:
            missing[name] = want - got
    return {"recorded": recorded, "recording_missing": missing}
