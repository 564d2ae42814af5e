"""Offline analysis of a recording: estimates (``imu``) against the truth (``imu_truth``).

:func:`analyze_file` makes one streaming pass over an MCAP recording
(:class:`~vibrogyro_ros.mcap_io.reader.McapStream`) and returns an :class:`Analysis`:

* rate and angle error (estimate − truth, the truth linearly interpolated at the
  estimate's stamp, angles compared modulo 2π) after the settling time: RMS, max |·|, mean,
  by :mod:`vibrogyro_ros.core.error_stats` (the computation ``vibrogyro run`` reports);
* the overlapping Allan deviation of the rate error with the IEEE 952 noise terms
  (:mod:`vibrogyro_ros.core.allan`);
* for a recorded forced-mode run with known noise parameters (open loop, mode matched, ideal
  suspension), its theoretical limits beside the measured terms: thermal and Cramér–Rao ARW
  at the run's mean true rate, the measured/theoretical Allan ratio and the ARW ratio
  (:func:`vibrogyro_ros.core.limits.compare_with_limits`, as ``vibrogyro noise`` reports them);
* the last identification result against the true stiffness from the recording's
  ``vibrogyro`` metadata record;
* in the closed-loop modes, the loop states (``loop_state``): lock, amplitude error,
  forces and PLL frequency (:mod:`vibrogyro_ros.core.closed_loop_stats`);
* bounded series for the plots of :func:`write_plots`.

Memory does not grow with the file: the error series kept for the Allan deviation is
halved by averaging adjacent pairs whenever it exceeds ``max_points`` (the base cluster
time doubles; the curve at τ ≥ the new τ0 is still the overlapping estimate, on fewer
overlaps), the plot series (``plot_points``) likewise, the trajectory keeps its last
samples; error statistics are exact running sums.
The JSON keys are documented in ``docs/mcap.md``.
"""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vibrogyro_ros import batch_codec, loop_codec
from vibrogyro_ros import contract as ct
from vibrogyro_ros.core import limits as lim
from vibrogyro_ros.core.allan import AllanResult, NoiseTerms, noise_terms, overlapping_adev
from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.closed_loop_stats import LoopStats, loop_stats_for
from vibrogyro_ros.core.config import sim_config_from_parameters
from vibrogyro_ros.core.error_stats import ErrorTotals, Pairs, Reading, TruthPairer, reading
from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.reader import McapError, McapStream, Message, read_statistics
from vibrogyro_ros.mcap_io.runconfig import node_parameters, read_config, true_stiffness
from vibrogyro_ros.mcap_io.writer import CONFIG_METADATA_NAME

#: Identification keys of the topic contract.
ID_KEYS = ("a", "b", "phi", "h", "omega_n_sq", "k_xy", "k_xx", "k_yy")
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, kw_only=True)
class AnalysisOptions:
    """What :func:`analyze_file` reads and how.

    Parameters
    ----------
    settle
        Seconds after the first truth sample excluded from the error statistics and the
        Allan deviation; ``None``: the recorded run's settling time (:func:`default_settle`).
    max_points
        Cap of the rate-error series kept for the Allan deviation (memory bound).
    plot_points
        Cap of the series kept for the time plots.
    trajectory_points
        Last mass positions kept for the x–y plot.
    """

    settle: float | None = None
    max_points: int = 1 << 18
    plot_points: int = 20_000
    trajectory_points: int = 20_000

    def __post_init__(self) -> None:
        if self.settle is not None and not (math.isfinite(self.settle) and self.settle >= 0):
            raise ValueError(f"settle: must be finite and >= 0, got {self.settle!r}")
        if self.max_points < 16:
            raise ValueError(f"max_points: must be >= 16, got {self.max_points!r}")
        if self.plot_points < 16:
            raise ValueError(f"plot_points: must be >= 16, got {self.plot_points!r}")
        if self.trajectory_points < 1:
            raise ValueError(f"trajectory_points: must be >= 1, got {self.trajectory_points!r}")


class BoundedSeries:
    """Append-only columns whose length stays ≤ ``cap`` by averaging adjacent pairs."""

    def __init__(self, ncols: int, cap: int) -> None:
        self.cap = cap
        self.factor = 1  # how many raw samples each kept row averages
        self._rows: list[FloatArray] = []
        self._n = 0
        self._pending = np.empty((0, ncols))
        self.ncols = ncols

    def extend(self, rows: FloatArray) -> None:
        """Append raw rows ``(k, ncols)``."""
        if rows.size == 0:
            return
        rows = np.concatenate([self._pending, rows]) if self._pending.size else rows
        usable = rows.shape[0] - rows.shape[0] % self.factor
        self._pending = rows[usable:].copy()
        if usable:
            r = rows[:usable].reshape(-1, self.factor, self.ncols).mean(axis=1)
            self._rows.append(r)
            self._n += r.shape[0]
        while self._n > self.cap:
            self._halve()

    def _halve(self) -> None:
        a = self.array()
        keep = a.shape[0] - a.shape[0] % 2
        halved = a[:keep].reshape(-1, 2, self.ncols).mean(axis=1)
        # an odd last row goes back to pending at the new factor (it averages factor raws)
        if a.shape[0] % 2:
            self._pending = np.concatenate([np.repeat(a[-1:], self.factor, axis=0), self._pending])
        self.factor *= 2
        self._rows = [halved]
        self._n = halved.shape[0]

    def array(self) -> FloatArray:
        """Kept rows ``(n, ncols)``."""
        if not self._rows:
            return np.empty((0, self.ncols))
        if len(self._rows) > 1:
            self._rows = [np.concatenate(self._rows)]
        return self._rows[0]


def _imu_reading(raw: bytes) -> Reading:
    """``(t, Ωz, yaw)`` of a recorded Imu (:func:`~vibrogyro_ros.core.error_stats.reading`)."""
    t, rate, yaw, qcov0, wcov0 = cdr.imu_numbers(raw)
    return reading(t, rate, yaw, rate_cov0=wcov0, yaw_cov0=qcov0)


@dataclass
class Series:
    """Bounded series kept for the plots."""

    paired: BoundedSeries  # t, est_rate, true_rate, est_yaw, true_yaw, rate_err, angle_err
    allan_input: BoundedSeries  # rate error after settling
    trajectory: deque[tuple[float, float]]
    raw_states: deque[bytes] = field(default_factory=lambda: deque(maxlen=1))
    ellipses: list[dict[str, float]] = field(default_factory=list)


@dataclass
class Analysis:
    """Result of :func:`analyze_file`: the JSON summary and the plot series."""

    summary: dict[str, Any]
    series: Series


#: The contract topics the analysis reads, with the type each must have.
_READ = (
    ct.IMU, ct.IMU_TRUTH, ct.IDENTIFICATION, ct.MASS_STATE, ct.MASS_STATE_BATCH, ct.LOOP_STATE
)  # fmt: skip


def _match(topic: str, name: str) -> bool:
    return topic == name or topic.endswith("/" + name)


def _identification_summary(
    last: dict[str, float] | None, cfg: dict[str, Any]
) -> dict[str, Any] | None:
    if last is None:
        return None
    true = true_stiffness(cfg)
    out: dict[str, Any] = {"estimated": last, "true": None, "error": None}
    if true is not None:
        t = dict(true)
        t["h"] = 0.5 * (true["k_xx"] - true["k_yy"])
        t["omega_n_sq"] = 0.5 * (true["k_xx"] + true["k_yy"])
        out["true"] = t
        out["error"] = {k: last[k] - t[k] for k in t if k in last and math.isfinite(last[k])}
    return out


def _decode(m: Message, fn: Callable[[bytes], Any]) -> Any:
    try:
        return fn(m.data)
    except cdr.CdrError as exc:
        raise McapError(
            f"message at log time {m.log_time} ns on {m.channel.topic} does not decode: {exc}"
        ) from None


def _check_type(m: Message, want: str) -> None:
    got = m.schema.name if m.schema else ""
    if got != want:
        raise McapError(f"topic {m.channel.topic} has type {got!r}, expected {want!r}")


def analyze_file(
    path: str | os.PathLike[str],
    *,
    options: AnalysisOptions | None = None,
    progress: Callable[[float], None] | None = None,
) -> Analysis:
    """Stream ``path`` once and compute the comparison (see the module docstring).

    Raises
    ------
    McapError
        For an unreadable, truncated, non-ros2 file or one without the needed topics.
    """
    opts = options or AnalysisOptions()
    pairer = TruthPairer()
    series = Series(
        paired=BoundedSeries(7, opts.plot_points),
        allan_input=BoundedSeries(2, opts.max_points),
        trajectory=deque(maxlen=opts.trajectory_points),
        raw_states=deque(maxlen=opts.trajectory_points),
    )
    totals = ErrorTotals()
    counts = {"imu": 0, "imu_truth": 0, "identification": 0, "mass_state": 0}
    last_id: dict[str, float] | None = None
    loop: LoopStats | None = None  # closed-loop modes: the loop states
    settle: float | None = opts.settle
    span: tuple[float, float] | None = None
    with McapStream(path) as stream:
        span = _time_span(path)

        def consume(pairs: Pairs | None) -> None:
            nonlocal settle
            if pairs is None:
                return
            if settle is None:
                # decided at the first pair: the metadata record precedes every message
                settle = default_settle(read_config(stream.metadata, path))
            rows = pairs.rows
            rate_err, angle_err = pairs.rate_error, pairs.angle_error
            # the plotted estimate angle is continuous (truth + wrapped error), so that
            # pair-averaging the plot series never mixes values across a ±π wrap
            full = np.column_stack(
                [rows[:, :3], rows[:, 4] + angle_err, rows[:, 4:], rate_err, angle_err]
            )
            series.paired.extend(full)
            assert pairer.first_t is not None and settle is not None
            after = totals.add(pairs, from_t=pairer.first_t + settle)
            ok = after & np.isfinite(rate_err)
            series.allan_input.extend(np.column_stack([rows[ok, 0], rate_err[ok]]))

        topics_seen: set[str] = set()
        kinds: dict[int, str] = {}
        expected = {t.name: t.type_name for t in _READ}
        has_state = False

        def wanted(topic: str) -> bool:
            return any(_match(topic, k) for k in expected)

        every = max(stream.size // 200, 1)
        next_tick = every
        for m in stream.messages(topics=wanted):
            kind = kinds.get(m.channel.id)
            if kind is None:
                kind = next(k for k in expected if _match(m.channel.topic, k))
                _check_type(m, expected[kind])
                kinds[m.channel.id] = kind
                topics_seen.add(kind)
                # channels of the first chunk are known now (not before the first message)
                has_state = any(_match(c.topic, "mass_state") for c in stream.channels.values())
            if kind == "imu":
                pairer.pending.append(_decode(m, _imu_reading))
                counts["imu"] += 1
                if len(pairer.pending) >= pairer.BLOCK:
                    consume(pairer.drain(final=False))
            elif kind == "imu_truth":
                pairer.add_truth(_decode(m, _imu_reading))
                counts["imu_truth"] += 1
            elif kind == "identification":
                _, statuses = _decode(m, cdr.decode_diagnostic_array)
                counts["identification"] += 1
                for st in statuses:
                    vals = {}
                    for k in ID_KEYS:
                        try:
                            vals[k] = float(st.values[k])
                        except (KeyError, ValueError):
                            continue
                    if vals:
                        if len(series.ellipses) < 1000:
                            series.ellipses.append(vals)
                        last_id = vals
            elif kind == "loop_state":
                if loop is None:
                    loop = loop_stats(read_config(stream.metadata, path))
                if loop is not None:
                    loop.add(_decode(m, loop_codec.decode))
            elif kind == "mass_state":
                # decoded at the end: only the last trajectory_points are plotted
                series.raw_states.append(m.data)
                counts["mass_state"] += 1
            elif not has_state:
                rows = _decode(m, batch_codec.decode)
                series.trajectory.extend(zip(rows[:, 1].tolist(), rows[:, 2].tolist(), strict=True))
            if progress is not None and stream.position >= next_tick:
                next_tick = stream.position + every
                progress(stream.position / max(stream.size, 1))
        for raw in series.raw_states:
            try:
                _, joints = cdr.decode_joint_state(raw)
            except cdr.CdrError as exc:
                raise McapError(f"{path}: a mass_state message does not decode: {exc}") from None
            if "x" in joints and "y" in joints:
                series.trajectory.append((joints["x"][0], joints["y"][0]))
        series.raw_states.clear()
        if pairer.first_t is None and pairer.pending:
            raise McapError(f"{path}: has imu but no imu_truth messages: nothing to compare")
        if pairer.first_t is not None:
            consume(pairer.drain(final=True))
        cfg = read_config(stream.metadata, path)
        version = stream.metadata.get(CONFIG_METADATA_NAME, {}).get("package_version")
    if (
        opts.settle is not None
        and pairer.first_t is not None  # (estimates that never meet the truth are not --settle's)
        and totals.rate.n + totals.no_rate_estimate == 0
        and counts["imu"]
    ):
        raise McapError(
            f"{path}: --settle {opts.settle:g} s leaves no imu estimate to compare (the "
            f"recording spans {_span_text(span)})"
        )
    if not ({"imu", "imu_truth"} <= topics_seen or "identification" in topics_seen):
        missing = sorted({"imu", "imu_truth"} - topics_seen)
        raise McapError(
            f"{path}: no {' / '.join(missing)} messages (and no identification): nothing to analyze"
        )
    if progress is not None:
        progress(1.0)
    allan = _allan(series.allan_input)
    summary: dict[str, Any] = {
        "file": str(path),
        "package_version": version,
        "time_span_s": None if span is None else [span[0], span[1]],
        "settle_s": settle,
        "counts": {
            **counts,
            "paired": totals.paired,
            "unmatched": pairer.unmatched,
            "no_rate_estimate": totals.no_rate_estimate,
            "no_angle_estimate": totals.no_angle_estimate,
            "before_settle": totals.before_settle,
            "nonfinite_truth": pairer.nonfinite_truth,
        },
        "settle_source": "--settle" if opts.settle is not None else "recorded configuration",
        "note": _settle_note(opts.settle, settle, totals, counts["imu"]),
        "rate_error": totals.rate.as_dict(),
        "angle_error": totals.angle.as_dict(),
        "allan": None if allan is None else _allan_summary(*allan),
        "limits": _limits_summary(cfg, allan, totals.true_rate.as_dict()["mean"]),
        "identification": _identification_summary(last_id, cfg),
        "loop": None if loop is None else loop.summary(),
        "config": cfg,
    }
    return Analysis(summary=summary, series=series)


def _settle_note(
    given: float | None, settle: float | None, totals: ErrorTotals, n_imu: int
) -> str | None:
    """Why no estimate was compared, when the run's own settling time left none."""
    if given is not None or not n_imu or totals.rate.n or totals.no_rate_estimate:
        return None
    return (
        f"the recording ends before its settling time ({settle or 0.0:.6g} s: the forced "
        "start-up transient from its initial state): every estimate is transient; "
        "--settle 0 compares them anyway"
    )


def _span_text(span: tuple[float, float] | None) -> str:
    return "no messages" if span is None else f"{span[0]:.6g} .. {span[1]:.6g} s"


def default_settle(config: dict[str, Any]) -> float:
    """The start-up time the error figures leave out, as ``vibrogyro run`` leaves it out.

    :attr:`~vibrogyro_ros.core.config.SimConfig.settling_time` of the recorded sim_node
    configuration: the forced transient's from the run's initial state (≈ 28.5/ε from rest,
    0 for a run started on its exact steady state; 0 in the free modes), or 0 when the
    recording holds no configuration this version reads.
    """
    try:
        sim = sim_config_from_parameters(node_parameters(config, "sim_node"))
    except (TypeError, ValueError):  # a recording made by another version, or edited
        return 0.0
    t = sim.settling_time
    return t if math.isfinite(t) else 0.0


def loop_stats(config: dict[str, Any]) -> LoopStats | None:
    """The loop-state summary of a recorded closed-loop run, or None without its configuration.

    The set point, interval and lock criterion are the recorded estimator_node's (falling
    back to sim_node's parameters, which it shares).
    """
    return loop_stats_for(
        node_parameters(config, "sim_node"), node_parameters(config, "estimator_node")
    )


def _allan(s: BoundedSeries) -> tuple[AllanResult, NoiseTerms, int] | None:
    """The rate error's Allan deviation, its noise terms and the count of time gaps."""
    a = s.array()
    if a.shape[0] < 16:
        return None
    dt = np.diff(a[:, 0])
    tau0 = float(np.median(dt))
    if not tau0 > 0:
        return None
    # Allan needs uniform sampling: gaps (dropped estimates) are counted, not hidden.
    gaps = int(np.count_nonzero(np.abs(dt - tau0) > 0.01 * tau0))
    res = overlapping_adev(a[:, 1], tau0=tau0)
    return res, noise_terms(res), gaps


def _allan_summary(res: AllanResult, terms: NoiseTerms, gaps: int) -> dict[str, Any]:
    return {
        "tau0_s": res.tau0,
        "n": res.n_samples,
        "gaps": gaps,
        "confidence": res.confidence,
        "tau_s": res.tau.tolist(),
        "adev": res.adev.tolist(),
        "lo": res.lo.tolist(),
        "hi": res.hi.tolist(),
        **terms.as_dict(),
    }


def _limits_summary(
    config: dict[str, Any],
    allan: tuple[AllanResult, NoiseTerms, int] | None,
    mean_rate: float | None,
) -> dict[str, Any] | None:
    """The recorded run's theoretical limits and the measured curve against them, or None.

    None unless the recording's sim_node configuration is a forced mode the limits hold for
    (:meth:`SimConfig.forced_experiment`) with some noise source that has a limit (thermal
    noise, pick-offs, ADC), and the estimates give an Allan curve.
    """
    params = node_parameters(config, "sim_node")
    if allan is None or mean_rate is None or not params:
        return None
    try:
        sim = sim_config_from_parameters(params)
        exp = sim.forced_experiment(rate=mean_rate)
        if exp is None:
            return None
        limits = exp.limits(sim.noise)
    except (TypeError, ValueError):  # a recording made by another version, or edited
        return None
    if limits["total_arw"] == 0.0:
        return None
    res, terms, _ = allan
    cmp = lim.compare_with_limits(res, arw=terms.arw, limits=limits, eps=exp.eps)
    return {
        **limits,
        "rate": mean_rate,
        **lim.limits_deg_per_sqrt_h(limits),
        "allan_ratio": cmp.allan_ratio,
        "arw_ratio": cmp.arw_ratio,
        "theory": cmp.theory.tolist(),
    }


def _time_span(path: str | os.PathLike[str]) -> tuple[float, float] | None:
    """Message time span from the summary statistics (bounded read), or None."""
    st = read_statistics(path)
    if st is None or st[0] > st[1]:
        return None
    return st[0] * 1e-9, st[1] * 1e-9


# -- plots ---------------------------------------------------------------------------


def write_plots(analysis: Analysis, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write the PNG figures (rate, angle, error, Allan, trajectory, identification).

    Each file is written under a temporary name and renamed when complete.
    """
    # matplotlib is the optional "plots" extra: imported only when plots are asked for.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    p = analysis.series.paired.array()

    def save(fig: Any, name: str) -> None:
        target = out / name
        tmp = out / f".{name}.partial.png"
        fig.tight_layout()
        fig.savefig(tmp, dpi=110)
        plt.close(fig)
        os.replace(tmp, target)
        written.append(target)

    if p.shape[0]:
        t = p[:, 0]
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(t, p[:, 2], label="truth", lw=1.5)
        ax.plot(t, p[:, 1], label="estimate (imu)", lw=0.8)
        ax.set(xlabel="simulation time (s)", ylabel="Ωz (rad/s)", title="Angular rate")
        ax.legend()
        save(fig, "rate.png")
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(t, p[:, 4], label="truth", lw=1.5)
        ax.plot(t, p[:, 3], label="estimate (imu)", lw=0.8)
        ax.set(xlabel="simulation time (s)", ylabel="angle (rad)", title="Rotation angle")
        ax.legend()
        save(fig, "angle.png")
        fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        axes[0].plot(t, p[:, 5], lw=0.7)
        axes[0].set(ylabel="rate error (rad/s)", title="Estimate − truth")
        axes[1].plot(t, p[:, 6], lw=0.7)
        axes[1].set(xlabel="simulation time (s)", ylabel="angle error (rad)")
        settle = analysis.summary.get("settle_s")
        if settle and p.shape[0]:
            for a in axes:
                a.axvline(t[0] + settle, color="k", ls=":", lw=0.8, label="settled")
        save(fig, "error.png")
    allan = analysis.summary.get("allan")
    if allan:
        tau = np.asarray(allan["tau_s"])
        adev = np.asarray(allan["adev"])
        fig, ax = plt.subplots(figsize=(6, 5))
        ax.errorbar(
            tau,
            adev,
            yerr=[adev - np.asarray(allan["lo"]), np.asarray(allan["hi"]) - adev],
            fmt="o-",
            ms=3,
            lw=1,
            capsize=2,
            label="overlapping ADEV",
        )
        if allan.get("arw"):
            n = allan["arw"]["value"]
            ax.loglog(tau, n / np.sqrt(tau), "--", label=f"−1/2: N = {n:.3g} rad/√s")
        if allan.get("rrw"):
            k = allan["rrw"]["value"]
            ax.loglog(tau, k * np.sqrt(tau / 3.0), "--", label=f"+1/2: K = {k:.3g} rad/s/√s")
        if allan.get("bias_instability"):
            b = allan["bias_instability"]
            ax.axhline(b["value"] * 0.664, color="g", ls=":", label=f"B = {b['value']:.3g} rad/s")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set(xlabel="τ (s)", ylabel="σ(τ) (rad/s)", title="Allan deviation of the rate error")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, "allan.png")
    traj = analysis.series.trajectory
    if traj:
        xy = np.asarray(traj)
        fig, ax = plt.subplots(figsize=(5, 5))
        ax.plot(xy[:, 0], xy[:, 1], lw=0.5)
        ax.set(xlabel="x", ylabel="y", title=f"Mass trajectory (last {xy.shape[0]} samples)")
        ax.set_aspect("equal", adjustable="datalim")
        save(fig, "trajectory.png")
    ell = [e for e in analysis.series.ellipses if {"a", "b", "phi"} <= e.keys()]
    if ell:
        fig, ax = plt.subplots(figsize=(5, 5))
        th = np.linspace(0.0, _TWO_PI, 200)
        for i, e in enumerate(ell[-12:]):
            a, b, ph = e["a"], e["b"], e["phi"]
            x = a * np.cos(th) * math.cos(ph) - b * np.sin(th) * math.sin(ph)
            y = a * np.cos(th) * math.sin(ph) + b * np.sin(th) * math.cos(ph)
            ax.plot(x, y, lw=1, label=f"#{i}: a={a:.3g}, b={b:.3g}, φ={ph:.3g}")
        if traj:
            xy = np.asarray(traj)
            ax.plot(xy[:, 0], xy[:, 1], "k", lw=0.3, alpha=0.4, label="measured")
        ax.set(xlabel="x", ylabel="y", title="Identification ellipses (29)/(30)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7)
        save(fig, "identification.png")
    return written
