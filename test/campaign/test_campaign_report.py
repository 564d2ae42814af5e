"""``--report``: the spread over the runs and the plots, from rows written as a campaign does."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from vibrogyro_ros.campaign import job, report, results
from vibrogyro_ros.campaign.plan import Planner
from vibrogyro_ros.campaign.spec import parse_spec


def test_an_identification_campaign_reports_its_errors(tmp_path: Path) -> None:
    spec = parse_spec(
        {
            "mode": "identify",
            "devices": 1,
            "chunk": 50.0,
            "vary": {"drive_amplitude": {"grid": [0.5, 1.0, 2.0]}, "eps": {"grid": [0.0, 2.0]}},
        }
    )
    p = Planner(spec)
    rows = [job.run_whole(p.setup(i)) for i in range(spec.runs)]
    # eps = 0 has no forcing (28): the nodes refuse it, the campaign records why
    assert [r["status"] for r in rows] == ["invalid", "ok"] * 3
    assert all(r["error"].startswith("eps:") for r in rows[::2])
    results.prepare(tmp_path, spec)
    results.write_rows(tmp_path, rows[:3])
    results.write_rows(tmp_path, rows[3:])
    s = report.summarize(tmp_path)
    assert (s["rows"], s["ok"], s["invalid"]) == (6, 3, 3)
    err = s["figures"]["id_h_error"]
    errs = np.array([r["id_h_error"] for r in rows[1::2]])
    assert err["n"] == 3
    assert math.isclose(err["p50"], float(np.median(errs)), rel_tol=1e-12)
    assert all(abs(e) < 1e-9 for e in errs)  # noise-free: the paper's exact solution
    assert len(s["per_grid_point"]) == 6
    assert s["identification_status"] == {"ok": 3}
    plots = report.write_plots(tmp_path, tmp_path / "plots")
    assert [q.name for q in plots] == ["identification.png"]
    text = report.format_summary(s)
    assert "identification error of h" in text and "3 invalid" in text
    assert "identification: ok 3" in text
