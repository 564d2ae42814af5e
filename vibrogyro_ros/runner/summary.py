"""The run's summary: counts, real-time factor, errors against the truth, Imu latency, text.

:func:`summarize` turns what the :class:`~vibrogyro_ros.runner.monitor.Monitor` saw into the
dictionary ``vibrogyro run --json`` prints; :func:`format_summary` is its text form. The
errors come from :mod:`vibrogyro_ros.core.error_stats`, the computation ``vibrogyro
analyze`` makes of the recording.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from vibrogyro_ros.core.error_stats import Comparison, Reading, compare
from vibrogyro_ros.runner.monitor import Monitor


def knot_report(sim: dict[str, str], expected: frozenset[str] | None) -> dict[str, Any]:
    """What sim_node's last ``sim_status`` says of the run's knots, and the faults in it.

    ``expected`` holds the ids (GID hex) of the publishers the run started (its
    profile_node), None when it started none. ``input_faults`` lists one line per fault:
    knots refused (with the count of each reason), knots followed from a publisher the run
    did not start, or a hand-over between publishers. A run with any fails.
    """
    refused = {
        k.removeprefix("refused:"): int(v)
        for k, v in sim.items()
        if k.startswith("refused:") and v.isdigit() and int(v) > 0
    }
    followed = sim.get("knot_publisher", "")
    out: dict[str, Any] = {
        "knots_accepted": int(sim.get("knots_accepted", "0") or 0),
        "knots_refused": refused,
        "knot_publisher": followed,
    }
    unexpected = expected is not None and bool(followed) and followed not in expected
    handovers = int(sim.get("publisher_handovers", "0") or 0)
    out["knot_publisher_unexpected"] = unexpected
    out["publisher_handovers"] = handovers
    faults = []
    if refused:
        counts = ", ".join(f"{k} {n}" for k, n in sorted(refused.items()))
        faults.append(f"angular_rate_profile: knots refused by sim_node: {counts}")
    if unexpected:
        assert expected is not None
        faults.append(
            f"angular_rate_profile: sim_node followed publisher {followed}, which this run "
            f"did not start (its profile_node: {', '.join(sorted(expected)) or 'none'})"
        )
    if handovers:
        faults.append(
            f"angular_rate_profile: {handovers} hand-over(s) between publishers: knots came "
            "from more than one"
        )
    out["input_faults"] = faults
    return out


def summarize(
    mon: Monitor,
    sim_cfg: Any,
    *,
    t_start: float,
    t_done: float,
    recording: str | None,
    expected_publishers: frozenset[str] | None = None,
) -> dict[str, Any]:
    """The summary of a completed run (wall times from ``time.monotonic``).

    The errors are the monitor's streaming ones (its ``settle`` window), the latency the
    median and 99th percentile of its histogram.
    """
    st = mon.status
    dt = float(sim_cfg.dt)
    end_t = float(sim_cfg.end_time)
    out: dict[str, Any] = {
        "mode": sim_cfg.mode,
        "sim_time": end_t,
        "dt": dt,
        "samples": int(st.get("samples", "0")),
        "samples_expected": round(end_t / dt) + 1,
        "batches": int(st.get("batches", "0")),
        "dropped_batches": int(st.get("gaps", "0")),
        "missing_samples": int(st.get("missing_samples", "0")),
        "imu_messages": mon.imu_count,
        "imu_truth_messages": mon.truth_count,
    }
    if mon.first_clock is not None:
        t0_sim, t0_wall = mon.first_clock
        wall = max(t_done - t0_wall, 1e-9)
        out["wall_time"] = wall
        out["real_time_factor"] = (end_t - t0_sim) / wall
    else:
        out["wall_time"] = t_done - t_start
        out["real_time_factor"] = end_t / max(t_done - t_start, 1e-9)
    out.update(comparison_summary(mon.comparison()))
    lat = mon.latency
    if lat.n:
        out["imu_latency_median_s"] = lat.quantile(0.5)
        out["imu_latency_p99_s"] = lat.quantile(0.99)
        out["imu_latency_samples"] = lat.n
    if mon.sim:
        out.update(knot_report(mon.sim, expected_publishers))
    if mon.identification:
        out["identification"] = mon.identification
    if mon.loop is not None:
        out["loop"] = mon.loop.summary()  # as vibrogyro analyze gives it
    if recording is not None:
        out["recording"] = recording
    return out


def compare_with_truth(
    imu: Sequence[Reading], truth: Sequence[Reading], *, settle: float
) -> dict[str, Any]:
    """Rate and angle errors of the estimates stamped ``settle`` s after the first truth or later.

    :func:`vibrogyro_ros.core.error_stats.compare`: the truth interpolated at the
    estimates' stamps, angles modulo 2π; estimates without a finite rate (angle) are left
    out of its statistics and counted, truth samples with a non-finite value likewise.
    """
    return comparison_summary(compare(imu, truth, settle=settle))


def comparison_summary(cmp: Comparison) -> dict[str, Any]:
    """The summary's error figures of a :class:`~vibrogyro_ros.core.error_stats.Comparison`."""
    tot = cmp.totals
    if tot.rate.n + tot.no_rate_estimate == 0:
        return {"matched": 0}
    rate, angle = tot.rate.as_dict(), tot.angle.as_dict()
    return {
        "matched": tot.paired,
        "error_from_t": cmp.from_t,
        "rate_error_rms": rate["rms"],
        "rate_error_max": rate["max_abs"],
        "angle_error_rms": angle["rms"],
        "angle_error_max": angle["max_abs"],
        "rate_true_max": cmp.truth_rate_max_abs,
        "no_rate_estimate": tot.no_rate_estimate,
        "no_angle_estimate": tot.no_angle_estimate,
        "nonfinite_truth": cmp.nonfinite_truth,
    }


def _left_out(s: dict[str, Any]) -> str:
    parts = [
        f"{s[k]} without {what}"
        for k, what in (("no_rate_estimate", "a rate"), ("no_angle_estimate", "an angle"))
        if s.get(k)
    ]
    if s.get("nonfinite_truth"):
        parts.append(f"{s['nonfinite_truth']} non-finite truth samples")
    return f"; left out: {', '.join(parts)}" if parts else ""


def format_loop(loop: dict[str, Any]) -> str:
    """One line of a closed-loop run's loop figures (:meth:`LoopStats.summary`'s)."""

    def g(v: Any) -> str:
        return "n/a" if v is None else f"{v:.3g}"

    after = loop.get("after_settle", {})

    def stat(key: str, what: str) -> str:
        return g(after.get(key, {}).get(what))

    lock = "locked at the end" if loop.get("locked_at_end") else "NOT locked at the end"
    if loop.get("mode") == "ftr":
        minor = f"residual |X|/|Y| max {stat('minor', 'max_abs')}"
        force = f"rebalance force rms {stat('rebalance', 'rms')} m/s²"
    else:
        minor = f"minor axis max {stat('minor', 'max_abs')} m"
        force = f"energy force rms {stat('gain', 'rms')} m/s²"
    omega = after.get("omega", {}).get("mean")
    return (
        f"  loop: {lock} (lock time {g(loop.get('lock_time_s'))} s) over "
        f"{loop.get('updates')} updates; unlocked {loop.get('unlocked_updates')} "
        f"({loop.get('unlocked_after_settle')} after {g(loop.get('settle_s'))} s), saturated "
        f"{loop.get('saturated_updates')} ({loop.get('saturated_after_settle')} after); "
        f"after settling: |amplitude error| max {stat('amplitude_error', 'max_abs')}, "
        f"{minor}, {force}, PLL frequency mean "
        + ("n/a" if omega is None else f"{omega:.9g}")
        + " rad/s"
    )


def format_summary(s: dict[str, Any]) -> str:
    """Human-readable form of a run's summary."""
    lines = [
        f"vibrogyro run: mode {s['mode']}, {s['sim_time']:.6g} s simulated "
        f"(dt = {s['dt']:.6g} s) in {s.get('wall_time', float('nan')):.3g} s wall "
        f"-> real-time factor {s.get('real_time_factor', float('nan')):.3g}",
        f"  samples: {s['samples']} received by the estimator of {s['samples_expected']} "
        f"simulated, {s['batches']} batches, dropped batches: {s['dropped_batches']} "
        f"(missing samples: {s['missing_samples']})",
    ]
    if s.get("matched"):
        lines.append(
            f"  rate  error vs imu_truth over {s['matched']} Imu samples"
            + (f" (t >= {s['error_from_t']:.3g} s)" if s["error_from_t"] else "")
            + f": rms {s['rate_error_rms']:.3e} rad/s, max {s['rate_error_max']:.3e} rad/s"
            + f" (|true rate| up to {s['rate_true_max']:.3g} rad/s)"
            + _left_out(s)
        )
        if s.get("angle_error_rms") is not None:
            lines.append(
                f"  angle error vs imu_truth: rms {s['angle_error_rms']:.3e} rad, "
                f"max {s['angle_error_max']:.3e} rad"
            )
    if "imu_latency_median_s" in s:
        lines.append(
            f"  imu latency (state published -> Imu received): median "
            f"{1e3 * s['imu_latency_median_s']:.3g} ms, p99 {1e3 * s['imu_latency_p99_s']:.3g} ms"
        )
    sol = s.get("identification", {}).get("identification/solution")
    if sol:
        lines.append(
            f"  identification: {sol.get('status')}: h = {sol.get('h')}, "
            f"omega_n^2 = {sol.get('omega_n_sq')}, k_xy = {sol.get('k_xy')} "
            f"(k_xx = {sol.get('k_xx')}, k_yy = {sol.get('k_yy')})"
        )
    if s.get("loop"):
        lines.append(format_loop(s["loop"]))
    for fault in s.get("input_faults", ()):
        lines.append(f"  FAILED: {fault}")
    if "recording" in s:
        lines.append(f"  recording: {s['recording']}")
    if "recorded" in s:
        counts = ", ".join(f"{t} {n}" for t, n in sorted(s["recorded"].items()))
        lost = s.get("recording_missing") or {}
        lines.append(
            f"  recorded messages: {counts or 'none (no summary)'}; missing: "
            + (", ".join(f"{t} {n}" for t, n in sorted(lost.items())) or "none")
        )
    lines.append(f"  node logs: {s['logs']}; exit codes {s['exit_codes']}")
    return "\n".join(lines)
