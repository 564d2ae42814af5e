"""A recording of a fast unpaced run holds every message, also when the recorder stalls.

``vibrogyro run --mode forced --out X`` as a user runs it (subprocess, real DDS) with the
``paper_model`` preset at 8 samples per period and one output per period: the simulator is
unpaced and cheap per sample, so the decimated outputs (``mass_state``, ``imu_truth`` and the
estimator's ``imu``) come as fast as the nodes can publish them — above 10 000 messages/s
on an idle 2-core machine, where the recorder lost 20-50 % of them before it had
back-pressure (issue 17). 24 000 s of simulation give 12 348 outputs per topic: more than
the 10 000 that a publisher's history and the recorder's queue hold, so a recorder that
falls behind without slowing the run must lose some.

The expected counts come from the run's configuration alone (samples ``k·dt`` for
``t <= duration``; a batch per ``batch_samples``; ``mass_state``/``imu_truth`` at
``k % decimation == decimation // 2``; the forced estimator one ``imu`` per complete
window of ``decimation`` samples; a ``/clock`` tick per batch), and the messages are
counted in the file with the ``mcap`` package's reader, never with the recorder's counters.

The stalled run stops the recorder process (SIGSTOP) for ``STALL_S`` seconds once it has
written its first chunks: the run must wait for it (its wall time exceeds the stall) and
still lose nothing. At load about 1 the tests take 11 s and 28 s (the fast run's outputs
came at 13 000 messages/s; 14 750 without a recorder), most of it node start-up and the
stall: the two properties need a run longer than the queues. On the old main both fail
(285 of 309 ``/clock`` with exit code 0; 11 707 of 12 347 ``imu`` after the stall).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader

from vibrogyro_ros.runner import CONFIG_DIR

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(300)]

VIBROGYRO = [sys.executable, "-m", "vibrogyro_ros.cli.main"]
DURATION = 24000.0
OVERRIDES = {"samples_per_period": 8, "decimation": 8}
#: Wall seconds the recorder is stopped in the stalled run.
STALL_S = 6.0


def _params(tmp_path: Path) -> tuple[Path, dict[str, Any]]:
    doc = yaml.safe_load((CONFIG_DIR / "presets" / "paper_model.yaml").read_text("utf-8"))
    params = doc["/**"]["ros__parameters"]
    params.update(OVERRIDES)
    f = tmp_path / "fast.yaml"
    f.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return f, params


def _expected(p: dict[str, Any]) -> dict[str, int]:
    """Messages per topic, from the configuration only (module docstring)."""
    dt = 2.0 * math.pi / p["omega_n"] / p["samples_per_period"]
    n = math.floor(DURATION / dt + 1e-9) + 1  # samples k·dt, k = 0 … n-1
    m, b = p["decimation"], p["batch_samples"]
    batches = -(-n // b)
    outputs = len(range(m // 2, n, m))
    return {
        "/mass_state_batch": batches,
        "/clock": batches,
        "/mass_state": outputs,
        "/imu_truth": outputs,
        "/imu": n // m,
    }


def _recorded(path: Path) -> tuple[Counter[str], dict[str, int]]:
    """Messages per topic in the file and the distinct log times per topic (mcap reader)."""
    counts: Counter[str] = Counter()
    stamps: dict[str, set[int]] = {}
    with path.open("rb") as f:
        for _schema, channel, msg in make_reader(f, validate_crcs=True).iter_messages():
            counts[channel.topic] += 1
            stamps.setdefault(channel.topic, set()).add(msg.log_time)
    return counts, {t: len(s) for t, s in stamps.items()}


def _children(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the processes whose parent is ``pid``."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
                out.append((int(entry), cmd))
        except (OSError, ValueError, IndexError):
            continue
    return out


def _run(tmp_path: Path, *, stall: float = 0.0) -> tuple[dict[str, Any], Path, dict[str, Any]]:
    params_file, params = _params(tmp_path)
    out = tmp_path / "run.mcap"
    cmd = [
        *VIBROGYRO, "run", "--mode", "forced", "--duration", str(DURATION),
        "--params-file", str(params_file), "--out", str(out), "--json", "--timeout", "240",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stalled = False
    try:
        if stall > 0.0:
            # the recorder is one of the runner's children: stopped once it has written
            # chunks (the run is under way), for `stall` seconds, then resumed
            deadline = time.monotonic() + 200.0
            while proc.poll() is None and time.monotonic() < deadline and not stalled:
                rec = [p for p, c in _children(proc.pid) if "recorder_node" in c]
                if rec and out.exists() and out.stat().st_size > 200_000:
                    os.kill(rec[0], signal.SIGSTOP)
                    try:
                        with pytest.raises(subprocess.TimeoutExpired):
                            proc.wait(timeout=stall)
                    finally:
                        os.kill(rec[0], signal.SIGCONT)
                    stalled = True
                else:
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        proc.wait(timeout=0.02)
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr[-3000:]
    assert stalled or stall == 0.0, "the recorder was never stalled"
    return json.loads(stdout), out, params


def _check_every_message(summary: dict[str, Any], out: Path, params: dict[str, Any]) -> None:
    expected = _expected(params)
    counts, distinct = _recorded(out)
    assert {t: counts[t] for t in expected} == expected
    # each message once: as many distinct stamps as messages on the stamped topics
    for topic in ("/mass_state", "/imu_truth", "/imu", "/mass_state_batch"):
        assert distinct[topic] == counts[topic], topic
    assert summary["samples"] == summary["samples_expected"]
    assert summary["dropped_batches"] == 0
    # the run's own check agrees: the file's summary counts every topic, nothing missing
    assert summary["recording_missing"] == {}
    assert {t: summary["recorded"][t] for t in expected} == expected


def test_fast_unpaced_run_records_every_message(tmp_path: Path) -> None:
    summary, out, params = _run(tmp_path)
    _check_every_message(summary, out, params)
    # how fast the outputs came (printed with -s; the figure depends on the machine)
    n = sum(_expected(params)[t] for t in ("/mass_state", "/imu_truth", "/imu"))
    print(f"decimated outputs: {n} in {summary['wall_time']:.2f} s: "
          f"{n / summary['wall_time']:.0f} messages/s")  # fmt: skip


def test_a_stalled_recorder_stalls_the_run_and_loses_nothing(tmp_path: Path) -> None:
    summary, out, params = _run(tmp_path, stall=STALL_S)
    _check_every_message(summary, out, params)
    # back-pressure: the simulation waited for the stopped recorder (without it the
    # estimator reaches the end within the stall and the recorder's queues overflow)
    assert summary["wall_time"] > STALL_S
