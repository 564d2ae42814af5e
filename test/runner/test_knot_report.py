"""The run's verdict on its knots from sim_status: refusals, foreign publishers, hand-overs."""

from __future__ import annotations

from vibrogyro_ros.runner.summary import format_summary, knot_report

OURS = "010f" + "00" * 14


def _status(**kw: str) -> dict[str, str]:
    base = {"knots_accepted": "200", "knot_publisher": OURS, "publisher_handovers": "0"}
    base.update({"refused:publisher": "0", "refused:ahead": "0", "refused:nonfinite": "0"})
    return base | kw


def test_a_clean_run_has_no_fault() -> None:
    rep = knot_report(_status(), frozenset({OURS}))
    assert rep["input_faults"] == [] and rep["knots_refused"] == {}
    assert rep["knots_accepted"] == 200 and not rep["knot_publisher_unexpected"]


def test_refusals_are_listed_with_their_counts() -> None:
    rep = knot_report(_status(**{"refused:ahead": "3", "refused:publisher": "12"}), None)
    assert rep["knots_refused"] == {"ahead": 3, "publisher": 12}
    assert rep["input_faults"] == [
        "angular_rate_profile: knots refused by sim_node: ahead 3, publisher 12"
    ]


def test_a_publisher_the_run_did_not_start_or_a_hand_over_is_a_fault() -> None:
    rep = knot_report(_status(knot_publisher="ff" * 16), frozenset({OURS}))
    assert rep["knot_publisher_unexpected"]
    assert "which this run did not start" in rep["input_faults"][0]
    rep = knot_report(_status(publisher_handovers="1"), frozenset({OURS}))
    assert rep["publisher_handovers"] == 1 and "hand-over" in rep["input_faults"][0]
    # without a profile node of its own (a constant rate), nobody is expected
    assert not knot_report(_status(knot_publisher="ff" * 16), None)["knot_publisher_unexpected"]


def test_the_text_summary_says_failed_for_each_fault() -> None:
    s = {
        "mode": "rate",
        "sim_time": 1.0,
        "dt": 1e-3,
        "samples": 1001,
        "samples_expected": 1001,
        "batches": 4,
        "dropped_batches": 0,
        "missing_samples": 0,
        "logs": "x",
        "exit_codes": {},
        "input_faults": ["angular_rate_profile: knots refused by sim_node: ahead 3"],
    }
    assert "  FAILED: angular_rate_profile: knots refused by sim_node: ahead 3" in format_summary(s)
