"""sim_node's flow control and /clock heartbeat, decided on times and counts (no DDS)."""

from __future__ import annotations

import math

import pytest

from vibrogyro_ros.nodes.flow import CLOCK_HEARTBEAT_S, FlowControl, heartbeat_due


def test_flow_control_waits_for_readers_then_paces_and_leads() -> None:
    # before the first block: the readers; after it: pace and lead, each 0 = no limit
    f = FlowControl(wait_for_subscribers=1, wait_for_monitors=2, max_real_time_factor=10.0,
                    max_lead=0.5)  # fmt: skip
    kw = {"sim_t": 0.0, "wall_elapsed": None, "consumer_t": None}
    assert not f.may_publish(**kw, batch_readers=0, monitor_readers=5)
    assert not f.may_publish(**kw, batch_readers=1, monitor_readers=1)
    assert f.may_publish(**kw, batch_readers=1, monitor_readers=2)
    g = FlowControl(wait_for_state_subscribers=1)
    assert not g.may_publish(**kw, batch_readers=0, monitor_readers=0)
    assert g.may_publish(**kw, batch_readers=0, monitor_readers=0, state_readers=1)
    run = {"batch_readers": 0, "monitor_readers": 0}  # readers no longer matter
    # 10x real time: 3 s of simulation after 0.3 s of wall time, not after 0.29 s
    assert f.may_publish(sim_t=3.0, wall_elapsed=0.3, consumer_t=2.6, **run)
    assert not f.may_publish(sim_t=3.0, wall_elapsed=0.29, consumer_t=2.6, **run)
    # at most 0.5 s ahead of the consumer (none reported yet: taken as 0)
    assert not f.may_publish(sim_t=3.0, wall_elapsed=1.0, consumer_t=2.4, **run)
    assert not f.may_publish(sim_t=0.6, wall_elapsed=1.0, consumer_t=None, **run)
    assert f.may_publish(sim_t=0.5, wall_elapsed=1.0, consumer_t=None, **run)
    free = FlowControl()
    assert free.may_publish(sim_t=1e6, wall_elapsed=1e-3, consumer_t=None, **run)
    assert heartbeat_due(last_sent=10.0, now=10.0 + CLOCK_HEARTBEAT_S)
    assert not heartbeat_due(last_sent=10.0, now=10.0 + 0.9 * CLOCK_HEARTBEAT_S)
    for field, bad in (("wait_for_subscribers", -1), ("max_lead", math.inf),
                       ("max_real_time_factor", -1.0), ("wait_for_monitors", -2)):  # fmt: skip
        with pytest.raises(ValueError, match=f"^{field}:"):
            FlowControl(**{field: bad})
