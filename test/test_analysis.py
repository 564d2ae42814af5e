"""analysis.analyze_file on synthetic recordings with known errors; plots; bad input."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from vibrogyro_ros import conversions as cv
from vibrogyro_ros.analysis import AnalysisOptions, BoundedSeries, analyze_file, write_plots
from vibrogyro_ros.mcap_io.reader import McapError
from vibrogyro_ros.mcap_io.writer import RecordingWriter


def _imu(t: float, rate: float, yaw: float) -> bytes:
    msg = cv.imu_truth_msg(t=t, omega=(0.0, 0.0, rate), phi=yaw, frame_id="g")
    return bytes(serialize_message(msg))


def _record(
    path: Path,
    *,
    n: int = 4000,
    dt: float = 0.01,
    sigma: float = 2e-3,
    angle_bias: float = 1e-3,
    truth_every: int = 1,
    config: dict[str, object] | None = None,
    with_imu: bool = True,
    with_truth: bool = True,
) -> Path:
    rng = np.random.default_rng(11)
    with RecordingWriter(path, config=config or {}) as w:
        w.add_channel("/gyro/imu", "sensor_msgs/msg/Imu")
        w.add_channel("/gyro/imu_truth", "sensor_msgs/msg/Imu")
        w.add_channel("/gyro/mass_state", "sensor_msgs/msg/JointState")
        for k in range(n):
            t = k * dt
            true_rate = 1.5 + math.sin(0.3 * t)  # angle = 1.5 t + (1 - cos 0.3 t)/0.3
            true_yaw = 1.5 * t + (1 - math.cos(0.3 * t)) / 0.3
            if with_truth and k % truth_every == 0:
                w.write("/gyro/imu_truth", _imu(t, true_rate, true_yaw))
            if with_imu:
                w.write(
                    "/gyro/imu",
                    _imu(t, true_rate + sigma * rng.standard_normal(), true_yaw + angle_bias),
                )
            state = (math.cos(7 * t), 0.3 * math.sin(7 * t), 0.0, 0.0)
            js = cv.joint_state_msg(t, state, (0.0, 0.0))
            w.write("/gyro/mass_state", bytes(serialize_message(js)))
    return path


def test_errors_and_allan_of_a_known_noise(tmp_path: Path) -> None:
    res = analyze_file(_record(tmp_path / "a.mcap"), options=AnalysisOptions(settle=5.0))
    s = res.summary
    assert s["counts"]["imu"] == 4000 and s["counts"]["unmatched"] == 0
    assert s["counts"]["paired"] == 4000 - 500  # t < 5 s excluded
    assert s["rate_error"]["rms"] == pytest.approx(2e-3, rel=0.05)
    # the angle keeps growing past ±π: compared modulo 2π, the error is the bias
    assert s["angle_error"]["mean"] == pytest.approx(1e-3, abs=1e-9)
    assert s["angle_error"]["max_abs"] == pytest.approx(1e-3, abs=1e-9)
    arw = s["allan"]["arw"]
    assert arw["value"] == pytest.approx(2e-3 * math.sqrt(0.01), rel=0.1)
    assert arw["lo"] < arw["value"] < arw["hi"]
    assert s["allan"]["gaps"] == 0
    assert len(res.series.trajectory) == 4000


def test_truth_at_a_lower_rate_is_interpolated(tmp_path: Path) -> None:
    s = analyze_file(
        _record(tmp_path / "b.mcap", sigma=0.0, angle_bias=0.0, truth_every=5),
        options=AnalysisOptions(settle=1.0),
    ).summary
    # linear interpolation of a smooth truth over 0.05 s: error of order (0.05²/8)·|Ω''|
    assert s["rate_error"]["max_abs"] < 0.05**2 / 8 * 0.09 * 1.01
    assert s["counts"]["unmatched"] <= 4  # estimates after the last truth sample


def test_identification_against_the_recorded_stiffness(tmp_path: Path) -> None:
    path = tmp_path / "id.mcap"
    cfg = {"sim_node": {"ros__parameters": {"omega_n": 2.0, "h": 0.5, "k_xy": 0.25}}}
    with RecordingWriter(path, config=cfg) as w:
        w.add_channel("/identification", "diagnostic_msgs/msg/DiagnosticArray")
        msg = cv.diagnostic_array(
            t=3.0,
            statuses=[
                ("identification/omega=3/ellipse", "ok", {"a": 1.0, "b": 0.5, "phi": 0.3}),
                (
                    "identification/solution",
                    "ok",
                    {"h": 0.5, "omega_n_sq": 4.0, "k_xy": 0.25, "k_xx": 4.5, "k_yy": 3.5001},
                ),
            ],
            hardware_id="est",
        )
        w.write("/identification", bytes(serialize_message(msg)))
    res = analyze_file(path)
    ident = res.summary["identification"]
    assert ident["true"] == {"k_xx": 4.5, "k_yy": 3.5, "k_xy": 0.25, "h": 0.5, "omega_n_sq": 4.0}
    assert ident["error"]["k_yy"] == pytest.approx(1e-4)
    assert res.series.ellipses[0] == {"a": 1.0, "b": 0.5, "phi": 0.3}
    assert res.summary["allan"] is None and res.summary["rate_error"]["n"] == 0


def test_plots_are_written_completely(tmp_path: Path) -> None:
    res = analyze_file(_record(tmp_path / "p.mcap", n=1500), options=AnalysisOptions(settle=1.0))
    res.series.ellipses.append({"a": 1.0, "b": 0.3, "phi": 0.2})
    files = write_plots(res, tmp_path / "plots")
    names = sorted(f.name for f in files)
    assert names == [
        "allan.png",
        "angle.png",
        "error.png",
        "identification.png",
        "rate.png",
        "trajectory.png",
    ]
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list((tmp_path / "plots").glob("*.partial*"))


def test_missing_topics_are_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(McapError, match="no imu_truth messages"):
        analyze_file(_record(tmp_path / "c.mcap", n=50, with_truth=False))
    with pytest.raises(McapError, match="nothing to analyze"):
        analyze_file(_record(tmp_path / "d.mcap", n=50, with_imu=False, with_truth=False))


def test_wrong_type_on_a_contract_topic(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    with RecordingWriter(path) as w:
        w.add_channel("/imu", "sensor_msgs/msg/JointState")
        js = cv.joint_state_msg(0.0, (0, 0, 0, 0), (0, 0))
        w.write("/imu", bytes(serialize_message(js)))
    with pytest.raises(McapError, match="expected 'sensor_msgs/msg/Imu'"):
        analyze_file(path)


def test_bounded_series_keeps_the_mean_and_its_cap() -> None:
    s = BoundedSeries(2, 64)
    data = np.column_stack([np.arange(1000.0), np.arange(1000.0) ** 2])
    for chunk in np.array_split(data, 37):
        s.extend(chunk)
    a = s.array()
    assert a.shape[0] <= 64 and s.factor == 16
    # each kept row is the mean of `factor` consecutive raw rows
    assert a[0, 0] == pytest.approx(np.mean(np.arange(16.0)))
    assert a[1, 1] == pytest.approx(np.mean(np.arange(16.0, 32.0) ** 2))


def _forced_recording(path: Path, *, sources: tuple[str, ...]) -> tuple[Path, dict[str, Any]]:
    """A consumer_mems forced run with ``sources`` on, as sim_node would record it.

    The estimates are the forced estimator's offline outputs (noise.run_forced); the recorded
    configuration is the preset's parameter file with the other sources switched off.
    """
    from vibrogyro_ros.core.noise import run_forced
    from vibrogyro_ros.core.noise.presets import build, load_preset

    params = dict(load_preset("consumer_mems"))
    params.update(samples_per_period=8, decimation=8, thermal_noise="thermal" in sources)
    if "pickoff" not in sources:
        params.update(pickoff_position_density=0.0, pickoff_velocity_density=0.0)
    params.update(adc_position_lsb=0.0, adc_velocity_lsb=0.0, drive_amplitude_noise=0.0)
    exp, noise, _ = build(params, sources=sources, periods=4000, samples_per_period=8)
    est = run_forced(exp, noise, np.random.default_rng(1))
    config = {"mode": "forced", "sim_node": {"ros__parameters": params}}
    with RecordingWriter(path, config=config) as w:
        w.add_channel("/gyro/imu", "sensor_msgs/msg/Imu")
        w.add_channel("/gyro/imu_truth", "sensor_msgs/msg/Imu")
        for t, rate in zip(est.t.tolist(), est.rate.tolist(), strict=True):
            w.write("/gyro/imu_truth", _imu(t, exp.rate, exp.rate * t))
            w.write("/gyro/imu", _imu(t, rate, exp.rate * t))
    return path, {"exp": exp, "noise": noise, "params": params}


def test_limits_of_a_recorded_noisy_forced_run(tmp_path: Path) -> None:
    from vibrogyro_ros.core.noise.reports import forced_report

    path, run = _forced_recording(tmp_path / "f.mcap", sources=("thermal", "pickoff"))
    s = analyze_file(path, options=AnalysisOptions(settle=0.0)).summary
    lim = s["limits"]
    assert lim is not None
    p = run["params"]
    # √(k_B T/(m A_y² ω Q)), A_y the drive-axis amplitude lowered by 1/(1 + (2Ωz/ε)²)
    w, eps, rate = p["omega_n"], p["eps"], p["omega_z"]
    a_y = p["drive_amplitude"] / (eps * w) / (1.0 + (2.0 * rate / eps) ** 2)
    thermal = math.sqrt(1.380649e-23 * 300.0 / (p["mass"] * a_y**2 * w * (w / eps)))
    assert lim["rate"] == pytest.approx(rate, rel=1e-12)
    assert lim["thermal_arw"] == pytest.approx(thermal, rel=1e-9)
    assert lim["thermal_arw_deg_per_sqrt_h"] == pytest.approx(thermal * 180 / math.pi * 60)
    assert lim["crb_arw"] > 0.0
    assert lim["total_arw"] == pytest.approx(math.hypot(thermal, lim["crb_arw"]))
    assert len(lim["theory"]) == len(s["allan"]["tau_s"])
    # The recording gives the figures `vibrogyro noise` computes from the same run directly,
    # and the round trip closes (the estimator adds less than 10 %).
    direct = forced_report(run["exp"], run["noise"], np.random.default_rng(1))
    assert lim["allan_ratio"] == pytest.approx(direct["allan_ratio"], rel=1e-6)
    assert 0.9 < lim["allan_ratio"] < 1.1


def test_no_limits_without_a_modelled_source_or_outside_the_forced_model(tmp_path: Path) -> None:
    # noise-free: no limit to compare with
    quiet, _ = _forced_recording(tmp_path / "q.mcap", sources=())
    assert analyze_file(quiet, options=AnalysisOptions(settle=0.0)).summary["limits"] is None
    # no configuration recorded at all
    assert analyze_file(_record(tmp_path / "r.mcap")).summary["limits"] is None
    # forced, with pick-off noise, but an anisotropic suspension (h ≠ 0), or a free mode
    from vibrogyro_ros.core.noise.presets import load_preset

    preset = dict(load_preset("consumer_mems"))
    for change in ({"h": 1e6}, {"mode": "rate"}):
        cfg = {"sim_node": {"ros__parameters": {**preset, **change}}}
        rec = _record(tmp_path / "s.mcap", config=cfg)
        assert analyze_file(rec, options=AnalysisOptions(settle=1.0)).summary["limits"] is None


def test_a_recorded_truth_that_is_not_finite_is_no_truth() -> None:
    from vibrogyro_ros.mcap_io.runconfig import true_stiffness

    assert true_stiffness({"sim_node": {"k_xx": 11.0, "k_yy": 10.0}}) == {
        "k_xx": 11.0,
        "k_yy": 10.0,
        "k_xy": 0.0,
    }
    assert true_stiffness({"sim_node": {"k_xx": math.nan, "k_yy": 1.0}}) is None
    assert true_stiffness({"sim_node": {"ros__parameters": {"omega_n": 1e200}}}) is None


def test_a_truth_sample_that_is_not_finite_is_left_out_and_counted(tmp_path: Path) -> None:
    # A NaN yaw or rate in imu_truth is no truth: left out of the unwrapping and the
    # interpolation (counted), so the neighbouring estimates keep finite errors.
    p = tmp_path / "t.mcap"
    with RecordingWriter(p, config={}) as w:
        w.add_channel("/imu", "sensor_msgs/msg/Imu")
        w.add_channel("/imu_truth", "sensor_msgs/msg/Imu")
        for k in range(2000):
            t = 0.01 * k
            rate = math.nan if k == 1500 else 1.0
            yaw = math.nan if k == 1600 else t  # a NaN quaternion
            w.write("/imu_truth", _imu(t, rate, yaw))
            w.write("/imu", _imu(t, 1.0 + 1e-3 * (k % 2), t))
    s = analyze_file(p, options=AnalysisOptions(settle=1.0)).summary
    c = s["counts"]
    assert c["nonfinite_truth"] == 2 and c["imu_truth"] == 2000
    assert c["paired"] == 1900 and c["no_rate_estimate"] == 0 and c["no_angle_estimate"] == 0
    assert s["rate_error"]["max_abs"] == pytest.approx(1e-3, rel=1e-9)
    assert s["angle_error"]["max_abs"] < 1e-12


def test_a_recorded_configuration_that_is_not_json_names_the_file() -> None:
    from vibrogyro_ros.mcap_io.runconfig import read_config
    from vibrogyro_ros.mcap_io.writer import CONFIG_METADATA_NAME

    with pytest.raises(McapError, match=r"^rec\.mcap: the vibrogyro metadata record holds invalid"):
        read_config({CONFIG_METADATA_NAME: {"config_json": "{bad"}}, "rec.mcap")
    assert read_config({}, "rec.mcap") == {}
    assert read_config({CONFIG_METADATA_NAME: {"config_json": "[1, 2]"}}, "rec.mcap") == {}
