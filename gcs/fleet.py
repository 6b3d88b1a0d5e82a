"""Fleet commands (arm, offboard/take-off, land, disarm, kill) with acknowledgements.

A :class:`~onboard.messages.Command` goes to every addressed agent; each
answers a :class:`~onboard.messages.CommandAck` with the same ``id``. The
command is re-sent every ``resend_s`` until every target has answered or the
timeout expires (agents handle a repeated ``id`` once; ``land`` and ``kill``
act again); the :class:`CommandReport` then says who accepted, who refused and
who did not answer. When ``send`` returns the message it published (signed:
:meth:`gcs.bus.GcsLink.send_command`), only acks of that signing session count
(ids are unique per session, so another ground station's acks never answer ours).
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from onboard.messages import Command, CommandAck

__all__ = ["ACTIONS", "UnknownAgentError", "CommandReport", "FleetCommander"]

ACTIONS = ("arm", "offboard", "land", "disarm", "kill")


class UnknownAgentError(ValueError):
    """A command names an agent the ground station does not know."""


@dataclass
class CommandReport:
    id: int
    action: str
    targets: list[int]
    acks: dict[int, CommandAck] = field(default_factory=dict)
    elapsed_s: float = 0.0
    timeout_s: float = 0.0
    session: int = 0  #: the signing session the command went out with (0: unsigned/unknown)

    @property
    def missing(self) -> list[int]:
        return sorted(set(self.targets) - set(self.acks))

    @property
    def refused(self) -> dict[int, CommandAck]:
        return {a: k for a, k in sorted(self.acks.items()) if k.result != "accepted"}

    @property
    def ok(self) -> bool:
        return not self.missing and not self.refused

    def summary(self) -> str:
        n_ok = len(self.acks) - len(self.refused)
        parts = [f"{self.action} (id {self.id}): {n_ok}/{len(self.targets)} accepted"]
        if self.missing:
            parts.append(
                f"no answer from agent{'s' if len(self.missing) > 1 else ''} "
                f"{', '.join(map(str, self.missing))} within {self.timeout_s:g} s"
            )
        for a, k in self.refused.items():
            parts.append(f"agent {a} {k.result}" + (f": {k.reason}" if k.reason else ""))
        return "; ".join(parts)


class FleetCommander:
    """Send commands and collect acks.

    Parameters
    ----------
    send:
        puts one Command on the bus (must not block for long).
    known_agents:
        the agents the ground station knows (configured and/or alive).
    """

    def __init__(
        self,
        send: Callable[[Command], Command | None],
        known_agents: Callable[[], Iterable[int]],
        timeout_s: float = 2.0,
        resend_s: float = 0.25,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.send, self.known_agents = send, known_agents
        self.timeout_s, self.resend_s, self.clock = timeout_s, resend_s, clock
        self._ids = itertools.count(int(time.time() * 1000) % 1_000_000_000)
        self._pending: dict[int, CommandReport] = {}
        self._cv = threading.Condition()
        self.stray_acks = 0
        self.history: list[CommandReport] = []

    def on_ack(self, ack: CommandAck) -> None:
        """Feed every CommandAck received from the bus."""
        with self._cv:
            rep = self._pending.get(ack.id)
            if (rep is None or ack.agent not in rep.targets or ack.action != rep.action
                    or (rep.session and ack.session != rep.session)):
                self.stray_acks += 1
                return
            rep.acks[ack.agent] = ack
            self._cv.notify_all()

    def resolve_targets(self, targets: Iterable[int] | None) -> list[int]:
        known = sorted(set(self.known_agents()))
        if targets is None:
            if not known:
                raise UnknownAgentError("no agents known: none configured or alive on the bus")
            return known
        ts = sorted(set(int(t) for t in targets))
        unknown = [t for t in ts if t not in known]
        if unknown:
            raise UnknownAgentError(
                f"unknown agent{'s' if len(unknown) > 1 else ''} {', '.join(map(str, unknown))}: "
                f"known agents are {', '.join(map(str, known)) or 'none'}"
            )
        if not ts:
            raise UnknownAgentError("empty target list")
        return ts

    def command(self, action: str, targets: Iterable[int] | None = None, timeout_s: float | None = None) -> CommandReport:
        """Send ``action`` to ``targets`` (None = every known agent) and wait for the acks."""
        if action not in ACTIONS:
            raise ValueError(f"unknown action {action!r}: must be one of {', '.join(ACTIONS)}")
        ts = self.resolve_targets(targets)
        timeout = self.timeout_s if timeout_s is None else timeout_s
        cid = next(self._ids)
        rep = CommandReport(id=cid, action=action, targets=ts, timeout_s=timeout)
        # explicit targets always (an agent never acts on a command not for it)
        msg = Command(id=cid, action=action, targets=ts, stamp_s=self.clock(), seq=cid)  # type: ignore[arg-type]
        t0 = self.clock()
        with self._cv:
            self._pending[cid] = rep
        try:
            while True:
                sent = self.send(msg)
                if isinstance(sent, Command) and sent.session and not rep.session:
                    with self._cv:  # an ack that came back before we knew our session must be ours
                        rep.session = sent.session
                        rep.acks = {a: k for a, k in rep.acks.items() if k.session == sent.session}
                with self._cv:
                    deadline = min(t0 + timeout, self.clock() + self.resend_s)
                    while rep.missing and self.clock() < deadline:
                        self._cv.wait(max(0.0, deadline - self.clock()))
                    if not rep.missing or self.clock() >= t0 + timeout:
                        break
        finally:
            with self._cv:
                self._pending.pop(cid, None)
        rep.elapsed_s = self.clock() - t0
        self.history.append(rep)
        return rep
