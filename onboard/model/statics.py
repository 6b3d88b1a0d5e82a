"""Gravity wrench from the static model (thesis 2.5.4, eqs 2.86–2.91).

``g(q)`` is the actuation wrench that holds the robot still against gravity.
Eq. (2.90) as printed drops the moment of each leg's weight about P through
the lever ``ᵖr_PAi`` and puts ``ᵖR_li`` outside the sum; the physically
complete static moment (which the thesis' own RNE comparison, Table 2.1,
requires) is used here::

    ᵖm_p,g = -(ᵖms_p × ᵖ𝔤 + Σ_i [ᵖR_li(ˡⁱms_i × ˡⁱ𝔤) + m_i ᵖr_PAi × ᵖ𝔤])
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from onboard.model.geometry import Frames
from onboard.model.params import RobotParams
from onboard.model.vec import cross, matvec

Array = NDArray[np.float64]


def gravity_static(params: RobotParams, fr: Frames) -> Array:
    """``g(q)`` by the static model (2.86–2.91)."""
    grav = np.array([0.0, 0.0, -params.g])  # 𝔤 in F_0
    g_p = fr.R_p.T @ grav  # ᵖ𝔤
    g_l = g_p @ fr.R_l  # ˡⁱ𝔤 = ᵖR_liᵀ ᵖ𝔤, (n,3)
    leg_m = cross(params.ms, g_l)  # ˡⁱms_i × ˡⁱ𝔤, (n,3)
    n = params.n
    tau = np.empty(6 + n)
    tau[0:3] = -params.m_tot * grav  # (2.88)
    tau[3:6] = -(
        cross(params.ms_p, g_p) + matvec(fr.R_l, leg_m).sum(axis=0) + cross(params.m @ fr.r_pa, g_p)
    )  # (2.90), completed: Σ m_i ᵖr_PAi × ᵖ𝔤 = (Σ m_i ᵖr_PAi) × ᵖ𝔤
    tau[6:] = -leg_m[:, 2]  # (2.91)
    return tau
