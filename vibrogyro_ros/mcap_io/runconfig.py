"""Read node parameters out of a recording's run configuration (pure logic).

The ``vibrogyro`` metadata record stores the run configuration as JSON. The parameters of
a node are looked up the way ``ros2 run --params-file`` applies a parameter file: the
``/**`` wildcard section first, then the node's own section, each either
``{"ros__parameters": {...}}`` or a flat mapping; a top-level ``nodes`` mapping is searched
the same way. Parameter files given on the command line (``--params-file``) use the same
reader and override the recorded values.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

import yaml

from vibrogyro_ros.core.files import MAX_PARAMS_BYTES, read_text
from vibrogyro_ros.core.paramfile import load_yaml


def _section(obj: Any) -> dict[str, Any]:
    if not isinstance(obj, dict):
        return {}
    inner = obj.get("ros__parameters", obj)
    return dict(inner) if isinstance(inner, dict) else {}


def section_applies(key: str, node: str) -> bool:
    """Whether a parameter-file section name applies to the root-namespace node ``node``.

    As rcl matches them: ``/**`` stands for any number of namespace tokens, ``*`` for one
    token, the leading slash is optional (``/**``, ``/**/sim_node``, ``/*`` and ``sim_node``
    all reach ``/sim_node``; ``/ns/sim_node`` does not).
    """
    if not isinstance(key, str) or not key.strip("/"):
        return False
    pattern = ""
    for token in key.strip("/").split("/"):
        if token == "**":
            pattern += r"(?:/[^/]+)*"
        else:
            pattern += "/" + "[^/]*".join(re.escape(t) for t in token.split("*"))
    return re.fullmatch(pattern, f"/{node}") is not None


def applying_sections(mapping: dict[str, Any], node: str) -> list[str]:
    """The section names of ``mapping`` that reach ``node``: wildcards first, then its name.

    Within each group in file order, a later section overriding an earlier one.
    """
    keys = [k for k in mapping if section_applies(k, node)]
    return [k for k in keys if "*" in k] + [k for k in keys if "*" not in k]


def node_parameters(config: dict[str, Any], node: str) -> dict[str, Any]:
    """Return the parameters of ``node`` in a run configuration or a parameter-file mapping."""
    out: dict[str, Any] = {}
    for scope in (config, config.get("nodes")):
        if not isinstance(scope, dict):
            continue
        for key in applying_sections(scope, node):
            out.update(_section(scope[key]))
    return out


def _flat_names(mapping: dict[str, Any], prefix: str = "") -> list[str]:
    # rcl flattens nested mappings into dotted names (``a: {b: 1}`` sets ``a.b``)
    out: list[str] = []
    for k, v in mapping.items():
        name = f"{prefix}{k}"
        out += _flat_names(v, f"{name}.") if isinstance(v, dict) else [name]
    return out


def unapplied_parameters(
    mapping: dict[str, Any], declared: Mapping[str, Collection[str]]
) -> list[str]:
    """What of a parameter-file mapping no node of a run takes, one line per finding.

    ``declared`` maps each node name of the run to the parameters it declares. ROS 2 drops
    a value whose name the node does not declare without a word, so a misspelt
    ``omgea_n`` would leave the default in place; these lines say so. A section that
    reaches none of the nodes, and a name that none of the nodes it reaches declares, are
    reported (a shared file's sections for other nodes among them: they are findings, not
    errors).
    """
    out: list[str] = []
    for key, section in mapping.items():
        reached = [n for n in declared if section_applies(key, n)]
        if not reached:
            out.append(f"section {key!r} applies to none of the nodes ({', '.join(declared)})")
            continue
        known = set().union(*(declared[n] for n in reached))
        for name in _flat_names(section.get("ros__parameters", {})):
            if name not in known:
                out.append(f"{key}: {name!r} is a parameter of none of {', '.join(reached)}")
    return out


def load_params_file(path: str | Path) -> dict[str, Any]:
    """Parse a ROS 2 parameter YAML file (raises ValueError/OSError with a clear message)."""
    p = Path(path)
    # a regular file under the cap (core.files): a FIFO or /dev/zero is refused, never read
    text = read_text(p, what="params-file", cap=MAX_PARAMS_BYTES)
    try:
        data = load_yaml(text)
    except yaml.YAMLError as exc:
        # one line: the problem and where, not PyYAML's multi-line rendering
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise ValueError(f"params-file: {p} is not valid YAML{at}: {problem}") from None
    if data is None:
        return {}  # an empty (or comments-only) file sets nothing, as for rcl
    if not isinstance(data, dict):
        raise ValueError(f"params-file: {p} must hold a mapping of node sections")
    # as rcl refuses them when a node loads the file: better said here, by name
    for key, section in data.items():
        if not isinstance(section, dict):
            raise ValueError(f"params-file: {p}: section {key!r} is not a mapping")
        inner = section.get("ros__parameters", {})
        if not isinstance(inner, dict):
            raise ValueError(f"params-file: {p}: {key}.ros__parameters is not a mapping")
    return data


def read_config(
    metadata: dict[str, dict[str, str]], source: str | os.PathLike[str]
) -> dict[str, Any]:
    """The run configuration of the ``vibrogyro`` metadata record (``{}`` if absent).

    Raises :class:`~vibrogyro_ros.mcap_io.errors.McapError` naming ``source`` when the record
    holds invalid JSON.
    """
    from vibrogyro_ros.mcap_io.errors import McapError
    from vibrogyro_ros.mcap_io.writer import CONFIG_METADATA_NAME

    rec = metadata.get(CONFIG_METADATA_NAME, {})
    try:
        cfg = json.loads(rec.get("config_json", "{}"))
    except json.JSONDecodeError:
        raise McapError(f"{source}: the vibrogyro metadata record holds invalid JSON") from None
    return cfg if isinstance(cfg, dict) else {}


def true_stiffness(config: dict[str, Any]) -> dict[str, float] | None:
    """Return the true ``k_xx, k_yy, k_xy`` (per unit mass) of the simulated resonator, if recorded.

    Uses explicit ``k_xx``/``k_yy`` when the configuration has them, else the simulator's
    ``omega_n``, ``h``, ``k_xy`` parameters (eq. (38): ``k_xx = ωn² + h``, ``k_yy = ωn² − h``).
    """
    explicit = _find_explicit(config)
    if explicit is not None:
        return explicit
    sim = node_parameters(config, "sim_node")
    try:
        wn = float(sim["omega_n"])
        h = float(sim.get("h", 0.0))
        kxy = float(sim.get("k_xy", 0.0))
    except (KeyError, TypeError, ValueError):
        return None
    k = {"k_xx": wn * wn + h, "k_yy": wn * wn - h, "k_xy": kxy}
    return k if all(math.isfinite(v) for v in k.values()) else None


def _find_explicit(obj: Any) -> dict[str, float] | None:
    if isinstance(obj, dict):
        if "k_xx" in obj and "k_yy" in obj:
            try:
                k = {
                    "k_xx": float(obj["k_xx"]),
                    "k_yy": float(obj["k_yy"]),
                    "k_xy": float(obj.get("k_xy", 0.0)),
                }
            except (TypeError, ValueError):
                return None
            # a damaged truth is no truth (as for the implicit one): no error against it
            return k if all(math.isfinite(v) for v in k.values()) else None
        for k, v in obj.items():
            if k != "recorder":
                found = _find_explicit(v)
                if found is not None:
                    return found
    elif isinstance(obj, list):
        for v in obj:
            found = _find_explicit(v)
            if found is not None:
                return found
    return None
