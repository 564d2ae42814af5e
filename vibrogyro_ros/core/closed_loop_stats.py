"""What ``vibrogyro analyze`` says of a closed-loop run's loop states (``loop_state``).

:class:`LoopStats` takes the recorded rows in update order and keeps running figures of
the loops: lock (by the estimator's own criterion,
:meth:`~vibrogyro_ros.core.estimators.closed_loop.ClosedLoopEstimator.lock`, with the
recorded ``lock_tolerance``), the amplitude error against the set point, the minor axis /
residual sense motion, the forces (AGC or energy ``gain``, ``rebalance``, ``quadrature``)
and the PLL frequency, over the rows at or after the settling time; the start-up is
summarized by the time the loop last became locked.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.closed_loop_sim import COLUMN
from vibrogyro_ros.core.config import EstimatorNodeConfig
from vibrogyro_ros.core.estimators.closed_loop import (
    ClosedLoopEstimator,
    ClosedLoopEstimatorConfig,
)


class _Running:
    """max |x|, mean and rms of a stream of values (exact sums, bounded memory)."""

    def __init__(self) -> None:
        self.n = 0
        self.total = 0.0
        self.squares = 0.0
        self.max_abs = 0.0

    def add(self, v: float) -> None:
        self.n += 1
        self.total += v
        self.squares += v * v
        self.max_abs = max(self.max_abs, abs(v))

    def as_dict(self) -> dict[str, float | int | None]:
        if not self.n:
            return {"n": 0, "mean": None, "rms": None, "max_abs": None}
        return {
            "n": self.n,
            "mean": self.total / self.n,
            "rms": math.sqrt(self.squares / self.n),
            "max_abs": self.max_abs,
        }


#: Loop states summarized after settling, and the key each goes under.
_SERIES = {
    "amplitude_error": "relative amplitude error (amplitude / set point − 1)",
    "minor": "ftr: residual |X|/|Y|; whole_angle: minor axis q (m)",
    "gain": "AGC / energy force (m/s²)",
    "rebalance": "ftr: in-phase rebalance force (m/s²)",
    "quadrature": "quadrature force (m/s²)",
    "omega": "PLL frequency (rad/s)",
}


class LoopStats:
    """Running summary of ``loop_state`` rows (see the module)."""

    def __init__(self, config: ClosedLoopEstimatorConfig) -> None:
        self.config = config
        self._lock = ClosedLoopEstimator(config)
        self.updates = 0
        self.unlocked = 0
        self.unlocked_after_settle = 0
        self.saturated = 0
        self.saturated_after_settle = 0
        self.first_t: float | None = None
        self.last_t: float | None = None
        self.last_unlocked_t: float | None = None
        self.last_reason = ""
        self.series = {k: _Running() for k in _SERIES}

    def add(self, rows: FloatArray) -> None:
        """Take rows in update order."""
        c = self.config
        for row in rows:
            t = float(row[COLUMN["t"]])
            locked, reason = self._lock.lock(row)
            sat = row[COLUMN["saturated"]] != 0.0
            settled = t >= c.settling_time
            self.updates += 1
            self.first_t = t if self.first_t is None else self.first_t
            self.last_t = t
            if not locked:
                self.unlocked += 1
                self.unlocked_after_settle += settled
                self.last_unlocked_t = t
                self.last_reason = reason
            self.saturated += int(sat)
            self.saturated_after_settle += int(sat and settled)
            if settled:
                s = self.series
                s["amplitude_error"].add(float(row[COLUMN["amplitude"]]) / c.amplitude - 1.0)
                for k in ("minor", "gain", "rebalance", "quadrature", "omega"):
                    s[k].add(float(row[COLUMN[k]]))

    def summary(self) -> dict[str, Any]:
        """JSON-friendly summary (keys documented in ``docs/mcap.md``)."""
        c = self.config
        locked_at_end = self.updates > 0 and self.last_unlocked_t != self.last_t
        lock_time = (
            None
            if not locked_at_end
            else (
                self.first_t if self.last_unlocked_t is None else self.last_unlocked_t + c.interval
            )
        )
        return {
            "mode": c.mode,
            "updates": self.updates,
            "interval_s": c.interval,
            "set_point": c.amplitude,
            "lock_tolerance": c.lock_tolerance,
            "settle_s": c.settling_time,
            "locked_at_end": locked_at_end,
            # the update time from which on every update was locked (None: not locked at the end)
            "lock_time_s": lock_time,
            "unlocked_updates": self.unlocked,
            "unlocked_after_settle": self.unlocked_after_settle,
            "saturated_updates": self.saturated,
            "saturated_after_settle": self.saturated_after_settle,
            "last_unlock_reason": self.last_reason or None,
            "after_settle": {k: v.as_dict() for k, v in self.series.items()},
        }


def loop_stats_for(sim: Mapping[str, Any], estimator: Mapping[str, Any]) -> LoopStats | None:
    """A :class:`LoopStats` for a run's node parameters, or None (not closed loop, or invalid).

    The set point, interval and lock criterion are estimator_node's (falling back to
    sim_node's parameters, which it shares): what ``vibrogyro analyze`` reads from a
    recording and ``vibrogyro run`` from its parameter files.
    """
    fields = set(EstimatorNodeConfig.__dataclass_fields__)
    values = {
        **{k: v for k, v in sim.items() if k in fields},
        **{k: v for k, v in estimator.items() if k in fields},
    }
    for k in ("identify_omegas", "initial_state"):
        if isinstance(values.get(k), list):
            values[k] = tuple(values[k])
    try:
        est = EstimatorNodeConfig(**values)
        return LoopStats(est.closed_loop_config()) if est.sim_config.closed_loop else None
    except (TypeError, ValueError):  # a recording made by another version, or edited
        return None
