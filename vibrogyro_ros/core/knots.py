"""The profile contract of sim_node: which received knots it accepts, and the counts of the rest.

Pure (no rclpy): sim_node hands each knot of ``angular_rate_profile`` to :class:`KnotGate` as
``(stamp, Ωz, publisher id)`` and learns whether it was accepted or the code of its refusal.
A knot is accepted only when

* it comes from the one publisher whose knots the simulator follows: the publisher of the
  first accepted knot (a second publisher on the topic is refused, whatever it sends). Only
  when that publisher has left the graph (the node tells :meth:`KnotGate.release_publisher`)
  may another take over, and the hand-over is counted;
* it is finite, below the resonator's lowest natural frequency and on the stamp rules of
  :class:`~vibrogyro_ros.core.profile.ProfileFollower` (forward; a jump is two knots at one
  stamp; a re-sent knot or another value at an accepted stamp is refused);
* its stamp is at most ``window`` seconds ahead of the simulation time (the simulator's last
  sample, or the external clock when that is later): a knot far ahead would be interpolated
  towards for as long, and every real knot before it refused as going backwards;
* fewer than ``max_held`` knots are held (a flood of valid knots 1 µs apart).

Every refusal is counted per reason (:data:`REFUSALS`) and costs a few microseconds: no
formatting and no logging on the refusal path. :class:`Throttle` says when a reason is due
for its next log line, one interval per reason, so no reason hides another.

:meth:`~vibrogyro_ros.core.sim_stream.SimCore.push_knot` stays the trusted path of offline
use (a whole profile pushed ahead); this gate is the path of knots from the network.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from vibrogyro_ros.core.profile import FOLLOWER_REFUSALS
from vibrogyro_ros.core.sim_stream import SimCore

#: Refusal codes, the keys of :attr:`KnotGate.refused` (``sim_status`` reports each as
#: ``refused:<code>``): a second publisher, a stamp beyond the window, the held-knot cap,
#: then the follower's own (:data:`~vibrogyro_ros.core.profile.FOLLOWER_REFUSALS`).
REFUSALS = ("publisher", "ahead", "held_cap", *FOLLOWER_REFUSALS)
#: Distinct refused publishers remembered (their count goes on beyond it).
MAX_OTHER_PUBLISHERS = 64


@dataclass(frozen=True, kw_only=True)
class KnotPolicy:
    """Limits of :class:`KnotGate`.

    Parameters
    ----------
    window
        Largest lead (s, simulation time) of a knot's stamp over the simulation time.
    max_held
        Most knots held (received, not yet passed by the simulation).
    """

    window: float
    max_held: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.window) and self.window > 0.0):
            raise ValueError(f"knot_window: must be finite and > 0, got {self.window!r}")
        if self.max_held < 2:
            raise ValueError(f"max_held_knots: must be >= 2, got {self.max_held!r}")

    def check_block(self, block: float) -> None:
        """Raise ValueError (naming ``knot_window``) if a block of ``block`` s cannot be covered."""
        if not self.window > block:
            raise ValueError(
                f"knot_window: {self.window!r} s is not above the block length {block:.6g} s "
                "(batch_samples · dt): the knots covering a block could never be accepted"
            )


def publisher_id(gid: bytes | None) -> str:
    """A publisher id as ``sim_status`` reports it: the GID in hex (``""`` for none)."""
    return gid.hex() if gid else ""


@dataclass(kw_only=True)
class KnotGate:
    """Accepts the knots of one publisher within the window into a :class:`SimCore`.

    Stream state owned by one node. ``refused`` counts refusals per code, ``accepted`` the
    knots accepted, ``publisher`` is the id the knots are followed from (None before the
    first accepted knot), ``other_publishers`` the distinct publishers refused.
    """

    policy: KnotPolicy
    refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REFUSALS, 0))
    accepted: int = 0
    publisher: bytes | None = None
    handovers: int = 0  # followed publishers that left the graph, another one following
    _others: set[bytes] = field(default_factory=set)
    _others_n: int = 0
    _last: str = ""  # the reason of the latest refusal (for the log line)

    @property
    def other_publishers(self) -> int:
        """Distinct publishers refused so far."""
        return self._others_n

    @property
    def refused_total(self) -> int:
        """Knots refused so far."""
        return sum(self.refused.values())

    def offer(
        self, sim: SimCore, t: float, omega_z: float, publisher: bytes | None = None
    ) -> str | None:
        """Offer the knot ``(t, Ωz)`` from ``publisher``: None if accepted, else its code.

        ``publisher`` is the sending writer's id (its GID); None (unknown) is taken as the
        followed publisher. The knot reaches ``sim`` only when accepted; a refusal leaves
        everything but the counts as it was. :meth:`reason` explains the latest refusal.
        """
        code = self._code(sim, t, omega_z, publisher)
        if code is None:
            sim.follower.accept(t, omega_z)
            self.accepted += 1
            if self.publisher is None and publisher is not None:
                self.publisher = publisher
            return None
        self.refused[code] += 1
        return code

    def _code(self, sim: SimCore, t: float, omega_z: float, publisher: bytes | None) -> str | None:
        if publisher is not None and self.publisher is not None and publisher != self.publisher:
            if publisher not in self._others:
                self._others_n += 1
                if len(self._others) < MAX_OTHER_PUBLISHERS:
                    self._others.add(publisher)
            self._last = (
                f"from publisher {publisher_id(publisher)}, not {publisher_id(self.publisher)} "
                "whose knots the simulation follows"
            )
            return "publisher"
        now = sim.t if sim.clock_limit is None else max(sim.t, sim.clock_limit)
        window = self.policy.window
        if t > now + window:  # (False for NaN: the follower names that)
            self._last = (
                f"stamp t={t!r} is more than knot_window = {window:.6g} s ahead of the "
                f"simulation time {now!r}"
            )
            return "ahead"
        follower = sim.follower
        refused = follower.refusal(t, omega_z)
        if refused is not None:
            self._last = refused[1]
            return refused[0]
        if len(follower) >= self.policy.max_held:
            self._last = f"{len(follower)} knots held already (max_held_knots)"
            return "held_cap"
        return None

    def release_publisher(self) -> None:
        """The followed publisher left the graph: the next accepted knot's publisher takes over."""
        if self.publisher is not None:
            self.publisher = None
            self.handovers += 1

    def reason(self) -> str:
        """The latest refusal's reason, a sentence."""
        return self._last

    def counters(self) -> dict[str, int | str]:
        """What ``sim_status`` reports of the knots (see :data:`REFUSALS`)."""
        out: dict[str, int | str] = {
            "knots_accepted": self.accepted,
            "knots_refused": self.refused_total,
            "knot_publisher": publisher_id(self.publisher),
            "other_publishers": self._others_n,
            "publisher_handovers": self.handovers,
        }
        out.update({f"refused:{k}": v for k, v in self.refused.items()})
        return out


@dataclass(kw_only=True)
class Throttle:
    """One log line per reason per ``interval`` (s): when one is due, and how many it stands for.

    Time is an input (the node passes its steady clock). :meth:`due` returns None while the
    reason's interval runs, else the number of occurrences since its previous line (this one
    included), and starts a new interval.
    """

    interval: float
    _last: dict[str, float] = field(default_factory=dict)
    _count: dict[str, int] = field(default_factory=dict)

    def due(self, reason: str, now: float) -> int | None:
        """Count one occurrence of ``reason`` at ``now``; its count when a line is due."""
        n = self._count.get(reason, 0) + 1
        last = self._last.get(reason)
        if last is not None and now - last < self.interval:
            self._count[reason] = n
            return None
        self._last[reason] = now
        self._count[reason] = 0
        return n
