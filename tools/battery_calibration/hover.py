"""Detect the hover segments of a flight log (only those are used for C.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .hoverlog import HoverLog

__all__ = ["HoverCriteria", "Segment", "detect_hover", "moving_average"]

G = 9.81


@dataclass(frozen=True)
class HoverCriteria:
    """Thresholds for "hovering" (all applied to 1-s moving averages)."""

    u_min: float = 0.08            # normalised thrust: below this the motors idle
    tilt_max_deg: float = 15.0
    v_z_max: float = 0.25          # m/s, vertical speed
    v_xy_max: float = 0.6          # m/s, horizontal speed
    acc_dev_max: float = 0.6       # m/s^2, |a_acc,z cos(tilt) - g| (used without velocity)
    du_max: float = 0.06           # 1/s, rate of change of u_f (rejects spool-up on the ground)
    min_altitude: float = 0.3      # m above the log's first altitude (if the log has altitude)
    window_s: float = 1.0


@dataclass(frozen=True)
class Segment:
    start: float   # s
    end: float     # s

    @property
    def duration(self) -> float:
        return self.end - self.start


def moving_average(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """Centred moving average over ``window_s`` seconds (NaN-free input)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    lo = np.searchsorted(t, t - window_s / 2, side="left")
    hi = np.searchsorted(t, t + window_s / 2, side="right")
    return (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


def detect_hover(log: HoverLog, crit: HoverCriteria = HoverCriteria()) -> tuple[np.ndarray, dict[str, float]]:
    """Boolean hover mask per sample, and per test the fraction it rejected.

    ``thrust_low`` is a fraction of all samples; the other tests are fractions
    of the samples in flight (thrust above ``u_min``).
    """
    t, w = log.t, crit.window_s
    u = moving_average(t, log.u_f, w)
    r33 = log.rotation_33()
    tests: dict[str, np.ndarray] = {
        "thrust_low": u >= crit.u_min,
        "tilted": moving_average(t, r33, w) >= np.cos(np.radians(crit.tilt_max_deg)),
    }
    du = np.gradient(u, t)
    tests["thrust_changing"] = np.abs(moving_average(t, du, w)) <= crit.du_max
    if np.all(np.isfinite(log.v_world)):
        tests["climbing_or_sinking"] = np.abs(moving_average(t, log.v_world[:, 2], w)) <= crit.v_z_max
        vxy = np.hypot(moving_average(t, log.v_world[:, 0], w), moving_average(t, log.v_world[:, 1], w))
        tests["moving_horizontally"] = vxy <= crit.v_xy_max
    else:
        dev = moving_average(t, log.acc_z * r33, w) - G
        tests["accelerating"] = np.abs(dev) <= crit.acc_dev_max
    if log.z is not None and np.all(np.isfinite(log.z)):
        tests["on_or_near_ground"] = log.z - log.z[0] >= crit.min_altitude
    mask = np.ones(t.shape, dtype=bool)
    for ok in tests.values():
        mask &= ok
    flying = tests["thrust_low"]
    rejected = {"thrust_low": float(np.mean(~flying))}
    for name, ok in tests.items():
        if name != "thrust_low":
            rejected[name] = float(np.mean(~ok[flying])) if flying.any() else 0.0
    return mask, rejected


def segments(t: np.ndarray, mask: np.ndarray) -> list[Segment]:
    """Contiguous runs of ``mask`` as time intervals."""
    if not mask.any():
        return []
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return [Segment(float(t[a]), float(t[b])) for a, b in zip(starts, ends)]
