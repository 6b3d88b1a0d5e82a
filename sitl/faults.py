"""Faults of one part of the robot, injected in lockstep around the shipped agent.

What breaks is outside the agent: its process (no tick: ``kill -9`` when the
window never ends, ``SIGSTOP`` when it does), the link to its autopilot, its
controller (a law that raises), its camera (marker hidden), the links between
the agents, or the ground station. Windows are in seconds since take-off
(``t0`` is set by the scenario at take-off). The agent code itself is the
shipped one: these wrappers only take away what it would have.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import msgspec

from onboard.configfile import FieldError, check_finite
from onboard.runtime.ports import AutopilotPort, ControlLaw
from onboard.runtime.types import VehicleState

__all__ = ["Fault", "FaultClock", "CutLink", "FailingLaw"]

FaultKind = Literal["agent", "autopilot_link", "controller", "marker", "peers", "gcs"]


class Fault(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """One fault: ``kind`` of ``agent`` (all agents for ``peers``, unused for ``gcs``)
    from ``start_s`` to ``end_s`` after take-off (None: for good).

    ``agent``: the agent process stops (kill -9; with an end, SIGSTOP then SIGCONT);
    ``autopilot_link``: its MAVLink link is cut; ``controller``: its control law
    raises; ``marker``: its camera no longer sees the marker; ``peers``: no ζ
    between any two agents; ``gcs``: the ground station dies (no teleop, no
    commands, nothing received).
    """

    kind: FaultKind
    start_s: float
    end_s: float | None = None
    agent: int = 0
    #: ``agent`` with an end: the process is restarted then (a new one, as systemd's
    #: Restart=always), rather than continued (SIGCONT)
    restart: bool = False
    #: ``controller``: the agent's fallback law raises too (a fault of what both share)
    fallback_too: bool = False

    def __post_init__(self) -> None:
        check_finite("start_s", self.start_s)
        if self.start_s < 0:
            raise FieldError("start_s", self.start_s, "must be >= 0 s after take-off")
        if self.end_s is not None and not (math.isfinite(self.end_s) and self.end_s > self.start_s):
            raise FieldError("end_s", self.end_s, "must be after start_s")
        if self.agent < 0:
            raise FieldError("agent", self.agent, "must be >= 0")


@dataclass
class FaultClock:
    """Which faults are on at a simulator time (windows anchored at take-off)."""

    faults: Sequence[Fault]
    t0: float | None = None  #: simulator time of the take-off

    def on(self, kind: FaultKind, agent: int | None, t_sim: float) -> bool:
        if self.t0 is None:
            return False
        t = t_sim - self.t0
        return any(
            f.kind == kind and (agent is None or f.agent == agent) and f.start_s <= t < (f.end_s or math.inf)
            for f in self.faults
        )

    def restarts(self, agent: int) -> bool:
        """Does agent ``agent``'s process come back as a new one when its fault ends?"""
        return any(f.kind == "agent" and f.agent == agent and f.restart for f in self.faults)

    def since(self, kind: FaultKind, agent: int, t_sim: float) -> float:
        """How long the fault has been on [s] (0 if it is off)."""
        if self.t0 is None:
            return 0.0
        t = t_sim - self.t0
        on = [t - f.start_s for f in self.faults
              if f.kind == kind and f.agent == agent and f.start_s <= t < (f.end_s or math.inf)]
        return max(on, default=0.0)


class CutLink:
    """An :class:`~onboard.runtime.ports.AutopilotPort` whose link is cut while ``cut(t)``:
    nothing goes through, and after ``timeout_s`` of silence the state says the
    link is down (as :class:`onboard.link.mavlink_link.MavLink` does)."""

    def __init__(self, inner: AutopilotPort, cut: Callable[[float], float], timeout_s: float = 1.0) -> None:
        self.inner = inner
        self.cut = cut  #: t_sim -> how long the cut has lasted [s] (0: no cut)
        self.timeout_s = timeout_s
        self._frozen: VehicleState | None = None

    @property
    def drops(self) -> dict[str, int]:
        return self.inner.drops

    def poll(self, now: float) -> VehicleState:
        lasted = self.cut(now)
        if lasted <= 0.0:
            self._frozen = None
            return self.inner.poll(now)
        if self._frozen is None:  # what the link last heard, unchanged from now on
            self._frozen = dataclasses.replace(self.inner.poll(now))
            self._frozen.params = dict(self._frozen.params)
        self._frozen.alive = lasted < self.timeout_s
        return self._frozen

    def take_events(self) -> list[str]:
        return self.inner.take_events()

    def send_attitude_target(self, now: float, q_enu_flu: tuple[float, ...], thrust_norm: float) -> bool:
        return False if self.cut(now) > 0.0 else self.inner.send_attitude_target(now, q_enu_flu, thrust_norm)

    def setpoint_stream_running(self, now: float) -> bool:
        return self.cut(now) <= 0.0 and self.inner.setpoint_stream_running(now)

    def arm(self, now: float):  # noqa: ANN201 - Pending
        return self.inner.arm(now)

    def disarm(self, now: float, force: bool = False):  # noqa: ANN201
        return self.inner.disarm(now, force)

    def set_offboard(self, now: float):  # noqa: ANN201
        return self.inner.set_offboard(now)

    def land(self, now: float):  # noqa: ANN201
        return self.inner.land(now)

    def close(self) -> None:
        self.inner.close()


class FailingLaw:
    """A :class:`~onboard.runtime.ports.ControlLaw` that raises while ``failing(t)``."""

    def __init__(self, inner: ControlLaw, failing: Callable[[float], bool]) -> None:
        self.inner = inner
        self.failing = failing
        self.label = getattr(inner, "label", type(inner).__name__)

    @property
    def last(self):  # noqa: ANN201 - the inner law's last ControlOutput (records)
        return getattr(self.inner, "last", None)

    def reset(self) -> None:
        self.inner.reset()

    def step(self, t, own, peers, ref, vehicle):  # noqa: ANN001, ANN201 - ControlLaw
        if self.failing(t):
            raise RuntimeError("injected controller fault")
        return self.inner.step(t, own, peers, ref, vehicle)
