"""Schemas and channel metadata in the form rosbag2 writes them into MCAP.

* :func:`ros2msg_definition` builds the ``ros2msg`` schema text of a message type: the
  type's own ``.msg`` file followed by every dependency, recursively, each preceded by a
  line of 80 ``=`` and a ``MSG: pkg/Type`` line. The ``.msg`` files are the installed ones,
  found through the ament index (``AMENT_PREFIX_PATH`` → ``share/<pkg>/msg/<Type>.msg``),
  and the dependency order (sorted per file, depth first, each type once) follows
  rosbag2_storage_mcap's ``MessageDefinitionCache`` so the text matches a ``ros2 bag``
  recording byte for byte.
* :func:`offered_qos_yaml` renders the ``offered_qos_profiles`` channel metadata in the
  rosbag2 "version 9" YAML form (lower-case policy names, ``sec``/``nsec`` durations).
* :func:`qos_for` is the QoS a topic's publisher offers (:mod:`vibrogyro_ros.contract`).
"""

from __future__ import annotations

import os
import re
from functools import lru_cache
from pathlib import Path

from vibrogyro_ros.contract import QosSpec, contract_topic

_PRIMITIVES = frozenset(
    {
        *("bool", "byte", "char", "float32", "float64", "string", "wstring"),
        *("int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64"),
    }
)
# Same field-type pattern as rosbag2_storage_mcap: the first word of a line, array
# suffix stripped; comment lines never match because '#' is not in the class.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_TYPE_NAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:msg/)?([a-zA-Z][a-zA-Z0-9_]*)$")
_MAX_DEPTH = 50


class SchemaError(ValueError):
    """A message definition cannot be found or understood."""


def normalize_type(type_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` → ``pkg/msg/Type`` (the rosbag2 schema name)."""
    m = _TYPE_NAME.match(type_name)
    if m is None:
        raise SchemaError(f"type: {type_name!r} is not a message type name (pkg/msg/Type)")
    return f"{m.group(1)}/msg/{m.group(2)}"


def _prefixes() -> list[Path]:
    raw = os.environ.get("AMENT_PREFIX_PATH", "")
    return [Path(p) for p in raw.split(os.pathsep) if p]


@lru_cache(maxsize=256)
def _msg_text(package: str, name: str, prefixes: tuple[Path, ...]) -> str:
    for prefix in prefixes:
        path = prefix / "share" / package / "msg" / f"{name}.msg"
        if path.is_file():
            return path.read_text(encoding="utf-8")
    raise SchemaError(
        f"type: no definition {package}/msg/{name}.msg under AMENT_PREFIX_PATH="
        f"{os.pathsep.join(str(p) for p in prefixes)!r}"
    )


def _dependencies(text: str, package: str) -> list[str]:
    deps: set[str] = set()
    for m in _FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)  # std::set<std::string> order in rosbag2


def ros2msg_definition(type_name: str, *, prefixes: list[Path] | None = None) -> str:
    """Full ``ros2msg`` text of a message type with all its dependencies.

    Parameters
    ----------
    type_name
        ``pkg/msg/Type`` or ``pkg/Type``.
    prefixes
        Install prefixes to search; default: ``AMENT_PREFIX_PATH``.

    Raises
    ------
    SchemaError
        When a definition is missing or the nesting is deeper than rosbag2 accepts.
    """
    pref = tuple(prefixes if prefixes is not None else _prefixes())
    seen: set[str] = set()

    def expand(name: str, depth: int) -> str:
        if depth <= 0:
            raise SchemaError(f"type: definition of {type_name!r} nests deeper than {_MAX_DEPTH}")
        m = _TYPE_NAME.match(name)
        if m is None:
            raise SchemaError(f"type: {name!r} is not a message type name")
        package, short = m.group(1), m.group(2)
        text = _msg_text(package, short, pref)
        out = text
        for dep in _dependencies(text, package):
            if dep in seen:
                continue
            seen.add(dep)
            out += "\n" + "=" * 80 + "\n" + f"MSG: {dep}\n" + expand(dep, depth - 1)
        return out

    normalize_type(type_name)
    return expand(type_name, _MAX_DEPTH)


def qos_for(topic: str) -> QosSpec:
    """The QoS the publisher of ``topic`` offers: the contract's, else rclpy's default."""
    t = contract_topic(topic)
    return t.qos if t is not None else QosSpec()


def offered_qos_yaml(profiles: list[QosSpec]) -> str:
    """``offered_qos_profiles`` channel metadata: rosbag2's YAML list of profiles."""
    lines: list[str] = []
    for q in profiles:
        lines += [
            f"- history: {q.history}",
            f"  depth: {q.depth}",
            f"  reliability: {q.reliability}",
            f"  durability: {q.durability}",
        ]
        for key in ("deadline", "lifespan"):
            sec, nsec = getattr(q, key)
            lines += [f"  {key}:", f"    sec: {sec}", f"    nsec: {nsec}"]
        sec, nsec = q.liveliness_lease_duration
        lines += [
            f"  liveliness: {q.liveliness}",
            "  liveliness_lease_duration:",
            f"    sec: {sec}",
            f"    nsec: {nsec}",
            f"  avoid_ros_namespace_conventions: {str(q.avoid_ros_namespace_conventions).lower()}",
        ]
    return "\n".join(lines)
