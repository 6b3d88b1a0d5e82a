"""Roll/pitch maps of the optimal leg angle and its margins (thesis 5.5, Figs 5.13–5.14).

Pure: the caller may split the grid across processes (``rows``) and pass a
``progress`` callback; nothing here reads clocks or spawns workers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.model.params import RobotParams
from onboard.model.rotations import euler_zyx_to_quat
from onboard.wrench.api import MARGIN_NAMES, leg_sweep
from onboard.wrench.errors import WrenchInputError
from onboard.wrench.thrust_set import ThrustSet

Array = NDArray[np.float64]


@dataclass(frozen=True)
class OrientationMap:
    """Per (roll, pitch): optimal equal leg angle and its margin for each margin kind.

    Arrays are (len(roll), len(pitch)); ``opt_theta_deg[kind]`` is nan and
    ``opt_margin[kind]`` is ``-inf`` where no leg angle is feasible.
    """

    roll_deg: Array
    pitch_deg: Array
    opt_theta_deg: dict[str, Array]
    opt_margin: dict[str, Array]
    admissible_low_deg: Array  #: lowest leg angle with ζ > 0 (nan if none)
    admissible_high_deg: Array  #: highest leg angle with ζ > 0 (nan if none)


def orientation_map(
    params: RobotParams,
    roll_deg: Sequence[float],
    pitch_deg: Sequence[float],
    leg_step_deg: float = 1.0,
    ats: ThrustSet | int | None = None,
    model: str = "default",
    yaw_deg: float = 0.0,
    progress: Callable[[int], None] | None = None,
) -> OrientationMap:
    """Sweep the equal leg angle at every (roll, pitch) of the grid (ZYX Euler angles)."""
    roll = np.asarray(roll_deg, dtype=float).ravel()
    pitch = np.asarray(pitch_deg, dtype=float).ravel()
    if not (np.all(np.isfinite(roll)) and np.all(np.isfinite(pitch)) and math.isfinite(yaw_deg)):
        raise WrenchInputError("roll/pitch/yaw grid must be finite")
    shape = (roll.shape[0], pitch.shape[0])
    th = {k: np.full(shape, np.nan) for k in MARGIN_NAMES}
    mg = {k: np.full(shape, -np.inf) for k in MARGIN_NAMES}
    lo = np.full(shape, np.nan)
    hi = np.full(shape, np.nan)
    for i, r in enumerate(roll):
        for j, p in enumerate(pitch):
            quat = euler_zyx_to_quat(math.radians(r), math.radians(p), math.radians(yaw_deg))
            sw = leg_sweep(params, quat, leg_step_deg, ats, model)
            for k in MARGIN_NAMES:
                th[k][i, j], mg[k][i, j] = sw.optimum(k)
            ok = sw.feasible
            if ok.any():
                lo[i, j] = sw.theta_deg[ok].min()
                hi[i, j] = sw.theta_deg[ok].max()
            if progress is not None:
                progress(1)
    return OrientationMap(roll, pitch, th, mg, lo, hi)
