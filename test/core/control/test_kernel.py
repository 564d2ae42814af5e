"""The compiled interval loop is the numpy batch's and the controller's math, to 1e-12.

:mod:`~vibrogyro_ros.core.control.kernel` repeats the controller's loops (PLL, PI, drive,
rebalance, whole angle) and the batch's interval solve in numba. These tests hold the two
together: from the same controller state, one batch of intervals by each path gives the
same loop states, held forces, samples and controller state to 1e-12 of each quantity's
scale, in each mode, with thermal noise, and with the loops saturated; over a whole run of
an anisotropic, cross-damped device the two stay within 1e-12 as well. Skipped without
numba (the numpy path is then the only one).
"""

from __future__ import annotations

import copy
import sys

import numpy as np
import pytest
from _devices import AMPLITUDE, DT, OMEGA_N, SPP, config, isotropic

from vibrogyro_ros.core.control import LOOP_STATES, ClosedLoopStream, kernel, run_closed_loop
from vibrogyro_ros.core.control.batch import IntervalBatch
from vibrogyro_ros.core.control.harmonic import HarmonicStepper
from vibrogyro_ros.core.control.measured import MeasuredController
from vibrogyro_ros.core.control.whole_angle import pattern
from vibrogyro_ros.core.params import ThermalNoise

pytest.importorskip("numba")

THERMAL = ThermalNoise(temperature=300.0, mass=2e-9)
RATE = 30.0
TOL = 1e-12
#: Columns that are angles (rad): their scale is at least 1 rad, whatever their values.
ANGLES = {"theta", "phase", "angle"}
#: The force columns: their scale is the largest force (a null force is a difference).
FORCES = {"gain", "rebalance", "quadrature"}


def _device():  # type: ignore[no-untyped-def]
    return isotropic(
        1e3, k_xx=OMEGA_N**2 * 1.001, k_xy=1e-4 * OMEGA_N**2, c_xy=0.01 * OMEGA_N / 1e3
    )


def _assert_rows(a: np.ndarray, b: np.ndarray, mode: str) -> None:
    """Each loop state within 1e-12 of its scale: its largest value, or its unit's.

    FTR's ``minor`` is the ratio |X|/|Y| (scale 1); whole angle's is q (the amplitude).
    """
    force = float(np.max(np.abs(a[:, [LOOP_STATES.index(k) for k in FORCES]])))
    floors = {k: 1.0 for k in ANGLES} | dict.fromkeys(FORCES, force)
    floors["minor"] = AMPLITUDE if mode == "whole_angle" else 1.0
    for i, name in enumerate(LOOP_STATES):
        scale = max(float(np.max(np.abs(a[:, i]))), floors.get(name, 1e-300))
        assert np.max(np.abs(a[:, i] - b[:, i])) <= TOL * scale, name


def _assert_states(a: np.ndarray, b: np.ndarray) -> None:
    assert np.max(np.abs(a[:, :2] - b[:, :2])) <= TOL * AMPLITUDE
    assert np.max(np.abs(a[:, 2:] - b[:, 2:])) <= TOL * AMPLITUDE * OMEGA_N


def _warm(mode: str, updates: int, **extra: object) -> ClosedLoopStream:
    """A stream run ``updates`` intervals on the numpy path: a controller mid-run."""
    start = (AMPLITUDE, 0.0, 0.0, 0.0) if mode == "whole_angle" else (0.0,) * 4
    stream = ClosedLoopStream(config(mode, 1e3, **extra), dt=DT, state0=start, omega_z0=RATE)
    stream.step(_device(), np.full(updates * SPP, RATE))
    return stream


@pytest.mark.parametrize("mode", ["drive", "ftr", "whole_angle"])
@pytest.mark.parametrize("thermal", [False, True])
@pytest.mark.parametrize("warm", [1, 150])
def test_one_batch_by_each_path_from_the_same_state(
    mode: str, thermal: bool, warm: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """20 intervals from a controller at its start and mid-lock: the same to 1e-12."""
    monkeypatch.setattr(kernel, "ENABLED", False)
    stream = _warm(mode, warm)
    out = {}
    for enabled in (False, True):
        monkeypatch.setattr(kernel, "ENABLED", enabled)
        ctrl = copy.deepcopy(stream.controller)
        stepper = HarmonicStepper(
            DT, thermal=THERMAL if thermal else None, rng=np.random.default_rng(3)
        )
        batch = IntervalBatch(stepper, _device(), RATE, SPP)
        st, fo = np.empty((20 * SPP, 4)), np.empty((20 * SPP, 2))
        rows, held = batch.run(ctrl, stream.state, 20, st, fo)
        out[enabled] = (rows, held, st, fo, ctrl)
    (r0, h0, s0, f0, c0), (r1, h1, s1, f1, c1) = out[False], out[True]
    assert r0.shape == r1.shape == (20, len(LOOP_STATES))
    _assert_rows(r0, r1, mode)
    _assert_states(s0, s1)
    assert np.max(np.abs(f0 - f1)) <= TOL * np.max(np.abs(f0))
    force = max(abs(h.ux) + abs(h.uy) for h in h0)
    for a, b in zip([*h0, c0.held], [*h1, c1.held], strict=True):
        assert abs(a.omega - b.omega) <= TOL * OMEGA_N
        assert abs(a.theta0 - b.theta0) <= TOL
        assert abs(a.ux - b.ux) + abs(a.uy - b.uy) <= TOL * force
    # the controller's state, written back: the next update from the same amplitudes alike
    # (its integrators compared through what they drive, not raw: the PLL's second
    # integrator moves by T kii ψ, 2e5 × the rounding of ψ, and enters ω times T)
    zx, zy = complex(1e-3 * AMPLITUDE, 2e-4 * AMPLITUDE), complex(0.3, 0.9) * AMPLITUDE
    nxt = [np.array([c.update_amplitudes(zx, zy)]) for c in (c0, c1)]
    _assert_rows(np.vstack([r0, nxt[0]]), np.vstack([r1, nxt[1]]), mode)
    assert abs(c0.held.ux - c1.held.ux) + abs(c0.held.uy - c1.held.uy) <= TOL * force


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
@pytest.mark.parametrize("warm", [1, 150])
def test_the_pickoff_corrections_by_each_path(
    mode: str, warm: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A MeasuredController's pick-off errors (1e-3 of A), added by each path: to 1e-12.

    (The numpy path adds them in ``update_amplitudes``, the compiled loop in its own sums.)
    """
    monkeypatch.setattr(kernel, "ENABLED", False)
    stream = _warm(mode, warm)
    errors = np.random.default_rng(6).normal(size=(20 * SPP, 4)) * 1e-3 * AMPLITUDE
    errors[:, 2:] *= OMEGA_N
    out = {}
    for enabled in (False, True):
        monkeypatch.setattr(kernel, "ENABLED", enabled)
        ctrl = MeasuredController(stream.controller.config, dt=DT)
        ctrl.__dict__.update(copy.deepcopy(stream.controller.__dict__))
        ctrl.correct(errors)
        batch = IntervalBatch(HarmonicStepper(DT), _device(), RATE, SPP)
        st, fo = np.empty((20 * SPP, 4)), np.empty((20 * SPP, 2))
        rows, _ = batch.run(ctrl, stream.state, 20, st, fo)
        assert ctrl.stop() == 20
        out[enabled] = (rows, st)
    plain = IntervalBatch(HarmonicStepper(DT), _device(), RATE, SPP).run(
        copy.deepcopy(stream.controller), stream.state, 20, np.empty((20 * SPP, 4)),
        np.empty((20 * SPP, 2)),
    )[0]  # fmt: skip
    (r0, s0), (r1, s1) = out[False], out[True]
    _assert_rows(r0, r1, mode)
    _assert_states(s0, s1)
    # (the errors reach the loop: the rows are not the uncorrected ones)
    minor = LOOP_STATES.index("minor")
    assert np.max(np.abs(r0[:, minor] - plain[:, minor])) > 1e-6 * np.max(np.abs(plain[:, minor]))


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_saturated_loops_take_the_same_branches(mode: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A force limit half what the set point needs: every update clamped, at 0.5 µm."""
    monkeypatch.setattr(kernel, "ENABLED", False)
    stream = _warm(mode, 300, max_force=2.0)
    out = {}
    for enabled in (False, True):
        monkeypatch.setattr(kernel, "ENABLED", enabled)
        ctrl = copy.deepcopy(stream.controller)
        batch = IntervalBatch(HarmonicStepper(DT), _device(), RATE, SPP)
        st, fo = np.empty((50 * SPP, 4)), np.empty((50 * SPP, 2))
        out[enabled] = batch.run(ctrl, stream.state, 50, st, fo)[0]
    assert np.all(out[True][:, LOOP_STATES.index("saturated")] == 1.0)
    _assert_rows(out[False], out[True], mode)


@pytest.mark.parametrize("mode", ["drive", "ftr", "whole_angle"])
def test_a_run_by_each_path(mode: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """300 updates of the anisotropic device with thermal noise: within 1e-12 throughout."""
    start = (AMPLITUDE, 0.0, 0.0, 0.0) if mode == "whole_angle" else (0.0,) * 4
    runs = {}
    for enabled in (False, True):
        monkeypatch.setattr(kernel, "ENABLED", enabled)
        runs[enabled] = run_closed_loop(
            _device(), config(mode, 1e3), dt=DT, n_updates=300, omega_z=RATE, state0=start,
            thermal=THERMAL, rng=np.random.default_rng(4),
        )  # fmt: skip
    a, b = runs[False], runs[True]
    _assert_states(a.state, b.state)
    assert np.max(np.abs(a.force - b.force)) <= TOL * np.max(np.abs(a.force))
    _assert_rows(
        np.stack([a.loop[k] for k in LOOP_STATES], axis=1),
        np.stack([b.loop[k] for k in LOOP_STATES], axis=1),
        mode,
    )
    assert [h.omega for h in a.held] == pytest.approx([h.omega for h in b.held], rel=TOL)


def test_the_switch_and_the_compiled_loop() -> None:
    """Numba present: the compiled loop is there; ``ENABLED`` says whether it is used."""
    assert kernel.compiled() is not None
    assert kernel.available() == kernel.ENABLED


def test_without_numba_the_numpy_path_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without numba importable: no compiled loop, and the same run by the numpy path."""
    args = {"dt": DT, "n_updates": 50, "omega_z": RATE}
    with_numba = run_closed_loop(_device(), config("ftr", 1e3), **args)  # type: ignore[arg-type]
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba raises ImportError
    monkeypatch.delitem(sys.modules, "vibrogyro_ros.core.control.compiled_loop")
    kernel.compiled.cache_clear()
    try:
        assert kernel.compiled() is None
        assert not kernel.available()
        without = run_closed_loop(_device(), config("ftr", 1e3), **args)  # type: ignore[arg-type]
    finally:
        kernel.compiled.cache_clear()
    _assert_states(with_numba.state, without.state)


def test_the_compiled_pattern_is_whole_angle_pattern() -> None:
    """``compiled_loop._pattern`` is a copy (numba's cache follows one file): the same."""
    cl = kernel.compiled()
    assert cl is not None
    rng = np.random.default_rng(5)
    for _ in range(200):
        zx, zy = (complex(*rng.normal(size=2)) * 10.0 ** rng.uniform(-9, -5) for _ in range(2))
        got, want = cl._pattern(zx, zy), pattern(zx, zy)
        scale = abs(zx) + abs(zy)
        assert abs(got[0] - want[0]) <= 1e-14 * scale
        assert abs(got[1] - want[1]) <= 1e-14 * scale
        assert abs(got[2] - want[2]) <= 1e-13 and abs(got[3] - want[3]) <= 1e-13
    assert cl._pattern(0j, 0j) == pattern(0j, 0j)
