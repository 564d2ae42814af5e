"""Back-pressure from a recorder: a real sim_node waits for the progress a recorder reports.

A real sim_node runs in this process (own Context, DDS on loopback) on a constant rate,
unpaced, ``max_lead`` = 4 batches. A probe node reads its batches and plays the recorder:
it publishes ``recorder_status`` with the per-topic counts it chooses (and an estimator
far ahead, so that only the recorder holds the run). While the "recorder"
reports nothing written, the simulation must stop within ``max_lead`` of its start; each
time the recorder reports progress it may go on, again at most ``max_lead`` further; once
the recorder is gone (its publisher destroyed), its last report no longer holds the run,
although a second recorder, always caught up, is still there.
The pure rules (backlog per topic, the slowest recorder) are in test_recorder_flow.py.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from vibrogyro_ros import batch_codec
from vibrogyro_ros import contract as ct
from vibrogyro_ros.nodes.common import qos_profile
from vibrogyro_ros.nodes.sim_node import SimNode

pytestmark = pytest.mark.timeout(120)

BATCH = 320
DT = 1.0 / 3200.0  # the default resonator: ωn = 2π·100, 32 samples per period
LEAD = 4 * BATCH * DT
#: Wall seconds a held simulation is watched for not moving (a negative needs some time).
HOLD_S = 1.0


def _spin_until(ex: SingleThreadedExecutor, pred: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        ex.spin_once(timeout_sec=0.02)
    return True


def _status(
    counts: dict[str, int], last_t: float | None, name: str = "fake_recorder"
) -> DiagnosticArray:
    values = [KeyValue(key=f"count:{t}", value=str(n)) for t, n in counts.items()]
    if last_t is not None:
        values.append(KeyValue(key="last_t:/mass_state_batch", value=repr(last_t)))
    msg = DiagnosticArray()
    msg.status = [DiagnosticStatus(name="recorder", hardware_id=name, values=values)]
    return msg


def test_sim_waits_for_the_recorder_and_goes_on_when_it_catches_up(ctx: Context) -> None:
    sim = SimNode(
        context=ctx,
        parameter_overrides=[
            Parameter("rate_source", value="parameter"),
            Parameter("omega_z", value=1.0),
            Parameter("duration", value=100.0),
            Parameter("batch_samples", value=BATCH),
            Parameter("max_lead", value=LEAD),
            Parameter("wait_for_subscribers", value=1),
        ],
    )
    probe = Node("fake_recorder", context=ctx)
    got: list[float] = []
    probe.create_subscription(
        Float64MultiArray,
        ct.MASS_STATE_BATCH.name,
        lambda raw: got.append(float(batch_codec.decode(raw)[-1, 0])),
        qos_profile(ct.MASS_STATE_BATCH.qos),
        raw=True,
    )
    status = probe.create_publisher(
        DiagnosticArray, ct.RECORDER_STATUS.name, qos_profile(ct.RECORDER_STATUS.qos)
    )
    estimator = probe.create_publisher(
        DiagnosticArray, ct.ESTIMATOR_STATUS.name, qos_profile(ct.ESTIMATOR_STATUS.qos)
    )
    far = DiagnosticArray()
    far.status = [
        DiagnosticStatus(name="estimator_status", values=[KeyValue(key="last_t", value="1e9")])
    ]
    # a second recorder that has always written everything: it never holds the run
    other = Node("other_recorder", context=ctx)
    other_status = other.create_publisher(
        DiagnosticArray, ct.RECORDER_STATUS.name, qos_profile(ct.RECORDER_STATUS.qos)
    )
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(sim)
    ex.add_node(probe)
    ex.add_node(other)
    # the recorder records the batches and has written none: reported before the first block
    # (not asserted: a sim without back-pressure does not read it, and must fail below)
    _spin_until(ex, lambda: status.get_subscription_count() >= 1, 10.0)
    assert _spin_until(ex, lambda: estimator.get_subscription_count() >= 1, 30.0)
    estimator.publish(far)
    assert _spin_until(ex, lambda: sim._consumer_t is not None, 30.0)
    status.publish(_status({"/mass_state_batch": 0, "/mass_state": 0}, None))
    _spin_until(ex, lambda: other_status.get_subscription_count() >= 1, 10.0)
    other_status.publish(_status({"/mass_state_batch": 10**9}, 1e9, "other_recorder"))
    # received (a sim without back-pressure has no such record and just runs on)
    assert _spin_until(ex, lambda: bool(getattr(sim, "_recorders", True)), 30.0)
    assert _spin_until(ex, lambda: len(got) >= 1, 30.0)
    for _round in range(3):
        written = list(got)
        reported = written[-1] if written else 0.0
        # held: the simulation stays within max_lead of what the recorder reported
        _spin_until(ex, lambda: False, HOLD_S)
        assert sim._core.t <= reported + LEAD + BATCH * DT + 1e-9
        assert got[-1] > reported or _round == 0  # it moved after the last report
        # the recorder reports everything received so far: the run goes on
        status.publish(_status({"/mass_state_batch": len(got), "/mass_state": 0}, got[-1]))
        before = got[-1]
        assert _spin_until(ex, lambda b=before: got[-1] > b + 0.5 * LEAD, 30.0)
    # nothing was lost on the way: every batch, in order, one per block
    assert got == pytest.approx([(k + 1) * BATCH * DT - DT for k in range(len(got))], abs=1e-9)
    # a recorder that is gone holds nothing: its publisher destroyed, the run goes on
    probe.destroy_publisher(status)
    held_at = got[-1]
    assert _spin_until(ex, lambda: got[-1] > held_at + 10 * LEAD, 30.0)
    sim.destroy_node()
    probe.destroy_node()
    other.destroy_node()
