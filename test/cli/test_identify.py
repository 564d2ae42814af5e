"""``vibrogyro identify`` run as a subprocess, checked against independent expectations.

The expected numbers are the paper's printed tables (digest §6, with the digest's 9.4936
correction) and the true stiffness of the simulated suspension, never values recomputed by
the code under test.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

PAPER_CASE_1 = {
    3.0: [("0.5", "8.5064", "-1.4436"), ("0.5", "10.45", "0.5"),
          ("-0.5", "7.55", "-0.5"), ("-0.5", "9.4936", "1.4436")],
    4.0: [("0.5", "10.45", "0.5"), ("0.5", "15.485", "5.535"),
          ("-0.5", "16.515", "-5.535"), ("-0.5", "21.55", "-0.5")],
}  # fmt: skip
PAPER_CASE_2 = {
    3.0: [("0.5", "7.55", "-0.5"), ("0.5", "9.4936", "1.4436"),
          ("-0.5", "8.5064", "-1.4436"), ("-0.5", "10.45", "0.5")],
    4.0: [("0.5", "16.515", "-5.535"), ("0.5", "21.55", "-0.5"),
          ("-0.5", "10.45", "0.5"), ("-0.5", "15.485", "5.535")],
}  # fmt: skip


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vibrogyro_ros.cli.main", "identify", *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def _json(*args: str) -> dict:
    proc = _run(*args, "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _printed(value: float, like: str) -> str:
    decimals = len(like.split(".")[1]) if "." in like else 0
    return f"{value:.{decimals}f}"


@pytest.mark.parametrize(
    ("extra", "table", "truth"),
    [
        ((), PAPER_CASE_1, (0.5, 10.45, 10.95, 9.95, 0.5)),
        (("--k-xx", "9.95", "--k-yy", "10.95"), PAPER_CASE_2, (-0.5, 10.45, 9.95, 10.95, 0.5)),
    ],
)
def test_paper_cases_json(extra, table, truth):
    out = _json(*extra)
    assert [t["omega"] for t in out["tests"]] == [3.0, 4.0]
    for test in out["tests"]:
        rows = table[test["omega"]]
        assert len(test["candidates"]) == 4
        for cand, (h, wn2, kxy) in zip(test["candidates"], rows, strict=True):
            assert (
                _printed(cand["h"], h),
                _printed(cand["omega_n_sq"], wn2),
                _printed(cand["k_xy"], kxy),
            ) == (h, wn2, kxy)
        assert test["a"] > test["b"] > 0
    sol = out["solution"]
    assert sol["status"] == "ok"
    h, wn2, k_xx, k_yy, k_xy = truth
    got = (sol["h"], sol["omega_n_sq"], sol["k_xx"], sol["k_yy"], sol["k_xy"])
    assert got == pytest.approx((h, wn2, k_xx, k_yy, k_xy), abs=1e-9)
    ls = out["least_squares"]
    assert ls["status"] == "ok"
    assert (ls["k_xx"], ls["k_yy"], ls["k_xy"]) == pytest.approx((k_xx, k_yy, k_xy), abs=1e-9)
    assert ls["residual"] < 1e-9 and ls["condition"] >= 1.0
    lsd = ls["with_damping"]
    assert lsd["status"] == "ok"
    assert (lsd["c_xx"], lsd["c_yy"], lsd["c_xy"]) == pytest.approx((2.0, 2.0, 0.0), abs=1e-9)


def test_example_command_of_the_issue():
    out = _json(
        "--k-xx", "10.95", "--k-yy", "9.95", "--k-xy", "0.5", "--eps", "2", "--f", "1",
        "--omega", "3", "4", "--periods", "30",
    )  # fmt: skip
    assert set(out) >= {"tests", "solution", "least_squares"}
    assert set(out["tests"][0]) >= {"omega", "a", "b", "phi", "candidates"}
    assert set(out["tests"][0]["candidates"][0]) >= {"h", "omega_n_sq", "k_xy"}
    assert set(out["solution"]) >= {"h", "omega_n_sq", "k_xx", "k_yy", "k_xy"}
    assert set(out["least_squares"]) >= {"k_xx", "k_yy", "k_xy", "residual", "condition"}


def test_other_suspension_three_frequencies():
    out = _json("--k-xx", "7.3", "--k-yy", "12.1", "--k-xy", "-1.2", "--eps", "1.5",
                "--f", "0.7", "--omega", "2.5", "3.5", "5", "--periods", "60")  # fmt: skip
    sol = out["solution"]
    assert sol["status"] == "ok"
    assert (sol["k_xx"], sol["k_yy"], sol["k_xy"]) == pytest.approx((7.3, 12.1, -1.2), abs=1e-8)
    ls = out["least_squares"]
    assert (ls["k_xx"], ls["k_yy"], ls["k_xy"]) == pytest.approx((7.3, 12.1, -1.2), abs=1e-8)
    assert ls["n_equations"] == 12


def test_slow_drive_gets_a_fine_enough_grid():
    # omega = 0.5 against a fastest resonance of 3.34 rad/s: 64 samples per drive period are
    # too coarse for the simulator (8 per resonance period need 54), the default adapts.
    out = _json("--omega", "0.5", "3", "--periods", "30")
    assert out["simulated"]["samples_per_period"][0] >= 54
    assert out["solution"]["status"] == "ok"
    sol = out["solution"]
    assert (sol["k_xx"], sol["k_yy"], sol["k_xy"]) == pytest.approx((10.95, 9.95, 0.5), abs=1e-8)


def test_tables_without_json():
    proc = _run()
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    for value in ("8.5064", "-1.4436", "9.4936", "15.485", "16.515", "-5.535", "21.55"):
        assert value in text
    assert "k_xx/m = 10.95" in text and "k_yy/m = 9.95" in text
    with pytest.raises(json.JSONDecodeError):
        json.loads(text)


def test_one_frequency_reports_least_squares():
    proc = _run("--omega", "3", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["solution"]["status"] == "single_test"
    assert out["solution"]["k_xx"] is None
    assert len(out["tests"][0]["candidates"]) == 4
    ls = out["least_squares"]
    assert ls["status"] == "ok"
    assert (ls["k_xx"], ls["k_yy"], ls["k_xy"]) == pytest.approx((10.95, 9.95, 0.5), abs=1e-9)
    assert out["least_squares"]["with_damping"]["status"] == "underdetermined"
    assert "one --omega" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_isotropic_in_h_is_reported_not_crashed():
    # h = 0: the (1, 1) drive moves the mass on a line; neither method can identify it.
    out = _json("--k-xx", "10", "--k-yy", "10", "--k-xy", "0.5")
    assert out["solution"]["status"] == "degenerate"
    assert out["least_squares"]["status"] in {"underdetermined", "ill_conditioned"}


def test_help_explains_units_and_model():
    proc = _run("--help")
    assert proc.returncode == 0
    for phrase in ("per unit mass", "rad/s", "rad^2/s^2", "(28)", "--samples-per-period"):
        assert phrase in proc.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--eps", "nan"), "--eps"),
        (("--k-xx", "inf"), "--k-xx"),
        (("--eps", "-1"), "--eps"),
        (("--eps", "0"), "--eps"),
        (("--f", "0"), "--f"),
        (("--k-xy", "20"), "positive definite"),
        (("--k-xx", "-3"), "--k-xx"),
        (("--omega", "0"), "--omega"),
        (("--omega", "3", "3"), "distinct"),
        (("--periods", "0"), "--periods"),
        (("--periods", "2.5"), "--periods"),
        (("--samples-per-period", "4"), "--samples-per-period"),
        (("--omega", "0.5", "3", "--samples-per-period", "32"), "--samples-per-period"),
        (("--demod-periods", "31"), "--demod-periods"),
        (("--tol", "0"), "--tol"),
        (("--k-xx", "abc"), "--k-xx"),
        # absurd sizes refused before anything is allocated (they ended in a MemoryError)
        (("--periods", "100000000000"), "--periods: 100000000000 periods"),
        (("--omega", "1e-9", "3", "--periods", "1"), "at omega=1e-09 need"),
        (("--omega", "1e-300"), "omega: 1e-300 rad/s is too slow"),
        # beyond the simulator's ranges the squares overflowed (a message about "t", "a", or
        # exit 0 with degenerate tables)
        (("--f", "1e308"), "--f: must be in"),
        (("--omega", "1e308", "4"), "--omega: must be in"),
        (("--eps", "1e308"), "--eps: must be in"),
        (("--k-xx", "1e300"), "--k-xx: must be within"),
    ],
)
def test_bad_arguments_one_line_exit_2(args, needle):
    proc = _run(*args, "--json")
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]
    assert "Traceback" not in proc.stderr
