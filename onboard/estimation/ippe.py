"""Choice between the two IPPE solutions of a planar marker (thesis 4.2.1).

A square marker seen small or nearly frontally has two poses that reproject
almost equally well (the planar pose ambiguity of IPPE_SQUARE); the wrong one
is tilted the other way, often tens of degrees off.  The reprojection error
alone picks the wrong one for about 1 in 6 small markers; a predicted pose
(the EKF's prediction (4.15), or the previous pose) tells them apart:
:func:`choose_ippe` takes the candidate whose rotation is closer to the
prediction and falls back to the reprojection error when the prediction does
not discriminate (both candidates about as close) or is too far from both to
be trusted.  Pure: arrays in, a choice out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.estimation.transforms import rot_angle

Array = NDArray[np.float64]

__all__ = ["TIE_RAD", "TRUST_RAD", "IppeChoice", "choose_ippe"]

#: Rotation-distance difference [rad] below which the prediction does not discriminate.
TIE_RAD = math.radians(1.0)
#: A prediction farther than this [rad] from both candidates is not used.
TRUST_RAD = math.radians(45.0)


@dataclass(frozen=True, slots=True)
class IppeChoice:
    """Index of the chosen candidate, why, and each candidate's distance to the prediction."""

    index: int
    by: str  #: "prediction" or "reprojection"
    distances_rad: tuple[float, ...]


def choose_ippe(
    rotations: Sequence[Array],
    errors_px: Sequence[float],
    R_pred: Array | None,
    tie_rad: float = TIE_RAD,
    trust_rad: float = TRUST_RAD,
) -> IppeChoice:
    """Pick one of the IPPE candidates ``rotations`` (3x3 each, ``ᶜR_M``) given ``R_pred``.

    ``errors_px`` are the candidates' RMS reprojection errors.  With a
    prediction, the candidate of smallest rotation distance to ``R_pred`` wins
    unless the distances differ by less than ``tie_rad`` or all exceed
    ``trust_rad``; then (and without a prediction) the smaller reprojection
    error wins.
    """
    n = len(rotations)
    if n == 0 or len(errors_px) != n:
        raise ValueError(f"choose_ippe: {n} rotations for {len(errors_px)} errors (need the same number, >= 1)")
    by_err = int(np.argmin(np.asarray(errors_px, float)))
    if R_pred is None or n == 1:
        return IppeChoice(by_err, "reprojection", ())
    d = tuple(rot_angle(np.asarray(R_pred, float), np.asarray(R, float)) for R in rotations)
    order = sorted(range(n), key=d.__getitem__)
    best, second = order[0], order[1]
    if d[best] > trust_rad or d[second] - d[best] < tie_rad:
        return IppeChoice(by_err, "reprojection", d)
    return IppeChoice(best, "prediction", d)
