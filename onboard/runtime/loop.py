"""Fixed-rate loop on the monotonic clock, or on an injected (simulator) clock.

Deadlines are absolute (``t0 + k·T``) so errors never accumulate. Jitter is
the lateness of each tick's start with respect to its deadline; an overrun
is a tick whose work ends after the next deadline (the missed deadlines are
skipped and the schedule re-anchored, never "caught up" in a burst).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from typing import Protocol

import numpy as np

__all__ = ["Clock", "MonotonicClock", "ManualClock", "LoopStats", "RateLoop"]

_HIST_BIN_S = 1e-5
_HIST_BINS = 2000


class Clock(Protocol):
    """Time source of the loop: seconds, monotonic."""

    def now(self) -> float: ...
    def sleep_until(self, t: float) -> None: ...


class MonotonicClock:
    """Wall monotonic clock; sleeps, then spins the last ``spin_s`` for precision.

    The default is not to spin: three agents spinning at real-time priority
    on two cores took CPU from each other's ticks (overruns at 250 Hz), and a
    plain ``time.sleep`` wakes within ~0.1 ms here, well inside the 1 ms
    jitter budget.
    """

    def __init__(self, spin_s: float = 0.0) -> None:
        self.spin_s = spin_s

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        rest = t - time.monotonic()
        if rest > self.spin_s:
            time.sleep(rest - self.spin_s)
        while time.monotonic() < t:
            pass


class ManualClock:
    """Simulator/lockstep clock: ``sleep_until`` jumps time (or waits for a callback)."""

    def __init__(self, t0: float = 0.0, on_sleep: Callable[[float], None] | None = None) -> None:
        self.t = t0
        self._on_sleep = on_sleep

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        if self._on_sleep is not None:
            self._on_sleep(t)  # e.g. step the simulator up to t
        self.t = max(self.t, t)

    def advance(self, dt: float) -> None:
        self.t += dt


class _Ring:
    """Fixed-size window of floats in a numpy buffer (cheap to append, to rank)."""

    def __init__(self, size: int) -> None:
        self.buf = np.zeros(max(1, size))
        self.n = 0  # values ever appended

    def append(self, x: float) -> None:
        self.buf[self.n % len(self.buf)] = x
        self.n += 1

    def values(self) -> np.ndarray:
        return self.buf[: min(self.n, len(self.buf))]

    def pct(self, p: float) -> float:
        """The ``p`` percentile by rank (the value below which p % of the window lie)."""
        v = self.values()
        if len(v) == 0:
            return 0.0
        k = min(len(v) - 1, int(math.ceil(p / 100.0 * len(v))) - 1)
        return float(np.partition(v, k)[k])


class LoopStats:
    """Period, jitter and overruns over a sliding window of ticks.

    Cheap enough to read every telemetry tick (a partition of the window, no
    sort); the whole-run p99 comes from a 10 µs histogram, and the start and
    length of the last overruns are kept so a benchmark can tell them apart
    from stalls of the machine itself.
    """

    def __init__(self, period_s: float, window: int = 2500) -> None:
        self.period_s = period_s
        self.window = window
        self.lateness = _Ring(window)
        self.intervals = _Ring(window)
        self.durations = _Ring(window)
        #: the loop thread's own CPU time per tick (wall duration less preemption and stalls)
        self.cpu_durations = _Ring(window)
        self.ticks = 0
        self.overruns = 0
        #: (start, duration, lateness) [s] of the latest overrun ticks, on the loop's clock
        self.overrun_log: deque[tuple[float, float, float]] = deque(maxlen=256)
        self._last_start: float | None = None
        #: whole-run histogram of lateness, 10 µs bins up to 20 ms (+ overflow bin)
        self.hist = [0] * (_HIST_BINS + 1)

    def record(self, deadline: float, start: float, end: float, overrun: bool, cpu_s: float = math.nan) -> None:
        self.ticks += 1
        self.cpu_durations.append(cpu_s)
        late = max(0.0, start - deadline)
        self.lateness.append(late)
        self.hist[min(_HIST_BINS, int(late / _HIST_BIN_S))] += 1
        self.durations.append(end - start)
        if self._last_start is not None:
            self.intervals.append(start - self._last_start)
        self._last_start = start
        if overrun:
            self.overruns += 1
            self.overrun_log.append((start, end - start, late))

    @property
    def jitter_p99_s(self) -> float:
        """p99 lateness over the window."""
        return self.lateness.pct(99.0)

    @property
    def jitter_p99_total_s(self) -> float:
        """p99 lateness over the whole run (upper edge of its 10 µs bin)."""
        total = sum(self.hist)
        if total == 0:
            return 0.0
        need = math.ceil(0.99 * total)
        acc = 0
        for k, c in enumerate(self.hist):
            acc += c
            if acc >= need:
                return (k + 1) * _HIST_BIN_S if k < _HIST_BINS else math.inf
        return math.inf

    def summary(self) -> dict[str, object]:
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "rate_hz": round(self.rate_hz, 3),
            "period_mean_ms": round(self.period_mean_s * 1e3, 4),
            "jitter_p99_window_ms": round(self.jitter_p99_s * 1e3, 4),
            "jitter_p99_total_ms": round(self.jitter_p99_total_s * 1e3, 4),
            "jitter_max_ms": round(self.jitter_max_s * 1e3, 4),
            "tick_duration_p99_ms": round(self.duration_p99_s * 1e3, 4),
            "tick_cpu_p99_ms": round(self.cpu_durations.pct(99.0) * 1e3, 4),
            #: [start s, duration ms, lateness ms] of the latest overruns
            "overruns_at": [[round(t, 6), round(d * 1e3, 3), round(lt * 1e3, 3)] for t, d, lt in self.overrun_log],
        }

    @property
    def jitter_max_s(self) -> float:
        """Largest lateness in the window."""
        v = self.lateness.values()
        return float(v.max()) if len(v) else 0.0

    @property
    def period_mean_s(self) -> float:
        v = self.intervals.values()
        return float(v.mean()) if len(v) else 0.0

    @property
    def duration_p99_s(self) -> float:
        return self.durations.pct(99.0)

    @property
    def rate_hz(self) -> float:
        m = self.period_mean_s
        return 1.0 / m if m > 0 else 0.0


class RateLoop:
    """Call ``tick(now)`` at ``rate_hz`` until ``stop()`` or ``max_ticks``."""

    def __init__(self, rate_hz: float, clock: Clock | None = None, window: int | None = None) -> None:
        if not (math.isfinite(rate_hz) and 0 < rate_hz <= 1000):
            raise ValueError(f"rate_hz = {rate_hz!r}: must be in (0, 1000]")
        self.period_s = 1.0 / rate_hz
        self.clock: Clock = clock or MonotonicClock()
        self.stats = LoopStats(self.period_s, window or int(10 * rate_hz))
        self._stop = False

    def stop(self) -> None:
        self._stop = True

    def reset_stats(self) -> None:
        """Start the statistics afresh (e.g. after a warm-up)."""
        self.stats = LoopStats(self.period_s, self.stats.window)

    def run(self, tick: Callable[[float], None], max_ticks: int | None = None) -> None:
        self._stop = False
        clock, T = self.clock, self.period_s
        t0 = clock.now()
        k = 0
        n = 0
        while not self._stop and (max_ticks is None or n < max_ticks):
            deadline = t0 + k * T
            clock.sleep_until(deadline)
            start, c0 = clock.now(), time.thread_time()
            tick(deadline if isinstance(clock, ManualClock) else start)
            end, c1 = clock.now(), time.thread_time()
            n += 1
            k += 1
            overrun = end > t0 + k * T
            if overrun:  # skip the deadlines we missed, re-anchor on the next one
                k = int(math.floor((end - t0) / T)) + 1
            self.stats.record(deadline, start, end, overrun, c1 - c0)
