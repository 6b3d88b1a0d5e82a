"""Failsafe logic of one agent: pure decisions, time is an argument.

- peers' ζ stale -> C falls back to NC, back to C once all are fresh for
  ``c_resume_s`` (thesis 4.3.2: the NC-controller needs no communication);
- teleop silent > ``teleop_timeout_s`` -> hold the current χ (latched once:
  zero velocities, the estimated roll/pitch and leg angles);
- marker stale beyond the EKF limit -> hold the last safe reference (zero
  velocities) and alert; still stale after ``descent_after_s`` -> controlled
  descent (the agent enters ``landing``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from onboard.control.config import Law
from onboard.messages import AgentInfo, Teleop
from onboard.runtime.config import FailsafeConfig
from onboard.runtime.types import Estimate, Reference

__all__ = ["Supervisor", "MarkerAction"]

MarkerAction = str  # "ok" | "hold" | "descend"

#: Teleop.controller (the wire's name of the law) -> Law
_LAW = {"motion": Law.PID, "impedance": Law.IMPEDANCE}


def _zero_rates(chi: Sequence[float]) -> list[float]:
    out = list(chi)
    out[0:4] = [0.0, 0.0, 0.0, 0.0]  # ^{Fp}v_p, ψ̇_p (4.25)
    return out


@dataclass
class Supervisor:
    cfg: FailsafeConfig
    n: int
    index: int
    theta0: float
    mode: str = "NC"
    events: list[str] = field(default_factory=list)
    _fresh_since: float | None = None
    _teleop_hold: list[float] | None = None
    _marker_hold: list[float] | None = None
    _stale_since: float | None = None
    _last_ref: Reference | None = None

    # -- communication scheme -------------------------------------------------
    def comm_mode(self, now: float, peers: Sequence[AgentInfo | None], requested: str = "auto") -> str:
        """C or NC for this tick; ``peers[j]`` None = stale (own entry ignored)."""
        all_fresh = all(p is not None for j, p in enumerate(peers) if j != self.index)
        if all_fresh:
            if self._fresh_since is None:
                self._fresh_since = now
        else:
            self._fresh_since = None
        if requested == "NC":
            want = "NC"
        elif not all_fresh:
            want = "NC"
        elif self.mode == "NC" and self._fresh_since is not None and now - self._fresh_since < self.cfg.c_resume_s:
            want = "NC"
        else:
            want = "C"
        if want != self.mode:
            stale = [j for j, p in enumerate(peers) if j != self.index and p is None]
            why = f"peers {stale} stale" if stale else ("NC requested" if requested == "NC" else "all peers fresh")
            self.events.append(f"{self.mode}->{want}: {why}")
            self.mode = want
        return self.mode

    # -- teleoperation --------------------------------------------------------
    def reference(
        self,
        now: float,
        teleop: Teleop | None,
        t_rx: float | None,
        own: Estimate | None,
        peers: Sequence[AgentInfo | None],
    ) -> tuple[Reference, bool]:
        """χ^d for this tick and whether teleop is fresh (else: holding current χ)."""
        fresh = teleop is not None and t_rx is not None and now - t_rx <= self.cfg.teleop_timeout_s
        if fresh:
            assert teleop is not None
            self._teleop_hold = None
            chi, chi_dot = teleop.chi(), teleop.chi_dot()
            if not teleop.theta_rad:
                chi += [self.theta0] * self.n
                chi_dot += [0.0] * self.n
            ref = Reference(chi, chi_dot, tuple(teleop.wrench_d), teleop.contact_force_n,
                            _LAW[teleop.controller], teleop.comm_mode)
        else:
            if self._teleop_hold is None:
                self._teleop_hold = self._current_chi(own, peers)
                self.events.append("teleop silent: holding the current chi")
            law = self._last_ref.law if self._last_ref else Law.PID
            ref = Reference(list(self._teleop_hold), [0.0] * (6 + self.n), (0.0,) * 6, 0.0, law, "auto")
        self._last_ref = ref
        return ref, fresh

    def _current_chi(self, own: Estimate | None, peers: Sequence[AgentInfo | None]) -> list[float]:
        if self._last_ref is not None:
            theta = list(self._last_ref.chi_d[6 : 6 + self.n])
        else:
            theta = [self.theta0] * self.n
        roll = pitch = 0.0
        if own is not None:
            roll, pitch = own.zeta.platform_rp_rad
            theta[self.index] = own.zeta.theta_rad
        for j, z in enumerate(peers):
            if z is not None and j != self.index and j < self.n:
                theta[j] = z.theta_rad
        return [0.0, 0.0, 0.0, 0.0, pitch, roll, *theta]

    # -- marker / EKF -----------------------------------------------------------
    def marker(self, now: float, own: Estimate | None) -> MarkerAction:
        stale = own is None or own.ekf_stale or own.marker_age_s > self.cfg.marker_stale_s
        if not stale:
            if self._stale_since is not None:
                self.events.append("marker back: resuming")
            self._stale_since = None
            self._marker_hold = None
            return "ok"
        if self._stale_since is None:
            self._stale_since = now
            self.events.append("marker stale beyond the EKF limit: holding the last safe reference")
        if now - self._stale_since >= self.cfg.descent_after_s:
            return "descend"
        return "hold"

    def hold_reference(self, ref: Reference) -> Reference:
        """The last safe reference with zero velocities (latched when the marker went stale)."""
        if self._marker_hold is None:
            self._marker_hold = _zero_rates(ref.chi_d)
        return Reference(list(self._marker_hold), [0.0] * len(ref.chi_d), (0.0,) * 6, 0.0, ref.law, ref.comm_mode)

    def descent_reference(self, ref: Reference, rate_mps: float | None = None) -> Reference:
        """Controlled descent: the held reference sinking at ``rate_mps`` (default
        ``descent_rate_mps``; F_Fp z up)."""
        chi = _zero_rates(self._marker_hold if self._marker_hold is not None else ref.chi_d)
        chi[2] = -(self.cfg.descent_rate_mps if rate_mps is None else rate_mps)
        return Reference(chi, [0.0] * len(chi), (0.0,) * 6, 0.0, ref.law, ref.comm_mode)

    @property
    def marker_stale_for(self) -> float:
        return math.nan if self._stale_since is None else self._stale_since

    def take_events(self) -> list[str]:
        ev, self.events = self.events, []
        return ev
