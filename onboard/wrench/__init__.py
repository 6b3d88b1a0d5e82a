"""Wrench capability of the FPR (paper sections 3–4, thesis chapter 5).

Pure numpy/scipy. Public API::

    from onboard.wrench import capacity_margin, leg_sweep, admissible_leg_range
    m = capacity_margin(params, q)            # Margins(zeta, zeta_f, zeta_tau, feasible, reason)
    sw = leg_sweep(params, quat)              # LegSweep over 1..89 deg
    rng = admissible_leg_range(params, quat, threshold=1.0)

Modules: ``thrust_set`` (ATS, Table 5.1), ``models`` (Jᵀ/g(q) default, paper,
paper-literal), ``polytope`` (slices, the exact H-rep of the AWS, any n),
``facets`` (its facet enumeration, output-sensitive for the all-edge pattern;
margins as running minima), ``four`` (n = 4 through the kernel of the thrust-plane map),
``margins`` (ζ, ζ_f, ζ_τ), ``batch`` (vectorised sweeps), ``api``, ``maps``
(roll/pitch maps), ``sets`` (projections and static sets for plots), ``gaws``
(the paper's ``A_t W⁻¹`` pipeline for n = 3, a cross-check), ``lp`` (LP
reference).
"""

from onboard.wrench.api import (
    LegRange,
    LegSweep,
    admissible_leg_range,
    capacity_margin,
    check_leg_angles,
    checked_q,
    default_thrust_set,
    leg_sweep,
)
from onboard.wrench.errors import WrenchInputError
from onboard.wrench.margins import Margins, WrenchSet, margins_of, warm_up_margins, wrench_set
from onboard.wrench.maps import OrientationMap, orientation_map
from onboard.wrench.models import MODELS, WrenchProblem, wrench_problem
from onboard.wrench.thrust_set import PRESETS, ThrustSet, exact_volume, make_thrust_set, preset_thrust_set

__all__ = [
    "MODELS",
    "PRESETS",
    "LegRange",
    "LegSweep",
    "Margins",
    "OrientationMap",
    "ThrustSet",
    "WrenchInputError",
    "WrenchProblem",
    "WrenchSet",
    "admissible_leg_range",
    "capacity_margin",
    "check_leg_angles",
    "checked_q",
    "default_thrust_set",
    "exact_volume",
    "leg_sweep",
    "make_thrust_set",
    "margins_of",
    "orientation_map",
    "preset_thrust_set",
    "warm_up_margins",
    "wrench_problem",
    "wrench_set",
]
