"""Which topics a recording holds and with which type and subscription QoS (pure logic).

A ``topics`` entry is a contract topic name (``imu``, ``/clock``; its type comes from
:data:`~vibrogyro_ros.contract.TOPICS`, matched by the last name component so
that namespaced names work) or ``name:pkg/msg/Type`` for anything else.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from vibrogyro_ros.contract import QosSpec, contract_topic
from vibrogyro_ros.mcap_io.schema import normalize_type, qos_for


@dataclass(frozen=True, kw_only=True)
class TopicSpec:
    """One recorded topic: name as given, ROS type and the QoS to subscribe with."""

    name: str
    type_name: str
    qos: QosSpec


def contract_type(topic: str) -> str | None:
    """Type of a contract topic (also when namespaced), else ``None``."""
    t = contract_topic(topic)
    return t.type_name if t is not None else None


def parse_topics(entries: list[str]) -> list[TopicSpec]:
    """Parse the recorder's ``topics`` parameter.

    Raises
    ------
    ValueError
        ``topics: ...`` for an empty list, an unknown topic without a type, a bad type
        name or a duplicate.
    """
    if not entries:
        raise ValueError("topics: at least one topic is needed")
    out: list[TopicSpec] = []
    seen: set[str] = set()
    for raw in entries:
        name, _, type_name = raw.strip().partition(":")
        if not name:
            raise ValueError(f"topics: empty topic name in {raw!r}")
        t = type_name or contract_type(name)
        if t is None:
            raise ValueError(
                f"topics: {name!r} is not a contract topic; give its type as {name}:pkg/msg/Type"
            )
        try:
            t = normalize_type(t)
        except ValueError as exc:
            raise ValueError(f"topics: {exc}") from None
        if name in seen:
            raise ValueError(f"topics: {name!r} listed twice")
        seen.add(name)
        out.append(TopicSpec(name=name, type_name=t, qos=qos_for(name)))
    return out


def message_class(type_name: str) -> Any:
    """Python class of ``pkg/msg/Type`` (imports the generated module)."""
    pkg, _, short = normalize_type(type_name).split("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), short)
    except (ImportError, AttributeError):
        raise ValueError(f"topics: message type {type_name!r} is not installed") from None
