"""The profile contract (KnotGate): what it refuses, and that refused knots change nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vibrogyro_ros.core.config import SimConfig
from vibrogyro_ros.core.knots import REFUSALS, KnotGate, KnotPolicy, Throttle, publisher_id
from vibrogyro_ros.core.profile import KnotStream, SineProfile
from vibrogyro_ros.core.sim_stream import SimCore

REAL = b"\x01" * 16
ROGUE = b"\x02" * 16
CFG = SimConfig(duration=0.3, batch_samples=64)
PROFILE = SineProfile(amplitude=2.0, frequency=0.5)


def _gate(**kw: float) -> KnotGate:
    return KnotGate(policy=KnotPolicy(window=kw.get("window", 2.0), max_held=1000))


def _run(rogue: list[tuple[int, float, float, bool]]) -> tuple[np.ndarray, KnotGate]:
    """The real profile streamed as profile_node does (lookahead 0.05 s), rogue knots between.

    ``rogue`` rows ``(after knot i, t, Ωz, from the followed publisher)``. Returns the
    simulated states and the gate.
    """
    sim, gate = SimCore(config=CFG), _gate()
    stream = KnotStream(profile=PROFILE, spacing=0.01)
    pending = sorted(rogue, key=lambda r: r[0])
    sent, states = 0, []
    while not sim.done:
        times, values = stream.advance(sim.t + 0.05)
        for t, v in zip(times, values, strict=True):
            assert gate.offer(sim, float(t), float(v), REAL) is None
            sent += 1
            while pending and pending[0][0] <= sent:
                _, rt, rv, same = pending.pop(0)
                assert gate.offer(sim, rt, rv, REAL if same else ROGUE) is not None
        while (b := sim.next_block()) is not None:
            states.append(b.state)
    return np.concatenate(states), gate


_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1.0, 300.0, 1e4]),
)
_stamps = st.one_of(
    st.floats(min_value=-1.0, max_value=1e7, allow_nan=False),
    st.sampled_from([0.0, 0.01, 5e5, math.nan, math.inf]),
)


def _refused_whoever_sends_it(r: tuple[int, float, float, bool]) -> bool:
    """A rogue's knots are all refused; of the followed publisher's, only these surely are.

    Non-finite, above ω_min (628 rad/s here), before t = 0 or beyond the window from any
    time of the run: any other knot of the followed publisher would be a real one.
    """
    _, t, w, same = r
    if not same or not (math.isfinite(t) and math.isfinite(w)):
        return True
    return abs(w) >= 1e3 or t < 0.0 or t > 2.0 + CFG.duration + 0.1


@given(
    st.lists(
        st.tuples(st.integers(1, 30), _stamps, _values, st.booleans()).filter(
            _refused_whoever_sends_it
        ),
        max_size=8,
    )
)
def test_refused_knots_change_no_sample(rogue: list[tuple[int, float, float, bool]]) -> None:
    # Whatever a rogue sends between the real knots, and whatever the followed publisher
    # sends that the contract refuses, the simulation is the clean one bit for bit.
    clean, _ = _run([])
    got, gate = _run(rogue)
    assert np.array_equal(got, clean)
    assert gate.refused_total == len(rogue)


def test_the_first_accepted_knot_fixes_the_publisher_until_it_is_released() -> None:
    sim, gate = SimCore(config=CFG), _gate()
    assert gate.offer(sim, 0.5, 1.0, ROGUE) == "late_start"  # a refused knot fixes nothing
    assert gate.publisher is None
    assert gate.offer(sim, 0.0, 1.0, REAL) is None and gate.publisher == REAL
    assert gate.offer(sim, 0.01, 1.0, ROGUE) == "publisher"
    assert gate.offer(sim, 0.01, 1.0, ROGUE) == "publisher"
    assert gate.other_publishers == 1 and gate.refused["publisher"] == 2
    assert "not " + publisher_id(REAL) in gate.reason()
    gate.release_publisher()  # the followed publisher left the graph
    assert gate.offer(sim, 0.01, 1.0, ROGUE) is None and gate.publisher == ROGUE
    c = gate.counters()
    assert c["publisher_handovers"] == 1 and c["knot_publisher"] == ROGUE.hex()
    assert c["knots_accepted"] == 2 and c["knots_refused"] == 3
    assert {k for k in c if k.startswith("refused:")} == {f"refused:{r}" for r in REFUSALS}


def test_stamps_at_or_before_the_latest_knot() -> None:
    sim, gate = SimCore(config=CFG), _gate()
    for t, w in ((0.0, 1.0), (0.1, 1.0), (0.1, 2.0), (0.2, 2.0)):  # a jump at 0.1
        assert gate.offer(sim, t, w) is None
    assert gate.offer(sim, 0.1, 1.0) == "duplicate"  # either side of the jump
    assert gate.offer(sim, 0.1, 2.0) == "duplicate"
    assert gate.offer(sim, 0.1, 3.0) == "conflict"
    assert "conflicts with the accepted Ωz=1.0 then 2.0" in gate.reason()
    assert gate.offer(sim, 0.05, 1.0) == "backwards"
    assert gate.offer(sim, 0.2, 5.0) is None  # a second knot at the latest stamp: a jump
    assert gate.offer(sim, 0.2, 6.0) == "conflict"  # a third
    assert gate.offer(sim, 0.2, 5.0) == "duplicate"


def test_the_window_follows_the_simulation_and_an_external_clock() -> None:
    sim, gate = SimCore(config=CFG), _gate(window=0.1)
    assert gate.offer(sim, 0.0, 0.0) is None
    assert gate.offer(sim, 0.1, 0.0) is None
    assert gate.offer(sim, 0.1000001, 0.0) == "ahead"
    sim.clock_limit = 1.0  # an external clock ahead of the simulation
    assert gate.offer(sim, 1.05, 0.0) is None


def test_the_policy_names_its_parameters() -> None:
    with pytest.raises(ValueError, match="^knot_window"):
        KnotPolicy(window=math.inf, max_held=10)
    with pytest.raises(ValueError, match="^max_held_knots"):
        KnotPolicy(window=1.0, max_held=1)
    with pytest.raises(ValueError, match="^knot_window"):
        KnotPolicy(window=1.0, max_held=10).check_block(1.0)


def test_the_throttle_counts_what_each_line_stands_for() -> None:
    th = Throttle(interval=1.0)
    assert [th.due("a", t) for t in (0.0, 0.2, 0.4, 1.0, 1.5)] == [1, None, None, 3, None]
    assert th.due("b", 1.5) == 1
