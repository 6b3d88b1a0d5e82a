"""The 50 Hz teleop publisher: poll a source, shape, publish χ^d, χ̇^d."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Protocol

from onboard.messages import Teleop

from .inputs import OperatorInput
from .shaping import TeleopShaper

__all__ = ["InputSource", "TeleopLoop"]

_log = logging.getLogger("gcs.teleop")


class InputSource(Protocol):
    name: str

    def poll(self, t: float) -> OperatorInput: ...

    def close(self) -> None: ...


class TeleopLoop:
    """Publish one :class:`Teleop` per tick (stamp = loop clock, seq counts up).

    ``publish`` gets every message; ``on_event`` every operator event (arm,
    land, kill...), called on the loop thread, so it must not block (the
    ground station hands fleet commands to a worker). :meth:`tick` does one
    step at a given time (tests); :meth:`start` runs it on a thread.
    """

    def __init__(
        self,
        shaper: TeleopShaper,
        source: InputSource,
        publish: Callable[[Teleop], None],
        on_event: Callable[[str], None] = lambda e: None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.shaper, self.source = shaper, source
        self.publish, self.on_event, self.clock = publish, on_event, clock
        self.period = 1.0 / shaper.config.rate_hz
        self.last: Teleop | None = None
        self.overruns = 0
        self.ticks = 0
        self._t0: float | None = None
        self._t_prev: float | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def source_time(self) -> float:
        """The time the source sees now (seconds since the first tick)."""
        return self.clock() - self._t0 if self._t0 is not None else 0.0

    def tick(self, t: float) -> Teleop:
        if self._t0 is None:
            self._t0 = t
        # fixed-rate digital filter: the nominal period is the step (late ticks are counted
        # as overruns, not folded into the filter), so its discretization is computed once
        dt = self.period
        self._t_prev = t
        inp = self.source.poll(t - self._t0)
        msg = self.shaper.step(inp, dt, stamp_s=t)
        self.last = msg
        self.ticks += 1
        try:
            self.publish(msg)
        except Exception:
            _log.exception("teleop publish failed")
        for e in self.shaper.status.events:
            try:
                self.on_event(e)
            except Exception:
                _log.exception("teleop event handler failed for %r", e)
        return msg

    def _run(self) -> None:
        nxt = self.clock()
        while not self._stop.is_set():
            self.tick(self.clock())
            nxt += self.period
            delay = nxt - self.clock()
            if delay < 0:
                self.overruns += 1
                nxt = self.clock()  # do not try to catch up with a burst
            elif self._stop.wait(delay):
                break

    def start(self) -> "TeleopLoop":
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="teleop", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        self.source.close()
