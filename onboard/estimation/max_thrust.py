"""Online observer of a quadrotor's maximum thrust f_max (thesis Appendix C).

PX4 receives a normalised collective thrust u_f = f_t^d / f_max (eq. C.1); the
real f_max falls roughly linearly with the battery voltage (eq. C.2,
f_max = a_f V + b_f).  Since the thrust produced is m a_acc,z (eq. C.3, the
accelerometer's body-z specific force), the measurement

    y = m a_acc,z / u_f

is a (noisy) sample of f_max, and the observers below low-pass it:

* :class:`MaxThrustObserver` — eq. (C.4), driven by the accelerometer:
  f̂(t) = K_I ∫ (m a_acc,z / u_f − f̂) dt, i.e. the first-order error
  dynamics (C.5) ḟ̂ + K_I (f̂ − f_max) = 0.
* :class:`MaxThrustVelocityObserver` — eq. (C.6), driven by the (EKF-filtered)
  body-z velocity and the attitude instead of the raw accelerometer:
  f̂(t) = K_I [ ∫ (−m ᵇg_z / u_f − f̂) dt + m ᵇv_z / u_f ].
  (The thesis prints ᵇv_z / u_f without the mass; m is needed for the units to
  agree with the integral term, since a_acc,z = v̇_z − ᵇg_z in hover.)

Both are discrete and exact for inputs held constant over a step: with
α = 1 − exp(−K_I Δt), f̂_k = f̂_{k−1} + α (y_k − f̂_{k−1}), so any K_I Δt is
stable.  For (C.6) the velocity term is accumulated as Σ m Δv_z / u_f, which
is the thesis' m v_z / u_f whenever u_f is constant and stays correct while
u_f changes; y_k = m (Δv_z/Δt − ᵇg_z) / u_f.

Pure numpy: time is an argument, no clocks.  A bad sample (non-finite value,
u_f below ``u_min``, time not increasing, non-positive mass) is dropped and
counted in :attr:`dropped` by reason; the estimate stays finite.

Frames are the thesis' (z-up world, z-up body); a_acc,z ≈ +g in hover.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "MaxThrustObserver",
    "MaxThrustVelocityObserver",
    "gravity_body_z",
    "fmax_measurement",
    "estimate_fmax_acc",
    "estimate_fmax_vel",
    "G",
]

G = 9.81  # m/s^2, thesis Appendix C


def gravity_body_z(quat_wxyz: np.ndarray, g: float = G) -> float | np.ndarray:
    """z component of ᵇg = Rᵀ [0, 0, −g] for a Hamilton quaternion (w first).

    Equal to −g R₃₃; accepts one quaternion (4,) or an array (N, 4).
    """
    q = np.asarray(quat_wxyz, dtype=float)
    w, x, y, z = (q[..., i] for i in range(4))
    n2 = w * w + x * x + y * y + z * z
    r33 = 1.0 - 2.0 * (x * x + y * y) / n2
    out = -g * r33
    return float(out) if np.ndim(out) == 0 else out


def fmax_measurement(u_f, acc_z, mass):
    """Instantaneous f_max sample m a_acc,z / u_f (from eqs. C.1 and C.3)."""
    return mass * np.asarray(acc_z, dtype=float) / np.asarray(u_f, dtype=float)


@dataclass
class _Base:
    K_I: float
    f_max0: float | None = None
    u_min: float = 0.05
    estimate: float = math.nan
    t_last: float | None = None
    accepted: int = 0
    dropped: Counter = field(default_factory=Counter)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.K_I) and self.K_I > 0):
            raise ValueError(f"K_I = {self.K_I!r}: must be finite and > 0")
        if not (math.isfinite(self.u_min) and 0 < self.u_min < 1):
            raise ValueError(f"u_min = {self.u_min!r}: must be in (0, 1)")
        if self.f_max0 is not None:
            if not (math.isfinite(self.f_max0) and self.f_max0 > 0):
                raise ValueError(f"f_max0 = {self.f_max0!r}: must be finite and > 0")
            self.estimate = float(self.f_max0)

    @property
    def initialised(self) -> bool:
        return math.isfinite(self.estimate)

    def _check(self, t: float, u_f: float, mass: float, *vals: float) -> str | None:
        if not all(math.isfinite(v) for v in (t, u_f, mass, *vals)):
            return "non_finite"
        if mass <= 0:
            return "bad_mass"
        if u_f < self.u_min or u_f > 1.0:
            return "u_f_out_of_range"
        if self.t_last is not None and t <= self.t_last:
            return "time_not_increasing"
        return None

    def _blend(self, t: float, y: float) -> float:
        """First-order step of (C.5), exact for y held over the step."""
        if not self.initialised:
            self.estimate = y  # no prior: start at the first measurement
        elif self.t_last is not None:
            alpha = -math.expm1(-self.K_I * (t - self.t_last))
            self.estimate += alpha * (y - self.estimate)
        self.t_last = t
        self.accepted += 1
        return self.estimate


@dataclass
class MaxThrustObserver(_Base):
    """Accelerometer-driven f_max observer, eq. (C.4).

    Parameters
    ----------
    K_I : estimation gain [1/s] (bandwidth of the first-order filter C.5).
    f_max0 : initial estimate [N]; ``None`` starts at the first measurement.
    u_min : samples with u_f below this are dropped (division by ~0).
    """

    def update(self, t: float, u_f: float, acc_z: float, mass: float) -> float:
        """Feed one sample; returns f̂_max [N] (NaN until the first good sample).

        t [s], u_f normalised thrust sent to PX4 (0..1], acc_z the
        accelerometer's body-z specific force a_acc,z [m/s²] (≈ +g in hover),
        mass [kg].
        """
        reason = self._check(t, u_f, mass, acc_z)
        if reason is not None:
            self.dropped[reason] += 1
            return self.estimate
        return self._blend(t, mass * acc_z / u_f)  # eq. (C.4)


@dataclass
class MaxThrustVelocityObserver(_Base):
    """Velocity-driven f_max observer, eq. (C.6) (smoother than C.4)."""

    v_last: float | None = None

    def update(self, t: float, u_f: float, v_body_z: float, g_body_z: float,
               mass: float) -> float:
        """Feed one sample; returns f̂_max [N].

        v_body_z: body-z velocity ᵇv_z [m/s] (z-up body), g_body_z: ᵇg_z =
        (Rᵀ[0,0,−g])_z [m/s²] (see :func:`gravity_body_z`), mass [kg].
        The first sample only initialises the velocity.
        """
        reason = self._check(t, u_f, mass, v_body_z, g_body_z)
        if reason is not None:
            self.dropped[reason] += 1
            return self.estimate
        if self.v_last is None:
            self.v_last, self.t_last = v_body_z, t
            return self.estimate
        dt = t - self.t_last
        # eq. (C.6): integrand −m ᵇg_z/u_f plus the increment of m ᵇv_z/u_f
        y = mass * ((v_body_z - self.v_last) / dt - g_body_z) / u_f
        self.v_last = v_body_z
        return self._blend(t, y)


def estimate_fmax_acc(t, u_f, acc_z, mass, K_I: float, f_max0: float | None = None,
                      u_min: float = 0.05) -> tuple[np.ndarray, MaxThrustObserver]:
    """Run :class:`MaxThrustObserver` (C.4) over arrays; returns (f̂(t), observer)."""
    obs = MaxThrustObserver(K_I=K_I, f_max0=f_max0, u_min=u_min)
    t, u_f, acc_z = (np.asarray(a, dtype=float) for a in (t, u_f, acc_z))
    m = np.broadcast_to(np.asarray(mass, dtype=float), t.shape)
    out = np.empty_like(t)
    for k in range(t.size):
        out[k] = obs.update(float(t[k]), float(u_f[k]), float(acc_z[k]), float(m[k]))
    return out, obs


def estimate_fmax_vel(t, u_f, v_body_z, g_body_z, mass, K_I: float,
                      f_max0: float | None = None, u_min: float = 0.05
                      ) -> tuple[np.ndarray, MaxThrustVelocityObserver]:
    """Run :class:`MaxThrustVelocityObserver` (C.6) over arrays."""
    obs = MaxThrustVelocityObserver(K_I=K_I, f_max0=f_max0, u_min=u_min)
    t, u_f, v, gz = (np.asarray(a, dtype=float) for a in (t, u_f, v_body_z, g_body_z))
    m = np.broadcast_to(np.asarray(mass, dtype=float), t.shape)
    out = np.empty_like(t)
    for k in range(t.size):
        out[k] = obs.update(float(t[k]), float(u_f[k]), float(v[k]), float(gz[k]), float(m[k]))
    return out, obs
