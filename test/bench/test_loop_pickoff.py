"""``vibrogyro bench loop_pickoff``: the closed loop's pick-off noise against closed forms.

The whole-angle rate is the difference of θ over an update, so white θ noise of σ an
update gives an Allan deviation ``√3 σ/τ``; σ is the closed form ``σ_d/(A √T)`` of the
demodulated pick-off noise (``σ_d² = (n_x² + n_v²/ω²)/2``). The FTR loop filters the
noise it holds the measured motion against: below that bound. Thermal noise alone: the
thermal limit (the tests of the closed loop hold it to 10 % over longer runs).
"""

from __future__ import annotations

import pytest

from vibrogyro_ros.bench.loop_pickoff import arw_figures, speed_figures


def test_the_pickoff_noise_is_the_white_angle_noise_of_its_closed_form() -> None:
    """0.15 s of the consumer_mems presets, 6 runs (about 1 s)."""
    out = arw_figures(duration=0.15)
    wa, ftr = out["whole_angle"], out["ftr"]
    assert wa["pickoff"]["adev_tau_over_sqrt3"] == pytest.approx(wa["pickoff_angle_noise"], rel=0.1)
    assert 0.2 < ftr["pickoff"]["adev_tau_over_sqrt3"] / ftr["pickoff_angle_noise"] < 1.0
    for mode in (wa, ftr):
        # far above the ARWs at every τ reached: the crossover is minutes away
        assert min(mode["pickoff"]["adev_sqrt_tau"]) > 5 * mode["thermal_limit"]
        assert mode["crossover_s"] > 100.0
        assert mode["thermal"]["adev_sqrt_tau"][-1] == pytest.approx(
            mode["thermal_limit"], rel=0.25
        )


def test_the_speed_figures_are_there() -> None:
    out = speed_figures(repeats=1, samples=32000)
    for mode in ("ftr", "whole_angle"):
        rates = out[mode]["samples_per_s"]
        assert set(rates) == {"none", "thermal", "pickoff", "pickoff_per_sample", "pickoff_adc"}
        assert all(v > 0 for v in rates.values())
