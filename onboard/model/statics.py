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

Array = NDArray[np.float64]


def gravity_static(params: RobotParams, fr: Frames) -> Array:
    """``g(q)`` by the static model (2.86–2.91)."""
    grav = np.array([0.0, 0.0, -params.g])  # 𝔤 in F_0
    g_p = fr.R_p.T @ grav  # ᵖ𝔤
    g_l = np.einsum("kji,j->ki", fr.R_l, g_p)  # ˡⁱ𝔤 = ᵖR_liᵀ ᵖ𝔤
    leg_m = np.cross(params.ms, g_l)  # ˡⁱms_i × ˡⁱ𝔤, (n,3)
    n = params.n
    tau = np.empty(6 + n)
    tau[0:3] = -params.m_tot * grav  # (2.88)
    tau[3:6] = -(
        np.cross(params.ms_p, g_p)
        + np.einsum("kij,kj->i", fr.R_l, leg_m)
        + np.cross(fr.r_pa, params.m[:, None] * g_p[None, :]).sum(axis=0)
    )  # (2.90), completed
    tau[6:] = -leg_m[:, 2]  # (2.91)
    return tau
