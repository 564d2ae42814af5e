"""A campaign's output directory: its spec stamp and its rows in Parquet.

Layout of ``DIR``:

* ``campaign.json`` — the spec (as parsed from its file), its digest and its run count;
  a rerun with another spec into the same ``DIR`` is refused, naming the field ``out``;
* ``rows/part-*.parquet`` — the rows, one per run, written by the campaign's client only
  (never by a worker), each part to a temporary name and renamed when complete, so a
  killed campaign leaves whole parts only and a rerun computes just the missing runs;
* ``mcap/run-NNNNNN.mcap`` — the full records of the runs chosen with ``keep.mcap``.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from vibrogyro_ros.campaign.spec import CampaignSpec

STAMP = "campaign.json"
ROWS = "rows"
MCAP = "mcap"


def prepare(out: str | os.PathLike[str], spec: CampaignSpec) -> Path:
    """Create (or reopen) ``out`` for ``spec``; ValueError if it holds another campaign."""
    d = Path(out)
    stamp = d / STAMP
    want = {"digest": spec.digest(), "runs": spec.runs, "spec": spec.source}
    if stamp.exists():
        try:
            have = json.loads(stamp.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise ValueError(f"out: {stamp} is not a campaign stamp") from None
        if have.get("digest") != want["digest"]:
            raise ValueError(
                f"out: {d} holds another campaign (spec digest {have.get('digest')}, this "
                f"spec's {want['digest']}): choose another --out"
            )
        return d
    if d.exists() and any(d.iterdir()):
        raise ValueError(f"out: {d} exists and is not a campaign directory")
    (d / ROWS).mkdir(parents=True, exist_ok=True)
    tmp = d / f".{STAMP}.partial"
    tmp.write_text(json.dumps(want, indent=2, sort_keys=True, default=str), encoding="utf-8")
    os.replace(tmp, stamp)
    return d


def write_rows(out: str | os.PathLike[str], rows: Iterable[dict[str, Any]]) -> Path | None:
    """Write rows as one new Parquet part (atomically); None when there are none."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = sorted(rows, key=lambda r: int(r["run"]))
    if not rows:
        return None
    d = Path(out) / ROWS
    d.mkdir(parents=True, exist_ok=True)
    name = f"part-{int(rows[0]['run']):07d}-{len(rows):05d}-{uuid.uuid4().hex[:8]}.parquet"
    tmp = d / f".{name}.partial"
    # every column of every row: from_pylist would take the first row's keys only (an
    # invalid run's row has few), dropping the others' figures
    columns = list(dict.fromkeys(k for r in rows for k in r))
    pq.write_table(pa.Table.from_pylist([{k: r.get(k) for k in columns} for r in rows]), tmp)
    os.replace(tmp, d / name)
    return d / name


def read_table(out: str | os.PathLike[str]) -> Any:
    """All rows (a ``pyarrow.Table``, sorted by run; None without any part)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = sorted((Path(out) / ROWS).glob("part-*.parquet"))
    if not parts:
        return None
    tables = [pq.read_table(p) for p in parts]
    table = pa.concat_tables(tables, promote_options="permissive")
    return table.sort_by("run")


def read_rows(out: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """All rows as dicts, sorted by run (a run written twice would appear twice)."""
    table = read_table(out)
    return [] if table is None else list(table.to_pylist())


def done_runs(out: str | os.PathLike[str]) -> set[int]:
    """Run indices that already have a row."""
    import pyarrow.parquet as pq

    done: set[int] = set()
    for p in (Path(out) / ROWS).glob("part-*.parquet"):
        done.update(int(r) for r in pq.read_table(p, columns=["run"]).column("run").to_pylist())
    return done


def mcap_path(out: str | os.PathLike[str], run: int) -> Path:
    """Where run ``run``'s full record goes."""
    return Path(out) / MCAP / f"run-{run:06d}.mcap"


def load_stamp(out: str | os.PathLike[str]) -> dict[str, Any]:
    """``campaign.json`` of a campaign directory (ValueError naming ``out`` if none)."""
    p = Path(out) / STAMP
    try:
        data: dict[str, Any] = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"out: {out} is not a campaign directory (no {STAMP})") from None
    return data
