"""A campaign on a real Dask cluster survives a killed worker: every row once, as on one.

A ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1 (no dashboard), a small
campaign of noisy consumer-MEMS runs in chunks; one worker is killed (SIGKILL) while it holds
a task. Every run must have exactly one row, and the rows must be those of a one-worker
LocalCluster run of the same spec. A rerun into a directory missing some rows computes
those only, and gives the same rows again.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import psutil
import pytest
import yaml

from vibrogyro_ros.campaign import results
from vibrogyro_ros.campaign.engine import run_campaign
from vibrogyro_ros.campaign.job import TIMING_COLUMNS
from vibrogyro_ros.campaign.spec import parse_spec
from vibrogyro_ros.cli.main import main

SPEC = {
    "mode": "forced",
    "base": "consumer_mems",
    "duration": 0.25,
    "devices": 10,
    "seed": 11,
    "chunk": 0.05,
    "settle": 0.0,
    "vary": {
        "mass": {"dist": "normal", "rel_std": 0.1},
        "eps": {"dist": "normal", "rel_std": 0.05, "target": "sim"},
    },
}


def _dask(*args: str, log: Path) -> subprocess.Popen[bytes]:
    exe = Path(sys.executable).with_name("dask")
    return subprocess.Popen(
        [str(exe), *args],
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def _wait(pred: Any, what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.05)


def _rows(d: Path) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in results.read_rows(d)]


def _diff(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    """Where two row lists differ: ``(run, column, one, other)``."""
    if [r["run"] for r in a] != [r["run"] for r in b]:
        return [("runs", [r["run"] for r in a], [r["run"] for r in b])]
    return [
        (x["run"], k, x.get(k), y.get(k))
        for x, y in zip(a, b, strict=True)
        for k in sorted(set(x) | set(y))
        if x.get(k) != y.get(k)
    ]


def test_a_killed_worker_loses_and_duplicates_no_row(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from dask.distributed import Client

    spec = parse_spec(SPEC)
    sched_file = tmp_path / "scheduler.json"
    procs: dict[str, subprocess.Popen[bytes]] = {}
    procs["scheduler"] = _dask(
        "scheduler",
        "--host",
        "127.0.0.1",
        "--port",
        "0",
        "--no-dashboard",
        "--dashboard-address",
        "127.0.0.1:0",  # (its HTTP server stays up without the dashboard: on loopback too)
        "--scheduler-file",
        str(sched_file),
        log=tmp_path / "scheduler.log",
    )
    try:
        _wait(lambda: sched_file.exists() and sched_file.stat().st_size > 0, "the scheduler")
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for name in ("wa", "wb"):
            procs[name] = _dask(
                "worker",
                address,
                "--name",
                name,
                "--nworkers",
                "1",
                "--nthreads",
                "1",
                "--host",
                "127.0.0.1",
                "--no-dashboard",
                "--dashboard-address",
                "127.0.0.1:0",
                "--no-nanny",
                log=tmp_path / f"{name}.log",
            )
        client = Client(address, timeout="30s")
        try:
            _wait(lambda: len(client.scheduler_info(n_workers=-1)["workers"]) == 2, "2 workers")
            for name, p in procs.items():
                ports = [
                    c.laddr
                    for c in psutil.Process(p.pid).net_connections(kind="inet")
                    if c.status == psutil.CONN_LISTEN
                ]
                assert ports and all(a.ip == "127.0.0.1" for a in ports), (name, ports)
            by_name = {
                w["name"]: a for a, w in client.scheduler_info(n_workers=-1)["workers"].items()
            }
            killed: list[str] = []

            def kill_one(row: dict[str, Any]) -> None:
                if killed:
                    return
                busy = client.processing()
                for name in ("wa", "wb"):
                    if busy.get(by_name[name]):
                        os.kill(procs[name].pid, signal.SIGKILL)
                        killed.append(name)
                        return

            a = tmp_path / "two"
            res = run_campaign(spec, a, client=client, progress=None, on_row=kill_one)
            assert killed, "no worker was busy when the first row came"
            procs[killed[0]].wait(timeout=10)
            assert res.computed == spec.runs and res.failed == 0
            rows = _rows(a)
            assert sorted(r["run"] for r in rows) == list(range(spec.runs))
            assert all(r["status"] == "ok" and r["arw"] is not None for r in rows)

            # the same spec on one LocalCluster worker: the same rows
            b = tmp_path / "one"
            run_campaign(spec, b, workers=1, progress=None)
            assert _diff(_rows(b), rows) == []

            # resumable: drop the odd runs' rows, the rerun computes those only
            kept = [r for r in results.read_rows(b) if r["run"] % 2 == 0]
            for p in (b / "rows").glob("part-*.parquet"):
                p.unlink()
            results.write_rows(b, kept)
            # (through the command line's --scheduler, on the surviving worker)
            spec_file = tmp_path / "spec.yaml"
            spec_file.write_text(yaml.safe_dump(SPEC))
            code = main(
                ["sweep", str(spec_file), "--out", str(b), "--scheduler", address, "--json"]
            )
            assert code == 0
            again = json.loads(capsys.readouterr().out)
            assert again["workers"] == 1
            assert again["already_done"] == len(kept)
            assert again["computed"] == spec.runs - len(kept)
            assert _diff(_rows(b), rows) == []
        finally:
            client.close()
    finally:
        for p in procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
