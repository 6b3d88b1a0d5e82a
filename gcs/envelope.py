"""Envelope protection: keep roll, pitch and leg-angle commands admissible.

The admissible set is where the capacity margin (wrench-capability paper,
margins ζ; thesis ch. 5) stays at or above a threshold. The paper's
simulations crashed when the margin reached zero (paper sec. 5.1): the
operator's value setpoints are therefore clamped, as they move, to the
furthest point along the requested move that keeps the margin above the
threshold.

The margin itself is a function passed in (``MarginFn``), so this module
does not depend on how it is computed; :func:`wrench_margin_fn` builds it
from ``onboard.wrench.capacity_margin`` (ζ, paper eq. 46 / thesis 5.29).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["MarginFn", "EnvelopeResult", "Envelope", "platform_quat", "wrench_margin_fn"]

#: (roll_rad, pitch_rad, theta_rad (n,)) -> capacity margin (>= 0 admissible; larger is safer)
MarginFn = Callable[[float, float, NDArray[np.float64]], float]


@dataclass(frozen=True)
class EnvelopeResult:
    roll_rad: float
    pitch_rad: float
    theta_rad: NDArray[np.float64]
    margin: float  # margin at the returned command
    limited: bool  # True when the request was cut back

    def as_vector(self) -> NDArray[np.float64]:
        return np.concatenate([[self.roll_rad, self.pitch_rad], self.theta_rad])


class Envelope:
    """Clamp value setpoints to ``margin >= threshold`` (bisection along the move).

    ``clamp(prev, req)``: if the requested configuration is admissible it is
    returned; otherwise the largest fraction s of the straight move prev → req
    with margin >= threshold (found by bisection, assumes the margin varies
    continuously along the move). If ``prev`` itself is below the threshold
    (threshold raised, start-up), a request is accepted only if it does not
    lower the margin further.
    """

    def __init__(self, margin_fn: MarginFn, threshold: float, iterations: int = 10, enabled: bool = True) -> None:
        if not math.isfinite(threshold):
            raise ValueError(f"envelope threshold must be finite, got {threshold!r}")
        self.margin_fn = margin_fn
        self.threshold = float(threshold)
        self.iterations = int(iterations)
        self.enabled = enabled
        self.evaluations = 0

    def margin(self, x: NDArray[np.float64]) -> float:
        self.evaluations += 1
        m = float(self.margin_fn(float(x[0]), float(x[1]), np.asarray(x[2:], dtype=float)))
        return m if math.isfinite(m) else -math.inf  # a failed evaluation is inadmissible

    def clamp(self, prev: NDArray[np.float64], req: NDArray[np.float64]) -> EnvelopeResult:
        """``prev``, ``req`` = [roll, pitch, θ_1..θ_n] (rad)."""
        prev = np.asarray(prev, dtype=float)
        req = np.asarray(req, dtype=float)
        m_req = self.margin(req)
        if not self.enabled or m_req >= self.threshold:
            return self._result(req, m_req, False)
        m_prev = self.margin(prev)
        if m_prev < self.threshold:
            # outside already: allow only moves that do not make it worse
            improving = m_req >= m_prev and m_req > -math.inf  # a failed evaluation never passes
            return self._result(req, m_req, False) if improving else self._result(prev, m_prev, True)
        lo, hi, m_lo = 0.0, 1.0, m_prev
        for _ in range(self.iterations):
            mid = 0.5 * (lo + hi)
            m_mid = self.margin(prev + mid * (req - prev))
            if m_mid >= self.threshold:
                lo, m_lo = mid, m_mid
            else:
                hi = mid
        return self._result(prev + lo * (req - prev), m_lo, True)

    @staticmethod
    def _result(x: NDArray[np.float64], m: float, limited: bool) -> EnvelopeResult:
        return EnvelopeResult(float(x[0]), float(x[1]), np.array(x[2:], dtype=float), m, limited)


def platform_quat(roll: float, pitch: float) -> NDArray[np.float64]:
    """Quaternion (w first) of ^{Fp}R_p^d = R_y(ϑ) R_x(φ), thesis sec. 4.3.1 (yaw 0)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    # q_y(pitch) ⊗ q_x(roll)
    return np.array([cp * cr, cp * sr, sp * cr, -sp * sr])


def wrench_margin_fn(params: object, which: str = "zeta") -> MarginFn:
    """Margin ``which`` (ζ [N] by default) from ``onboard.wrench.capacity_margin(params, q)``.

    The platform position does not enter the margin; yaw is 0 (the margin of
    the flat-frame configuration, thesis 4.3.1). An input the wrench package
    refuses (e.g. a leg angle outside (0, 90)°) counts as inadmissible.
    """
    from onboard.model import make_q
    from onboard.wrench import WrenchInputError, capacity_margin, warm_up_margins

    warm_up_margins(int(params.n))  # type: ignore[attr-defined] # n >= 6: compiled now, not mid-flight

    def fn(roll: float, pitch: float, theta: NDArray[np.float64]) -> float:
        q = make_q(np.zeros(3), platform_quat(roll, pitch), theta)
        try:
            m = capacity_margin(params, q)  # type: ignore[arg-type]
        except WrenchInputError:
            return -math.inf
        return float(getattr(m, which))

    return fn
