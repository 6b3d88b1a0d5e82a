"""Momentum-based external wrench observers (thesis 3.2).

All three take, at each step, the generalised momentum ``𝒫 = M ν`` (3.3)
and the accessible part of its dynamics ``β = Cᵀν − g + τ`` (3.6, 3.19),
where τ is the actuation wrench currently applied (2.28; in the
decentralized scheme rebuilt from the agents' attitudes and thrust
commands, 4.37). They return ``τ̂_e`` in the frames of (3.2): platform force
in the (flat) world frame, platform moment in F_p, leg moments.

* :class:`FirstOrderObserver` — FOWO (3.8, 4.35): ``τ̂̇_e = K_O (τ_e − τ̂_e)``
  (3.10), time constant 1/K_O per component (3.11).
* :class:`SecondOrderObserver` — SOWO (3.13): ``τ̂̈_e + K_O1 τ̂̇_e + K_O1 K_O2 (τ̂_e − τ_e) = 0``
  (3.14–3.15).
* :class:`SlidingModeObserver` — SMWO, super-twisting (3.20–3.24) with the
  continuous sign function sgn* (3.21).

Discretisation: the integrals of (3.8), (3.13), (3.24) are taken with the
rectangle rule over ``[t − Δt, t]`` using the current β and the previous
estimate ``τ̂_e(t − Δt)``, exactly the form the thesis writes. The initial
momentum ``𝒫(t₀)`` is the one of the first step (not assumed zero), so an
observer started in flight has no initial transient.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from onboard.control.config import ObserverGains, ObserverKind, expand_groups

Array = NDArray[np.float64]

__all__ = [
    "FirstOrderObserver",
    "SecondOrderObserver",
    "SlidingModeObserver",
    "WrenchObserver",
    "make_observer",
    "sgn_star",
]


class WrenchObserver(Protocol):
    """Common interface of the wrench observers."""

    estimate: Array  #: current τ̂_e (6+n,)

    def reset(self) -> None:
        """Forget everything; the next update re-initialises from its 𝒫."""

    def update(self, dt: float, momentum: Array, beta: Array) -> Array:
        """Advance by ``dt`` with ``𝒫(t)`` and ``β(t) = Cᵀν − g + τ``; return τ̂_e(t)."""


class FirstOrderObserver:
    """FOWO (3.8 / 4.35): ``τ̂_e = K_O [𝒫 − ∫(Cᵀν − g + τ + τ̂_e) dt − 𝒫(t₀)]``."""

    def __init__(self, k_o: Array) -> None:
        self.k_o = np.asarray(k_o, float)
        self.estimate = np.zeros_like(self.k_o)
        self._integral = np.zeros_like(self.k_o)
        self._p0: Array | None = None

    def reset(self) -> None:
        self.estimate = np.zeros_like(self.k_o)
        self._integral = np.zeros_like(self.k_o)
        self._p0 = None

    def update(self, dt: float, momentum: Array, beta: Array) -> Array:
        if self._p0 is None:
            self._p0 = momentum.copy()
            return self.estimate
        self._integral += dt * (beta + self.estimate)
        self.estimate = self.k_o * (momentum - self._p0 - self._integral)
        return self.estimate


class SecondOrderObserver:
    """SOWO (3.13): ``τ̂_e = K_O1 ∫(−τ̂_e + K_O2 [𝒫 − ∫(Cᵀν − g + τ + τ̂_e) dt]) dt``."""

    def __init__(self, k_o1: Array, k_o2: Array) -> None:
        self.k_o1 = np.asarray(k_o1, float)
        self.k_o2 = np.asarray(k_o2, float)
        self.estimate = np.zeros_like(self.k_o1)
        self._inner = np.zeros_like(self.k_o1)
        self._outer = np.zeros_like(self.k_o1)
        self._p0: Array | None = None

    def reset(self) -> None:
        self.estimate = np.zeros_like(self.k_o1)
        self._inner = np.zeros_like(self.k_o1)
        self._outer = np.zeros_like(self.k_o1)
        self._p0 = None

    def update(self, dt: float, momentum: Array, beta: Array) -> Array:
        if self._p0 is None:
            self._p0 = momentum.copy()
            return self.estimate
        prev = self.estimate
        self._inner += dt * (beta + prev)
        self._outer += dt * (-prev + self.k_o2 * (momentum - self._p0 - self._inner))
        self.estimate = self.k_o1 * self._outer
        return self.estimate


def sgn_star(s: Array, eps: float) -> Array:
    """Continuous sign function sgn* (3.21): ``s/ε`` inside ``|s| <= ε``, ±1 outside."""
    return np.clip(s / eps, -1.0, 1.0)


class SlidingModeObserver:
    """SMWO (3.20, 3.24): super-twisting estimate of 𝒫 and τ_e.

    ``𝒫̂̇ = Cᵀν − g + τ − K_OT |𝒫̃|^½ sgn*(𝒫̃) + σ``, ``σ̇ = −K_OS sgn*(𝒫̃)``,
    ``τ̂_e = σ`` with ``𝒫̃ = 𝒫̂ − 𝒫`` (element-wise).
    """

    def __init__(self, k_os: Array, k_ot: Array, epsilon: float) -> None:
        self.k_os = np.asarray(k_os, float)
        self.k_ot = np.asarray(k_ot, float)
        self.epsilon = float(epsilon)
        self.estimate = np.zeros_like(self.k_os)
        self._p_hat: Array | None = None
        self._p_err = np.zeros_like(self.k_os)

    def reset(self) -> None:
        self.estimate = np.zeros_like(self.k_os)
        self._p_hat = None
        self._p_err = np.zeros_like(self.k_os)

    def update(self, dt: float, momentum: Array, beta: Array) -> Array:
        if self._p_hat is None:
            self._p_hat = momentum.copy()
            return self.estimate
        e = self._p_err  # 𝒫̃(t − Δt)
        self._p_hat = self._p_hat + dt * (
            beta - self.k_ot * np.sqrt(np.abs(e)) * sgn_star(e, self.epsilon) + self.estimate
        )
        self._p_err = self._p_hat - momentum
        self.estimate = self.estimate - dt * self.k_os * sgn_star(self._p_err, self.epsilon)
        return self.estimate


def make_observer(gains: ObserverGains, n: int) -> WrenchObserver:
    """The observer chosen by ``gains.kind`` for a robot with ``n`` legs."""
    if gains.kind is ObserverKind.FIRST_ORDER:
        return FirstOrderObserver(expand_groups(gains.k_o, n))
    if gains.kind is ObserverKind.SECOND_ORDER:
        return SecondOrderObserver(expand_groups(gains.k_o1, n), expand_groups(gains.k_o2, n))
    return SlidingModeObserver(expand_groups(gains.k_os, n), expand_groups(gains.k_ot, n), gains.epsilon)
