"""Phases of a flight on the flight clock: from the GCS script, else detected in flight / on ground.

Times are seconds since the recording's first message (:attr:`Flight.t0`).
With the scripted operator's :class:`~gcs.teleop.phases.Phases`, script time
0 is placed as :mod:`.assess` does (first offboard command, else arm).
Without a script the recording is cut where the robot is in the air:
platform above its ground height by :data:`AIRBORNE_M` (simulator truth), or
without truth every agent reporting ``armed`` in state ``offboard``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.teleop.phases import Phases

from .flight import Flight
from .recording import Recording

__all__ = ["AIRBORNE_M", "Segment", "detect_segments", "in_flight_mask", "script_segments"]

AIRBORNE_M = 0.05      # platform this far above its ground height: in the air
MIN_FLIGHT_S = 0.5     # shorter airborne blips are not a flight


@dataclass(frozen=True)
class Segment:
    name: str
    t0: float          # s, flight time
    t1: float
    in_flight: bool = True

    def mask(self, t: np.ndarray) -> np.ndarray:
        return (t >= self.t0) & (t <= self.t1)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))


def detect_segments(fl: Flight) -> list[Segment]:
    """Flight segments (``flight 1``, ``flight 2``…) and the ground time between them."""
    if fl.truth_t.size >= 2:
        t, z = fl.truth_t, fl.truth_position[:, 2]
        n0 = max(1, min(z.size, int(np.searchsorted(t, t[0] + 1.0))))
        z_ground = float(np.median(z[:n0]))
        air = z > z_ground + AIRBORNE_M
    else:
        tel = [a for a in fl.agents.values() if a.tel_t.size]
        if not tel:
            return []
        t = np.unique(np.concatenate([a.tel_t for a in tel]))
        air = np.ones(t.size, dtype=bool)
        for a in tel:
            flying = a.armed & np.isin(a.state, ("offboard", "landing")) if a.state.size == a.tel_t.size else a.armed
            idx = np.searchsorted(a.tel_t, t, side="right") - 1
            air &= (idx >= 0) & flying[np.clip(idx, 0, None)]
    out: list[Segment] = []
    t_prev = float(t[0])
    k = 0
    for s, e in _runs(air):
        if t[e] - t[s] < MIN_FLIGHT_S:
            continue
        k += 1
        if t[s] > t_prev:
            out.append(Segment("ground", t_prev, float(t[s]), in_flight=False))
        out.append(Segment(f"flight {k}", float(t[s]), float(t[e])))
        t_prev = float(t[e])
    if t[-1] > t_prev:
        out.append(Segment("ground", t_prev, float(t[-1]), in_flight=False))
    return out


def script_origin(rec: Recording, robot: str, ph: Phases) -> float:
    """Log time [s] of script time 0: the first offboard command (else arm) was sent at its script time."""
    cmds = rec.topics.get(f"fpr/{robot}/command", [])
    for action, t_script in (("offboard", ph.offboard), ("arm", ph.arm)):
        sent = [t for t, m in cmds if m.get("action") == action]
        if sent:
            return sent[0] - t_script
    return rec.t0


def script_segments(rec: Recording, fl: Flight, ph: Phases) -> list[Segment]:
    """The script's phases (take-off, hold, each set, each stick move, landing) on the flight clock.

    Only take-off to land are flight phases; before arm and after the end of
    the landing are not. Phases are named by what the operator did.
    """
    shift = script_origin(rec, fl.robot, ph) - fl.t0   # script time + shift = flight time
    segs = [Segment("take-off", ph.climb[0], ph.climb[1]), Segment("hold", *ph.hold)]
    for t, t_next, vals in ph.sets:
        segs.append(Segment("set " + ", ".join(f"{k} {v:g}°" for k, v in vals.items()), t, t_next))
    for t, stop, axes in ph.moves:
        segs.append(Segment("move " + ", ".join(f"{k} {v:g}" for k, v in axes.items()), t, stop))
    segs.append(Segment("landing", ph.land, ph.end))
    segs.sort(key=lambda s: s.t0)
    return [Segment(s.name, s.t0 + shift, s.t1 + shift, s.in_flight) for s in segs]


def in_flight_mask(segments: list[Segment], t: np.ndarray) -> np.ndarray:
    """Samples at ``t`` inside any in-flight segment (all of them if there is no segment)."""
    fl = [s for s in segments if s.in_flight]
    if not fl:
        return np.ones(t.shape, dtype=bool)
    m = np.zeros(t.shape, dtype=bool)
    for s in fl:
        m |= s.mask(t)
    return m
