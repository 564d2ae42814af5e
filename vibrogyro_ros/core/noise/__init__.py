"""Error sources of the simulated gyroscope, noisy records and the experiments built on them.

Modules, bottom up: :mod:`~.models` (the error sources and :class:`NoiseConfig`),
:mod:`~.stationary` (steady-state and thermal-equilibrium starts), :mod:`~.record` (the
random streams and :func:`simulate_record`), :mod:`~.experiments` (a record through an
estimator, with its limits), :mod:`~.reports` (an experiment's Allan reading against its
limits, as dicts) and :mod:`~.presets` (a device preset file read into an experiment).
``presets`` is not imported here: it reads a preset through
:mod:`vibrogyro_ros.core.config`, which builds on this package.
"""

from vibrogyro_ros.core.noise.experiments import (
    ForcedExperiment,
    FreeExperiment,
    run_forced,
    run_free,
)
from vibrogyro_ros.core.noise.models import (
    DriveNoise,
    NoiseConfig,
    PickoffNoise,
    Quantizer,
    TemperatureModel,
    add_pickoff_noise,
    bench_sources,
    drive_gains,
    drive_perturbations,
    quantize,
)
from vibrogyro_ros.core.noise.record import (
    NoiseStreams,
    NoisyRecord,
    available_cpus,
    measure,
    noise_worker,
    simulate_record,
)
from vibrogyro_ros.core.noise.stationary import (
    forced_steady_state,
    steady_amplitudes,
    thermal_covariance,
    thermal_state,
)

__all__ = [
    "DriveNoise",
    "ForcedExperiment",
    "FreeExperiment",
    "NoiseConfig",
    "NoiseStreams",
    "NoisyRecord",
    "PickoffNoise",
    "Quantizer",
    "TemperatureModel",
    "add_pickoff_noise",
    "available_cpus",
    "bench_sources",
    "drive_gains",
    "drive_perturbations",
    "forced_steady_state",
    "measure",
    "noise_worker",
    "quantize",
    "run_forced",
    "run_free",
    "simulate_record",
    "steady_amplitudes",
    "thermal_covariance",
    "thermal_state",
]
