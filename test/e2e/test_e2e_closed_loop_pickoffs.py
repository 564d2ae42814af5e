"""End to end, closed loop with pick-off noise and ADC: what the controller read is published.

``vibrogyro run --mode ftr|whole_angle --params-file config/closed_loop_pickoff.yaml`` through
:class:`vibrogyro_ros.runner.Runner` (the nodes as child processes over loopback DDS, with
a recording). Then, from the recording:

* ``mass_state_batch`` is, bit for bit, the offline core's noisy, quantized readings (the
  same parameters and seed: whatever DDS did), and not the noise-free run's;
* the recorded ``loop_state`` rows are the offline rows, and each row's measured drive
  amplitude (FTR) or pattern energy (whole angle) is the demodulation, written out here, of
  the recorded batch samples of its interval: the controller in sim_node read exactly the
  samples the topic carries, not the true motion;
* the live Imu is the offline core's, the replay reproduces the recorded ``imu`` byte for
  byte, and ``analyze`` finds the loop locked.

About 6 s wall each (process start-up and discovery; 2 s simulated at 100 Hz).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_e2e_closed_loop import _fed_sim, _imu, _offline, _values

from vibrogyro_ros import batch_codec, loop_codec
from vibrogyro_ros.analysis import analyze_file
from vibrogyro_ros.core.closed_loop_sim import COLUMN
from vibrogyro_ros.core.config import sim_config_from_parameters
from vibrogyro_ros.mcap_io.reader import McapStream
from vibrogyro_ros.replay import replay
from vibrogyro_ros.runner import CONFIG_DIR, Runner, RunOptions

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(300)]

NOISY = CONFIG_DIR / "closed_loop_pickoff.yaml"


def _offline_blocks(opts: RunOptions, **change: object) -> tuple[np.ndarray, np.ndarray]:
    """The batches' rows (t, state, force) and the loop rows of the core alone (no DDS)."""
    cfg = replace(sim_config_from_parameters(_values(opts, "sim_node")), **change)  # type: ignore[arg-type]
    sim = _fed_sim(opts, cfg)
    rows, loop = [], []
    while (b := sim.next_block()) is not None:
        assert b.loop is not None
        rows.append(np.column_stack((b.t, b.state, b.force)))
        loop.append(b.loop)
    return np.vstack(rows), np.vstack(loop)


def _recorded(path: Path) -> tuple[np.ndarray, np.ndarray]:
    batches, loops = [], []
    with McapStream(path) as s:
        for m in s.messages(topics={"/mass_state_batch", "/loop_state"}):
            if m.channel.topic == "/mass_state_batch":
                batches.append(batch_codec.decode(m.data))
            else:
                loops.append(loop_codec.decode(m.data))
    rows = np.vstack(batches)
    return rows[np.argsort(rows[:, 0], kind="stable")], np.vstack(loops)


def _read_by_the_loop(
    rows: np.ndarray, loop: np.ndarray, mode: str, n: int, dt: float
) -> np.ndarray:
    """|Y| (FTR) or |X|² + |Y|² (whole angle) of each update's interval of ``rows``."""
    out = []
    for k, row in enumerate(loop):
        s = rows[k * n + 1 : (k + 1) * n + 1, 1:5]
        w = row[COLUMN["omega"]]
        theta = row[COLUMN["theta"]] + w * dt * np.arange(1, n + 1)
        rate = loop[k - 1, COLUMN["rate"]] if mode == "whole_angle" and k else 0.0
        rot = np.exp(-1j * theta)
        zx = np.mean((s[:, 0] - 1j * (s[:, 2] - rate * s[:, 1]) / w) * rot)
        zy = np.mean((s[:, 1] - 1j * (s[:, 3] + rate * s[:, 0]) / w) * rot)
        out.append(abs(zy) if mode == "ftr" else abs(zx) ** 2 + abs(zy) ** 2)
    return np.array(out)


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_noisy_closed_loop_run_publishes_what_its_controller_read(
    mode: str, tmp_path: Path
) -> None:
    out = tmp_path / f"{mode}.mcap"
    opts = RunOptions(mode=mode, duration=2.0, params_file=str(NOISY), out=str(out), timeout=240)
    runner = Runner(opts, keep_messages=True)
    s = runner.run()
    assert all(code == 0 for code in s["exit_codes"].values()), s
    assert s["samples"] == s["samples_expected"] and s["dropped_batches"] == 0
    cfg = sim_config_from_parameters(_values(opts, "sim_node"))
    assert cfg.measures and cfg.draws_random

    rows, loop = _recorded(out)
    ref_rows, ref_loop = _offline_blocks(opts)
    assert rows.tobytes() == ref_rows.tobytes()
    assert loop.tobytes() == ref_loop.tobytes()
    quiet_rows, _ = _offline_blocks(
        opts, pickoff_position_density=0.0, pickoff_velocity_density=0.0,
        adc_position_lsb=0.0, adc_velocity_lsb=0.0,
        adc_position_full_scale=0.0, adc_velocity_full_scale=0.0,
    )  # fmt: skip
    assert not np.array_equal(rows[:, 1:5], quiet_rows[:, 1:5])

    # the controller read the published samples: each row's measurement from the recording
    col = "amplitude" if mode == "ftr" else "energy"
    n = cfg.control_samples_per_update
    read = loop[:, COLUMN[col]]
    published = _read_by_the_loop(rows, loop, mode, n, cfg.dt)
    assert np.max(np.abs(read - published)) <= 1e-10 * np.max(np.abs(read))

    # the Imu: the core's, replayed byte for byte; analyze finds the loop locked
    assert sorted(runner.mon.imu_rows) == _offline(opts)
    again = tmp_path / f"{mode}.replay.mcap"
    report = replay(out, again)
    assert report.rejected_batches == 0
    assert _imu(again) == _imu(out)
    loop_summary = analyze_file(out).summary["loop"]
    assert loop_summary["locked_at_end"] and loop_summary["saturated_after_settle"] == 0
