"""The trim's springs, and its residual with pick-off noise against the predicted spread.

The residual after tuning is computed here from the simulated suspension and the springs
by their definition; the spread it is judged against is the identification's own (linear
propagation of the state noise), and its calibration is checked over seeds.
"""

from __future__ import annotations

import numpy as np
import pytest

from vibrogyro_ros.core.identification.campaign import plan_campaign
from vibrogyro_ros.core.identification.trim import Tuning, identify_noisy, tuning_for

FORCING = {"eps": 2.0, "f": 1.0, "omegas": [3.0, 4.0], "periods": 30}


def test_the_springs_are_negative_and_remove_h_and_k_xy() -> None:
    t = tuning_for(h=-0.3, k_xy=0.2, max_spring=1.0)
    assert t.s_x == 0.0 and t.s_y == pytest.approx(0.6) and t.s_minus == 0.0
    dxx, dyy, dxy = t.delta
    assert 0.5 * (dxx - dyy) == pytest.approx(0.3) and dxy == pytest.approx(-0.2)
    with pytest.raises(ValueError, match="^s_x:"):
        Tuning(s_x=-1.0)
    with pytest.raises(ValueError, match="^max_tuning:"):
        tuning_for(h=1.0, k_xy=0.0, max_spring=1.0)


def test_with_pickoff_noise_the_residual_is_within_3_sigma_of_the_predicted_spread() -> None:
    """20 seeds: every residual within 3σ, and the normalized residuals' spread near 1."""
    plan = plan_campaign(k_xx=10.95, k_yy=9.95, k_xy=0.5, **FORCING)
    sigma = 1e-4 * np.array([0.2, 0.2, 0.6, 0.6])  # ~1e-3 of the response, per component
    z = []
    for seed in range(20):
        r = identify_noisy(plan, sigma=sigma, rng=np.random.default_rng(seed))
        t = tuning_for(h=r.identified.h, k_xy=r.identified.k_xy, max_spring=2.0)
        dxx, dyy, dxy = t.delta
        h_res = 0.5 * ((10.95 + dxx) - (9.95 + dyy))
        k_res = 0.5 + dxy
        z.append((h_res / r.sigma_h, k_res / r.sigma_k_xy))
    zz = np.abs(np.asarray(z))
    assert np.max(zz) <= 3.0
    spread = np.sqrt(np.mean(zz**2, axis=0))
    assert np.all((spread > 0.6) & (spread < 1.5))
    assert r.sigma_h > 0.0 and r.sigma_k_xy > 0.0
