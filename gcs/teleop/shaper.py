"""From operator input to the teleop reference χ^d, χ̇^d (thesis sec. 4.3.1).

Rate sticks (``v_p``, ``ψ̇_p``): dead zone → expo → scale → rate limit →
low-pass with derivative. Value setpoints (roll ϑ/φ, leg angle θ_l, contact
force): nudged or set → clamped to their static range → rate limited →
envelope-protected (capacity margin, :mod:`gcs.envelope`) → low-pass with
derivative. The filter states are χ^d (4.25) and χ̇^d, from which each agent
builds ν^d, ν̇^d (4.26). All legs get the same θ^d (thesis 4.4).

Pure: time step and stamp are arguments, no clocks, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from onboard.messages import Teleop

from ..envelope import Envelope
from .config import RATE_AXES, VALUE_AXES, TeleopConfig
from .inputs import OperatorInput
from .shaping import LowPassDerivative, RateLimiter, dead_zone, expo

__all__ = ["TeleopShaper", "ShaperStatus"]

_ANGLE = {"roll": True, "pitch": True, "theta": True, "force": False}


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
