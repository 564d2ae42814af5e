"""The campaign engine on Dask (``dask.distributed``): runs as chains of chunk tasks.

Each missing run becomes a chain of tasks ``chunk 0 → chunk 1 → … → finish``
(:func:`~vibrogyro_ros.campaign.job.run_chunk`, :func:`~vibrogyro_ros.campaign.job.finish_task`):
a task simulates ``spec.chunk`` seconds and hands the run's state on, so a long record is
many tasks of a few seconds and the scheduler balances them. A worker that dies mid-task
loses its tasks and the results it held; the scheduler runs them again from their inputs
(Dask's own retry, up to ``distributed.scheduler.allowed-failures``). Only this client
writes rows, once per run as each run's ``finish`` result arrives (:mod:`.results`), so no
row is written twice or lost, and a rerun computes only the runs without a row.

The cluster is a ``LocalCluster`` by default (worker processes, one thread each, one per
core, everything on 127.0.0.1: the dashboard too, when bokeh is installed) or the
scheduler at ``--scheduler tcp://HOST:PORT``. At
most ``IN_FLIGHT_PER_WORKER`` runs per worker are in the scheduler at once, so that a
campaign of a million runs is not a million task graphs in memory.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, TextIO

from vibrogyro_ros.campaign import job, results
from vibrogyro_ros.campaign.plan import InvalidRun, Planner, RunSetup
from vibrogyro_ros.campaign.spec import CampaignSpec

#: Runs submitted per worker ahead of their results.
IN_FLIGHT_PER_WORKER = 4
#: Rows written together in one Parquet part, at most; a part is also written every
#: FLUSH_S seconds, so an interrupted campaign loses little.
FLUSH_ROWS = 256
FLUSH_S = 5.0


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did."""

    runs: int
    already_done: int
    computed: int = 0
    failed: int = 0
    invalid: int = 0
    workers: int = 0
    wall_time: float = 0.0
    compute_time: float = 0.0
    cpu_time: float = 0.0
    tasks: int = 0
    mcap: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """JSON form."""
        return dict(self.__dict__)


class Progress:
    """A one-line progress bar on a text stream (runs done, rate, time left)."""

    def __init__(self, total: int, stream: TextIO | None, done: int = 0) -> None:
        self.total, self.done, self.stream = total, done, stream
        self.t0 = time.monotonic()
        self._first = done
        # not a terminal (a log file): one line per tenth instead of a redrawn bar
        self._tty = stream is not None and stream.isatty()
        self._tenth = 10 * done // max(total, 1)

    def update(self, n: int = 1) -> None:
        """Count ``n`` more runs done and redraw."""
        self.done += n
        if self.stream is None:
            return
        width = 30
        frac = self.done / max(self.total, 1)
        bar = "#" * round(width * frac) + "." * (width - round(width * frac))
        el = time.monotonic() - self.t0
        new = self.done - self._first
        left = (self.total - self.done) * el / new if new else math.nan
        eta = f"{left:.0f} s left" if math.isfinite(left) else ""
        text = f"[{bar}] {self.done}/{self.total} runs, {el:.0f} s {eta}"
        if self._tty:
            self.stream.write(f"\r{text}   ")
        elif 10 * self.done // max(self.total, 1) > self._tenth or self.done == self.total:
            self._tenth = 10 * self.done // max(self.total, 1)
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the line."""
        if self._tty and self.stream is not None:
            self.stream.write("\n")
            self.stream.flush()


def open_client(*, scheduler: str | None, workers: int | None) -> tuple[Any, Any]:
    """``(client, cluster)``: the scheduler's client, or a LocalCluster's.

    ``cluster`` is None for an existing scheduler.
    """
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        return Client(scheduler, timeout="30s"), None
    n = workers or len(os.sched_getaffinity(0))
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        # the scheduler's HTTP server (the dashboard, with bokeh) on loopback only
        dashboard_address="127.0.0.1:0",
        silence_logs=40,
    )
    return Client(cluster), cluster


def dashboard_link(client: Any) -> str | None:
    """The dashboard's address, when the scheduler serves one (bokeh installed)."""
    import importlib.util

    if importlib.util.find_spec("bokeh") is None:
        return None
    link = getattr(client, "dashboard_link", None)
    return str(link) if link else None


def _warm() -> bool:
    """Import the job's modules on a worker (run once on each before the clock starts)."""
    import vibrogyro_ros.campaign.job  # noqa: F401

    return True


def _chain(client: Any, setup: RunSetup, tag: str) -> Any:
    """Submit one run's chunk tasks and its finish; the finish's future."""
    prio = -setup.index  # earlier runs first: rows come in about in order
    key = f"{tag}-run{setup.index}"
    fut = client.submit(job.run_chunk, setup, 0, key=f"{key}-chunk0", priority=prio)
    for k in range(1, setup.chunks):
        fut = client.submit(job.run_chunk, fut, k, key=f"{key}-chunk{k}", priority=prio)
    return client.submit(job.finish_task, fut, key=f"{key}-finish", priority=prio)


def _setups(planner: Planner, todo: list[int]) -> Iterator[RunSetup | InvalidRun]:
    for i in todo:
        yield planner.setup(i)


def run_campaign(
    spec: CampaignSpec,
    out: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    client: Any = None,
    progress: TextIO | None = sys.stderr,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> CampaignResult:
    """Compute every run of ``spec`` without a row in ``out`` and write their rows.

    ``client`` (a ``distributed.Client``) takes the place of ``scheduler`` / ``workers``;
    ``on_row`` is called with each row as it is written (the tests watch the campaign).
    """
    from dask.distributed import as_completed

    d = results.prepare(out, spec)
    done = results.done_runs(d)
    todo = [i for i in range(spec.runs) if i not in done]
    res = CampaignResult(runs=spec.runs, already_done=len(done))
    bar = Progress(spec.runs, progress, done=len(done))
    if not todo:
        bar.close()
        return res
    planner = Planner(spec)
    own = client is None
    cluster = None
    if own:
        client, cluster = open_client(scheduler=scheduler, workers=workers)
    pending: list[dict[str, Any]] = []
    last_flush = time.monotonic()

    def flush() -> None:
        nonlocal last_flush
        results.write_rows(d, pending)
        pending.clear()
        last_flush = time.monotonic()

    def take(row: dict[str, Any]) -> None:
        pending.append(row)
        res.computed += 1
        res.failed += row.get("status") == "failed"
        res.invalid += row.get("status") == "invalid"
        res.compute_time += float(row.get("compute_time") or 0.0)
        res.cpu_time += float(row.get("cpu_time") or 0.0)
        bar.update()
        if on_row is not None:
            on_row(row)
        if len(pending) >= FLUSH_ROWS or time.monotonic() - last_flush >= FLUSH_S:
            flush()

    t0 = time.monotonic()
    try:
        # every worker imports numpy, scipy and the cores once, before the clock starts
        # (a worker that dies meanwhile is the scheduler's to replace)
        with contextlib.suppress(Exception):
            client.run(_warm)
        link = dashboard_link(client)
        if link and progress is not None:
            progress.write(f"dashboard: {link}\n")
        t0 = time.monotonic()
        res.workers = len(client.scheduler_info(n_workers=-1)["workers"])
        tag = f"vg-{spec.digest()}"
        window = max(1, IN_FLIGHT_PER_WORKER * max(res.workers, 1))
        source = _setups(planner, todo)
        futures = as_completed()

        def submit_next() -> bool:
            for s in source:
                if isinstance(s, InvalidRun):
                    take(job.invalid_row(s))
                    continue
                res.tasks += s.chunks + 1
                futures.add(_chain(client, s, tag))
                return True
            return False

        for _ in range(window):
            if not submit_next():
                break
        for fut in futures:
            row = fut.result()
            fut.release()
            take(row)
            submit_next()
    finally:
        res.wall_time = time.monotonic() - t0
        flush()
        bar.close()
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    return res
