"""When a bounded run may end: sim_node exits once its readers hold everything it caused.

Pure Python (no rclpy), like :mod:`vibrogyro_ros.nodes.flow`. A publisher that leaves drops
the reliable repairs it still owes and a node stopped by ``launch`` drops what it has not
published yet, so sim_node, done with its duration, stays until

* the estimator (when one reports ``estimator_status``) has processed the last sample and
  published every output it made from it (``pending_outputs`` 0: paced outputs are queued,
  :mod:`vibrogyro_ros.nodes.pacing`), and
* the recorder (when one reports ``recorder_status``) holds the last batch and, when it
  records the estimator's outputs, the last of them (``last_output_t``).

The statuses come as ``{key: value}`` strings (DiagnosticStatus key-values). Decisions are on
reported times and counts only, never on wall time.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from vibrogyro_ros.nodes.flow import RecorderProgress


def _time(values: dict[str, str], key: str) -> float:
    try:
        return float(values.get(key, "-inf"))
    except ValueError:
        return -math.inf


def waiting_for(
    *,
    end_t: float,
    dt: float,
    estimator: dict[str, str] | None,
    recorders: Iterable[RecorderProgress],
    batch_topic: str,
    output_topics: tuple[str, ...],
) -> str | None:
    """What the end still waits for (a phrase for the log), or None when the run may end.

    ``end_t`` is the time of the last sample, ``estimator`` its latest status (None: there
    is none on the graph), ``recorders`` the latest progress of each recorder on the graph
    (an empty one for a recorder not heard from yet), ``batch_topic`` and ``output_topics``
    the resolved names under which a recorder reports the batches and the estimator's
    outputs.
    """
    last_output = -math.inf
    if estimator is not None:
        if _time(estimator, "last_t") < end_t - 0.5 * dt:
            return f"estimator_node to process the samples up to t={end_t!r} s"
        if estimator.get("pending_outputs", "0") != "0":
            return "estimator_node to publish its queued outputs"
        last_output = _time(estimator, "last_output_t")
    for rec in recorders:
        if rec.last_t.get(batch_topic, -math.inf) < end_t - 0.5 * dt:
            return f"the recorder to hold the batches up to t={end_t!r} s"
        # the outputs it subscribes (it reports their publishers), none of the others
        kept = [rec.last_t.get(t, -math.inf) for t in output_topics if t in rec.publishers]
        if kept and max(kept) < last_output:
            return f"the recorder to hold the estimator's outputs up to t={last_output!r} s"
    return None
