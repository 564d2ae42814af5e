"""Device presets: a parameter file read into a forced experiment and its error sources.

A preset (``vibrogyro_ros/config/presets/*.yaml``) is a standard ROS 2 parameter file with
sim_node's parameter names, error sources included
(:data:`~vibrogyro_ros.core.config.NOISE_FIELDS`). :func:`load_preset`
reads its parameters; :func:`build` reads them as sim_node does
(:func:`~vibrogyro_ros.core.config.sim_config_from_parameters`) into the run's
:class:`~vibrogyro_ros.core.noise.ForcedExperiment` and the selected :data:`SOURCES`.

Not imported by the package's ``__init__``: it builds on :mod:`vibrogyro_ros.core.config`,
which builds on the noise models.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml

from vibrogyro_ros.contract import CLOSED_LOOP_MODES
from vibrogyro_ros.core.config import sim_config_from_parameters
from vibrogyro_ros.core.files import MAX_PARAMS_BYTES, read_text
from vibrogyro_ros.core.noise.experiments import ForcedExperiment
from vibrogyro_ros.core.noise.models import (
    DriveNoise,
    NoiseConfig,
    PickoffNoise,
    Quantizer,
    TemperatureModel,
)
from vibrogyro_ros.core.paramfile import load_yaml

PRESET_DIR = Path(__file__).resolve().parents[2] / "config" / "presets"
#: Error sources a preset's experiment can switch on.
SOURCES = ("thermal", "pickoff", "adc", "drive", "temperature")
#: What a noise preset must state (the rest has sim_node's defaults).
REQUIRED = ("omega_n", "eps", "mass", "drive_amplitude", "omega_z")


class OverrideError(ValueError):
    """A value given in place of a preset's ``parameter`` is refused, for ``reason``.

    Its message is the parameter's own (``"name: reason"``), as for the preset's value.
    """

    def __init__(self, parameter: str, reason: str) -> None:
        super().__init__(f"{parameter}:{reason}")
        self.parameter = parameter
        self.reason = reason


def noise_presets() -> list[str]:
    """The device presets (forced mode), without their closed-loop variants ``DEVICE_MODE``."""
    loops = tuple(f"_{m}" for m in CLOSED_LOOP_MODES)
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml") if not p.stem.endswith(loops))


def preset_path(name: str) -> Path:
    """The parameter file of a preset name, or ``name`` itself when it is a path."""
    path = Path(name)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return path
    return PRESET_DIR / f"{name}.yaml"


def load_preset(name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of a preset file (``/**`` or the first node's section)."""
    path = preset_path(name)
    if not path.exists():
        names = noise_presets()
        raise ValueError(f"no preset {name!r} (known: {', '.join(names) or 'none'})")
    # a regular file under the cap (core.files): a FIFO or /dev/zero is refused, never read
    text = read_text(path, what="preset", cap=MAX_PARAMS_BYTES)
    try:
        doc = load_yaml(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict) or not doc:
        raise ValueError(f"{path}: not a ROS 2 parameter file")
    section = doc.get("/**", next(iter(doc.values())))
    params = section.get("ros__parameters") if isinstance(section, dict) else None
    if not isinstance(params, dict):
        raise ValueError(f"{path}: no ros__parameters section")
    if params.get("mode", "forced") != "forced":
        raise ValueError(f"{path}: mode {params.get('mode')!r}: noise presets use mode forced")
    return params


def build(
    params: dict[str, Any],
    *,
    sources: Sequence[str],
    periods: int,
    samples_per_period: int | None = None,
    rate: float | None = None,
    temperature: float | None = None,
    temperature_ramp: float = 0.0,
    seed: int | None = None,
) -> tuple[ForcedExperiment, NoiseConfig, int]:
    """The forced experiment, noise configuration and seed of a preset and selected sources.

    The preset is read as sim_node reads its parameters (:func:`sim_config_from_parameters`,
    the same checks and messages); ``samples_per_period``, ``rate`` (``omega_z``),
    ``temperature`` and ``seed`` (``noise_seed``) stand in for the preset's values, a
    refused one raising :class:`OverrideError`. The experiment is the run's
    :meth:`~vibrogyro_ros.core.config.SimConfig.forced_experiment`, whose limits apply.
    The seed is ``seed`` or the preset's ``noise_seed``.
    """
    given = {
        "samples_per_period": samples_per_period,
        "temperature": temperature,
        "noise_seed": seed,
        "omega_z": rate,
    }
    over: dict[str, Any] = {k: v for k, v in given.items() if v is not None}
    for key in REQUIRED:
        if key not in params and key not in over:  # (a given value stands in: rate)
            raise ValueError(f"preset: missing parameter {key!r}")
    try:
        cfg = sim_config_from_parameters({**params, **over, "mode": "forced"})
    except ValueError as exc:
        name, _, why = str(exc).partition(":")
        if name in over:
            raise OverrideError(name, why) from None
        raise
    exp = cfg.forced_experiment(rate=rate)
    if exp is None:
        raise ValueError(
            "preset: noise presets need the open-loop, mode-matched forced mode (h = 0, "
            "k_xy = 0, drive_omega 0 = omega_n)"
        )
    base = cfg.noise
    noise = replace(
        base,
        thermal="thermal" in sources,
        pickoff=base.pickoff if "pickoff" in sources else PickoffNoise(),
        adc=base.adc if "adc" in sources else Quantizer(),
        drive=base.drive if "drive" in sources else DriveNoise(),
        temperature_model=base.temperature_model
        if "temperature" in sources
        else TemperatureModel(reference_temperature=base.temperature_model.reference_temperature),
        temperature_ramp=temperature_ramp,
    )
    return replace(exp, periods=periods), noise, cfg.noise_seed
