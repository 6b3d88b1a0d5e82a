"""Public, pure API for the ground station and the agents (arrays in, dataclasses out).

``capacity_margin(params, q)`` → :class:`Margins` of one configuration;
``leg_sweep(params, quat)`` → margins over equal leg angles in (0°, 90°);
``admissible_leg_range(params, quat, threshold)`` → the leg-angle interval
whose margin is at least ``threshold``, and the optimum (paper 4.3, thesis 5.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.model.params import RobotParams
from onboard.model.rotations import quat_normalized
from onboard.wrench.batch import batch_margins
from onboard.wrench.errors import WrenchInputError
from onboard.wrench.margins import Margins, fast_margins
from onboard.wrench.models import MODELS, wrench_problem
from onboard.wrench.thrust_set import ThrustSet, preset_thrust_set

Array = NDArray[np.float64]

#: Distance of a leg angle from the singular 0° and 90° that is still accepted [rad].
SINGULAR_TOL = 1e-6
MARGIN_NAMES = ("zeta", "zeta_f", "zeta_tau")


def _check_params(params: RobotParams) -> None:
    if params.n < 3:
        raise WrenchInputError(f"n = {params.n} legs: wrench analysis needs n >= 3 (n < 3 is under-actuated)")


@lru_cache(maxsize=32)
def _cached_ats(f_max: float, gamma: float, n_vertices: int) -> ThrustSet:
    return preset_thrust_set(f_max, gamma, n_vertices)


def default_thrust_set(params: RobotParams, n_vertices: int = 17) -> ThrustSet:
    """The thesis' ATS preset (17 or 38 vertices) for the robot's ``thrust_max`` and ``tilt_max``."""
    return _cached_ats(float(params.thrust_max), float(params.tilt_max), int(n_vertices))


def _resolve_ats(params: RobotParams, ats: ThrustSet | int | None) -> ThrustSet:
    if ats is None:
        return default_thrust_set(params, 17)
    if isinstance(ats, ThrustSet):
        return ats
    return default_thrust_set(params, int(ats))


def check_leg_angles(theta: Array) -> None:
    """Leg angles must be finite and strictly inside (0°, 90°) (0° and 90° are singular)."""
    if not np.all(np.isfinite(theta)):
        raise WrenchInputError(f"leg angles {np.degrees(theta).tolist()} deg: must be finite")
    bad = (theta <= SINGULAR_TOL) | (theta >= math.pi / 2 - SINGULAR_TOL)
    if bad.any():
        i = int(np.argmax(bad))
        raise WrenchInputError(
            f"leg angle theta_{i + 1} = {math.degrees(theta[i]):.6g} deg: must be strictly inside (0, 90) deg "
            "(0 and 90 deg are singular)"
        )


def checked_q(params: RobotParams, q: ArrayLike) -> Array:
    """Validate ``q = [p_p, q_p, θ]`` for wrench analysis (sizes, finiteness, unit q_p, θ in (0°, 90°))."""
    qa = np.array(q, dtype=float)
    n = params.n
    if qa.shape != (7 + n,):
        raise WrenchInputError(f"q must have 7 + n = {7 + n} elements, got shape {qa.shape}")
    if not np.all(np.isfinite(qa)):
        raise WrenchInputError(f"q has non-finite values: {qa.tolist()}")
    try:
        qa[3:7] = quat_normalized(qa[3:7], 1e-3, name="platform quaternion q_p")
    except ValueError as exc:
        raise WrenchInputError(str(exc)) from None
    check_leg_angles(qa[7:])
    return qa


def _check_model(model: str) -> None:
    if model not in MODELS:
        raise WrenchInputError(f"wrench model {model!r}: choose one of {', '.join(MODELS)}")


def capacity_margin(
    params: RobotParams, q: ArrayLike, ats: ThrustSet | int | None = None, model: str = "default"
) -> Margins:
    """ζ, ζ_f, ζ_τ of configuration ``q = [p_p, q_p, θ]`` (paper eq. 46, thesis 5.29).

    ``ats``: a :class:`ThrustSet`, a preset size (17 or 38) or None (17, from
    ``params.thrust_max`` / ``params.tilt_max``). ``model``: ``default``
    (``Jᵀ``, ``g(q)``), ``paper`` (same numbers, paper's equations) or
    ``paper-literal`` (eq. 26 as printed).
    """
    _check_params(params)
    _check_model(model)
    t = _resolve_ats(params, ats)
    qa = checked_q(params, q)
    return fast_margins(wrench_problem(params, qa, model), t)


@dataclass(frozen=True)
class LegSweep:
    """Margins over equal leg angles for one platform orientation (paper Fig. 9, thesis Figs 5.10–5.11)."""

    theta_deg: Array  #: (k,) leg angles [deg]
    zeta: Array  #: (k,) [N]
    zeta_f: Array  #: (k,) [N]
    zeta_tau: Array  #: (k,) [N m]
    feasible: Array  #: (k,) bool

    def margin(self, which: str) -> Array:
        if which not in MARGIN_NAMES:
            raise WrenchInputError(f"margin {which!r}: choose one of {', '.join(MARGIN_NAMES)}")
        return getattr(self, which)

    def optimum(self, which: str = "zeta") -> tuple[float, float]:
        """(leg angle [deg], margin) maximising ``which``; (nan, -inf) if nothing is feasible."""
        m = np.where(self.feasible, self.margin(which), -np.inf)
        if not np.any(np.isfinite(m)) or np.max(m) <= 0:
            return math.nan, -math.inf
        k = int(np.argmax(m))
        return float(self.theta_deg[k]), float(m[k])


def _sweep_angles(step_deg: float) -> Array:
    if not (math.isfinite(step_deg) and 0 < step_deg < 90):
        raise WrenchInputError(f"leg-angle step {step_deg!r} deg: must be in (0, 90)")
    k = int(math.floor(90.0 / step_deg + 1e-9))
    th = step_deg * np.arange(1, k + 1)
    return th[th < 90.0 - 1e-9]


def leg_sweep(
    params: RobotParams,
    quat: ArrayLike,
    step_deg: float = 1.0,
    ats: ThrustSet | int | None = None,
    model: str = "default",
    theta_deg: ArrayLike | None = None,
) -> LegSweep:
    """Margins for equal leg angles ``step, 2·step, … < 90°`` (paper 4.3, thesis 5.5).

    The platform position does not matter (statics only); ``quat`` is the
    platform orientation (w first). Pass ``theta_deg`` to choose the angles.
    """
    _check_params(params)
    _check_model(model)
    t = _resolve_ats(params, ats)
    qp = np.asarray(quat, dtype=float)
    if qp.shape != (4,) or not np.all(np.isfinite(qp)):
        raise WrenchInputError(f"platform quaternion must be 4 finite numbers, got {np.asarray(quat).tolist()}")
    try:
        qp = quat_normalized(qp, 1e-3, name="platform quaternion q_p")
    except ValueError as exc:
        raise WrenchInputError(str(exc)) from None
    th = _sweep_angles(step_deg) if theta_deg is None else np.asarray(theta_deg, dtype=float).ravel()
    check_leg_angles(np.radians(th))
    n = params.n
    q = np.zeros(7 + n)
    q[3:7] = qp
    problems = []
    for a in np.radians(th):
        q[7:] = a
        problems.append(wrench_problem(params, q, model))
    ms = batch_margins(problems, t)
    out = np.array([(m.zeta, m.zeta_f, m.zeta_tau) for m in ms], dtype=float).reshape(-1, 3)
    feas = np.array([m.feasible for m in ms], dtype=bool)
    return LegSweep(th, out[:, 0], out[:, 1], out[:, 2], feas)


@dataclass(frozen=True)
class LegRange:
    """Admissible equal-leg-angle interval for one orientation (paper Table 3)."""

    low_deg: float  #: lowest admissible angle of the interval holding the optimum
    high_deg: float  #: highest admissible angle of that interval
    optimum_deg: float  #: angle maximising the margin
    optimum_margin: float  #: margin at the optimum
    which: str  #: "zeta", "zeta_f" or "zeta_tau"
    threshold: float  #: margin required
    admissible: bool  #: False if no angle reaches the threshold (then the fields are nan)


def admissible_leg_range(
    params: RobotParams,
    quat: ArrayLike,
    threshold: float = 0.0,
    which: str = "zeta",
    step_deg: float = 1.0,
    ats: ThrustSet | int | None = None,
    model: str = "default",
    sweep: LegSweep | None = None,
) -> LegRange:
    """Leg angles whose margin ``which`` is > ``threshold`` (and feasible), around the optimum.

    The interval returned is the connected run of admissible sweep angles that
    contains the optimum; its ends are sweep samples (resolution ``step_deg``).
    """
    if not math.isfinite(threshold):
        raise WrenchInputError(f"threshold {threshold!r}: must be finite")
    if which not in MARGIN_NAMES:
        raise WrenchInputError(f"margin {which!r}: choose one of {', '.join(MARGIN_NAMES)}")
    sw = sweep if sweep is not None else leg_sweep(params, quat, step_deg, ats, model)
    m = sw.margin(which)
    ok = sw.feasible & (m > threshold)
    if not ok.any():
        return LegRange(math.nan, math.nan, math.nan, math.nan, which, float(threshold), False)
    k = int(np.argmax(np.where(ok, m, -np.inf)))
    lo = k
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    hi = k
    while hi < ok.shape[0] - 1 and ok[hi + 1]:
        hi += 1
    return LegRange(
        float(sw.theta_deg[lo]), float(sw.theta_deg[hi]), float(sw.theta_deg[k]), float(m[k]),
        which, float(threshold), True,
    )
