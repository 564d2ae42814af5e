"""estimator_node's output pacing and sim_node's end of a bounded run: pure policies."""

from __future__ import annotations

import numpy as np
import pytest

from vibrogyro_ros.nodes.ending import waiting_for
from vibrogyro_ros.nodes.flow import recorder_progress
from vibrogyro_ros.nodes.pacing import CATCH_UP, MARGIN_S, MAX_LATE_S, OutputPacer


def test_paced_outputs_are_due_at_their_own_time() -> None:
    # ten outputs of one batch, 0.01 s apart, all handed over at once at wall time 100
    p = OutputPacer(rtf=1.0)
    due = [p.deadline(0.005 + 0.01 * k, 100.0) for k in range(10)]
    assert due == pytest.approx([100.0 + MARGIN_S + 0.01 * k for k in range(10)], abs=1e-12)
    # the next batch, arriving a little late, keeps the schedule
    assert p.deadline(0.105, 100.11) == pytest.approx(100.1 + MARGIN_S, abs=1e-12)


def test_the_pace_scales_the_spacing() -> None:
    p = OutputPacer(rtf=4.0)
    assert p.deadline(1.0, 0.0) == pytest.approx(MARGIN_S)
    assert p.deadline(2.0, 0.0) == pytest.approx(0.25 + MARGIN_S)


def test_outputs_far_behind_restart_the_schedule() -> None:
    p = OutputPacer(rtf=1.0)
    p.deadline(0.0, 10.0)
    late = 10.0 + 0.01 + MARGIN_S + MAX_LATE_S + 0.5
    assert p.deadline(0.01, late) == pytest.approx(late + MARGIN_S)
    assert p.deadline(0.02, late) == pytest.approx(late + 0.01 + MARGIN_S)


def test_late_outputs_catch_up_at_a_bounded_rate() -> None:
    # The first of 30 outputs 0.01 s apart left 0.1 s late (a stalled process): the next
    # ones follow 0.01 / CATCH_UP apart until they are back on their schedule, at k = 20.
    p = OutputPacer(rtf=1.0)
    due = [p.deadline(0.01 * k, 0.0) for k in range(30)]
    times = [due[0] + 0.1]
    p.sent(0.0, times[0])
    for k in range(1, 30):
        at = p.send_time(due[k], 0.01 * k)
        p.sent(0.01 * k, at)
        times.append(at)
    gaps = np.diff(times)
    assert gaps[:20] == pytest.approx(np.full(20, 0.01 / CATCH_UP))
    assert gaps[20:] == pytest.approx(np.full(9, 0.01))
    assert times[20:] == pytest.approx(due[20:])


def test_outputs_on_time_leave_on_their_schedule() -> None:
    p = OutputPacer(rtf=1.0)
    times = []
    for k in range(10):
        at = p.send_time(p.deadline(0.01 * k, 0.0), 0.01 * k)
        p.sent(0.01 * k, at)
        times.append(at)
    assert times == pytest.approx([MARGIN_S + 0.01 * k for k in range(10)])


@pytest.mark.parametrize("rtf", [0.0, -1.0, float("inf"), float("nan")])
def test_a_pace_must_be_positive(rtf: float) -> None:
    with pytest.raises(ValueError, match="^max_real_time_factor:"):
        OutputPacer(rtf=rtf)


def _wait(estimator: dict[str, str] | None, recorder: dict[str, str] | None) -> str:
    """What a run that ended at t = 2 s (dt 1 ms) still waits for ("None": nothing)."""
    return str(
        waiting_for(
            end_t=2.0,
            dt=0.001,
            estimator=estimator,
            recorders=[] if recorder is None else [recorder_progress(recorder)],
            batch_topic="/b",
            output_topics=("/imu",),
        )
    )


def test_the_run_ends_when_nobody_reads_it() -> None:
    assert _wait(None, None) == "None"


def test_the_end_waits_for_the_estimator_and_its_queue() -> None:
    est = {"last_t": "1.5", "pending_outputs": "0", "last_output_t": "1.495"}
    assert "estimator_node to process" in _wait(est, None)
    est.update(last_t="2.0", pending_outputs="3")
    assert "queued outputs" in _wait(est, None)
    est.update(pending_outputs="0", last_output_t="1.995")
    assert _wait(est, None) == "None"
    assert "estimator_node" in _wait({}, None)


def test_the_end_waits_for_the_recorder_to_hold_the_batches_and_outputs() -> None:
    est = {"last_t": "2.0", "pending_outputs": "0", "last_output_t": "1.995"}
    rec = {"last_t:/b": "1.9", "publishers:/imu": "1", "last_t:/imu": "1.5"}
    assert "batches" in _wait(est, rec)
    rec["last_t:/b"] = "2.0"
    assert "outputs up to t=1.995" in _wait(est, rec)
    rec["last_t:/imu"] = "1.995"
    assert _wait(est, rec) == "None"
    # a recorder that does not subscribe the outputs is not waited for them
    assert _wait(est, {"last_t:/b": "2.0"}) == "None"
