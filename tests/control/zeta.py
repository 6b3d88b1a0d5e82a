"""ζ_j for controller tests: the one ζ type (:class:`onboard.messages.AgentInfo`, 4.36)
from numpy values, and an unvalidated stand-in to feed the controller bad input."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onboard.messages import AgentInfo


def _t(x) -> tuple[float, ...]:
    return tuple(float(c) for c in np.asarray(x, dtype=float))


def zeta(theta: float, v, quat=(1.0, 0.0, 0.0, 0.0), thrust: float | None = 0.0, agent: int = 0) -> AgentInfo:
    """A valid ζ_j: leg angle [rad], ᶠᵖv_j, ᶠᵖq_j (normalised), last thrust [N]."""
    q = np.asarray(quat, dtype=float)
    return AgentInfo(agent=agent, theta_rad=float(theta), v_fp_mps=_t(v), q_fp=_t(q / np.linalg.norm(q)),  # type: ignore[arg-type]
                     thrust_n=0.0 if thrust is None else float(thrust))


@dataclass
class RawZeta:
    """The fields of a ζ without the message's validation (bad-input tests of the controller)."""

    theta_rad: float
    v_fp_mps: object
    q_fp: object = (1.0, 0.0, 0.0, 0.0)
    thrust_n: float = 0.0
