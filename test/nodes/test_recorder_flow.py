"""The back-pressure rules of sim_node's flow control, on counts and times (no DDS)."""

from __future__ import annotations

import pytest

from vibrogyro_ros.contract import OUTPUT, RECORDER_BACKLOG
from vibrogyro_ros.nodes.ending import waiting_for
from vibrogyro_ros.nodes.flow import (
    FlowControl,
    RecorderProgress,
    estimator_published,
    recorder_backlog,
    recorder_progress,
    recorder_time,
)
from vibrogyro_ros.nodes.recorder_node import QUEUE_DEPTH, status_message


def test_the_backlog_bound_leaves_room_in_every_queue() -> None:
    # what may be in flight, plus a block, stays below the publisher's history and the
    # recorder's queue: neither evicts an unwritten message
    assert 2 * RECORDER_BACKLOG <= OUTPUT.depth <= QUEUE_DEPTH


def test_recorder_progress_parses_counts_and_times_and_names_a_bad_key() -> None:
    p = recorder_progress(
        {
            "messages": "7",
            "count:/imu": "5",
            "count:/clock": "0",
            "last_t:/imu": "0.25",
            "publishers:/imu": "1",
        }
    )
    assert p == RecorderProgress(
        counts={"/imu": 5, "/clock": 0}, last_t={"/imu": 0.25}, publishers={"/imu": 1}
    )
    bad_values = (
        ("count:/imu", "-1"),
        ("count:/imu", "x"),
        ("last_t:/imu", "nan"),
        ("publishers:/imu", "-2"),
    )
    for key, bad in bad_values:
        with pytest.raises(ValueError, match=f"^{key}:"):
            recorder_progress({key: bad})


def test_the_status_the_recorder_sends_is_what_the_simulator_reads() -> None:
    from vibrogyro_ros import conversions as cv

    msg = status_message({"/imu": (3, 2_500_000_000)}, "rec", {"/imu": 1}, ("/imu", "/clock"))
    p = recorder_progress(cv.diagnostic_values(msg.status[0]))
    # a recorded topic not written yet counts 0: the simulator waits for it as well
    assert p.counts == {"/imu": 3, "/clock": 0} and p.last_t == {"/imu": 2.5}


def test_backlog_is_the_worst_topic_of_the_slowest_recorder() -> None:
    sent = {"/mass_state": 120, "/imu_truth": 120, "/mass_state_batch": 12}
    fast = RecorderProgress(counts={"/mass_state": 120, "/imu_truth": 120, "/mass_state_batch": 12})
    slow = RecorderProgress(counts={"/mass_state": 100, "/imu_truth": 90})
    other = RecorderProgress(counts={"/unrelated": 0})  # records none of these topics
    nxt = {"/mass_state": 10, "/imu_truth": 10, "/mass_state_batch": 1}
    assert recorder_backlog(sent, [fast, other], nxt) == 0  # all written: the next block goes
    # over the limit by: in flight + the next block − the limit
    assert recorder_backlog(sent, [fast, slow], nxt, {"/imu_truth": 35}) == 30 + 10 - 35
    assert recorder_backlog(sent, [fast, slow], nxt, {"/imu_truth": 40}) == 0
    assert recorder_backlog(sent, [slow], None, {"/imu_truth": 29, "/mass_state": 1}) == 19
    assert recorder_backlog(sent, [slow]) == 0  # RECORDER_BACKLOG by default
    many = {"/mass_state": RECORDER_BACKLOG + 1}
    assert recorder_backlog(many, [RecorderProgress(counts={"/mass_state": 0})]) == 1
    # a block larger than the limit goes out once everything before it is written
    assert recorder_backlog(sent, [fast], {"/mass_state": 10**6}) == 0
    # the batches' time: the slowest recorder that records them (0 before its first)
    t = {"/mass_state_batch": 1.5}
    a = RecorderProgress(counts={"/mass_state_batch": 3}, last_t=t)
    b = RecorderProgress(counts={"/mass_state_batch": 0})
    assert recorder_time("/mass_state_batch", [a]) == 1.5
    assert recorder_time("/mass_state_batch", [a, b]) == 0.0
    assert recorder_time("/mass_state_batch", [other]) is None


def test_the_estimators_imu_counts_in_the_backlog() -> None:
    # an unpaced estimator publishes a batch's outputs at once: a recorder that lags on
    # them holds the run as it does on sim_node's own topics
    sent = {"/mass_state_batch": 12, **estimator_published({"imu_published": "9000"}, "/imu")}
    assert sent == {"/mass_state_batch": 12, "/imu": 9000}
    rec = RecorderProgress(counts={"/mass_state_batch": 12, "/imu": 9000 - RECORDER_BACKLOG - 7})
    assert recorder_backlog(sent, [rec]) == 7
    assert estimator_published(None, "/imu") == {}
    assert estimator_published({"last_t": "1.0"}, "/imu") == {}  # an estimator without it
    assert estimator_published({"imu_published": "-1"}, "/imu") == {}


def test_the_end_waits_for_every_recorder() -> None:
    done = recorder_progress({"last_t:/b": "2.0", "count:/b": "3"})
    behind = recorder_progress({"last_t:/b": "1.0", "count:/b": "2"})
    kw = {"end_t": 2.0, "dt": 0.001, "estimator": None, "batch_topic": "/b"}
    assert waiting_for(recorders=[done], output_topics=(), **kw) is None
    assert "recorder" in str(waiting_for(recorders=[done, behind], output_topics=(), **kw))
    # a recorder on the graph not heard from yet holds nothing
    assert "recorder" in str(waiting_for(recorders=[RecorderProgress()], output_topics=(), **kw))


def test_flow_waits_for_the_slowest_of_estimator_and_recorder_and_for_the_backlog() -> None:
    f = FlowControl(max_lead=0.5)
    run = {"wall_elapsed": 1.0, "batch_readers": 0, "monitor_readers": 0}
    # the recorder behind the estimator holds the lead
    assert f.may_publish(sim_t=3.0, consumer_t=2.6, recorder_t=2.5, **run)
    assert not f.may_publish(sim_t=3.0, consumer_t=2.6, recorder_t=2.4, **run)
    assert not f.may_publish(sim_t=3.0, consumer_t=2.4, recorder_t=2.9, **run)
    # no recorder: the estimator alone
    assert f.may_publish(sim_t=3.0, consumer_t=2.6, recorder_t=None, **run)
    # a topic over its limit holds the next block, whatever the lead
    assert f.may_publish(sim_t=3.0, consumer_t=2.9, recorder_t=2.9, backlog=0, **run)
    assert not f.may_publish(sim_t=3.0, consumer_t=2.9, recorder_t=2.9, backlog=1, **run)
    unlimited = FlowControl()
    assert not unlimited.may_publish(sim_t=1e6, consumer_t=None, backlog=1, **run)
