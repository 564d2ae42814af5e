"""Identification of the suspension stiffness from forced oscillation, section 6 of Bugrov (2005).

Two methods on the same measurements of the forced motion (27)/(28) (base at rest, isotropic
damping ``ε`` applied as part of the forcing, drive ``f sin ωt`` on both axes):

* **The paper's procedure** (eqs. 31, 32, 39, 40, 43, 38), reproduced exactly
  (:mod:`.paper`): ellipse, four candidate triples per test, the triple common to the tests;
  :func:`identify_paper` chains them.
* **Beyond the paper** (:mod:`.least_squares`): keeping the phase of the response against the
  drive makes the steady-state equations linear in the stiffness (and damping);
  :func:`identify_least_squares` solves them over one or several frequencies.

With ``h = 0`` the drive direction (1, 1) is an eigenvector of the stiffness, the mass moves on
a line and neither method can identify the suspension from this drive. Floating point makes
the formulas scale-free: a 10 kHz device is identified to ~1e-15 relative without the
dimensionless time the paper recommends. Failures of the data are *results* with a ``status``
and a ``message``; exceptions are reserved for invalid arguments.

:func:`simulate_forced` (:mod:`.experiment`) simulates one test run; :mod:`.campaign` runs a
whole identification (the tests at every frequency and both methods) from validated inputs;
:mod:`.settling` sizes the tests from the damping (the transient ``e^{−εt/2}`` must have
decayed) and explains a failure of tests that were too short.
"""

from vibrogyro_ros.core.identification.experiment import (
    ForcedRun,
    min_samples_per_period,
    simulate_forced,
)
from vibrogyro_ros.core.identification.least_squares import (
    ILL_CONDITIONED,
    LeastSquaresResult,
    Response,
    demodulate,
    identify_least_squares,
    response_from_state,
)
from vibrogyro_ros.core.identification.paper import (
    DEFAULT_MATCH_TOL,
    DEGENERATE_RATIO,
    FAMILY_30,
    FAMILY_41,
    FAMILY_EQUATION,
    CandidateSet,
    Ellipse,
    PaperResult,
    Triple,
    candidates,
    candidates_from_state,
    common_triple,
    ellipse_from_state,
    identify_paper,
    mean_ellipse,
)
from vibrogyro_ros.core.identification.settling import (
    SETTLE_MARGIN,
    TRANSIENT_NOT_SETTLED,
    default_periods,
    explain_unsettled,
    settling_periods,
)

__all__ = [
    "DEFAULT_MATCH_TOL",
    "DEGENERATE_RATIO",
    "FAMILY_30",
    "FAMILY_41",
    "FAMILY_EQUATION",
    "ILL_CONDITIONED",
    "SETTLE_MARGIN",
    "TRANSIENT_NOT_SETTLED",
    "CandidateSet",
    "Ellipse",
    "ForcedRun",
    "LeastSquaresResult",
    "PaperResult",
    "Response",
    "Triple",
    "candidates",
    "candidates_from_state",
    "common_triple",
    "default_periods",
    "demodulate",
    "ellipse_from_state",
    "explain_unsettled",
    "identify_least_squares",
    "identify_paper",
    "mean_ellipse",
    "min_samples_per_period",
    "response_from_state",
    "settling_periods",
    "simulate_forced",
]
