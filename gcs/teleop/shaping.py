"""From operator input to the teleop reference χ^d, χ̇^d (thesis sec. 4.3.1).

Rate sticks (``v_p``, ``ψ̇_p``): dead zone → expo → scale → rate limit →
low-pass with derivative. Value setpoints (roll ϑ/φ, leg angle θ_l, contact
force): nudged or set → clamped to their static range → rate limited →
envelope-protected (capacity margin, :mod:`gcs.envelope`) → low-pass with
derivative. The filter states are χ^d (4.25) and χ̇^d, from which each agent
builds ν^d, ν̇^d (4.26). All legs get the same θ^d (thesis 4.4).

The shaping blocks (:func:`dead_zone`, :func:`expo`, :class:`RateLimiter`,
:class:`LowPassDerivative`) and the stateful :class:`TeleopShaper` that
chains them. Pure: time step and stamp are arguments, no clocks, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.messages import Teleop

from ..envelope import Envelope
from .config import RATE_AXES, VALUE_AXES, TeleopConfig
from .inputs import OperatorInput

__all__ = ["dead_zone", "expo", "RateLimiter", "LowPassDerivative", "TeleopShaper", "ShaperStatus"]

F = NDArray[np.float64]


def dead_zone(x: ArrayLike, width: ArrayLike) -> F:
    """Rescaled dead zone: 0 for |x| <= width, then linear to ±1 at |x| = 1.

    Continuous at the edge (no jump, the fine-positioning problem of thesis
    4.4.1 comes from a *large* hardware dead zone; keep ``width`` small).
    """
    x = np.clip(np.asarray(x, dtype=float), -1.0, 1.0)
    w = np.asarray(width, dtype=float)
    mag = np.maximum(np.abs(x) - w, 0.0) / np.maximum(1.0 - w, 1e-12)
    return np.sign(x) * mag


def expo(x: ArrayLike, e: ArrayLike) -> F:
    """RC-style expo ``(1-e) x + e x³`` (e in [0, 1]): finer control near centre."""
    x = np.asarray(x, dtype=float)
    e = np.asarray(e, dtype=float)
    return (1.0 - e) * x + e * x**3


class RateLimiter:
    """Limit how fast a signal may change: |Δy| <= max_rate · dt per step."""

    def __init__(self, max_rate: ArrayLike, initial: ArrayLike) -> None:
        self.max_rate = np.asarray(max_rate, dtype=float)
        self.y = np.array(initial, dtype=float)

    def reset(self, value: ArrayLike) -> None:
        self.y = np.array(value, dtype=float)

    def step(self, target: ArrayLike, dt: float) -> F:
        step = self.max_rate * dt
        self.y = self.y + np.clip(np.asarray(target, dtype=float) - self.y, -step, step)
        return self.y.copy()


class LowPassDerivative:
    """Second-order low-pass filter whose state gives the signal and its derivative.

    Per axis ``ÿ = ω²(u − y) − 2ζω ẏ`` (ω = 2π·cutoff_hz, ζ = damping; ζ = 1 is
    critically damped: a step is followed without overshoot). The outputs are
    χ^d = y and χ̇^d = ẏ of thesis sec. 4.3.1, so ẏ is the exact derivative of
    y, continuous even for a step input (ÿ stays bounded). Discretized exactly
    (zero-order hold on u), stable for any dt.
    """

    def __init__(self, cutoff_hz: ArrayLike, damping: ArrayLike = 1.0, initial: ArrayLike = 0.0) -> None:
        w = 2.0 * np.pi * np.atleast_1d(np.asarray(cutoff_hz, dtype=float))
        z = np.broadcast_to(np.asarray(damping, dtype=float), w.shape).copy()
        if np.any(w <= 0) or np.any(z <= 0) or not (np.all(np.isfinite(w)) and np.all(np.isfinite(z))):
            raise ValueError(f"cutoff_hz and damping must be finite and > 0, got {cutoff_hz!r}, {damping!r}")
        self.omega, self.zeta = w, z
        self.y = np.broadcast_to(np.asarray(initial, dtype=float), w.shape).copy()
        self.yd = np.zeros_like(self.y)
        self._dt = -1.0
        self._Ad = np.empty((w.size, 2, 2))
        self._Bd = np.empty((w.size, 2))

    def reset(self, value: ArrayLike, rate: ArrayLike = 0.0) -> None:
        self.y = np.broadcast_to(np.asarray(value, dtype=float), self.omega.shape).copy()
        self.yd = np.broadcast_to(np.asarray(rate, dtype=float), self.omega.shape).copy()

    def _discretize(self, dt: float) -> None:
        from scipy.linalg import expm

        for k, (w, z) in enumerate(zip(self.omega, self.zeta)):
            M = np.zeros((3, 3))
            M[0, 1] = 1.0
            M[1, 0], M[1, 1], M[1, 2] = -(w**2), -2.0 * z * w, w**2
            E = expm(M * dt)  # augmented ZOH: [[Ad, Bd], [0, 1]]
            self._Ad[k], self._Bd[k] = E[:2, :2], E[:2, 2]
        self._dt = dt

    def step(self, u: ArrayLike, dt: float) -> tuple[F, F]:
        """Advance by ``dt`` with input ``u``; returns (y, ẏ) = (χ^d, χ̇^d)."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        if abs(dt - self._dt) > 1e-12:
            self._discretize(dt)
        u = np.broadcast_to(np.asarray(u, dtype=float), self.y.shape)
        s = np.stack([self.y, self.yd], axis=-1)  # (k, 2)
        s = np.einsum("kij,kj->ki", self._Ad, s) + self._Bd * u[:, None]
        self.y, self.yd = s[:, 0].copy(), s[:, 1].copy()
        return self.y.copy(), self.yd.copy()


@dataclass
class ShaperStatus:
    margin: float = math.nan        # capacity margin at the commanded configuration
    limited: bool = False           # envelope cut the last request back
    dropped_nonfinite: int = 0      # inputs refused because of NaN/inf
    stale: bool = False             # no fresh input: sticks treated as centred
    events: list[str] = field(default_factory=list)


class TeleopShaper:
    """Stateful shaping; call :meth:`step` at the publish rate."""

    def __init__(self, config: TeleopConfig, envelope: Envelope | None = None) -> None:
        self.config = c = config
        self.envelope = envelope
        ax = [getattr(c, a) for a in RATE_AXES]
        self._rate_lim = RateLimiter([a.rate_limit for a in ax], np.zeros(4))
        self._rate_lp = LowPassDerivative([a.cutoff_hz for a in ax], [a.damping for a in ax])
        va = [getattr(c, a) for a in VALUE_AXES]
        init = np.array([a.initial for a in va])
        self._lo = np.array([a.min for a in va])
        self._hi = np.array([a.max for a in va])
        self._target = init.copy()
        self._val_lim = RateLimiter([a.rate_limit for a in va], init)
        self._val_lp = LowPassDerivative([a.cutoff_hz for a in va], [a.damping for a in va], init)
        for lp in (self._rate_lp, self._val_lp):  # discretize once, at the publish period
            lp._discretize(1.0 / c.rate_hz)
        self._stick = np.zeros(4)
        self._since_fresh = 0.0
        self.controller = c.controller
        self.comm_mode = c.comm_mode
        self.seq = 0
        self.status = ShaperStatus()

    # configuration in radians for the envelope: [roll, pitch, θ_1..θ_n]
    def _env_vec(self, vals: np.ndarray) -> np.ndarray:
        return np.concatenate([np.radians(vals[:2]), np.full(self.config.n_legs, math.radians(vals[2]))])

    @property
    def value_targets(self) -> dict[str, float]:
        return dict(zip(VALUE_AXES, map(float, self._target)))

    def step(self, inp: OperatorInput, dt: float, stamp_s: float) -> Teleop:
        c, st = self.config, self.status
        st.events = []
        ok = all(math.isfinite(v) for v in (*inp.axes.values(), *inp.values.values()))
        if not ok:
            st.dropped_nonfinite += 1  # the whole sample is refused, the last good one is held
        fresh = ok and inp.fresh
        if fresh:
            self._since_fresh = 0.0
            raw = np.array([inp.axes.get(a, 0.0) for a in RATE_AXES])
            shape = [getattr(c, a) for a in RATE_AXES]
            shaped = expo(dead_zone(raw, [s.dead_zone for s in shape]), [s.expo for s in shape])
            self._stick = shaped * np.array([s.max for s in shape])
            for k, v in inp.values.items():
                if k in VALUE_AXES:
                    self._target[VALUE_AXES.index(k)] = v
            for k, n in inp.nudges.items():
                if k in VALUE_AXES:
                    i = VALUE_AXES.index(k)
                    self._target[i] += n * getattr(c, k).step
            for e in inp.events:
                if e == "reset_values":
                    self._target = np.array([getattr(c, a).initial for a in VALUE_AXES])
                elif e == "toggle_controller":
                    self.controller = "impedance" if self.controller == "motion" else "motion"
                elif e == "toggle_comm":
                    self.comm_mode = {"auto": "C", "C": "NC", "NC": "auto"}[self.comm_mode]
                st.events.append(e)
        else:
            self._since_fresh += dt
        st.stale = self._since_fresh > c.input_timeout_s
        if st.stale:
            self._stick = np.zeros(4)  # lost operator: stop moving (values are held)

        # rate axes
        v_cmd = self._rate_lim.step(self._stick, dt)
        v, vd = self._rate_lp.step(v_cmd, dt)

        # value axes
        self._target = np.clip(self._target, self._lo, self._hi)
        prev = self._val_lim.y.copy()
        want = self._val_lim.step(self._target, dt)
        if self.envelope is not None:
            res = self.envelope.clamp(self._env_vec(prev), self._env_vec(want))
            st.margin, st.limited = res.margin, res.limited
            if res.limited:
                want = want.copy()
                want[0], want[1] = math.degrees(res.roll_rad), math.degrees(res.pitch_rad)
                want[2] = math.degrees(float(np.mean(res.theta_rad)))
                self._val_lim.reset(want)
                self._target[:3] = want[:3]  # the request does not run on beyond the envelope
        x, xd = self._val_lp.step(want, dt)

        n = c.n_legs
        th, thd = math.radians(x[2]), math.radians(xd[2])
        msg = Teleop(
            stamp_s=float(stamp_s),
            seq=self.seq,
            v_p_mps=(float(v[0]), float(v[1]), float(v[2])),
            yaw_rate_rps=float(v[3]),
            roll_rad=math.radians(x[0]),
            pitch_rad=math.radians(x[1]),
            theta_rad=[th] * n,
            a_p_mps2=(float(vd[0]), float(vd[1]), float(vd[2])),
            yaw_acc_rps2=float(vd[3]),
            roll_rate_rps=math.radians(xd[0]),
            pitch_rate_rps=math.radians(xd[1]),
            theta_rate_rps=[thd] * n,
            # desired contact force along +z of F_Fp (e.g. pushing on a ceiling), thesis 3.3 / 4.3.3
            wrench_d=(0.0, 0.0, float(x[3]), 0.0, 0.0, 0.0),
            controller=self.controller,
            comm_mode=self.comm_mode,
        )
        self.seq += 1
        return msg
