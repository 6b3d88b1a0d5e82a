"""What goes into and comes out of one control step (see :class:`Controller`).

All vectors are numpy float arrays in the thesis' frames: the flat platform
frame F_Fp (z up, zero platform yaw, 4.2.3) for positions, velocities,
attitudes and thrusts; body frames z-up; quaternions Hamilton, w first.
Agents are indexed from 0 (agent ``i`` is quadrotor ``i + 1`` of the thesis).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from enum import Enum
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from onboard.control.config import Law
from onboard.messages import AgentInfo

Array = NDArray[np.float64]

__all__ = ["ControlInput", "ControlInputError", "ControlOutput", "Mode"]


class ControlInputError(ValueError):
    """A :class:`ControlInput` is malformed (one-line reason)."""


class Mode(str, Enum):
    """Decentralized scheme (4.3.2)."""

    AUTO = "auto"  #: C when every peer's ζ is present, NC otherwise
    C = "C"  #: communicating: peers' shared ζ_j
    NC = "NC"  #: non-communicating: peers' desired values through the IKM (4.32)


@dataclass(frozen=True, slots=True)
class ControlInput:
    """Everything one control step needs.

    ``agents[j]`` is ζ_j (:class:`onboard.messages.AgentInfo`, 4.36: θ_j,
    ᶠᵖv_j, ᶠᵖ𝔮_j, f_t,j) for every agent, the own entry included (it must be
    present: its attitude ᶠᵖ𝔮_i is the own attitude, its thrust the own last
    command, as shared); a peer is ``None`` when its ζ_j is missing or stale
    (the caller judges staleness).
    ``chi_d``/``chi_d_dot`` are χᵈ, χ̇ᵈ (6+n,) in the order of (4.25), see
    :func:`onboard.control.reference.make_chi`.
    """

    t: float  #: time [s] (any monotonic clock; only differences matter)
    #: platform attitude ᶠᵖ𝔮_p (4,) in the flat frame: roll and pitch only, zero ZYX yaw
    #: (4.21); the velocities in ``agents`` must be in the same frame (4.23)
    quat_p: Array
    agents: Sequence[AgentInfo | None]  #: ζ_j of all n agents (own included)
    chi_d: Array  #: teleop χᵈ (6+n,)
    chi_d_dot: Array  #: its derivative χ̇ᵈ (6+n,)
    #: own yaw ⁰ⁱψ_i from the autopilot's local z-up frame [rad]; None: no re-basing
    #: (the returned attitude is then in F_Fp)
    yaw_local: float | None = None
    battery_v: float | None = None  #: battery voltage V [V]; None: f_max = thrust_max
    contact_force: float = 0.0  #: desired contact force f_cᵈ along the platform normal [N] (3.43)
    #: further desired interaction wrench τ_eᵈ (6+n,) in the frames of (3.2), or None
    wrench_d: Array | None = None
    mode: Mode = Mode.AUTO  #: C / NC / automatic choice
    law: Law | None = None  #: control law for this step; None: the configured one


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """Result of one control step for agent ``agent``."""

    t: float
    agent: int  #: own index (0-based)
    mode: Mode  #: scheme actually used (C or NC)
    law: Law  #: law actually used
    fallback: bool  #: C was wanted (auto or requested) but some peer was missing
    thrust: float  #: commanded thrust magnitude f_t,iᵈ [N]
    u_f: float  #: normalised thrust for the autopilot, [0, 1] (C.1)
    f_max: float  #: f_max(V) used for u_f [N] (C.2)
    quat: Array  #: desired attitude in the quadrotor's local z-up frame (4.38), w first
    quat_fp: Array  #: desired attitude in F_Fp (3.38)
    yaw: float  #: desired yaw in the local frame [rad]
    f_own: Array  #: (3,) own commanded thrust vector in F_Fp
    f: Array  #: (3n,) all agents' thrust vectors after saturation, F_Fp
    f_raw: Array  #: (3n,) before saturation (3.32 / 4.27)
    saturated: bool  #: own thrust was saturated to the available set
    saturated_any: bool  #: some agent's thrust was saturated
    u_f_clipped: bool  #: u_f was clipped to [0, 1]
    battery_clamped: bool  #: f_max(V) was outside its configured range
    reference_saturated: bool  #: leg angle or roll/pitch reference clipped
    singular: bool  #: Jᵀ was (nearly) singular; least-squares thrusts used
    tau: Array  #: (6+n,) demanded actuation wrench
    tau_e_hat: Array  #: (6+n,) external wrench estimate τ̂_e
    contact_force_est: float  #: estimated contact force (3.45) [N]
    q: Array  #: (7+n,) state used (4.24), peers per ``mode``
    nu: Array  #: (6+n,) velocity used (FKM, 2.21)
    q_d: Array  #: (7+n,) reference
    nu_d: Array  #: (6+n,)
    eps: Array  #: (6+n,) tracking error (4.29)

    @classmethod
    def _fast(cls, *values: object) -> ControlOutput:
        """``cls(*values)`` (all fields, in order) without the frozen ``__init__``'s 28
        ``object.__setattr__`` calls: the slots are filled directly (the step's path)."""
        o = object.__new__(cls)
        for slot, v in zip(_OUTPUT_SLOTS, values, strict=True):
            slot.__set__(o, v)
        return o

    @property
    def any_flag(self) -> bool:
        """Something was clipped, saturated or singular on this step."""
        return bool(
            self.saturated_any or self.u_f_clipped or self.battery_clamped or self.reference_saturated or self.singular
        )


_OUTPUT_SLOTS = tuple(getattr(ControlOutput, f.name) for f in fields(ControlOutput))


def as_vector(x: object, size: int, name: str) -> Array:
    """Validate a finite float vector of ``size`` elements."""
    a = np.asarray(x, dtype=float)
    if a.shape != (size,):
        raise ControlInputError(f"{name} must have {size} elements, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ControlInputError(f"{name} has non-finite values: {a.tolist()}")
    return a
