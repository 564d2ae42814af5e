"""``vibrogyro trim`` as a subprocess: residuals after trimming, against the known device.

The residual is recomputed here from the simulated suspension (the options given) and the
printed springs by the tuning's definition (negative springs along x, y and the diagonals),
not taken from the code's own "simulated" figures.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vibrogyro_ros.cli.main", "trim", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def _residual(k_xx: float, k_yy: float, k_xy: float, t: dict) -> tuple[float, float]:
    diag = 0.5 * (t["s_plus"] + t["s_minus"])
    kxx, kyy = k_xx - t["s_x"] - diag, k_yy - t["s_y"] - diag
    return 0.5 * (kxx - kyy), k_xy - 0.5 * (t["s_plus"] - t["s_minus"])


@pytest.mark.parametrize(
    ("k_xx", "k_yy", "k_xy"),
    [(10.95, 9.95, 0.5), (9.95, 10.95, 0.5), (10.5, 10.4, -0.2)],
)
def test_trim_removes_h_and_k_xy_to_1e_6_of_omega_n_sq(
    k_xx: float, k_yy: float, k_xy: float
) -> None:
    proc = _run("--k-xx", str(k_xx), "--k-yy", str(k_yy), "--k-xy", str(k_xy), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    wn2 = 0.5 * (k_xx + k_yy)
    assert set(out) >= {"before", "after", "tuning"}
    assert out["before"]["h"] == pytest.approx(0.5 * (k_xx - k_yy), abs=1e-9 * wn2)
    assert out["before"]["k_xy"] == pytest.approx(k_xy, abs=1e-9 * wn2)
    h, kxy = _residual(k_xx, k_yy, k_xy, out["tuning"])
    assert abs(h) <= 1e-6 * wn2 and abs(kxy) <= 1e-6 * wn2
    # the identification after trimming sees the same residual
    assert abs(out["after"]["h"]) <= 1e-6 * wn2 and abs(out["after"]["k_xy"]) <= 1e-6 * wn2
    split = math.hypot(0.5 * (k_xx - k_yy), k_xy) / math.sqrt(wn2) / (2 * math.pi)
    assert out["before"]["split_hz"] == pytest.approx(split, rel=1e-2)
    assert out["after"]["split_hz"] <= 1e-6 * out["before"]["split_hz"]
    # negative springs only
    assert min(out["tuning"][k] for k in ("s_x", "s_y", "s_plus", "s_minus")) >= 0.0


def test_trim_takes_the_identify_options_and_a_preset() -> None:
    proc = _run("--omega", "3", "3.5", "4", "--periods", "40", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert abs(out["after"]["h"]) <= 1e-6 * 10.45
    proc = _run("--preset", "consumer_mems", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    wn2 = (2 * math.pi * 20e3) ** 2
    assert abs(out["after"]["h"]) <= 1e-6 * wn2 and abs(out["after"]["k_xy"]) <= 1e-6 * wn2


def test_a_trim_beyond_the_tuning_range_is_one_line_and_exit_2() -> None:
    proc = _run("--k-xy", "5")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--max-tuning" in proc.stderr


def test_with_pickoff_noise_the_residual_is_within_3_sigma_of_the_identification() -> None:
    """Six seeds of the paper's case 1, σ ≈ 1e-3 of the response: residuals within 3σ.

    Each residual, from the printed springs, within 3σ of the uncertainty trim states for its
    identification; the same seed gives the same springs; and a failed re-identification is
    said, not hidden.
    """
    device = ("--k-xx", "10.95", "--k-yy", "9.95", "--k-xy", "0.5", "--pickoff-noise", "2e-5")
    z = []
    for seed in range(6):
        proc = _run(*device, "--seed", str(seed), "--json")
        assert proc.returncode == 0, proc.stderr
        out = json.loads(proc.stdout)
        h, k = _residual(10.95, 9.95, 0.5, out["tuning"])
        sig = out["uncertainty"]["before"]
        assert sig["sigma_h"] > 0.0 and sig["sigma_k_xy"] > 0.0
        z.append((h / sig["sigma_h"], k / sig["sigma_k_xy"]))
        if out["after"] is None:
            assert "identification" in out["after_error"]
        if seed == 0:
            again = json.loads(_run(*device, "--seed", "0", "--json").stdout)
            assert again["tuning"] == out["tuning"]
    assert max(abs(v) for pair in z for v in pair) <= 3.0
    # not a noise-free trim in disguise: the residuals are of the stated size
    assert max(abs(v) for pair in z for v in pair) > 0.3


def test_a_negative_pickoff_noise_is_one_line_and_exit_2() -> None:
    proc = _run("--pickoff-noise", "-1")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--pickoff-noise" in proc.stderr
