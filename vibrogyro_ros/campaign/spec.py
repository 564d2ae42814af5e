"""A campaign spec: parsed and validated once, in pure code, errors naming the field.

A spec is a YAML mapping (``docs/campaigns.md``)::

    mode: forced                 # a campaign mode (MODE_TABLE)
    base: consumer_mems          # optional: a device preset name or a ROS 2 parameter file
    duration: 2.0                # simulated seconds per run (omit: the mode's / base's)
    devices: 100                 # random draws per grid point
    seed: 2026                   # root of every run's SeedSequence
    chunk: 0.5                   # simulated seconds per Dask task (long runs are split)
    settle: 0.0                  # optional: seconds left out of the errors (default the mode's)
    set: {thermal_noise: true}   # fixed parameter values (sim_node and estimator_node)
    vary:
      mass:  {dist: normal, rel_std: 0.1}          # mean defaults to the base value
      eps:   {dist: lognormal, sigma: 0.2, target: sim}
      temperature: {grid: [290.0, 300.0, 310.0], target: sim}
    keep:
      allan_curve: true          # the Allan curve of each run in its row
      mcap: [0, 17]              # runs whose full record is written as MCAP

Runs are the grid points' product times ``devices``: run ``i`` is device ``i % devices``
of grid point ``i // devices``. ``target`` says who sees a varied value: ``both`` (as a
``/**`` parameter file would: the device is known to its estimator), ``sim`` (the true
device only, the estimator keeps the nominal value: an uncalibrated device) or
``estimator``. Every error is a ValueError whose message starts with the field's path
(``vary.mass.rel_std: ...``); :func:`load_spec` is the only reader.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vibrogyro_ros.core.parameters import node_parameters
from vibrogyro_ros.core.paramfile import load_yaml

#: Campaign modes -> the node set's mode (``contract.MODES``) they run. Open: the
#: closed-loop modes join here with their own entries.
MODE_TABLE: dict[str, str] = {
    "rate": "rate",
    "angle": "angle",
    "forced": "forced",
    "identify": "identify",
    "ftr": "ftr",
    "whole_angle": "whole_angle",
}
#: Who a varied value is given to.
TARGETS = ("both", "sim", "estimator")
#: Distributions a varied quantity may be drawn from, with their parameters.
DISTRIBUTIONS: dict[str, tuple[str, ...]] = {
    "normal": ("mean", "std", "rel_std"),
    "uniform": ("low", "high"),
    "lognormal": ("median", "sigma"),
}
_TOP = ("mode", "base", "duration", "devices", "seed", "chunk", "settle", "set", "vary", "keep")
_KEEP = ("allan_curve", "mcap")
#: Most runs one spec may ask for (each is a row; a guard against a typo of a grid).
MAX_RUNS = 1_000_000

#: Numeric parameters of the two nodes whose values a campaign may vary.
_NUMERIC = {
    p.name: p
    for node in ("sim_node", "estimator_node")
    for p in node_parameters(node)
    if isinstance(p.default, int | float) and not isinstance(p.default, bool)
}
_KNOWN = {p.name for node in ("sim_node", "estimator_node") for p in node_parameters(node)}


@dataclass(frozen=True, kw_only=True)
class Varied:
    """One varied quantity: a grid of values or a distribution."""

    name: str
    target: str = "both"
    grid: tuple[float, ...] = ()
    dist: str | None = None
    args: tuple[tuple[str, float], ...] = ()

    @property
    def is_grid(self) -> bool:
        """True for a grid (a campaign axis), False for a random draw."""
        return bool(self.grid)

    def arg(self, key: str) -> float | None:
        """A distribution parameter, or None when not given."""
        return dict(self.args).get(key)


@dataclass(frozen=True, kw_only=True)
class CampaignSpec:
    """A validated campaign spec (see the module docstring)."""

    mode: str
    base: str | None = None
    duration: float | None = None
    devices: int = 1
    seed: int = 0
    chunk: float = 1.0
    settle: float | None = None
    fixed: tuple[tuple[str, Any], ...] = ()
    vary: tuple[Varied, ...] = ()
    allan_curve: bool = True
    mcap: tuple[int, ...] = ()
    source: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def node_mode(self) -> str:
        """The node set's mode the runs run in."""
        return MODE_TABLE[self.mode]

    @property
    def grid(self) -> tuple[Varied, ...]:
        """The grid axes, in spec order."""
        return tuple(v for v in self.vary if v.is_grid)

    @property
    def grid_points(self) -> int:
        """Number of grid points (1 without a grid)."""
        return math.prod(len(v.grid) for v in self.grid)

    @property
    def runs(self) -> int:
        """Number of runs: grid points times devices."""
        return self.grid_points * self.devices

    def grid_values(self, point: int) -> dict[str, float]:
        """The grid values of grid point ``point`` (the last axis varies fastest)."""
        out: dict[str, float] = {}
        for v in reversed(self.grid):
            point, j = divmod(point, len(v.grid))
            out[v.name] = v.grid[j]
        return dict(reversed(list(out.items())))

    def digest(self) -> str:
        """Hash of what determines the rows (not ``keep.mcap``): a rerun must match it."""
        data = dict(self.source)
        keep = dict(data.get("keep") or {})
        keep.pop("mcap", None)
        data["keep"] = keep
        text = json.dumps(data, sort_keys=True, default=str)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _number(path: str, v: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{path}: must be a finite number, got {v!r}")
    if positive and not v > 0:
        raise ValueError(f"{path}: must be > 0, got {v!r}")
    if nonneg and not v >= 0:
        raise ValueError(f"{path}: must be >= 0, got {v!r}")
    return float(v)


def _integer(path: str, v: Any, *, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{path}: must be an integer in [{lo}, {hi}], got {v!r}")
    return int(v)


def _mapping(path: str, v: Any) -> Mapping[str, Any]:
    if v is None:
        return {}
    if not isinstance(v, Mapping):
        raise ValueError(f"{path}: must be a mapping, got {type(v).__name__}")
    for k in v:
        if not isinstance(k, str):
            raise ValueError(f"{path}: keys must be names, got {k!r}")
    return v


def _varied(name: str, raw: Any) -> Varied:
    path = f"vary.{name}"
    if name not in _NUMERIC:
        what = "not a numeric parameter" if name in _KNOWN else "no such parameter"
        raise ValueError(f"{path}: {what} of sim_node or estimator_node")
    m = _mapping(path, raw)
    target = m.get("target", "both")
    if target not in TARGETS:
        raise ValueError(f"{path}.target: must be one of {', '.join(TARGETS)}, got {target!r}")
    if "grid" in m:
        extra = set(m) - {"grid", "target"}
        if extra:
            raise ValueError(f"{path}.{sorted(extra)[0]}: not allowed beside grid")
        g = m["grid"]
        if not isinstance(g, list | tuple) or not g:
            raise ValueError(f"{path}.grid: must be a non-empty list of numbers")
        vals = tuple(_number(f"{path}.grid[{i}]", x) for i, x in enumerate(g))
        return Varied(name=name, target=target, grid=vals)
    dist = m.get("dist")
    if dist not in DISTRIBUTIONS:
        raise ValueError(
            f"{path}.dist: must be one of {', '.join(DISTRIBUTIONS)} (or give grid), got {dist!r}"
        )
    allowed = DISTRIBUTIONS[dist]
    extra = set(m) - {"dist", "target", *allowed}
    if extra:
        raise ValueError(f"{path}.{sorted(extra)[0]}: not a parameter of {dist}")
    args = {k: _number(f"{path}.{k}", m[k]) for k in allowed if k in m}
    if dist == "normal":
        if ("std" in args) == ("rel_std" in args):
            raise ValueError(f"{path}.std: give exactly one of std, rel_std")
        spread = "std" if "std" in args else "rel_std"
        _number(f"{path}.{spread}", args[spread], nonneg=True)
    elif dist == "uniform":
        for k in ("low", "high"):
            if k not in args:
                raise ValueError(f"{path}.{k}: required for uniform")
        if not args["low"] <= args["high"]:
            raise ValueError(f"{path}.high: must be >= low")
    else:
        if "sigma" not in args:
            raise ValueError(f"{path}.sigma: required for lognormal")
        _number(f"{path}.sigma", args["sigma"], nonneg=True)
        if "median" in args:
            _number(f"{path}.median", args["median"], positive=True)
    return Varied(name=name, target=target, dist=dist, args=tuple(sorted(args.items())))


def parse_spec(data: Any, *, base_dir: Path | None = None) -> CampaignSpec:
    """Validate a spec mapping (ValueError naming the field).

    A relative ``base`` file is taken from ``base_dir`` (the spec file's folder).
    """
    m = _mapping("spec", data)
    unknown = sorted(set(m) - set(_TOP))
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown field (known: {', '.join(_TOP)})")
    mode = m.get("mode")
    if mode not in MODE_TABLE:
        raise ValueError(f"mode: must be one of {', '.join(MODE_TABLE)}, got {mode!r}")
    base = m.get("base")
    if base is not None:
        if not isinstance(base, str) or not base:
            raise ValueError(f"base: must be a preset name or a parameter file, got {base!r}")
        p = Path(base)
        if p.suffix in (".yaml", ".yml") and not p.is_absolute() and base_dir is not None:
            base = str((base_dir / p).resolve())
    duration = m.get("duration")
    if duration is not None:
        duration = _number("duration", duration, positive=True)
    devices = _integer("devices", m.get("devices", 1), lo=1, hi=MAX_RUNS)
    seed = _integer("seed", m.get("seed", 0), lo=0, hi=2**63 - 1)
    chunk = _number("chunk", m.get("chunk", 1.0), positive=True)
    settle = m.get("settle")
    if settle is not None:
        settle = _number("settle", settle, nonneg=True)
    fixed = _mapping("set", m.get("set"))
    for k in fixed:
        if k not in _KNOWN:
            raise ValueError(f"set.{k}: no such parameter of sim_node or estimator_node")
        if k == "mode":
            raise ValueError("set.mode: the mode is the spec's mode field")
    vary = tuple(_varied(k, v) for k, v in _mapping("vary", m.get("vary")).items())
    for v in vary:
        if v.name in fixed:
            raise ValueError(f"vary.{v.name}: also fixed in set")
    keep = _mapping("keep", m.get("keep"))
    unknown = sorted(set(keep) - set(_KEEP))
    if unknown:
        raise ValueError(f"keep.{unknown[0]}: unknown field (known: {', '.join(_KEEP)})")
    curve = keep.get("allan_curve", True)
    if not isinstance(curve, bool):
        raise ValueError(f"keep.allan_curve: must be true or false, got {curve!r}")
    spec = CampaignSpec(
        mode=mode,
        base=base,
        duration=duration,
        devices=devices,
        seed=seed,
        chunk=chunk,
        settle=settle,
        fixed=tuple(fixed.items()),
        vary=vary,
        allan_curve=curve,
        source=dict(m),
    )
    if spec.runs > MAX_RUNS:
        raise ValueError(f"devices: {spec.runs} runs (grid x devices) is more than {MAX_RUNS}")
    mcap = keep.get("mcap", [])
    if not isinstance(mcap, list | tuple):
        raise ValueError("keep.mcap: must be a list of run indices")
    idx = tuple(_integer(f"keep.mcap[{i}]", r, lo=0, hi=spec.runs - 1) for i, r in enumerate(mcap))
    return CampaignSpec(**{**spec.__dict__, "mcap": idx})


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and validate a spec file (ValueError naming the field or the file)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"spec: {p} not found") from None
    try:
        data = load_yaml(text)
    except Exception as exc:  # (PyYAML's errors: one line, not a traceback)
        raise ValueError(f"spec: {p} is not valid YAML ({exc.__class__.__name__})") from None
    return parse_spec(data, base_dir=p.parent)
