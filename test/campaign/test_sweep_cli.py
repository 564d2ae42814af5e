"""``vibrogyro sweep``: a campaign, its rerun, its records and its report from the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vibrogyro_ros.analysis import analyze_file
from vibrogyro_ros.campaign import results
from vibrogyro_ros.cli.main import main


def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "s.yaml"
    spec.write_text("mode: rate\nvary:\n  eps: {dist: normal}\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "vary.eps.std:" in err
    assert main(["sweep", "--report", str(tmp_path)]) == 2
    assert "out:" in capsys.readouterr().err
    assert main(["sweep", str(spec)]) == 2


def test_a_campaign_its_rerun_record_and_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "s.yaml"
    spec.write_text(
        "mode: rate\nduration: 0.5\ndevices: 3\nseed: 3\nchunk: 0.2\n"
        "vary:\n  omega_z0: {grid: [0.0, 0.1]}\n  k_xy: {dist: normal, mean: 0.0, std: 50.0}\n"
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["computed"] == 6 and first["already_done"] == 0
    rows = results.read_rows(out)
    assert [r["run"] for r in rows] == list(range(6))
    # the rerun has nothing to do; --mcap writes a chosen run's record
    assert main(["sweep", str(spec), "--out", str(out), "--mcap", "4", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["computed"] == 0 and again["already_done"] == 6
    rec = Path(again["mcap"][0])
    summary = analyze_file(rec).summary
    assert summary["counts"]["paired"] == rows[4]["matched"]
    assert summary["rate_error"]["rms"] == pytest.approx(rows[4]["rate_error_rms"], rel=1e-12)
    # another spec into the same directory is refused
    spec.write_text(spec.read_text().replace("seed: 3", "seed: 4"))
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    assert "out:" in capsys.readouterr().err
    assert main(["sweep", "--report", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["rows"] == 6 and rep["ok"] == 6
    assert rep["figures"]["rate_error_rms"]["n"] == 6
    assert [e["omega_z0"] for e in rep["per_grid_point"]] == [0.0, 0.1]
    assert any(p.endswith("allan_band.png") for p in rep["plots"])
    assert all(Path(p).stat().st_size > 1000 for p in rep["plots"])
