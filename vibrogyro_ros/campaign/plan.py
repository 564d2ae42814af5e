"""From a spec and a run index to that run's validated configurations: what a job runs.

A run's parameters are merged exactly as ``vibrogyro run`` merges them
(:class:`~vibrogyro_ros.runner.options.RunOptions`: ``config/<mode>.yaml``, the spec's
``base``, then the spec's fixed and varied values as the last, node-specific file), and
read into the cores' configurations by the nodes' own ``build_config`` functions: so the
job (:mod:`vibrogyro_ros.campaign.job`) runs the configuration the nodes would run.

Randomness (``docs/campaigns.md``): the root ``SeedSequence(seed)`` is spawned twice over,
``spawn_key=(0, d, q)`` for device ``d``'s draw of quantity ``q`` (:func:`quantity_key`
of its name: the same device at every grid point, and a draw that depends neither on the
order of ``vary`` nor on the other quantities) and ``spawn_key=(1, i)`` for run ``i``'s
``noise_seed``; so the rows depend on
the spec only, never on the number of workers or the order of completion.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vibrogyro_ros.campaign.spec import CampaignSpec, Varied
from vibrogyro_ros.core.config import EstimatorNodeConfig, SimConfig
from vibrogyro_ros.core.noise.presets import preset_path
from vibrogyro_ros.core.profile import RateProfile

#: Largest noise seed (the parameter's range).
_SEED_MAX = 2**31 - 1


@dataclass(frozen=True, kw_only=True)
class RunSetup:
    """One run's configurations (picklable: what a Dask task receives)."""

    index: int
    device: int
    point: int
    noise_seed: int
    values: tuple[tuple[str, float], ...]  # the varied quantities' values, spec order
    sim: SimConfig
    estimator: EstimatorNodeConfig
    decimation: int
    profile: RateProfile | None
    knot_spacing: float
    settle: float
    chunk_samples: int
    allan_curve: bool
    frame_id: str = ""
    estimator_frame_id: str = ""

    @property
    def total_samples(self) -> int:
        """Samples of the whole run (the initial one included)."""
        return round(self.sim.end_time / self.sim.dt) + 1

    @property
    def chunks(self) -> int:
        """Tasks the run is split into."""
        return max(1, math.ceil(self.total_samples / self.chunk_samples))


@dataclass(frozen=True, kw_only=True)
class InvalidRun:
    """A run whose drawn parameters no configuration accepts: a row saying why."""

    index: int
    device: int
    point: int
    noise_seed: int
    values: tuple[tuple[str, float], ...]
    error: str


def quantity_key(name: str) -> int:
    """A parameter name as a spawn key: the first 4 bytes of its SHA-256 (stable)."""
    return int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:4], "big")


def device_rng(spec: CampaignSpec, device: int, name: str) -> np.random.Generator:
    """The generator of device ``device``'s draw of the varied quantity ``name``."""
    key = (0, device, quantity_key(name))
    return np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=key))


def run_noise_seed(spec: CampaignSpec, index: int) -> int:
    """Run ``index``'s ``noise_seed``: from its own SeedSequence (or the spec's fixed one)."""
    fixed = dict(spec.fixed)
    if "noise_seed" in fixed:
        return int(fixed["noise_seed"])
    ss = np.random.SeedSequence(spec.seed, spawn_key=(1, index))
    return int(ss.generate_state(1, np.uint32)[0]) & _SEED_MAX


def _draw(v: Varied, rng: np.random.Generator, nominal: float) -> float:
    """One value of a distribution (nominal: the base value, the default centre)."""
    if v.dist == "normal":
        mean = v.arg("mean")
        mean = nominal if mean is None else mean
        std = v.arg("std")
        std = abs(mean) * float(v.arg("rel_std") or 0.0) if std is None else std
        return float(rng.normal(mean, std))
    if v.dist == "uniform":
        return float(rng.uniform(float(v.arg("low") or 0.0), float(v.arg("high") or 0.0)))
    median = v.arg("median")
    median = nominal if median is None else median
    return float(median * math.exp(float(v.arg("sigma") or 0.0) * rng.standard_normal()))


class Planner:
    """Builds the :class:`RunSetup` of each run index of a spec."""

    def __init__(self, spec: CampaignSpec) -> None:
        from vibrogyro_ros.runner.options import RunOptions

        self.spec = spec
        base = str(preset_path(spec.base)) if spec.base else None
        if base is not None and not Path(base).is_file():
            raise ValueError(f"base: no preset or parameter file {spec.base!r}")
        self._base = RunOptions(mode=spec.node_mode, duration=spec.duration, params_file=base)
        self._nominal = {
            node: self._base.node_parameters(node) for node in ("sim_node", "estimator_node")
        }

    def nominal(self, name: str, target: str) -> float:
        """The base value of a parameter (the merged files', else the table default)."""
        from vibrogyro_ros.core.parameters import defaults

        node = "estimator_node" if target == "estimator" else "sim_node"
        for n in (node, "estimator_node", "sim_node"):
            if name in self._nominal[n]:
                return float(self._nominal[n][name])
            if name in defaults(n):
                return float(defaults(n)[name])
        raise ValueError(f"vary.{name}: no base value")

    def values(self, index: int) -> tuple[tuple[str, float], ...]:
        """The varied quantities' values of run ``index``, in spec order."""
        spec = self.spec
        point, device = divmod(index, spec.devices)
        grid = spec.grid_values(point)
        out = []
        for v in spec.vary:
            if v.is_grid:
                out.append((v.name, grid[v.name]))
            else:
                rng = device_rng(spec, device, v.name)
                x = _draw(v, rng, self.nominal(v.name, v.target))
                # an integer parameter gets an integer (the nodes' validators are exact)
                out.append((v.name, round(x) if isinstance(self._nominal_type(v.name), int) else x))
        return tuple(out)

    def options(self, index: int) -> Any:
        """Run ``index``'s :class:`~vibrogyro_ros.runner.options.RunOptions`.

        As ``vibrogyro run`` would take them: the spec's values as the last, node-specific file.
        """
        from vibrogyro_ros.runner.options import RunOptions

        spec = self.spec
        sim_over: dict[str, Any] = dict(spec.fixed)
        est_over: dict[str, Any] = dict(spec.fixed)
        sim_over["noise_seed"] = run_noise_seed(spec, index)
        targets = {v.name: v.target for v in spec.vary}
        for name, value in self.values(index):
            if targets[name] in ("both", "sim"):
                sim_over[name] = value
            if targets[name] in ("both", "estimator"):
                est_over[name] = value
        return RunOptions(
            mode=spec.node_mode,
            duration=spec.duration,
            params_file=self._base.params_file,
            overrides={"sim_node": sim_over, "estimator_node": est_over},
        )

    def run_config(self, index: int) -> dict[str, Any]:
        """Run ``index``'s configuration in a recording's form (``vibrogyro run``'s keys)."""
        out = self.options(index).recorded_config()
        out["campaign"] = {"run": index, "values": dict(self.values(index))}
        return out

    def setup(self, index: int) -> RunSetup | InvalidRun:
        """Run ``index``'s configurations, or why its drawn parameters are refused."""
        point, device = divmod(index, self.spec.devices)
        values = self.values(index)
        seed = run_noise_seed(self.spec, index)
        try:
            return self._build(index, device, point, seed, values, self.options(index))
        except (ValueError, TypeError) as exc:
            return InvalidRun(
                index=index,
                device=device,
                point=point,
                noise_seed=seed,
                values=values,
                error=str(exc),
            )

    @staticmethod
    def _nominal_type(name: str) -> Any:
        from vibrogyro_ros.core.parameters import defaults

        for node in ("sim_node", "estimator_node"):
            if name in defaults(node):
                return defaults(node)[name]
        return 0.0

    def _build(
        self,
        index: int,
        device: int,
        point: int,
        seed: int,
        values: tuple[tuple[str, float], ...],
        opt: Any,
    ) -> RunSetup:
        # the nodes' own readers of their parameters (the same checks, the same messages)
        from vibrogyro_ros.nodes import profile_node, sim_node
        from vibrogyro_ros.nodes.estimator_node import build_config as estimator_config
        from vibrogyro_ros.replay import estimator_values

        spec = self.spec
        sim_vals = {p.name: p.default for p in sim_node.ALL_PARAMS}
        sim_vals.update({k: v for k, v in opt.node_parameters("sim_node").items() if k in sim_vals})
        shell = sim_node.build_config(sim_vals)
        sim = shell.sim
        if sim.mode != spec.node_mode:
            raise ValueError(f"base: sets mode {sim.mode!r}, the spec's mode is {spec.mode!r}")
        if math.isinf(sim.end_time):
            raise ValueError("duration: a run needs a finite duration")
        est_cfg = {"estimator_node": {"ros__parameters": opt.node_parameters("estimator_node")}}
        est_shell = estimator_config(estimator_values(est_cfg, None))
        est = est_shell.core
        profile: RateProfile | None = None
        spacing = 0.0
        if sim.follows_profile:
            pv = {p.name: p.default for p in profile_node.PROFILE_PARAMS}
            pv.update({k: v for k, v in opt.node_parameters("profile_node").items() if k in pv})
            pc = profile_node.build_config(pv)
            profile, spacing = pc.profile, pc.knot_spacing
        # whole batches per chunk: the chunk boundaries fall between sim_node's blocks
        batches = max(1, round(spec.chunk / (sim.batch_samples * sim.dt)))
        return RunSetup(
            index=index,
            device=device,
            point=point,
            noise_seed=seed,
            values=values,
            sim=sim,
            estimator=est,
            decimation=shell.decimation,
            profile=profile,
            knot_spacing=spacing,
            settle=sim.settling_time if spec.settle is None else spec.settle,
            chunk_samples=batches * sim.batch_samples,
            allan_curve=spec.allan_curve,
            frame_id=shell.frame_id,
            estimator_frame_id=est_shell.frame_id,
        )
