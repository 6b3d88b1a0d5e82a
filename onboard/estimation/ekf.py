"""Relative-pose EKF of one agent (thesis 4.2.2, eqs 4.4–4.16), on filterpy.

State ``x = [ᵖpᵢ, ᵖqᵢ]`` (4.4): the multirotor's position and orientation
(unit quaternion, w first) in the platform frame.  Prediction at the control
rate from the gyro ``ᵇⁱωᵢ``: ``ᵖṗᵢ = 0``, ``ᵖq̇ᵢ = Ω(ω) ᵖqᵢ`` (4.6–4.8),
discretised as ``x_k = (1 + Ω T_s) x_{k-1}`` (4.11–4.13) — linear in ``x``,
so filterpy's ``ExtendedKalmanFilter.predict`` with ``F = ∂f/∂x`` is exact.
Correction with a detection ``z = [ᵖpᵢ, ᵖqᵢ]``, ``h(x) = x``, ``H = 1₇``
(4.14, 4.16), asynchronous, at the detection's *capture* stamp.

Beyond the thesis (all configurable in :class:`EkfConfig`):

* **Delayed detections**: the filter keeps ``history_s`` of (time, gyro,
  state, covariance); a detection older than the filter time is applied at
  its stamp and the later gyro samples are replayed.
* **Quaternion normalisation** after every step (Section 4.2.2) and **sign
  continuity**: the measured quaternion is flipped to the hemisphere of the
  state before the innovation; the state never jumps sign.
* **Gating**: χ² test of the Mahalanobis distance ``yᵀ S⁻¹ y`` (6 effective
  degrees of freedom: a unit quaternion has 3) at ``chi2_prob``, plus the
  thesis' rule (Table 4.8): reject if the detection is more than
  ``gate_pos_m`` / ``gate_rot_deg`` from the prediction.
* **Acquisition**: the first state is taken from two mutually consistent
  detections (so one false detection cannot seed the filter); when the
  filter is stale, or after ``reset_after_rejects`` consecutive rejections,
  two mutually consistent rejected detections re-initialise it.
* **Staleness**: ``stale`` when no detection was accepted for ``stale_after_s``.
* **Bad input** (non-finite or wrongly sized gyro/measurement, time going
  backwards, detections too old) is dropped and counted in ``drops``.

Pure: no clock; every call takes the time as an argument.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from numpy.typing import ArrayLike, NDArray
from scipy.stats import chi2

from onboard.estimation.config import EkfConfig
from onboard.estimation.transforms import vec_to_pose

Array = NDArray[np.float64]

__all__ = ["RelativePoseEKF", "EkfOutput", "omega_matrix", "CorrectResult"]

_I7 = np.eye(7)


def _H_identity(_x: Array) -> Array:
    return _I7  # H_k = 1₇ (4.14)


def _h_identity(x: Array) -> Array:
    return x  # h(x) = x (4.14)


def omega_matrix(w: Array) -> Array:
    """``Ω(ω) = ½ [[0, -ωᵀ], [ω, -[ω]×]]`` (4.8), so that ``q̇ = Ω(ω) q = ½ q ∘ [0; ω]``."""
    x, y, z = w
    return 0.5 * np.array([[0.0, -x, -y, -z], [x, 0.0, z, -y], [y, -z, 0.0, x], [z, y, -x, 0.0]])


def _quat_angle(qa: Array, qb: Array) -> float:
    """Rotation angle between two unit quaternions (sign-insensitive)."""
    c = abs(float(qa @ qb)) / math.sqrt(float(qa @ qa) * float(qb @ qb))
    return 2.0 * math.acos(min(1.0, c))


@dataclass(frozen=True)
class EkfOutput:
    """Filter output at ``t_s``: estimate, covariance, health and counters."""

    t_s: float
    p: Array  #: ᵖpᵢ (3,) [m]
    q: Array  #: ᵖqᵢ (4,) unit, w first, sign-continuous
    P: Array  #: (7,7) covariance
    initialized: bool
    stale: bool
    last_accept_s: float  #: capture stamp of the last accepted detection (nan: none)
    accepted: int
    rejected: int
    drops: Mapping[str, int] = field(default_factory=dict)

    @property
    def T(self) -> Array:
        """ᵖT_bᵢ (4x4)."""
        return vec_to_pose(np.concatenate((self.p, self.q)))

    @property
    def valid(self) -> bool:
        """Initialised and not stale: usable by the controller."""
        return self.initialized and not self.stale


#: Results of :meth:`RelativePoseEKF.correct`.
CorrectResult = str  # "accepted" | "initialized" | "reinitialized" | "candidate" | "rejected_chi2" | "rejected_gate" | "dropped_<reason>"


@dataclass
class _Snap:
    t: float
    omega: Array  # rate used to propagate into t
    x: Array
    P: Array


class RelativePoseEKF:
    """EKF on ``[ᵖpᵢ, ᵖqᵢ]`` (4.4) driven by the gyro and corrected by ArUco detections."""

    def __init__(
        self, cfg: EkfConfig | None = None, leg_anchor: ArrayLike | None = None, leg_length: float | None = None
    ) -> None:
        """``leg_anchor`` = ``ᵖp_Aᵢ`` (2.7) and ``leg_length`` = ``l`` enable the leg constraint (see :meth:`_constrain`)."""
        self.cfg = cfg or EkfConfig()
        c = self.cfg
        self._anchor: Array | None = None
        if leg_anchor is not None:
            a = np.asarray(leg_anchor, dtype=float)
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a[:2]) < 1e-9:
                raise ValueError(f"leg_anchor = {leg_anchor!r}: must be a finite 3-vector off the platform axis")
            if leg_length is None or not (math.isfinite(leg_length) and leg_length > 0):
                raise ValueError(f"leg_length = {leg_length!r}: must be > 0 with a leg_anchor")
            self._anchor = a
            self._leg_len = float(leg_length)
            tang = np.cross([0.0, 0.0, 1.0], a)
            self._tangent = tang / np.linalg.norm(tang)
            self._Rc = np.eye(2) * c.leg_constraint_sigma_m**2
        self.kf = ExtendedKalmanFilter(dim_x=7, dim_z=7)
        self.kf.x = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        self.R = np.diag([c.r_pos_m**2] * 3 + [c.r_quat**2] * 4)  # R_k (4.16)
        self.kf.R = self.R
        self.P0 = np.diag([c.p0_pos_m**2] * 3 + [c.p0_quat**2] * 4)
        self.chi2_limit = float(chi2.ppf(c.chi2_prob, 6))
        self.gate_rot_rad = math.radians(c.gate_rot_deg)
        self.t: float = -math.inf
        self.initialized = False
        self.last_accept_s = math.nan
        self.accepted = 0
        self.rejected = 0
        self.rejected_chi2 = 0
        self.rejected_gate = 0
        self.consecutive_rejects = 0
        self.reinits = 0
        self.future_stamps = 0
        self.drops: Counter[str] = Counter()
        self.last_mahalanobis2 = math.nan
        self._omega = np.zeros(3)
        self._q_dt = -1.0
        self._q_mat = np.zeros((7, 7))
        self._hist: deque[_Snap] = deque()
        self._cands: deque[tuple[float, Array]] = deque(maxlen=4)

    # -- model -------------------------------------------------------------------
    def _Q(self, dt: float) -> Array:
        if dt != self._q_dt:
            c = self.cfg
            self._q_mat = np.diag([c.q_pos**2 * dt] * 3 + [c.q_quat**2 * dt] * 4)
            self._q_dt = dt
        return self._q_mat

    def _propagate(self, omega: Array, dt: float) -> None:
        """One or more prediction steps (4.12, 4.13, 4.15) on the filterpy object; normalises q."""
        if dt <= 0.0:
            return
        n = min(max(1, math.ceil(dt / self.cfg.max_dt_s - 1e-9)), 50)
        h = dt / n
        F = np.eye(7)
        x, y, z = 0.5 * h * omega[0], 0.5 * h * omega[1], 0.5 * h * omega[2]
        F[3:, 3:] = ((1.0, -x, -y, -z), (x, 1.0, z, -y), (y, -z, 1.0, x), (z, y, -x, 1.0))  # 1 + Ω(ω) h (4.13)
        kf = self.kf
        kf.F = F
        kf.Q = self._Q(h)
        for _ in range(n):
            kf.predict()  # x' = F x (4.12: linear in x), P' = F P Fᵀ + Q (4.15)
            q = kf.x[3:7]
            q /= math.sqrt(float(q @ q))

    # -- inputs ------------------------------------------------------------------
    def predict(self, t_s: float, gyro_rad_s: ArrayLike) -> bool:
        """Advance the filter to ``t_s`` with the body rate ``ᵇⁱωᵢ`` held since the last call.

        Returns ``False`` (and counts the reason) if the sample is dropped.
        """
        if not isinstance(t_s, (int, float)) or not math.isfinite(t_s):
            self.drops["bad_time"] += 1
            return False
        try:
            w = np.asarray(gyro_rad_s, dtype=float)
        except (TypeError, ValueError):
            self.drops["gyro_bad_shape"] += 1
            return False
        if w.shape != (3,):
            self.drops["gyro_bad_shape"] += 1
            return False
        w2 = float(w @ w)
        if not math.isfinite(w2):
            self.drops["gyro_nonfinite"] += 1
            return False
        if w2 > self.cfg.max_gyro_rad_s**2:
            self.drops["gyro_out_of_range"] += 1
            return False
        if t_s < self.t:
            self.drops["time_backwards"] += 1
            return False
        dt = t_s - self.t if math.isfinite(self.t) else 0.0
        self._omega = w
        if self.initialized:
            self._propagate(w, dt)
        self.t = float(t_s)
        if self.initialized:
            self._push(self.t, w)
        return True

    def _push(self, t: float, w: Array) -> None:
        h = self._hist
        h.append(_Snap(t, w, self.kf.x.copy(), self.kf.P.copy()))
        limit = t - self.cfg.history_s
        while len(h) > 2 and h[1].t < limit:
            h.popleft()

    def _consistent(self, za: Array, zb: Array) -> bool:
        return (
            np.linalg.norm(za[:3] - zb[:3]) <= self.cfg.gate_pos_m
            and _quat_angle(za[3:], zb[3:]) <= self.gate_rot_rad
        )

    def _init_from(self, stamp_s: float, z: Array, R: Array) -> None:
        kf = self.kf
        x = z.copy()
        if self.initialized and float(x[3:] @ kf.x[3:]) < 0:
            x[3:] = -x[3:]  # keep the output's sign continuous across re-initialisations
        kf.x = x
        kf.P = self.P0.copy()
        self.initialized = True
        self.last_accept_s = stamp_s
        self.consecutive_rejects = 0
        self._cands.clear()
        if not math.isfinite(self.t) or stamp_s > self.t:
            self.t = stamp_s
        self._hist.clear()
        self._push(self.t, self._omega)

    def correct(self, stamp_s: float, z: ArrayLike, R: ArrayLike | None = None) -> CorrectResult:
        """Fuse the detection ``z = [ᵖpᵢ, ᵖqᵢ]`` captured at ``stamp_s`` (4.16), with gating.

        ``R`` overrides the measurement covariance (7x7) for this detection.
        """
        if not isinstance(stamp_s, (int, float)) or not math.isfinite(stamp_s):
            self.drops["bad_stamp"] += 1
            return "dropped_bad_stamp"
        zz = np.asarray(z, dtype=float)
        if zz.shape != (7,) or not np.all(np.isfinite(zz)):
            self.drops["bad_measurement"] += 1
            return "dropped_bad_measurement"
        nq = float(np.linalg.norm(zz[3:]))
        if abs(nq - 1.0) > 1e-3:
            self.drops["bad_measurement"] += 1
            return "dropped_bad_measurement"
        zz = zz.copy()
        zz[3:] /= nq
        Rk = self.R if R is None else np.asarray(R, dtype=float)
        if Rk.shape != (7, 7) or not np.all(np.isfinite(Rk)):
            self.drops["bad_measurement"] += 1
            return "dropped_bad_measurement"

        if not self.initialized:
            return self._acquire(stamp_s, zz, Rk, reinit=False)
        if stamp_s < self.t - self.cfg.history_s or stamp_s < self._hist[0].t:
            self.drops["too_old"] += 1
            return "dropped_too_old"
        if stamp_s > self.t:  # camera clock slightly ahead of the gyro stream: apply now
            self.future_stamps += 1
            stamp_s = self.t

        # roll back to the last snapshot at or before the stamp
        h = self._hist
        j = len(h) - 1
        while j > 0 and h[j].t > stamp_s:
            j -= 1
        base = h[j]
        kf = self.kf
        in_order = j == len(h) - 1  # the stamp is the filter time: nothing to replay
        saved_x, saved_P = kf.x, kf.P  # filterpy's update/predict assign new arrays
        if not in_order:
            kf.x, kf.P = base.x.copy(), base.P.copy()
        if stamp_s > base.t:
            w = h[j + 1].omega if j + 1 < len(h) else self._omega
            self._propagate(w, stamp_s - base.t)
        t_c = max(stamp_s, base.t)

        # innovation with sign continuity
        x = kf.x
        if float(zz[3:] @ x[3:]) < 0.0:
            zz[3:] = -zz[3:]
        dp = zz[:3] - x[:3]
        far = math.sqrt(float(dp @ dp)) > self.cfg.gate_pos_m or _quat_angle(zz[3:], x[3:]) > self.gate_rot_rad
        d2 = math.inf
        if not far:
            kf.update(zz, HJacobian=_H_identity, Hx=_h_identity, R=Rk)  # (4.14, 4.16)
            y = kf.y
            d2 = float(y @ kf.SI @ y)  # Mahalanobis² of the innovation, S = H P' Hᵀ + R
        self.last_mahalanobis2 = d2
        if far or not d2 <= self.chi2_limit:
            kf.x, kf.P = saved_x, saved_P
            self.rejected += 1
            self.consecutive_rejects += 1
            if far:
                self.rejected_gate += 1
            else:
                self.rejected_chi2 += 1
            stale = self.t - self.last_accept_s > self.cfg.stale_after_s
            n = self.cfg.reset_after_rejects
            if stale or (n > 0 and self.consecutive_rejects >= n):
                res = self._acquire(stamp_s, zz, Rk, reinit=True)
                if res == "reinitialized":
                    return res
            return "rejected_gate" if far else "rejected_chi2"

        if self._anchor is not None and self.cfg.leg_constraint_sigma_m > 0:
            self._constrain()
        q = kf.x[3:7]
        q /= math.sqrt(float(q @ q))
        kf.P = 0.5 * (kf.P + kf.P.T)
        self.accepted += 1
        self.consecutive_rejects = 0
        self._cands.clear()
        self.last_accept_s = max(self.last_accept_s, stamp_s) if math.isfinite(self.last_accept_s) else stamp_s

        if in_order:
            h[-1] = _Snap(base.t, base.omega, kf.x.copy(), kf.P.copy())
            return "accepted"
        # rewrite the history after the stamp by replaying the stored gyro samples
        t_prev = t_c
        new = deque(list(h)[: j + 1])
        if stamp_s > base.t:
            new.append(_Snap(t_c, h[j + 1].omega if j + 1 < len(h) else self._omega, kf.x.copy(), kf.P.copy()))
        else:
            new[-1] = _Snap(base.t, base.omega, kf.x.copy(), kf.P.copy())
        for s in list(h)[j + 1 :]:
            self._propagate(s.omega, s.t - t_prev)
            t_prev = s.t
            new.append(_Snap(s.t, s.omega, kf.x.copy(), kf.P.copy()))
        if self.t > t_prev:  # current time is past the last snapshot (should not happen)
            self._propagate(self._omega, self.t - t_prev)
        self._hist = new
        return "accepted"

    def _constrain(self) -> None:
        """Leg pseudo-measurement (beyond the thesis): ``‖ᵖpᵢ − ᵖp_Aᵢ‖ = l`` and ``ᵖpᵢ`` in the leg plane.

        The multirotor sits at the tip of a rigid leg turning about a revolute
        axis tangent to the platform (2.8), so ``ᵖpᵢ`` has one degree of
        freedom (θᵢ); two scalar constraints with standard deviation
        ``leg_constraint_sigma_m`` (flexibility, calibration) remove most of the
        detection noise off that circle.
        """
        a, tg = self._anchor, self._tangent
        assert a is not None
        kf = self.kf
        d = kf.x[:3] - a
        nd = math.sqrt(float(d @ d))
        if nd < 1e-9:
            return
        H = np.array([d / nd, tg])  # (2,3) Jacobian w.r.t. ᵖpᵢ (the other columns are zero)
        r = -np.array([nd - self._leg_len, float(tg @ d)])
        P = kf.P
        PHt = P[:, :3] @ H.T  # (7,2)
        S = H @ PHt[:3] + self._Rc
        K = PHt @ np.linalg.inv(S)
        kf.x = kf.x + K @ r
        A = -K @ H  # I - K Hfull, applied on the first 3 columns
        IKH = np.eye(7)
        IKH[:, :3] += A
        kf.P = IKH @ P @ IKH.T + K @ self._Rc @ K.T  # Joseph form, as filterpy

    def _acquire(self, stamp_s: float, z: Array, R: Array, reinit: bool) -> CorrectResult:
        """Collect candidates; (re-)initialise on two mutually consistent ones within 1 s."""
        for ts, zc in reversed(self._cands):
            if abs(stamp_s - ts) <= max(1.0, self.cfg.stale_after_s) and self._consistent(z, zc):
                self._init_from(stamp_s, z, R)
                if reinit:
                    self.reinits += 1
                    return "reinitialized"
                return "initialized"
        self._cands.append((stamp_s, z.copy()))
        return "candidate"

    # -- output ------------------------------------------------------------------
    def stale_at(self, t_s: float) -> bool:
        return not self.initialized or not (t_s - self.last_accept_s <= self.cfg.stale_after_s)

    def output(self, t_s: float | None = None) -> EkfOutput:
        """Current estimate; ``t_s`` (default: filter time) is used for the staleness flag."""
        t = self.t if t_s is None else t_s
        x = self.kf.x
        return EkfOutput(
            t_s=self.t,
            p=x[:3].copy(),
            q=x[3:7].copy(),
            P=self.kf.P.copy(),
            initialized=self.initialized,
            stale=self.stale_at(t),
            last_accept_s=self.last_accept_s,
            accepted=self.accepted,
            rejected=self.rejected,
            drops=dict(self.drops),
        )
