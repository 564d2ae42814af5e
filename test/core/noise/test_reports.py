"""Reports of core/noise/reports.py: the Allan round trip of every device preset.

Thermal noise only → measured / theoretical Allan deviation in [0.9, 1.1]; pick-off noise
only → within 10 % of the Cramér–Rao curve. Four fixed seeds each; the stated confidence is
the 99 % Student-t interval of the mean ratio, which must lie inside the band.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from vibrogyro_ros.core.noise.presets import build, load_preset
from vibrogyro_ros.core.noise.reports import forced_report

PRESETS = ("paper_model", "consumer_mems", "tactical_high_q")


def _ci99(r: np.ndarray) -> tuple[float, float]:
    half = stats.t.ppf(0.995, r.size - 1) * float(np.std(r, ddof=1)) / math.sqrt(r.size)
    return float(np.mean(r)) - half, float(np.mean(r)) + half


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("source", ["thermal", "pickoff"])
def test_preset_allan_round_trip(name: str, source: str) -> None:
    # 20000 periods at 8 samples per period: the paper model (Q = 1.6) shows the white ARW
    # over three decades; the high-Q presets the √τ rise of their thermal curve (τ ≪ 2Q/ω),
    # which measures the same N. Pick-off noise is white at every τ.
    exp, noise, _ = build(load_preset(name), sources=(source,), periods=20000, samples_per_period=8)
    r = np.asarray(
        [forced_report(exp, noise, np.random.default_rng(seed))["allan_ratio"] for seed in range(4)]
    )
    lo, hi = _ci99(r)
    assert lo > 0.9 and hi < 1.1, (r, lo, hi)
