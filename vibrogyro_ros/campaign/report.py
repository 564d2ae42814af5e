"""A campaign's summary: tables of the spread over runs, and PNG plots.

:func:`summarize` reads a campaign directory's rows (:mod:`.results`) into a JSON-ready
summary: the runs done, failed and refused, and for each figure (rate error, ARW, bias
instability, rate random walk, the theoretical ARW, identification errors) its count,
mean, standard deviation and 5/50/95 % percentiles over the runs, per grid point too when
the spec has a grid. :func:`write_plots` draws the histograms of ARW and bias instability
over the devices, the band of the Allan curves (5-95 % and median at each τ) and, in
identify mode, the identification error against each varied quantity.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from vibrogyro_ros.campaign import results

#: Figures summarized, with their customary unit: (column, label, factor to that unit).
_DEG = 180.0 / math.pi
FIGURES: tuple[tuple[str, str, float], ...] = (
    ("rate_error_rms", "rate error RMS (deg/h)", _DEG * 3600.0),
    ("arw", "ARW (deg/sqrt(h))", _DEG * 60.0),
    ("bias_instability", "bias instability (deg/h)", _DEG * 3600.0),
    ("rrw", "rate random walk (deg/h/sqrt(h))", _DEG * 3600.0 * 60.0),
    ("limit_total_arw", "thermal + Cramer-Rao ARW (deg/sqrt(h))", _DEG * 60.0),
    ("arw_ratio", "measured / theoretical ARW", 1.0),
    ("id_h_error", "identification error of h", 1.0),
    ("id_omega_n_sq_error", "identification error of omega_n^2", 1.0),
    ("id_k_xy_error", "identification error of k_xy", 1.0),
)


def _values(rows: list[dict[str, Any]], column: str) -> np.ndarray[Any, np.dtype[np.float64]]:
    v = [r.get(column) for r in rows if r.get("status") == "ok"]
    return np.asarray(
        [x for x in v if isinstance(x, int | float) and math.isfinite(x)], dtype=float
    )


def spread(x: np.ndarray[Any, np.dtype[np.float64]]) -> dict[str, Any]:
    """Count, mean, std and 5/50/95 % percentiles of ``x`` (None values without data)."""
    if x.size == 0:
        return {"n": 0, "mean": None, "std": None, "p5": None, "p50": None, "p95": None}
    p5, p50, p95 = np.percentile(x, [5, 50, 95])
    return {
        "n": int(x.size),
        "mean": float(np.mean(x)),
        "std": float(np.std(x, ddof=1)) if x.size > 1 else 0.0,
        "p5": float(p5),
        "p50": float(p50),
        "p95": float(p95),
    }


def summarize(out: str | os.PathLike[str]) -> dict[str, Any]:
    """The summary of the campaign in ``out`` (ValueError naming ``out`` if none)."""
    stamp = results.load_stamp(out)
    rows = results.read_rows(out)
    status = [r.get("status") for r in rows]
    figures = {}
    for col, label, factor in FIGURES:
        s = spread(_values(rows, col) * factor)
        if s["n"]:
            figures[col] = {"label": label, **s}
    out_d: dict[str, Any] = {
        "dir": str(out),
        "runs": stamp.get("runs"),
        "rows": len(rows),
        "ok": status.count("ok"),
        "failed": status.count("failed"),
        "invalid": status.count("invalid"),
        "mode": stamp.get("spec", {}).get("mode"),
        "figures": figures,
        # identify mode: how often identification found its solution, by status
        "identification_status": {
            k: v
            for k, v in sorted(
                Counter(r.get("id_status") for r in rows if r.get("status") == "ok").items(),
                key=lambda kv: str(kv[0]),
            )
            if k is not None
        },
        "errors": sorted({str(r.get("error")) for r in rows if r.get("error")})[:10],
    }
    points = sorted({int(r["grid_point"]) for r in rows})
    if len(points) > 1:
        grid_cols = [
            k for k, v in (stamp.get("spec", {}).get("vary") or {}).items() if "grid" in (v or {})
        ]
        per = []
        for g in points:
            sub = [r for r in rows if int(r["grid_point"]) == g]
            entry: dict[str, Any] = {"grid_point": g}
            entry.update({c: sub[0].get(f"p_{c}") for c in grid_cols})
            for col, _, factor in FIGURES[:3]:
                entry[col] = spread(_values(sub, col) * factor)["p50"]
            per.append(entry)
        out_d["per_grid_point"] = per
    return out_d


def format_summary(s: dict[str, Any]) -> str:
    """The summary as text tables."""
    lines = [
        f"campaign {s['dir']}: mode {s['mode']}, {s['rows']} of {s['runs']} runs "
        f"({s['ok']} ok, {s['failed']} failed, {s['invalid']} invalid)",
        f"  {'figure':42s} {'n':>5s} {'mean':>11s} {'std':>11s} {'p5':>11s} {'p50':>11s} "
        f"{'p95':>11s}",
    ]
    for f in s["figures"].values():
        lines.append(
            f"  {f['label']:42s} {f['n']:5d} {f['mean']:11.4g} {f['std']:11.4g} {f['p5']:11.4g} "
            f"{f['p50']:11.4g} {f['p95']:11.4g}"
        )
    for e in s.get("per_grid_point", []):
        vals = ", ".join(
            f"{k} {v:.6g}" for k, v in e.items() if v is not None and k != "grid_point"
        )
        lines.append(f"  grid point {e['grid_point']}: medians {vals}")
    if s["identification_status"]:
        counts = ", ".join(f"{k} {v}" for k, v in s["identification_status"].items())
        lines.append(f"  identification: {counts}")
    for e in s["errors"]:
        lines.append(f"  error: {e}")
    return "\n".join(lines)


def _allan_band(rows: list[dict[str, Any]]) -> tuple[Any, Any] | None:
    """τ and the stacked curves of the runs on the most common τ grid (None if none)."""
    curves = [
        (tuple(r["allan_tau"]), r["allan_adev"])
        for r in rows
        if r.get("status") == "ok" and r.get("allan_tau")
    ]
    if not curves:
        return None
    lengths = [len(t) for t, _ in curves]
    n = max(set(lengths), key=lengths.count)
    use = [(t, a) for t, a in curves if len(t) == n]
    tau = np.asarray(use[0][0])
    return tau, np.asarray([a for _, a in use], dtype=float)


def write_plots(
    out: str | os.PathLike[str], plot_dir: str | os.PathLike[str] | None = None
) -> list[Path]:
    """Write the PNG plots into ``plot_dir`` (default ``out/report``); their paths."""
    # matplotlib is the optional "plots" extra: imported only when plots are asked for
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = results.read_rows(out)
    d = Path(plot_dir) if plot_dir is not None else Path(out) / "report"
    d.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        tmp = d / f".{name}.partial.png"
        fig.savefig(tmp, dpi=110)
        plt.close(fig)
        os.replace(tmp, d / name)
        written.append(d / name)

    hist = [(c, label, f) for c, label, f in FIGURES if c in ("arw", "bias_instability")]
    data = [(label, _values(rows, c) * f) for c, label, f in hist]
    if any(x.size for _, x in data):
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for ax, (label, x) in zip(axes, data, strict=True):
            if x.size:
                ax.hist(x, bins=max(5, min(30, x.size // 3)), color="tab:blue", alpha=0.8)
                ax.axvline(float(np.median(x)), color="k", ls="--", lw=1, label="median")
                ax.legend()
            ax.set(
                xlabel=label, ylabel="devices", title=f"{label.split(' (')[0]} over {x.size} runs"
            )
        save(fig, "histograms.png")
    band = _allan_band(rows)
    if band is not None:
        tau, adev = band
        fig, ax = plt.subplots(figsize=(6, 5))
        lo, med, hi = np.percentile(adev, [5, 50, 95], axis=0)
        ax.fill_between(tau, lo, hi, alpha=0.3, label="5-95 % of runs")
        ax.loglog(tau, med, "o-", ms=3, label="median")
        ax.loglog(tau, adev.min(axis=0), ":", lw=0.8, color="gray", label="min / max")
        ax.loglog(tau, adev.max(axis=0), ":", lw=0.8, color="gray")
        lim = _values(rows, "limit_total_arw")
        if lim.size:
            n = float(np.median(lim))
            ax.loglog(
                tau, n / np.sqrt(tau), "--", color="k", lw=1, label="median theoretical N/sqrt(tau)"
            )
        ax.set(
            xlabel="tau (s)",
            ylabel="sigma(tau) (rad/s)",
            title=f"Allan deviation band, {adev.shape[0]} runs",
        )
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, "allan_band.png")
    id_err = _values(rows, "id_h_error")
    varied = sorted({k[2:] for r in rows for k in r if k.startswith("p_")})
    if id_err.size and varied:
        fig, axes = plt.subplots(1, len(varied), figsize=(5 * len(varied), 4), squeeze=False)
        ok = [r for r in rows if r.get("status") == "ok" and r.get("id_h_error") is not None]
        for ax, name in zip(axes[0], varied, strict=True):
            px = [r[f"p_{name}"] for r in ok]
            for col in ("id_h_error", "id_omega_n_sq_error", "id_k_xy_error"):
                ax.semilogy(px, [abs(r[col]) for r in ok], "o", ms=3, label=col[3:-6])
            ax.set(
                xlabel=name,
                ylabel="|identification error|",
                title=f"Identification error vs {name}",
            )
            ax.legend(fontsize=8)
        save(fig, "identification.png")
    return written
