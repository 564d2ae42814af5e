"""A noisy record: the run's random streams, the worker that draws them, the measured state.

:func:`simulate_record` integrates a record with every configured error source
(:class:`~vibrogyro_ros.core.noise.models.NoiseConfig`) and returns the true and the measured
state (:class:`NoisyRecord`). Its random numbers come from :class:`NoiseStreams`, one
independent stream per source; :func:`noise_worker` gives a thread that draws the normals a
block ahead (the same values, sooner on a second core). :func:`measure` is what the pick-offs
and the ADC make of a true state, here and in sim_node's stream core.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.gaussian import STREAM_CHUNK, NoiseWorker, NormalSource, NormalStream
from vibrogyro_ros.core.noise.common import as_states, check_dt, check_generator
from vibrogyro_ros.core.noise.models import (
    NoiseConfig,
    add_pickoff_noise,
    drive_gains,
    drive_perturbations,
    quantize,
)
from vibrogyro_ros.core.params import Drive, ResonatorParams, ThermalNoise, check_state
from vibrogyro_ros.core.propagator import Block, Propagator


@dataclass(frozen=True, kw_only=True)
class NoisyRecord:
    """A simulated record: the true motion and what the pick-offs and ADC deliver.

    Attributes
    ----------
    t
        Sample times (s), (N,).
    state
        True case-frame state (N, 4) (with thermal motion, without measurement errors).
    measured
        Measured state (N, 4): ``quantize(state + pick-off noise)``.
    force
        Drive force per unit mass actually applied (N, 2) (with drive noise).
    omega_z, phi
        True rate and angle (N,).
    params
        The resonator actually simulated (at the record's temperature).
    """

    t: FloatArray
    state: FloatArray
    measured: FloatArray
    force: FloatArray
    omega_z: FloatArray
    phi: FloatArray
    params: ResonatorParams


@dataclass(frozen=True, kw_only=True)
class NoiseStreams:
    """The random streams of one simulated run: thermal force, pick-offs, drive errors.

    Three independent children of one ``SeedSequence`` (numpy's way to split one seed into
    streams that do not overlap), so no source's draws depend on how many another took:
    switching a source on or off, or changing a block size, leaves the others' noise as it
    was (a paired comparison of one thermal realization with and without pick-off noise).
    The thermal and pick-off normals come from :class:`NormalStream` buffers (drawn on
    ``worker`` ahead of use when one is given; the same values either way); the drive
    errors, one pair per hold interval, straight from their Generator.
    """

    thermal: NormalStream
    pickoff: NormalStream
    drive: np.random.Generator

    @classmethod
    def from_seed(
        cls,
        seed: int | Sequence[int],
        *,
        chunk: int = STREAM_CHUNK,
        worker: NoiseWorker | None = None,
        thermal_total: int | None = None,
        pickoff_total: int | None = None,
        pickoff_scale: tuple[float, float] | None = None,
    ) -> NoiseStreams:
        """The streams of ``SeedSequence(seed)``'s three children.

        ``worker`` draws both normal streams' chunks ahead; ``thermal_total``,
        ``pickoff_total``: the draws each will be asked for, where known; ``pickoff_scale``
        (σ of x and y, σ of ẋ and ẏ) makes the pick-off draws N(0, σ²) for rows of four
        (:class:`NormalStream`'s ``pair_scale``).
        """
        thermal, pickoff, drive = (
            np.random.default_rng(child) for child in np.random.SeedSequence(seed).spawn(3)
        )
        return cls(
            thermal=NormalStream(thermal, chunk=chunk, worker=worker, total=thermal_total),
            pickoff=NormalStream(
                pickoff, chunk=chunk, worker=worker, total=pickoff_total, pair_scale=pickoff_scale
            ),
            drive=drive,
        )


@contextmanager
def noise_worker(enabled: bool | None = None) -> Iterator[NoiseWorker | None]:
    """A :class:`NoiseWorker` for a record's draws, shut down on exit.

    ``enabled=None`` takes one where this process may run on two or more CPUs (on one it
    would only add thread switches); ``False`` gives ``None``, drawing in the caller's
    thread. The draws are the same values either way. On exit, draws not yet started are
    cancelled (their Generators belong to streams that end with the caller's run).
    """
    if enabled is None:
        enabled = available_cpus() >= 2
    if not enabled:
        yield None
        return
    pool = NoiseWorker()
    try:
        yield pool
    finally:
        pool.shutdown()


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


#: Rows per piece in :func:`measure` (64 k draws, 512 kB: resident in L2).
_MEASURE_ROWS = 1 << 14


def measure(
    state: ArrayLike,
    noise: NoiseConfig,
    *,
    dt: float,
    rng: NormalSource,
) -> FloatArray:
    """What the instrument reads for a true state (N, 4): pick-off noise, then the ADC."""
    s = as_states(state)
    if noise.pickoff.is_zero:
        return quantize(s, noise.adc) if not noise.adc.is_identity else np.array(s, copy=True)
    out = np.empty(s.shape)
    # In row pieces that stay in cache; the draws do not depend on the split (even sizes).
    for lo in range(0, s.shape[0], _MEASURE_ROWS):
        piece = out[lo : lo + _MEASURE_ROWS]
        add_pickoff_noise(s[lo : lo + _MEASURE_ROWS], noise.pickoff, dt=dt, rng=rng, out=piece)
        if not noise.adc.is_identity:
            quantize(piece, noise.adc, in_place=True)
    return out


def simulate_record(
    params: ResonatorParams,
    *,
    dt: float,
    omega_z: ArrayLike,
    state0: ArrayLike,
    noise: NoiseConfig,
    rng: np.random.Generator,
    drive: Drive | None = None,
    omega_z0: float | None = None,
    block: int = 1 << 18,
    worker: NoiseWorker | None = None,
) -> NoisyRecord:
    """Simulate ``len(omega_z)`` samples after ``state0`` with every configured error source.

    Parameters
    ----------
    params
        Nominal resonator at the temperature model's reference temperature.
    dt
        Sample step (s).
    omega_z
        Ωz at the samples ``t = (k+1) dt``, k = 0..N−1 (rad/s).
    state0
        Initial case-frame state at t = 0 (true, not measured).
    noise
        The error sources.
    rng
        Seeds the run's random streams (:class:`NoiseStreams`, from four words of it, the
        same four whatever the sources): thermal noise, pick-offs and drive errors each
        draw from their own stream.
    drive
        Nominal drive (``None``: free oscillation).
    omega_z0
        Ωz at t = 0 (default: the first sample, so a constant profile stays constant).
    block
        Samples per propagator step (a multiple of the drive hold when drive noise is on).
    worker
        A :class:`NoiseWorker` (:func:`noise_worker`) that draws the thermal and pick-off
        normals a block ahead while this thread integrates, adds the pick-offs and applies
        the ADC: the same record, sooner on a second core. Nothing of the record is left on
        it when this returns or raises.
    """
    check_generator(rng)
    step = check_dt(dt)
    w = np.asarray(omega_z, dtype=np.float64).reshape(-1)
    n = int(w.shape[0])
    if block < 1:
        raise ValueError(f"block: must be >= 1, got {block!r}")
    p = noise.params_at_temperature(params)
    w0 = (float(w[0]) if n else 0.0) if omega_z0 is None else float(omega_z0)
    noisy_drive = drive is not None and not drive.is_zero and not noise.drive.is_zero
    first_block, per = _block_sizes(noise, noisy_drive=noisy_drive, block=block)
    thermal_on = noise.thermal_noise is not None and (p.c_xx > 0.0 or p.c_yy > 0.0)
    sig = noise.pickoff.sigmas(dt=step)
    noisy_channels = int(np.count_nonzero(sig > 0.0))
    # All four pick-offs, x like y and ẋ like ẏ (the usual case): their σ rides in the
    # Box–Muller radius (on the worker, if any), and a block's reading here is one sum and
    # the ADC. Otherwise measure() scales the draws here.
    folded = noisy_channels == 4 and sig[0] == sig[1] and sig[2] == sig[3]
    # A block's requests are whole chunks (views, no copies), and each stream draws what
    # it will be asked for, no more.
    streams = NoiseStreams.from_seed(
        rng.bit_generator.random_raw(4).tolist(),
        chunk=4 * per,
        worker=worker,
        thermal_total=4 * n if thermal_on else 0,
        pickoff_total=noisy_channels * n,
        pickoff_scale=(float(sig[0]), float(sig[2])) if folded else None,
    )
    prop = Propagator(
        p,
        dt=step,
        state0=check_state(state0),
        omega_z0=w0,
        drive=drive,
        thermal=noise.thermal_noise,
        rng=streams.thermal,
    )
    # The worker begins at once on the first block's draws, in the order they are needed.
    first_draws = 4 * min(first_block, max(n, 1))
    if thermal_on:
        streams.thermal.start(first=first_draws)
    if folded:
        streams.pickoff.start(first=first_draws)
    blocks: list[Block] = []
    measured: list[FloatArray] = []
    k = 0
    try:
        while k < n:
            kk = min(per if k else first_block, n - k)
            held = _drive_errors(noise, kk, dt=step, rng=streams.drive) if noisy_drive else None
            if noise.temperature_ramp == 0.0:
                steps = [
                    prop.step(w[k : k + kk], drive_error=held, drive_error_hold=noise.drive.hold)
                ]
            else:
                prop, steps = _step_ramp(
                    prop,
                    params,
                    w[k : k + kk],
                    k,
                    dt=step,
                    noise=noise,
                    drive=drive,
                    rng=streams.thermal,
                    held=held,
                )
            for blk in steps:
                blocks.append(blk)
                measured.append(measure(blk.state, noise, dt=step, rng=streams.pickoff))
            k += kk
    finally:
        # On an error (a bad rate sample, say) nothing of this record stays on the worker.
        streams.thermal.close()
        streams.pickoff.close()
    return _assemble(blocks, measured, params=p)


def _block_sizes(noise: NoiseConfig, *, noisy_drive: bool, block: int) -> tuple[int, int]:
    """(first, per): samples of a record's first propagator step and of every later one.

    Blocks start on a drive hold and on a temperature hold, so both stay on the global
    sample grid whatever the block size. The first block is an eighth of the others (on
    that unit), whatever the sources, so that the partition, and with it every rounding, is
    the same with a source on or off: with a worker, the caller then waits for the first
    block's draws alone.
    """
    ramp = noise.temperature_ramp != 0.0
    unit = math.lcm(noise.drive.hold if noisy_drive else 1, noise.temperature_hold if ramp else 1)
    per = max(1, block // unit) * unit
    return max(unit, per // 8 // unit * unit), per


def _drive_errors(
    noise: NoiseConfig, samples: int, *, dt: float, rng: np.random.Generator
) -> NDArray[np.complex128]:
    """A block's drive errors: one draw per hold (the block starts on one), as gains.

    Held over its samples (hold = 1: white up to Nyquist), applied by the propagator as an
    input of the linear system.
    """
    n_h = -(-samples // noise.drive.hold)
    alpha, beta = drive_perturbations(noise.drive, n_holds=n_h, dt=dt, rng=rng)
    return drive_gains(alpha, beta)


def _step_ramp(
    prop: Propagator,
    params: ResonatorParams,
    w: FloatArray,
    k: int,
    *,
    dt: float,
    noise: NoiseConfig,
    drive: Drive | None,
    rng: NormalStream,
    held: NDArray[np.complex128] | None,
) -> tuple[Propagator, list[Block]]:
    """A block's rates ``w`` (from record index ``k``) under the temperature ramp.

    Each segment's resonator is ``params`` at the temperature of its middle sample (ωn, ε
    and k_B T follow it), integrated by a new propagator that continues the previous one
    exactly (state, time, Ωz, φ). Returns the last propagator and the segments' blocks.
    """
    step, hold, thold = dt, noise.drive.hold, noise.temperature_hold
    kk = int(w.shape[0])
    blocks = []
    for lo in range(k, k + kk, thold):
        hi = min(lo + thold, k + kk)
        temp = noise.temperature_at(0.5 * (lo + hi + 1) * step)
        seg_p = noise.temperature_model.params_at(params, temperature=temp)
        seg_th = noise.thermal_noise
        if seg_th is not None:
            seg_th = ThermalNoise(temperature=temp, mass=noise.mass)
        prop = Propagator(
            seg_p,
            dt=step,
            state0=prop.state,
            t0=prop.t,
            omega_z0=prop.omega_z,
            phi0=prop.phi,
            drive=drive,
            thermal=seg_th,
            rng=rng,
        )
        # A segment need not start on a drive hold: its holds, and the offset into the
        # first (the block starts on one).
        first_hold, offset = divmod(lo - k, hold)
        seg_gain = None if held is None else held[first_hold : (hi - k - 1) // hold + 1]
        blocks.append(
            prop.step(
                w[lo - k : hi - k],
                drive_error=seg_gain,
                drive_error_hold=hold,
                drive_error_offset=offset,
            )
        )
    return prop, blocks


def _assemble(
    blocks: Sequence[Block], measured: Sequence[FloatArray], *, params: ResonatorParams
) -> NoisyRecord:
    """The record of the propagator's blocks and their measured states, in order."""
    if not blocks:
        return NoisyRecord(
            t=np.empty(0),
            state=np.empty((0, 4)),
            measured=np.empty((0, 4)),
            force=np.empty((0, 2)),
            omega_z=np.empty(0),
            phi=np.empty(0),
            params=params,
        )
    return NoisyRecord(
        t=np.concatenate([b.t for b in blocks]),
        state=np.concatenate([b.state for b in blocks]),
        measured=np.concatenate(measured),
        force=np.concatenate([b.force for b in blocks]),
        omega_z=np.concatenate([b.omega_z for b in blocks]),
        phi=np.concatenate([b.phi for b in blocks]),
        params=params,
    )
