"""Merge a quadrotor's own PX4 ULog into a flight: clock alignment by thrust.

The ULog's clock is the autopilot's boot time, ours the ground station's log
time.  The offset is found by maximising the normalised cross-correlation
of the normalised thrust the agent reports sending (telemetry ``thrust_norm``)
with the thrust setpoint PX4 logged — the same signal seen from both ends.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .flight import Flight

__all__ = ["UlogTrack", "MergeError", "merge_ulog", "align_offset"]


class MergeError(ValueError):
    """A ULog cannot be merged (one line)."""


@dataclass
class UlogTrack:
    agent: int
    path: str
    offset_s: float          # add to ULog time (since its start) to get flight time
    correlation: float
    t: np.ndarray            # flight time, s
    u_f: np.ndarray
    voltage: np.ndarray


def align_offset(t_a: np.ndarray, x_a: np.ndarray, t_b: np.ndarray, x_b: np.ndarray,
                 rate_hz: float = 20.0) -> tuple[float, float]:
    """Offset d maximising corr(x_a(t), x_b(t - d)); returns (d, correlation)."""
    dt = 1.0 / rate_hz
    ga = np.arange(t_a[0], t_a[-1], dt)
    gb = np.arange(t_b[0], t_b[-1], dt)
    if ga.size < 10 or gb.size < 10:
        raise MergeError("too few samples to align the clocks")
    a = np.interp(ga, t_a, x_a)
    b = np.interp(gb, t_b, x_b)
    a, b = a - a.mean(), b - b.mean()
    if a.std() < 1e-6 or b.std() < 1e-6:
        raise MergeError("thrust is constant in one of the logs: cannot align the clocks")
    full = np.correlate(a, b, mode="full")
    # overlap-normalised correlation
    na = np.sqrt(np.correlate(a * a, np.ones_like(b), mode="full"))
    nb = np.sqrt(np.correlate(np.ones_like(a), b * b, mode="full"))
    overlap = np.correlate(np.ones_like(a), np.ones_like(b), mode="full")
    with np.errstate(invalid="ignore", divide="ignore"):
        c = full / (na * nb)
    c[overlap < 0.25 * min(a.size, b.size)] = -np.inf
    k = int(np.argmax(c))
    lag = k - (b.size - 1)
    return float(ga[0] - gb[0] + lag * dt), float(c[k])


def merge_ulog(fl: Flight, agent: int, path: str | Path) -> UlogTrack:
    from tools.battery_calibration.hoverlog import LogError
    from tools.battery_calibration.log_formats import read_log

    if agent not in fl.agents or fl.agents[agent].tel_t.size < 2:
        raise MergeError(f"{path}: agent {agent} has no telemetry in the recording to align with")
    try:
        hl = read_log(path)
    except LogError as exc:
        raise MergeError(str(exc)) from None
    a = fl.agents[agent]
    ok = np.isfinite(a.thrust_norm)
    off, corr = align_offset(a.tel_t[ok], a.thrust_norm[ok], hl.t, hl.u_f)
    if corr < 0.5:
        raise MergeError(f"{path}: ULog thrust does not match agent {agent}'s (best correlation {corr:.2f})")
    return UlogTrack(agent, str(path), off, corr, hl.t + off, hl.u_f, hl.voltage)
