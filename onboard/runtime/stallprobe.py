"""Machine stall probe: how long is a top-priority thread kept off its CPU?

    python -m onboard.runtime.stallprobe --duration 60 [--cpu 0] [--priority 50]

One process per CPU, pinned, SCHED_FIFO above the agents, memory locked,
wakes every ``--period-ms`` on absolute deadlines and records every wake-up
later than ``--threshold-ms``. Nothing in the guest's user space can delay
such a thread; a late wake-up is the kernel (interrupts off) or, in a virtual
machine, the hypervisor not running the vCPU. It qualifies a machine for the
250 Hz loop (like ``cyclictest``, but with the time of each stall, so an
agent's overrun can be matched to a stall of the machine). Prints one JSON
line: ``{"cpu", "wakeups", "stalls": [[t_end, late_s], ...], "worst_s"}``,
times on CLOCK_MONOTONIC (system-wide on Linux).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

from onboard.runtime.realtime import lock_memory, set_realtime

__all__ = ["probe", "during_stalls", "main"]


def probe(duration_s: float, period_s: float = 1e-3, threshold_s: float = 5e-4) -> dict[str, object]:
    """Wake every ``period_s`` for ``duration_s``; the late wake-ups (> threshold)."""
    stop = [False]
    signal.signal(signal.SIGTERM, lambda *_a: stop.__setitem__(0, True))
    stalls: list[list[float]] = []
    worst = 0.0
    t0 = time.monotonic()
    k = wakeups = 0
    while not stop[0]:
        k += 1
        deadline = t0 + k * period_s
        if deadline - t0 > duration_s:
            break
        wakeups += 1
        rest = deadline - time.monotonic()
        if rest > 0:
            time.sleep(rest)
        now = time.monotonic()
        late = now - deadline
        if late > threshold_s:
            stalls.append([round(now, 6), round(late, 6)])
            worst = max(worst, late)
            k = int((now - t0) / period_s)  # re-anchor: one record per stall
    return {"wakeups": wakeups, "stalls": stalls, "worst_s": round(worst, 6)}


def during_stalls(
    ticks: list[tuple[float, float]],
    stalls: list[tuple[float, float]],
    min_stall_s: float = 1e-3,
    period_s: float = 1e-3,
) -> list[bool]:
    """For each span ``(start, duration)`` (e.g. a tick, from its deadline to
    its end): did a stall of at least
    ``min_stall_s`` overlap it? A stall ``(t_end, late)`` of a probe waking
    every ``period_s`` kept it off the CPU somewhere in
    ``[t_end - late - period_s, t_end]``."""
    spans = sorted((t - late - period_s, t) for t, late in stalls if late >= min_stall_s)
    return [any(a < start + dur and start < b for a, b in spans) for start, dur in ticks]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="stallprobe", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds")
    ap.add_argument("--cpu", type=int, default=None, help="pin to this CPU")
    ap.add_argument("--priority", type=int, default=50, help="SCHED_FIFO priority (0 = normal)")
    ap.add_argument("--period-ms", type=float, default=1.0)
    ap.add_argument("--threshold-ms", type=float, default=0.5)
    args = ap.parse_args(argv)
    if args.cpu is not None:
        try:
            os.sched_setaffinity(0, {args.cpu})
        except OSError as exc:
            print(f"stallprobe: --cpu {args.cpu}: {exc}", file=sys.stderr)
            return 2
    rt = set_realtime(args.priority)
    lock_memory()
    out = probe(args.duration, args.period_ms * 1e-3, args.threshold_ms * 1e-3)
    print(json.dumps({"cpu": args.cpu, "realtime": rt, **out}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
