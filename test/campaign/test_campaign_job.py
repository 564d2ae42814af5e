"""A campaign run is the run ``vibrogyro run`` makes, to rounding, however it is chunked.

The reference is the committed recordings of the real pipeline (``test/data/*.mcap``:
``vibrogyro run --mode MODE --out``, nodes over DDS): the campaign job of the same mode and
duration must give the same batches, the same Imu estimates and, through
``vibrogyro analyze`` of the recording, the same error figures and identification.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vibrogyro_ros import batch_codec
from vibrogyro_ros.analysis import AnalysisOptions, analyze_file
from vibrogyro_ros.campaign import job
from vibrogyro_ros.campaign.plan import Planner, RunSetup
from vibrogyro_ros.campaign.record import record_run
from vibrogyro_ros.campaign.spec import parse_spec
from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.reader import McapStream

DATA = Path(__file__).resolve().parents[1] / "data"
#: The fixtures' simulated seconds (test/data/README.md; identify: the mode's own).
DURATION = {"rate": 1.5, "forced": 2.5, "identify": None}


def _setup(mode: str, **extra: Any) -> RunSetup:
    spec: dict[str, Any] = {"mode": mode, **extra}
    if DURATION[mode] is not None:
        spec["duration"] = DURATION[mode]
    s = Planner(parse_spec(spec)).setup(0)
    assert isinstance(s, RunSetup)
    return s


def _recorded(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rows, imu = [], []
    with McapStream(path) as stream:
        for m in stream.messages():
            if m.channel.topic.endswith("/mass_state_batch"):
                rows.append(batch_codec.decode(m.data))
            elif m.channel.topic.endswith("/imu"):
                ns, rate, yaw, _, _ = cdr.imu_numbers(m.data)
                imu.append((ns, rate, yaw))
    return np.vstack(rows), np.asarray(imu, dtype=float).reshape(-1, 3)


def _close(a: float | None, b: float | None, *, rel: float = 1e-7, abs_: float = 1e-12) -> bool:
    if a is None or b is None:
        return a is b
    return abs(a - b) <= abs_ + rel * abs(b)


@pytest.mark.parametrize("mode", ["rate", "forced"])
def test_a_campaign_run_gives_the_recorded_run_of_vibrogyro_run(mode: str, tmp_path: Path) -> None:
    setup = _setup(mode, chunk=0.4)
    assert setup.chunks > 1
    row = job.run_whole(setup)
    live = analyze_file(DATA / f"{mode}.mcap").summary
    assert row["status"] == "ok"
    assert row["imu"] == live["counts"]["imu"]
    assert row["matched"] == live["counts"]["paired"]
    assert row["settle"] == pytest.approx(live["settle_s"], rel=1e-12)
    # rate mode's errors are rounding (1e-13 rad/s): equal to rounding, not relatively
    for ours, theirs in (
        (row["rate_error_rms"], live["rate_error"]["rms"]),
        (row["rate_error_max"], live["rate_error"]["max_abs"]),
        (row["rate_error_mean"], live["rate_error"]["mean"]),
        (row["angle_error_rms"], live["angle_error"]["rms"]),
    ):
        assert _close(ours, theirs), (ours, theirs)
    # the same run recorded by the campaign: batches and Imu sample for sample
    rec = tmp_path / "run.mcap"
    again = record_run(
        Planner(parse_spec({"mode": mode, "duration": DURATION[mode], "chunk": 0.4})), 0, rec
    )
    assert {k: v for k, v in again.items() if k not in job.TIMING_COLUMNS} == {
        k: v for k, v in row.items() if k not in job.TIMING_COLUMNS
    }
    live_rows, live_imu = _recorded(DATA / f"{mode}.mcap")
    our_rows, our_imu = _recorded(rec)
    assert our_rows.shape == live_rows.shape
    np.testing.assert_array_equal(our_rows[:, 0], live_rows[:, 0])
    scale = np.max(np.abs(live_rows[:, 1:]), axis=0)
    assert np.all(np.max(np.abs(our_rows[:, 1:] - live_rows[:, 1:]), axis=0) <= 1e-9 * scale)
    assert our_imu.shape == live_imu.shape
    np.testing.assert_array_equal(our_imu[:, 0], live_imu[:, 0])
    np.testing.assert_allclose(our_imu[:, 1], live_imu[:, 1], rtol=0, atol=1e-11)
    np.testing.assert_allclose(our_imu[:, 2], live_imu[:, 2], rtol=0, atol=1e-11)
    # and analyze reads the campaign's record as the campaign's row
    mine = analyze_file(rec).summary
    assert mine["counts"]["paired"] == row["matched"]
    assert _close(mine["rate_error"]["rms"], row["rate_error_rms"], rel=1e-12, abs_=0.0)


def test_a_campaign_identification_gives_the_recorded_solution() -> None:
    row = job.run_whole(_setup("identify", chunk=20.0))
    live = analyze_file(DATA / "identify.mcap").summary["identification"]
    assert row["id_status"] == "ok"
    for k in ("h", "omega_n_sq", "k_xy"):
        assert row[f"id_{k}"] == pytest.approx(live["estimated"][k], rel=1e-11, abs=1e-12)
        assert row[f"id_{k}_true"] == pytest.approx(live["true"][k], rel=1e-15)


def test_chunks_carry_the_state_the_noise_streams_included() -> None:
    """Chunks pickled between them (as Dask moves them) give the one-piece run exactly."""
    spec = {
        "mode": "forced",
        "base": "consumer_mems",
        "duration": 0.1,
        "settle": 0.0,
        "vary": {"mass": {"dist": "normal", "rel_std": 0.1}},
    }
    whole = Planner(parse_spec({**spec, "chunk": 10.0})).setup(0)
    split = Planner(parse_spec({**spec, "chunk": 0.011})).setup(0)
    assert isinstance(whole, RunSetup) and isinstance(split, RunSetup)
    assert whole.chunks == 1 and split.chunks >= 5
    a = job.run_whole(whole)
    state: Any = split
    for k in range(split.chunks):
        before = pickle.dumps(state)
        out = job.run_chunk(state, k)
        if k:  # a task leaves its input state as it was (a setup fills its cached views)
            assert pickle.dumps(state) == before
        state = pickle.loads(pickle.dumps(out))
    b = job.finish_task(state)
    assert a["arw"] is not None and a["limit_total_arw"] is not None
    skip = {*job.TIMING_COLUMNS, "chunks"}
    assert {k: v for k, v in a.items() if k not in skip} == {
        k: v for k, v in b.items() if k not in skip
    }


def test_a_noisy_runs_allan_terms_and_limits_are_analyzes(tmp_path: Path) -> None:
    """A consumer-MEMS run's row against ``vibrogyro analyze`` of its own record."""
    spec = parse_spec(
        {"mode": "forced", "base": "consumer_mems", "duration": 0.12, "settle": 0.0, "seed": 4}
    )
    rec = tmp_path / "noisy.mcap"
    row = record_run(Planner(spec), 0, rec)
    a = analyze_file(rec, options=AnalysisOptions(settle=0.0)).summary
    assert row["matched"] == a["counts"]["paired"] > 1000
    assert row["rate_error_rms"] == pytest.approx(a["rate_error"]["rms"], rel=1e-12)
    arw = a["allan"]["arw"]
    assert arw is not None and row["arw"] is not None
    for key in ("value", "lo", "hi", "tau_min"):
        col = "arw" if key == "value" else f"arw_{key}"
        assert row[col] == pytest.approx(arw[key], rel=1e-9)
    np.testing.assert_allclose(row["allan_adev"], a["allan"]["adev"], rtol=1e-9)
    lim = a["limits"]
    assert row["limit_total_arw"] == pytest.approx(lim["total_arw"], rel=1e-9)
    assert row["arw_ratio"] == pytest.approx(lim["arw_ratio"], rel=1e-9)


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_a_closed_loop_campaign_run_gives_the_recorded_run(mode: str) -> None:
    # the fixtures are 2 s of config/<mode>.yaml through the pipeline (test/data/README.md)
    s = Planner(parse_spec({"mode": mode, "duration": 2.0, "chunk": 0.4})).setup(0)
    assert isinstance(s, RunSetup) and s.chunks > 1
    row = job.run_whole(s)
    live = analyze_file(DATA / f"{mode}.mcap").summary
    assert row["status"] == "ok"
    assert row["imu"] == live["counts"]["imu"]
    assert row["matched"] == live["counts"]["paired"]
    assert row["settle"] == pytest.approx(live["settle_s"], rel=1e-12)
    assert _close(row["rate_error_rms"], live["rate_error"]["rms"], rel=1e-9)
    assert _close(row["angle_error_rms"], live["angle_error"]["rms"], rel=1e-9)
