"""sim_node's simulator as a stream, free of rclpy: knots and clock in, gap-free blocks out.

sim_node is a thin shell around :class:`SimCore`: it feeds received profile knots and clock
ticks in, asks :meth:`SimCore.next_block` for the next integration block whenever one can be
computed, and publishes what comes out. Everything that decides *what* is simulated lives
here, so that it is unit-tested without DDS and the simulation is a pure function of the
parameters and of the accepted profile knots.

Time rules (see the README, "ROS 2 interface"):

* The simulation advances in fixed blocks of ``batch_samples`` samples of ``dt``; a block is
  computed only when Ωz is known over all of it: with ``rate_source="profile"`` the profile
  knots received must cover the block (no extrapolation), and when an external clock is
  followed the block must end at or before the latest clock time.
* The first published sample is the initial state at ``t0``; consecutive batches join with
  no gap (``next.t[0] == last.t[-1] + dt``).
* In ``identify`` mode each test of :meth:`SimConfig.schedule` starts from the initial state
  with the forcing (28) restarted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.closed_loop_sim import ClosedLoopSim
from vibrogyro_ros.core.config import IdentifyTest, SimConfig
from vibrogyro_ros.core.noise import NoiseStreams, drive_gains, drive_perturbations, measure
from vibrogyro_ros.core.params import Drive, check_state
from vibrogyro_ros.core.pickoff_readout import DelayLine, NoisyPickoffs
from vibrogyro_ros.core.profile import FollowerConfig, ProfileFollower
from vibrogyro_ros.core.propagator import Propagator


@dataclass(frozen=True)
class SimBlock:
    """One published integration block (samples in time order).

    ``state`` is what the instrument reads (pick-off noise and ADC applied, when configured):
    what ``mass_state_batch`` and ``mass_state`` carry. ``true_state`` is the resonator's
    actual motion (the same array when no measurement error is configured); ``omega`` and
    ``phi`` are the truth of ``imu_truth``. ``force`` is the drive actually applied (with
    drive noise, when configured).
    """

    t: FloatArray
    state: FloatArray
    force: FloatArray
    omega: FloatArray  # (N, 3) true (Ωx, Ωy, Ωz)
    phi: FloatArray
    true_state: FloatArray | None = None
    #: closed-loop modes: the loop states of the updates completed in the block
    #: (:data:`~vibrogyro_ros.core.closed_loop_sim.LOOP_FIELDS` columns)
    loop: FloatArray | None = None

    @property
    def truth(self) -> FloatArray:
        """The true case-frame state (N, 4)."""
        return self.state if self.true_state is None else self.true_state


@dataclass(kw_only=True)
class SimCore:
    """The simulator as a stream: knots and clock in, gap-free blocks out.

    Mutable stream state owned by one node; the configuration is frozen.

    Randomness: one independent stream per source, spawned from ``noise_seed``
    (:class:`~vibrogyro_ros.core.noise.NoiseStreams`) when a source first needs it. Each
    stream is consumed in the samples' order, so the blocks are a pure function of the
    parameters: the same parameters and seed give the same samples whatever DDS does, and
    whatever the batch size (tested), since no source's draws depend on how many another
    one took.
    """

    config: SimConfig
    follower: ProfileFollower = field(init=False)
    clock_limit: float | None = None  # latest external clock time, when one is followed
    _prop: Propagator | None = None
    _test: int = 0
    _started: bool = False
    _n: int = 0  # samples published
    _noise: NoiseStreams | None = None
    _drive: Drive | None = None  # nominal drive of the current segment
    # drive errors of hold intervals _gain0, _gain0 + 1, ... (the ones drawn, not yet done)
    _gains: ComplexArray = field(default_factory=lambda: np.zeros(0, dtype=np.complex128))
    _gain0: int = 0
    _loop: ClosedLoopSim | None = None  # the closed-loop modes' controller and resonator
    _pickoffs: NoisyPickoffs | None = None  # what its controller reads, when not the truth
    _delay: DelayLine | None = None  # open loop: the readout's latency (pickoff_delay)

    def __post_init__(self) -> None:
        self.follower = ProfileFollower(
            config=FollowerConfig(omega_limit=_rate_limit(self.config), t_start=0.0)
        )

    @property
    def t(self) -> float:
        """Time of the last published sample (``0`` before the first block)."""
        return self._n_time(self._n - 1) if self._n else 0.0

    @property
    def samples(self) -> int:
        """Samples published so far."""
        return self._n

    @property
    def done(self) -> bool:
        """True once the configured duration (or the identification tests) is simulated."""
        return self._started and self.t >= self.config.end_time - 0.5 * self.config.dt

    def _n_time(self, k: int) -> float:
        # sample k at k·dt (no accumulated round-off), as the Propagator's own times
        return k * self.config.dt

    def _sources(self) -> NoiseStreams:
        # created on first use only: a noise-free run never owns (or draws from) one
        if self._noise is None:
            self._noise = NoiseStreams.from_seed(self.config.noise_seed)
        return self._noise

    def _propagator(
        self,
        *,
        state0: ArrayLike,
        t0: float,
        omega_z0: float,
        phi0: float,
        drive: Drive | None,
    ) -> Propagator:
        """A propagator of the true resonator (at its temperature, with thermal noise)."""
        cfg = self.config
        thermal = cfg.thermal
        return Propagator(
            cfg.true_params,
            dt=cfg.dt,
            state0=state0,
            t0=t0,
            omega_z0=omega_z0,
            phi0=phi0,
            drive=drive,
            thermal=thermal,
            rng=self._sources().thermal if thermal is not None else None,
        )

    def _continue(self, drive: Drive | None) -> None:
        """Replace the propagator by one with ``drive`` continuing the current motion."""
        prop = self._prop
        assert prop is not None
        self._prop = self._propagator(
            state0=prop.state, t0=prop.t, omega_z0=prop.omega_z, phi0=prop.phi, drive=drive
        )

    def check_reconfigure(self, config: SimConfig) -> None:
        """Raise ValueError (naming a parameter) if :meth:`reconfigure` would refuse ``config``.

        Only parameters that keep the time grid may change (damping, drive, constant rate,
        temperature): a different ``dt``, mode, batch size, schedule or noise seed is
        refused (the node declares those read-only). Nor may the resonator's lowest natural
        frequency fall to the rate it is turning at, or to a profile knot already held.
        """
        old = self.config
        for name in (
            "mode", "samples_per_period", "batch_samples", "rate_source", "noise_seed",
            "pickoff_delay",
        ):  # fmt: skip
            if getattr(config, name) != getattr(old, name):
                raise ValueError(f"{name}: cannot change while running")
        if config.dt != old.dt or config.schedule() != old.schedule():
            raise ValueError("omega_n: the time grid cannot change while running")
        if config.closed_loop and config.measures != old.measures:
            # the closed loop's readout is chosen at the start (no readout: the exact path)
            raise ValueError(
                "pickoff_position_density: pick-off noise and ADC cannot be switched on or off "
                "while running in closed loop"
            )
        limit = _rate_limit(config)
        held = max(self.follower.max_abs(), abs(self._prop.omega_z) if self._prop else 0.0)
        if not held < limit:
            name = next(
                (n for n in ("temperature", "h", "k_xy") if getattr(config, n) != getattr(old, n)),
                "temperature",
            )
            raise ValueError(
                f"{name}: would bring the lowest natural frequency to {limit:.6g} rad/s, not "
                f"above the rate |Ωz| = {held:.6g} rad/s the simulation has reached or holds"
            )

    def reconfigure(self, config: SimConfig) -> None:
        """Apply new parameters from the next block on, continuing the current state.

        ValueError as :meth:`check_reconfigure` says. The run's random streams carry on.
        """
        self.check_reconfigure(config)
        self.follower.limit_to(_rate_limit(config))
        self.config = config
        if self._prop is None:
            return
        test = config.schedule()[self._test] if config.mode == "identify" else None
        self._drive = config.drive_at(test)
        self._continue(self._drive)

    def push_knot(self, t: float, omega_z: float) -> str | None:
        """Offer a profile knot; return the rejection reason or None."""
        return self.follower.push(t, omega_z)

    def _rate(self, times: FloatArray) -> FloatArray | None:
        cfg = self.config
        if self.clock_limit is not None and times.size and times[-1] > self.clock_limit:
            return None
        if cfg.mode == "identify":
            return np.zeros(times.shape)
        if cfg.rate_source == "parameter":
            return np.full(times.shape, cfg.omega_z)
        if not self.follower.covers(float(times[0]), float(times[-1])):
            return None
        return self.follower.sample(times)

    def _new_propagator(self, *, t0: float, omega_z0: float, test: IdentifyTest | None) -> None:
        cfg = self.config
        self._drive = cfg.drive_at(test)
        # a new identification test within a hold interval keeps that interval's errors
        self._prop = self._propagator(
            state0=cfg.initial_state,
            t0=t0,
            omega_z0=omega_z0,
            phi0=0.0,
            drive=self._drive,
        )

    def _interval_gains(self, first: int, last: int) -> ComplexArray:
        """Drive errors ``g = (1 + α) e^{iβ} − 1`` of hold intervals ``first … last``.

        Intervals are drawn once, in order, from the run's generator (so the values do not
        depend on the batch size); earlier intervals than ``first`` are dropped.
        """
        cfg = self.config
        drawn = self._gain0 + self._gains.shape[0] - 1  # last interval drawn so far
        if last > drawn:  # draw the missing ones, in order
            alpha, beta = drive_perturbations(
                cfg.noise.drive, n_holds=last - drawn, dt=cfg.dt, rng=self._sources().drive
            )
            self._gains = np.concatenate((self._gains, drive_gains(alpha, beta)))
        if first > self._gain0:  # earlier intervals are done with
            self._gains = self._gains[first - self._gain0 :]
            self._gain0 = first
        out: ComplexArray = self._gains[first - self._gain0 : last - self._gain0 + 1]
        return out

    def _step(self, w: FloatArray, *, k_first: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Integrate the steps into samples ``k_first …`` (Ωz ``w`` there): state, force, φ."""
        cfg = self.config
        prop = self._prop_now()
        if not (cfg.drive_noisy and self._drive is not None) or not w.size:
            blk = prop.step(w)
            return blk.state, blk.force, blk.phi
        # The steps into samples k_first … k_first + n − 1 are those of hold intervals
        # (k − 1) // hold: passed held, one value per interval, with the first interval's
        # samples before this block as the offset (no per-sample gains).
        hold = cfg.noise.drive.hold
        first, offset = divmod(k_first - 1, hold)
        last = (k_first + w.size - 2) // hold
        gain = self._interval_gains(first, last)
        blk = prop.step(w, drive_error=gain, drive_error_hold=hold, drive_error_offset=offset)
        return blk.state, blk.force, blk.phi

    def _prop_now(self) -> Propagator:
        prop = self._prop
        assert prop is not None
        return prop

    def _last_index(self) -> int | None:
        """Index of the last sample of the current segment (duration or identification test)."""
        cfg = self.config
        tests = cfg.tests
        if tests:
            return round(tests[self._test].t_end(cfg.dt) / cfg.dt)
        if math.isinf(cfg.end_time):
            return None
        return round(cfg.end_time / cfg.dt)

    def next_block(self) -> SimBlock | None:
        """Integrate and return the next block, or None if its Ωz (or clock) is not there yet."""
        cfg = self.config
        if self.done:
            return None
        k0 = self._n
        k1 = k0 + cfg.batch_samples - 1
        last = self._last_index()
        if last is not None:
            k1 = min(k1, last)
        # sample k is at k·dt exactly: the times published are these, not a running sum
        times = np.arange(k0, k1 + 1, dtype=np.float64) * cfg.dt
        w = self._rate(times)
        if w is None:
            return None
        if cfg.closed_loop:
            return self._closed_loop_block(times, w, k1)
        tests = cfg.tests
        if not self._started:
            self._new_propagator(t0=0.0, omega_z0=float(w[0]), test=tests[0] if tests else None)
            prop = self._prop_now()
            f0 = np.zeros((1, 2))
            if prop.drive is not None:
                noisy = cfg.drive_noisy and self._drive is not None
                # the force of sample 0 is hold interval 0's, as the first step's
                g0 = self._interval_gains(0, 0) if noisy else None
                f0 = prop.drive.force(times[:1], gain=g0)
            st, fo, ph = self._step(w[1:], k_first=1)
            s0 = check_state(cfg.initial_state)[None, :]
            state = np.vstack((s0, st))
            force = np.vstack((f0, fo))
            phi = np.concatenate(([0.0], ph))
            self._started = True
        else:
            state, force, phi = self._step(w, k_first=k0)
        self._n = k1 + 1
        self.follower.release(float(times[-1]))
        if tests and self._test + 1 < len(tests) and last is not None and k1 == last:
            # next identification test: the forcing (28) restarts from the initial state
            self._test += 1
            self._new_propagator(t0=float(times[-1]), omega_z0=0.0, test=tests[self._test])
        p = cfg.params
        omega = np.column_stack((np.full(times.size, p.omega_x), np.full(times.size, p.omega_y), w))
        if not cfg.measures:
            return SimBlock(t=times, state=state, force=force, omega=omega, phi=phi)
        # what the instrument reads: pick-off noise, then the ADC (the truth stays here),
        # of the state pickoff_delay samples back
        seen = state
        if cfg.pickoff_delay:
            if self._delay is None:
                self._delay = DelayLine(cfg.pickoff_delay)
            seen = self._delay.shift(state)
        read = measure(seen, cfg.noise, dt=cfg.dt, rng=self._sources().pickoff)
        return SimBlock(t=times, state=read, force=force, omega=omega, phi=phi, true_state=state)

    def _closed_loop_block(self, times: FloatArray, w: FloatArray, k1: int) -> SimBlock:
        """The next block of the closed-loop modes: the controller runs in the device."""
        cfg = self.config
        if self._loop is None:
            self._loop = ClosedLoopSim(
                cfg.control_config, dt=cfg.dt, state0=cfg.initial_state, omega_z0=float(w[0]),
                thermal=cfg.thermal,
                rng=self._sources().thermal if cfg.thermal is not None else None,
                pickoffs=self._readout(),
            )  # fmt: skip
            out = self._loop.start(cfg.true_params, w)
            self._started = True
        else:
            if self._pickoffs is not None and self._pickoffs.noise is not cfg.noise:
                self._pickoffs.configure(cfg.noise)  # runtime pick-off / ADC changes
            out = self._loop.step(cfg.true_params, w)
        self._n = k1 + 1
        self.follower.release(float(times[-1]))
        p = cfg.params
        omega = np.column_stack((np.full(times.size, p.omega_x), np.full(times.size, p.omega_y), w))
        return SimBlock(
            t=times, state=out.state, force=out.force, omega=omega, phi=out.phi, loop=out.loop,
            true_state=out.true_state,
        )  # fmt: skip

    def _readout(self) -> NoisyPickoffs | None:
        cfg = self.config
        if cfg.measures:
            self._pickoffs = NoisyPickoffs(
                cfg.noise, dt=cfg.dt, rng=self._sources().pickoff, delay=cfg.pickoff_delay
            )
        return self._pickoffs


def _rate_limit(config: SimConfig) -> float:
    """The rates the simulation may take: below both the nominal and the true ω_min.

    The propagator runs the true resonator (moved by the temperature model), the estimators
    the nominal one: a rate must be below the lowest natural frequency of both.
    """
    return min(config.params.omega_min, config.true_params.omega_min)


def output_indices(*, k0: int, n: int, decimation: int) -> NDArray[np.intp]:
    """Select the indices within a block (first sample ``k0``) of the decimated outputs.

    Sample ``k`` is published on ``mass_state`` and ``imu_truth`` when
    ``k % decimation == decimation // 2``: the reference sample of the free estimator's
    output interval, so ``imu`` and ``imu_truth`` share stamps in the free modes.
    """
    m = max(1, int(decimation))
    first = (m // 2 - k0) % m
    return np.arange(first, n, m, dtype=np.intp)
