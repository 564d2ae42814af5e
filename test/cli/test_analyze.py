"""``vibrogyro analyze``: JSON keys, plots, progress bar only on a TTY, clean errors."""

from __future__ import annotations

import io
import json
from pathlib import Path

from mcap_cli_helpers import DATA, assert_clean_error, vibrogyro

from vibrogyro_ros.cli.analyze import ProgressBar

KEYS = {
    "file",
    "package_version",
    "time_span_s",
    "settle_s",
    "counts",
    "rate_error",
    "angle_error",
    "allan",
    "limits",
    "identification",
    "loop",
    "config",
    "settle_source",
    "note",
}


def test_json_and_plots(tmp_path: Path) -> None:
    proc = vibrogyro("analyze", str(DATA / "rate.mcap"), "--json", "--plots", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert set(out) == KEYS
    assert out["rate_error"]["rms"] < 1e-9
    assert {"arw", "bias_instability", "rrw", "tau_s", "adev", "lo", "hi"} <= set(out["allan"])
    assert {p.name for p in tmp_path.glob("*.png")} >= {"rate.png", "allan.png", "error.png"}
    assert proc.stderr == ""  # not a terminal: no progress bar


def test_human_summary() -> None:
    proc = vibrogyro("analyze", str(DATA / "identify.mcap"))
    assert proc.returncode == 0, proc.stderr
    assert "identification: " in proc.stdout and "k_xx=" in proc.stdout


def test_bad_inputs(tmp_path: Path) -> None:
    assert_clean_error(vibrogyro("analyze", str(tmp_path / "none.mcap")), "no such file")
    text = tmp_path / "text.mcap"
    text.write_text("hello")
    assert_clean_error(vibrogyro("analyze", str(text)), "not an MCAP file")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes((DATA / "rate.mcap").read_bytes()[:50_000])
    assert_clean_error(vibrogyro("analyze", str(cut)), "truncated.*recover")
    plots = tmp_path / "plots"
    assert_clean_error(vibrogyro("analyze", str(cut), "--plots", str(plots)), "truncated")
    assert not plots.exists()  # nothing written for a bad input
    assert_clean_error(vibrogyro("analyze", str(tmp_path)), "is a directory")


def test_bad_options_and_recordings_without_estimates(tmp_path: Path) -> None:
    rate = str(DATA / "rate.mcap")
    for settle in ("-1", "nan", "inf"):
        assert_clean_error(vibrogyro("analyze", rate, "--settle", settle), "^.*settle: must be")
    taken = tmp_path / "taken"
    taken.write_text("a file, not a directory")
    assert_clean_error(
        vibrogyro("analyze", rate, "--plots", str(taken)), "--plots: .* is not a directory"
    )
    assert taken.read_text() == "a file, not a directory"
    # a ROS 2 recording with neither imu nor imu_truth nor identification
    from mcap_ros2.writer import Writer

    other = tmp_path / "other.mcap"
    with other.open("wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("std_msgs/msg/String", "string data")
        w.write_message(topic="/other", schema=schema, message={"data": "hi"}, log_time=1)
        w.finish()
    assert_clean_error(vibrogyro("analyze", str(other)), "nothing to analyze")
    # a settling time past the last estimate: said, instead of "n/a" errors at exit 0
    assert_clean_error(
        vibrogyro("analyze", rate, "--settle", "100"),
        r"--settle 100 s leaves no imu estimate to compare",
    )


def test_progress_bar_only_on_a_terminal() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    quiet = io.StringIO()
    ProgressBar(quiet)(0.5)
    assert quiet.getvalue() == ""
    tty = Tty()
    bar = ProgressBar(tty, width=10)
    bar(0.5)
    bar(1.0)
    assert tty.getvalue() == "\r[#####.....]  50%\r[##########] 100%\n"
