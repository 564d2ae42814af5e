"""Overlapping Allan deviation and the IEEE Std 952 / 1431 noise terms of a rate signal.

:func:`overlapping_adev` computes the fully overlapping Allan deviation of rate samples
``y`` (rad/s) taken every ``tau0`` seconds, at octave-spaced cluster times (or given ones),
with χ² confidence bounds from the equivalent degrees of freedom (EDF) for white rate
noise, the noise that dominates where the terms below are read. The deviation, the EDF and
the bounds are allantools' (``oadev``, ``edf_simple``, ``confidence_interval``; NIST SP 1065
eqs. (11), (45) and Table 5).

The EDF is the Howe, Allan & Barnes (1981) approximation for white FM (``edf_simple``), not
Greenhall's computed EDF (``edf_greenhall``), which for the same noise differs by +17 % at
m = 1, −12 % at m = 4, −5 % at m = 16 and < 1 % from m = 64 on (N = 10³–2·10⁵): the
approximation is what every committed analysis and ``vibrogyro noise`` report have used, and
its bounds are checked for coverage at m = 16 (test_allan.py).

The deviation agrees with the direct numpy form (the phase as a cumulative sum, one dot
product of its second differences per cluster) to 3e-14 relative, the last bits of the sums.
It is slower than that form: on this 2-core machine, interleaved medians of 21 calls at
octave clusters, 1.0 ms against 0.09 ms for 10³ samples,
1.45 against 0.20 ms for 10⁴ (the fixed cost is the per-point χ² quantiles of
``confidence_interval``), 12 against 6 ms for 10⁵ and 164 against 82 ms for 10⁶ (2.0×:
``oadev``'s temporaries per cluster). Importing allantools (it loads scipy.stats) adds about
1 s, paid on the first call, not at import of this module.

:func:`noise_terms` reads the log–log curve as the standards do:

* **angle random walk** N: on the slope −1/2 region, σ(τ) = N/√τ, so N = σ(1 s) of the
  fitted −1/2 line (rad/√s, i.e. rad/s/√Hz);
* **bias instability** B: at the flat minimum, B = σ_min / √(2 ln 2 / π) ≈ σ_min / 0.664;
* **rate random walk** K: on the slope +1/2 region, σ(τ) = K √(τ/3), so K = σ(3 s) of the
  fitted +1/2 line (rad/s/√s).

A term whose region is not present in the curve is ``None``: the function never invents a
value from the wrong part of the curve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.core.arrays import FloatArray

#: √(2 ln 2 / π): σ_min of flicker rate noise in units of its bias-instability coefficient.
BIAS_INSTABILITY_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
_RAD2DEG = 180.0 / math.pi


@dataclass(frozen=True, kw_only=True)
class AllanResult:
    """An Allan-deviation curve.

    Attributes
    ----------
    tau
        Cluster times (s).
    adev
        Overlapping Allan deviation at ``tau`` (units of the input).
    lo, hi
        Confidence bounds of ``adev`` at level ``confidence``.
    edf
        Equivalent degrees of freedom of each point.
    n_samples, tau0, confidence
        Input length, sample interval and the confidence level of ``lo``/``hi``.
    """

    tau: FloatArray
    adev: FloatArray
    lo: FloatArray
    hi: FloatArray
    edf: FloatArray
    n_samples: int
    tau0: float
    confidence: float


def octave_clusters(n: int) -> NDArray[np.int64]:
    """Cluster sizes 1, 2, 4, … up to the largest with at least two clusters (``2m ≤ n - 1``)."""
    if n < 3:
        return np.empty(0, dtype=np.int64)
    top = math.floor(math.log2((n - 1) / 2.0))
    return np.asarray([1 << k for k in range(top + 1)], dtype=np.int64)


def edf_white_fm(n_phase: int, m: ArrayLike) -> FloatArray:
    """EDF of the overlapping Allan variance for white rate noise (Howe, Allan & Barnes 1981).

    allantools' ``edf_simple`` for white FM, at least 1. ``n_phase`` is the number of phase
    (integrated) points, ``len(y) + 1``.
    """
    import allantools  # (imports scipy.stats: ~1 s, paid by the first analysis only)

    mm = np.asarray(m, dtype=np.float64).reshape(-1)
    edf = np.asarray([allantools.edf_simple(n_phase, float(k), 0) for k in mm], dtype=np.float64)
    # The approximation falls apart for the last one or two clusters; one degree of
    # freedom is the honest floor there.
    return np.asarray(np.maximum(edf, 1.0), dtype=np.float64).reshape(np.shape(m))


def overlapping_adev(
    y: ArrayLike,
    *,
    tau0: float,
    m: ArrayLike | None = None,
    confidence: float = 0.683,
) -> AllanResult:
    """Fully overlapping Allan deviation of rate samples (allantools ``oadev``).

    Parameters
    ----------
    y
        Rate samples (finite), equally spaced by ``tau0``.
    tau0
        Sample interval (s, > 0).
    m
        Cluster sizes (samples); default :func:`octave_clusters`. Each needs at least two
        overlapping second differences (``2m ≤ n − 1``): allantools drops a size with one.
    confidence
        Two-sided confidence level of the bounds, in [0.5, 1) (allantools reads a level
        c < 0.5 as 1 − c).

    Raises
    ------
    ValueError
        ``y: ...`` for fewer than 3 samples or non-finite values, ``tau0: ...``,
        ``m: ...`` for cluster sizes that are not whole, not strictly increasing, or outside
        ``1 ≤ m ≤ (n − 1)/2``, ``confidence: ...``.
    """
    import allantools

    data = np.asarray(y, dtype=np.float64).reshape(-1)
    if data.size < 3:
        raise ValueError(f"y: at least 3 samples are needed, got {data.size}")
    if not np.all(np.isfinite(data)):
        raise ValueError("y: samples must be finite")
    if not (math.isfinite(tau0) and tau0 > 0.0):
        raise ValueError(f"tau0: must be finite and > 0, got {tau0!r}")
    if not 0.5 <= confidence < 1.0:
        raise ValueError(f"confidence: must be in [0.5, 1), got {confidence!r}")
    n = data.size
    if m is None:
        ms = octave_clusters(n)
    else:
        raw = np.asarray(m, dtype=np.float64).reshape(-1)
        # whole, strictly increasing sizes: the terms are read off the curve in τ order
        if not np.all(np.isfinite(raw)) or np.any(raw != np.round(raw)):
            raise ValueError(f"m: cluster sizes must be whole numbers, got {raw.tolist()}")
        ms = raw.astype(np.int64)
        if np.any(np.diff(ms) <= 0):
            raise ValueError(f"m: cluster sizes must be strictly increasing, got {ms.tolist()}")
    if ms.size and (ms.min() < 1 or 2 * ms.max() > n - 1):
        raise ValueError(f"m: cluster sizes must be in [1, {(n - 1) // 2}], got {ms.tolist()}")
    adev = np.empty(0)
    if ms.size:
        # rate = 1: τ in samples, and the deviation in the units of y whatever tau0 is
        taus, adev, _, _ = allantools.oadev(
            data, rate=1.0, data_type="freq", taus=ms.astype(np.float64)
        )
        if not np.array_equal(taus, ms):  # (a size allantools dropped or merged)
            raise ValueError(f"m: allantools evaluated {taus.tolist()}, not {ms.tolist()}")
    adev = np.asarray(adev, dtype=np.float64)
    edf = edf_white_fm(n + 1, ms)
    bounds = [
        allantools.confidence_interval(a, k, ci=confidence) for a, k in zip(adev, edf, strict=True)
    ]
    lo = np.asarray([b[0] for b in bounds], dtype=np.float64)
    hi = np.asarray([b[1] for b in bounds], dtype=np.float64)
    return AllanResult(
        tau=ms.astype(np.float64) * tau0,
        adev=adev,
        lo=lo,
        hi=hi,
        edf=edf,
        n_samples=n,
        tau0=float(tau0),
        confidence=float(confidence),
    )


@dataclass(frozen=True, kw_only=True)
class Term:
    """One noise coefficient with its confidence bounds and the τ range it was read on."""

    value: float
    lo: float
    hi: float
    tau_min: float
    tau_max: float


@dataclass(frozen=True, kw_only=True)
class NoiseTerms:
    """IEEE 952 reading of an Allan curve (``None`` where the region is absent).

    Attributes
    ----------
    arw
        Angle random walk N (rad/√s), σ at τ = 1 s on the −1/2 line.
    bias_instability
        B (rad/s) = σ_min / 0.664 at the flat minimum (``tau_min == tau_max`` = its τ).
    rrw
        Rate random walk K (rad/s/√s), σ at τ = 3 s on the +1/2 line.
    """

    arw: Term | None
    bias_instability: Term | None
    rrw: Term | None

    def as_dict(self) -> dict[str, dict[str, float] | None]:
        """JSON form, SI units plus the customary deg/√h, deg/h, deg/h/√h."""
        scale = {
            "arw": _RAD2DEG * 60.0,
            "bias_instability": _RAD2DEG * 3600.0,
            "rrw": _RAD2DEG * 3600.0 * 60.0,
        }
        unit = {"arw": "deg_per_sqrt_h", "bias_instability": "deg_per_h", "rrw": "deg_per_h_sqrt_h"}
        out: dict[str, dict[str, float] | None] = {}
        for name in ("arw", "bias_instability", "rrw"):
            t: Term | None = getattr(self, name)
            out[name] = (
                None
                if t is None
                else {
                    "value": t.value,
                    "lo": t.lo,
                    "hi": t.hi,
                    "tau_min": t.tau_min,
                    "tau_max": t.tau_max,
                    unit[name]: t.value * scale[name],
                }
            )
        return out


def _slopes(res: AllanResult) -> FloatArray:
    return np.asarray(np.diff(np.log(res.adev)) / np.diff(np.log(res.tau)), dtype=np.float64)


def _slope_run(res: AllanResult, target: float, tol: float) -> tuple[int, int] | None:
    """Longest run of consecutive points whose joining segments have slope ≈ ``target``."""
    s = _slopes(res)
    ok = np.abs(s - target) <= tol
    best: tuple[int, int] | None = None
    i = 0
    while i < ok.size:
        if ok[i]:
            j = i
            while j + 1 < ok.size and ok[j + 1]:
                j += 1
            if best is None or (j - i) > (best[1] - best[0] - 1):
                best = (i, j + 1)  # points i .. j+1 inclusive
            i = j + 1
        else:
            i += 1
    return best


def _line_term(res: AllanResult, run: tuple[int, int], slope: float, tau_ref: float) -> Term:
    a, b = run
    sl = slice(a, b + 1)
    lt = np.log(res.tau[sl] / tau_ref)
    # σ(τ) = C (τ/τ_ref)^slope  →  log C = mean(log σ − slope log(τ/τ_ref)); bounds likewise.
    c = float(np.exp(np.mean(np.log(res.adev[sl]) - slope * lt)))
    lo = float(np.exp(np.mean(np.log(res.lo[sl]) - slope * lt)))
    hi = float(np.exp(np.mean(np.log(res.hi[sl]) - slope * lt)))
    return Term(value=c, lo=lo, hi=hi, tau_min=float(res.tau[a]), tau_max=float(res.tau[b]))


def noise_terms(res: AllanResult, *, slope_tol: float = 0.15) -> NoiseTerms:
    """Read ARW, bias instability and RRW from an Allan curve (IEEE Std 952 Annex C).

    Parameters
    ----------
    res
        The curve, from :func:`overlapping_adev`.
    slope_tol
        How far (in log–log slope) a segment may deviate from ∓1/2 and still belong to
        the random-walk region.
    """
    if not slope_tol > 0.0:
        raise ValueError(f"slope_tol: must be > 0, got {slope_tol!r}")
    if res.tau.size < 2 or not np.all(res.adev > 0.0):
        return NoiseTerms(arw=None, bias_instability=None, rrw=None)
    arw_run = _slope_run(res, -0.5, slope_tol)
    rrw_run = _slope_run(res, 0.5, slope_tol)
    arw = None if arw_run is None else _line_term(res, arw_run, -0.5, 1.0)
    rrw = None if rrw_run is None else _line_term(res, rrw_run, 0.5, 3.0)
    bias = None
    k = int(np.argmin(res.adev))
    # A minimum at either end of the curve is not a flat region: the curve may still fall
    # (too short a record) or never have risen; report nothing rather than a bound.
    if 0 < k < res.tau.size - 1:
        f = BIAS_INSTABILITY_FACTOR
        t = float(res.tau[k])
        bias = Term(
            value=float(res.adev[k]) / f,
            lo=float(res.lo[k]) / f,
            hi=float(res.hi[k]) / f,
            tau_min=t,
            tau_max=t,
        )
    return NoiseTerms(arw=arw, bias_instability=bias, rrw=rrw)
