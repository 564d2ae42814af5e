"""A matplotlib stand-in for a Foxglove screenshot: the layout's panels drawn from a recording.

The Foxglove app cannot run here, so ``docs/foxglove.md`` shows this instead, labelled as
such. It reads the layout file itself: the panels are placed as its mosaic splits them, each
Plot series is the path the layout names, evaluated on the recording's messages (decoded
with rosbags), and the two user scripts' topics (``/studio_script/vibrogyro_errors``,
``/studio_script/vibrogyro_amplitude``) are computed by :func:`script_errors` and
:func:`script_amplitude`, which follow the scripts' TypeScript line for line. Only the part
of Foxglove's path syntax the layout uses is understood: ``/topic.field.field[i]`` and, in
the Raw Messages panel, one ``status[:]{name=="..."}`` filter.

    python -m vibrogyro_ros.layout_preview run.mcap --out preview.png
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from vibrogyro_ros.mcap_io.cdr import deserialize
from vibrogyro_ros.mcap_io.reader import McapStream

#: The layout this package ships.
LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove" / "vibrogyro_layout.json"
ERRORS_TOPIC = "/studio_script/vibrogyro_errors"
AMPLITUDE_TOPIC = "/studio_script/vibrogyro_amplitude"
_FILTER = re.compile(r'^(?P<head>.*)\[:\]\{name=="(?P<name>[^"]*)"\}$')

Series = list[tuple[float, Any]]  # (header stamp s, message or value)


def _stamp(m: Any) -> float:
    return float(m.header.stamp.sec) + 1e-9 * float(m.header.stamp.nanosec)


def load_messages(path: Path) -> dict[str, Series]:
    """Every message of a recording, decoded, by topic: ``(header stamp, message)``."""
    out: dict[str, Series] = {}
    stream = McapStream(path)
    for msg in stream.messages():
        name = msg.schema.name if msg.schema else ""
        m = deserialize(msg.data, name)
        t = _stamp(m) if hasattr(m, "header") else msg.log_time * 1e-9
        out.setdefault(msg.channel.topic, []).append((t, m))
    return out


def _yaw(q: Any) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def _wrap(a: float) -> float:
    r = a - 2.0 * math.pi * round(a / (2.0 * math.pi))
    return r + 2.0 * math.pi if r <= -math.pi else r


def script_errors(messages: dict[str, Series]) -> Series:
    """``vibrogyro errors``: imu against imu_truth at equal stamps (the script's output)."""
    pending: dict[str, dict[float, tuple[float, float]]] = {"/imu": {}, "/imu_truth": {}}
    merged = sorted(
        ((t, topic, m) for topic in pending for t, m in messages.get(topic, [])),
        key=lambda e: e[0],
    )
    out: Series = []
    for t, topic, m in merged:
        mine = (float(m.angular_velocity.z), _yaw(m.orientation))
        other = "/imu_truth" if topic == "/imu" else "/imu"
        match = pending[other].pop(t, None)
        if match is None:
            pending[topic][t] = mine
            continue
        est, truth = (mine, match) if topic == "/imu" else (match, mine)
        out.append(
            (
                t,
                {
                    "rate": est[0],
                    "rate_true": truth[0],
                    "rate_error": est[0] - truth[0],
                    "angle": est[1],
                    "angle_true": truth[1],
                    "angle_error": _wrap(est[1] - truth[1]),
                },
            )
        )
    return out


def script_amplitude(messages: dict[str, Series], omega_n: float) -> Series:
    """``vibrogyro amplitude``: sqrt(x² + y² + (vx² + vy²)/ωn²) and the radius, per mass_state."""
    out: Series = []
    for t, m in messages.get("/mass_state", []):
        x, y = m.position[0], m.position[1]
        vx, vy = m.velocity[0], m.velocity[1]
        amplitude = math.sqrt(x * x + y * y + (vx * vx + vy * vy) / (omega_n * omega_n))
        out.append((t, {"amplitude": amplitude, "radius": math.hypot(x, y)}))
    return out


def _field(obj: Any, part: str) -> Any:
    m = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(-?\d+)\])?", part)
    if m is None:
        raise ValueError(f"path: {part!r} is not a field the preview understands")
    v = obj[m.group(1)] if isinstance(obj, dict) else getattr(obj, m.group(1))
    return v[int(m.group(2))] if m.group(2) is not None else v


def split_path(path: str, topics: set[str]) -> tuple[str, list[str]]:
    """``/topic.a.b[0]`` → (``/topic``, [``a``, ``b[0]``]), the longest known topic first."""
    for topic in sorted(topics, key=len, reverse=True):
        if path == topic or path.startswith(topic + "."):
            rest = path[len(topic) + 1 :]
            return topic, rest.split(".") if rest else []
    raise ValueError(f"path: no topic of the recording in {path!r}")


def evaluate(path: str, messages: dict[str, Series]) -> tuple[np.ndarray, np.ndarray]:
    """Stamps and values of a numeric path over a topic's messages."""
    topic, parts = split_path(path, set(messages))
    ts, vs = [], []
    for t, m in messages[topic]:
        v = m
        for part in parts:
            v = _field(v, part)
        ts.append(t)
        vs.append(float(v))
    return np.asarray(ts), np.asarray(vs)


def _leaves(node: Any, rect: tuple[float, float, float, float]) -> Iterator[tuple[str, Any]]:
    """(panel id, (left, bottom, width, height)) of a mosaic tree in figure fractions."""
    if isinstance(node, str):
        yield node, rect
        return
    x, y, w, h = rect
    f = float(node.get("splitPercentage", 50.0)) / 100.0
    if node["direction"] == "row":
        yield from _leaves(node["first"], (x, y, w * f, h))
        yield from _leaves(node["second"], (x + w * f, y, w * (1 - f), h))
    else:  # column: first on top
        yield from _leaves(node["first"], (x, y + h * (1 - f), w, h * f))
        yield from _leaves(node["second"], (x, y, w, h * (1 - f)))


def _statuses_text(messages: dict[str, Series], topic: str, name: str | None) -> str:
    """The text of a Raw Messages or a Diagnostics Summary panel.

    ``name``: the last message's status of that name, with its values (Raw Messages); None:
    the latest status of each name over all messages (Diagnostics Summary).
    """
    if not messages.get(topic):
        return f"(no {topic} in this recording)"
    if name is not None:
        _, last = messages[topic][-1]
        lines = []
        for st in (st for st in last.status if st.name == name):
            lines.append(f"{st.name}: {st.message}")
            lines += [f"  {kv.key}: {kv.value}" for kv in st.values]
        return "\n".join(lines) or "(no matching status)"
    latest = {st.name: st.message for _, m in messages[topic] for st in m.status}
    return "\n".join(f"{k}: {v}" for k, v in sorted(latest.items())[:40])


def render(
    recording: Path, out: Path, layout_path: Path = LAYOUT, omega_n: float | None = None
) -> None:
    """Draw the layout's panels from ``recording`` into the PNG ``out``.

    ``omega_n``: the layout variable's value, as a user sets it for the run (default: the
    layout's).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    layout = json.loads(layout_path.read_text(encoding="utf-8"))
    messages = load_messages(recording)
    if omega_n is None:
        omega_n = float(layout.get("globalVariables", {}).get("omega_n", 2 * math.pi * 100))
    messages[ERRORS_TOPIC] = script_errors(messages)
    messages[AMPLITUDE_TOPIC] = script_amplitude(messages, omega_n)
    messages = {k: v for k, v in messages.items() if v}

    fig = plt.figure(figsize=(16, 10), dpi=80)
    fig.suptitle(
        f"NOT a Foxglove screenshot: matplotlib rendering of the panels of {layout_path.name}, "
        f"from {recording.name}",
        fontsize=13,
        color="#b00000",
    )
    area = (0.01, 0.01, 0.98, 0.93)
    for pid, (x, y, w, h) in _leaves(layout["layout"], area):
        cfg = layout["configById"][pid]
        title = cfg.get("foxglovePanelTitle", pid)
        kind = pid.split("!")[0]
        if kind == "Plot":
            ax = fig.add_axes((x + 0.045 * w + 0.02, y + 0.16 * h + 0.02, w * 0.86, h * 0.62))
            ax.set_title(title, fontsize=10)
            for s in cfg["paths"]:
                try:
                    if cfg.get("xAxisVal") == "custom":
                        _, xs = evaluate(cfg["xAxisPath"]["value"], messages)
                        _, ys = evaluate(s["value"], messages)
                        ax.plot(xs, ys, ".", ms=2, color=s.get("color"), label=s.get("label"))
                        ax.set_aspect("equal", adjustable="datalim")
                    else:
                        ts, ys = evaluate(s["value"], messages)
                        ax.plot(ts, ys, lw=1, color=s.get("color"), label=s.get("label"))
                except ValueError:
                    ax.plot([], [], label=f"{s.get('label')} (no data)")
            ax.set_xlabel(cfg.get("xAxisLabel", "simulation time (s)"), fontsize=8)
            ax.set_ylabel(cfg.get("yAxisLabel", ""), fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            if cfg.get("showLegend"):
                ax.legend(fontsize=7, loc="upper right")
        else:
            ax = fig.add_axes((x + 0.01, y + 0.01, w - 0.02, h - 0.02))
            ax.set_axis_off()
            ax.set_title(title, fontsize=10)
            if kind == "RawMessages":
                m = _FILTER.match(cfg["topicPath"])
                head = m.group("head") if m else cfg["topicPath"]
                text = _statuses_text(messages, head.split(".")[0], m.group("name") if m else None)
            else:
                text = _statuses_text(messages, cfg["topicToRender"], None)
            ax.text(0, 1, text, va="top", ha="left", family="monospace", fontsize=7)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Render one recording; a bad input is one line on stderr and exit 2."""
    p = argparse.ArgumentParser(prog="python -m vibrogyro_ros.layout_preview")
    p.add_argument("recording", help="a vibrogyro MCAP recording")
    p.add_argument("--out", required=True, help="PNG to write")
    p.add_argument("--layout", default=str(LAYOUT), help="layout JSON (default: the package's)")
    p.add_argument("--omega-n", type=float, default=None, help="the omega_n variable (rad/s)")
    args = p.parse_args(argv)
    try:
        render(Path(args.recording), Path(args.out), Path(args.layout), args.omega_n)
    except (OSError, ValueError, KeyError) as exc:
        sys.stderr.write(f"layout_preview: error: {exc}\n")
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
