"""Geometry sweeps of the wrench capability (``fpr-wrench design``): leg length l,
platform radius r, leg count n, thrust limit f_max and tilt limit γ_max.

Each design point is a robot config with those values replaced; its figures
come from the orientation map of the optimal equal leg angle (thesis 5.5,
Figs 5.13–5.14; paper 4.3) over a roll/pitch grid: how much of the grid has
an admissible leg angle (ζ > threshold), the optimal margins, and the
admissible leg range of the flat platform (paper Table 3). Pure: one design
in, one row out (``tools.wrench.jobs`` spreads them over Dask workers).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np

from onboard.model.params import RobotConfig, RobotParams
from onboard.wrench import admissible_leg_range, orientation_map

__all__ = ["Design", "DesignGrid", "designs", "design_params", "evaluate_design"]


@dataclass(frozen=True)
class Design:
    l: float  #: leg length [m]
    r: float  #: platform radius [m]
    n: int  #: legs
    f_max: float  #: thrust limit [N]
    gamma_deg: float  #: tilt limit [deg]


@dataclass(frozen=True)
class DesignGrid:
    """The orientation grid and thresholds every design is judged on."""

    roll_pitch_deg: tuple[float, ...]
    leg_step_deg: float = 1.0
    threshold: float = 0.0  #: ζ [N] a leg angle must exceed to be admissible
    ats: int = 17
    model: str = "default"


def designs(l: list[float], r: list[float], n: list[int], f_max: list[float], gamma_deg: list[float]) -> list[Design]:
    """Every combination (Cartesian product) of the swept values."""
    return [Design(*v) for v in itertools.product(l, r, n, f_max, gamma_deg)]


def design_params(base: RobotConfig, d: Design) -> RobotParams:
    """``base`` with the design's geometry and limits (quadrotor masses cycled to n legs)."""
    q = base.quadrotors
    masses = [q.masses[i % len(q.masses)] for i in range(d.n)]
    cfg = msgspec.structs.replace(
        base,
        n_legs=d.n,
        legs=msgspec.structs.replace(base.legs, length=d.l, alpha_deg=None),
        platform=msgspec.structs.replace(base.platform, radius=d.r),
        quadrotors=msgspec.structs.replace(q, masses=masses, thrust_max=d.f_max, tilt_max_deg=d.gamma_deg),
    )
    return RobotParams.from_config(cfg)


def evaluate_design(base: RobotConfig, job: tuple[Design, DesignGrid]) -> dict[str, Any]:
    """One design's row: the design values and its figures over the grid."""
    d, g = job
    p = design_params(base, d)
    grid = list(g.roll_pitch_deg)
    om = orientation_map(p, grid, grid, g.leg_step_deg, g.ats, g.model)
    z = om.opt_margin["zeta"]
    ok = np.isfinite(z) & (z > g.threshold)
    flat = admissible_leg_range(p, [1.0, 0.0, 0.0, 0.0], g.threshold, "zeta", g.leg_step_deg, g.ats, g.model)

    def fin(x: float) -> float:
        return float(x) if math.isfinite(x) else math.nan

    return {
        "l_m": d.l, "r_m": d.r, "n": d.n, "f_max_n": d.f_max, "gamma_deg": d.gamma_deg,
        "mass_kg": round(p.m_tot, 4),
        "admissible_fraction": float(ok.mean()),
        "zeta_opt_min_n": fin(float(np.min(np.where(ok, z, np.inf)))) if ok.any() else math.nan,
        "zeta_opt_mean_n": float(np.mean(z[ok])) if ok.any() else math.nan,
        "zeta_f_opt_mean_n": float(np.mean(om.opt_margin["zeta_f"][ok])) if ok.any() else math.nan,
        "zeta_tau_opt_mean_nm": float(np.mean(om.opt_margin["zeta_tau"][ok])) if ok.any() else math.nan,
        "flat_theta_opt_deg": fin(flat.optimum_deg),
        "flat_zeta_opt_n": fin(flat.optimum_margin),
        "flat_theta_low_deg": fin(flat.low_deg),
        "flat_theta_high_deg": fin(flat.high_deg),
    }
