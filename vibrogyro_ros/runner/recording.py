"""What a run's recording holds against what the run produced: ``vibrogyro run --out``'s check.

After the recorder has finished the file, its summary's per-topic message counts (every
channel, 0 included) are compared with the least each topic must hold, known without the
recorder: the batches the estimator received, the decimated ``mass_state`` and
``imu_truth`` outputs of those samples (sample ``k`` when ``k % decimation ==
decimation // 2``), the ``imu`` messages the estimator reports published
(``imu_published``), and the ``imu``, ``imu_truth`` and ``/clock`` messages the runner's own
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


def decimated_outputs(samples: int, decimation: int) -> int:
    """The ``mass_state`` / ``imu_truth`` outputs of ``samples`` samples (module docstring)."""
    m = max(1, int(decimation))
    return len(range(m // 2, int(samples), m))


def imu_published(mon: Monitor) -> int:
    """The ``imu`` messages of the run: as many as the estimator reports published.

    At least as many as the runner's own subscriber saw: that reader keeps up or loses some
    (a viewer's QoS), so its count alone would excuse a recording that lost the same ones.
    """
    try:
        reported = int(mon.status.get("imu_published", "0"))
    except ValueError:
        reported = 0
    return max(mon.imu_count, reported)


def expected_counts(mon: Monitor, summary: dict[str, Any], decimation: int) -> dict[str, int]:
    """The least each topic of a complete recording holds (module docstring)."""
    outputs = decimated_outputs(int(summary["samples"]), decimation)
    return {
        "mass_state_batch": int(summary["batches"]),
        "mass_state": outputs,
        "imu_truth": max(outputs, mon.truth_count),
        "imu": imu_published(mon),
        "/clock": mon.clock_count,
    }


def _matching(counts: dict[str, int], name: str) -> list[int]:
    # recorded names are resolved (``/imu``, ``/gyro/imu``): matched by their last part
    return [n for t, n in counts.items() if t == name or t.rsplit("/", 1)[-1] == name]


def written_all(status: dict[str, str], want: dict[str, int]) -> bool:
    """Whether a recorder's ``recorder_status`` counts reach ``want`` on every topic it records.

    The runner stops the recorder only then: each topic has its own subscription, so one
    topic caught up (the batches) says nothing of the others still queued.
    """
    try:
        counts = {k[len("count:") :]: int(v) for k, v in status.items() if k.startswith("count:")}
    except ValueError:
        return False
    for name, n in want.items():
        have = _matching(counts, name)
        if have and sum(have) < n:
            return False
    return True


def recording_check(
    path: str | Path, mon: Monitor, summary: dict[str, Any], decimation: int
) -> dict[str, Any]:
    """``recorded`` (per topic) and ``recording_missing`` (topic: messages short) of a run."""
    recorded = recorded_counts(path)
    missing: dict[str, int] = {}
    for name, want in expected_counts(mon, summary, decimation).items():
        have = _matching(recorded, name)
        got = sum(have) if have else 0
        if want > got:
            missing[name] = want - got
    return {"recorded": recorded, "recording_missing": missing}
