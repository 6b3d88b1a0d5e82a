"""Merge a quadrotor's own PX4 ULog into a flight — only when it is that quadrotor's log of that flight.

The ULog's clock is the autopilot's boot time, ours the ground station's log
time.  The offset is found by maximising the normalised cross-correlation of
the normalised thrust the agent reports sending (telemetry ``thrust_norm``)
with the thrust setpoint PX4 logged — the same signal seen from both ends.

A high correlation alone proves nothing (a short step in any log correlates
with a step in ours), so a ULog is merged only if, in this order:

1. **identity**: its system id (``MAV_SYS_ID`` / ``vehicle_status.system_id``)
   equals the agent's configured MAVLink sysid, and its vehicle UUID the
   agent's, where both sides have them;
2. **time window**: where the ULog has GPS UTC time and the recording wall-clock
   log times, the ULog was recorded during the recording (the clock offset is
   then searched within :data:`UTC_TOL_S` of the one UTC gives);
3. **coverage**: aligned, it covers >= :data:`MIN_COVERAGE` of the agent's
   flight (armed time in its telemetry);
4. **quality**: over that overlap the thrusts correlate >= :data:`MIN_CORRELATION`
   and agree in scale (least-squares gain within :data:`GAIN_RANGE`: the same
   setpoint, at most rescaled by PX4's battery compensation).

Otherwise :class:`MergeError` says, in one line, which test failed and by how much.

Thrust: ``vehicle_thrust_setpoint.xyz[2]`` (PX4 >= 1.13), else
``actuator_controls_0.control[3]`` (<= 1.13), else
``vehicle_rates_setpoint.thrust_body[2]`` (PX4 1.12 logs without actuator
controls); FRD body z, so u_f = −xyz[2].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC
from pathlib import Path

import numpy as np

from .flight import Flight

__all__ = [
    "GAIN_RANGE",
    "MIN_CORRELATION",
    "MIN_COVERAGE",
    "UTC_TOL_S",
    "AgentIdentity",
    "MergeError",
    "UlogData",
    "UlogTrack",
    "align_offset",
    "merge_ulog",
    "read_ulog_track",
]

MIN_COVERAGE = 0.8          # of the agent's flight the aligned ULog must cover
MIN_CORRELATION = 0.9       # thrust correlation over that overlap
GAIN_RANGE = (0.7, 1.45)    # ULog u_f / agent u_f (least squares): same setpoint, battery scaling at most
UTC_TOL_S = 5.0             # GPS UTC vs ground-station wall clock


class MergeError(ValueError):
    """A ULog cannot be merged (one line)."""


@dataclass(frozen=True)
class AgentIdentity:
    """What the recording's configuration says about the agent's vehicle."""

    sysid: int | None = None
    uuid: str | None = None
    source: str = ""            # where it was read from


@dataclass
class UlogData:
    path: str
    t: np.ndarray               # s since the ULog's first sample
    u_f: np.ndarray             # normalised collective thrust setpoint
    t_v: np.ndarray
    voltage: np.ndarray
    thrust_source: str
    sysid: int | None
    uuid: str | None
    utc_start_s: float | None   # UTC [s] of t = 0 (from GPS), None without a GPS fix


@dataclass
class UlogTrack:
    agent: int
    path: str
    offset_s: float          # add to ULog time (since its start) to get flight time
    correlation: float
    t: np.ndarray            # flight time, s
    u_f: np.ndarray
    voltage: np.ndarray
    coverage: float = float("nan")      # of the agent's flight
    gain: float = float("nan")
    checks: list[str] = field(default_factory=list)   # identity / time checks that passed
    thrust_source: str = ""
    t_v: np.ndarray = field(default_factory=lambda: np.zeros(0))   # flight time of the voltage samples

    def quality(self) -> str:
        """One line: how good the match is."""
        return (f"clock offset {self.offset_s:.3f} s, correlation {self.correlation:.3f}, covers "
                f"{100 * self.coverage:.0f} % of the agent's flight, thrust gain {self.gain:.2f} "
                f"({self.thrust_source}); " + ("; ".join(self.checks) or "no identity in the logs"))


def align_offset(t_a: np.ndarray, x_a: np.ndarray, t_b: np.ndarray, x_b: np.ndarray,
                 rate_hz: float = 20.0, min_overlap: float = MIN_COVERAGE,
                 window: tuple[float, float] | None = None) -> tuple[float, float]:
    """Offset d maximising corr(x_a(t), x_b(t - d)); returns (d, correlation).

    Only offsets where b overlaps >= ``min_overlap`` of a's span are considered
    (a is the agent's flight), and only d in ``window`` if given.
    """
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
    c[~np.isfinite(c) | (overlap < min_overlap * a.size)] = -np.inf
    lags = np.arange(c.size) - (b.size - 1)
    offs = ga[0] - gb[0] + lags * dt
    if window is not None:
        c[(offs < window[0]) | (offs > window[1])] = -np.inf
    if not np.isfinite(c).any():
        raise MergeError(f"no clock offset lets the ULog cover {100 * min_overlap:.0f} % of the agent's flight"
                         + (f" within {window[0]:.1f}..{window[1]:.1f} s (UTC)" if window else ""))
    k = int(np.argmax(c))
    return float(offs[k]), float(c[k])


def _topic(ulog, name: str):
    return next((d for d in ulog.data_list if d.name == name and d.multi_id == 0), None)


def read_ulog_track(path: str | Path) -> UlogData:
    """Thrust, battery voltage and identity of a ``.ulg`` (pyulog); MergeError in one line."""
    p = Path(path)
    if not p.is_file():
        raise MergeError(f"{p}: no such file")
    try:
        from pyulog import ULog
        ulog = ULog(str(p))
    except Exception as exc:   # noqa: BLE001 - pyulog raises anything on garbage
        raise MergeError(f"{p}: not a readable ULog ({type(exc).__name__}: {str(exc)[:80]})") from None
    t0 = ulog.start_timestamp
    thrust = None
    for topic, fld, sign in (("vehicle_thrust_setpoint", "xyz[2]", -1.0), ("actuator_controls_0", "control[3]", 1.0),
                             ("vehicle_rates_setpoint", "thrust_body[2]", -1.0)):
        d = _topic(ulog, topic)
        if d is None or fld not in d.data or d.data[fld].size < 2:
            continue
        u = sign * np.asarray(d.data[fld], dtype=float)
        if np.ptp(u) == 0 and topic == "actuator_controls_0":
            continue        # unused by dynamic control allocation (PX4 >= 1.13): all zero
        thrust = ((np.asarray(d.data["timestamp"], dtype=float) - t0) * 1e-6, u, f"{topic}.{fld}")
        break
    if thrust is None:
        raise MergeError(f"{p}: ULog has none of vehicle_thrust_setpoint, actuator_controls_0, "
                         "vehicle_rates_setpoint.thrust_body (the thrust setpoint is needed)")
    bat = _topic(ulog, "battery_status")
    t_v, v = np.zeros(0), np.zeros(0)
    if bat is not None:
        fld = "voltage_filtered_v" if "voltage_filtered_v" in bat.data else "voltage_v"
        if fld in bat.data:
            t_v, v = (np.asarray(bat.data["timestamp"], dtype=float) - t0) * 1e-6, np.asarray(bat.data[fld], float)
    sysid = ulog.initial_parameters.get("MAV_SYS_ID")
    st = _topic(ulog, "vehicle_status")
    if st is not None and "system_id" in st.data and st.data["system_id"].size:
        sysid = int(np.median(st.data["system_id"]))
    uuid = ulog.msg_info_dict.get("sys_uuid")
    utc = None
    for name in ("vehicle_gps_position", "sensor_gps"):
        g = _topic(ulog, name)
        if g is not None and "time_utc_usec" in g.data:
            tu, ts = np.asarray(g.data["time_utc_usec"], dtype=float), np.asarray(g.data["timestamp"], dtype=float)
            ok = tu > 1e15       # after 2001: a GPS fix with UTC
            if ok.any():
                utc = float(np.median(tu[ok] - ts[ok]) + t0) * 1e-6
                break
    return UlogData(str(p), thrust[0], thrust[1], t_v, v, thrust[2],
                    int(sysid) if sysid is not None else None, str(uuid) if uuid else None, utc)


def _agent_flight(fl: Flight, agent: int) -> tuple[np.ndarray, np.ndarray]:
    a = fl.agents[agent]
    ok = np.isfinite(a.thrust_norm)
    if a.armed.size == a.tel_t.size and a.armed.any():
        idx = np.flatnonzero(a.armed)
        ok &= (np.arange(a.tel_t.size) >= idx[0]) & (np.arange(a.tel_t.size) <= idx[-1])
    return a.tel_t[ok], a.thrust_norm[ok]


def merge_ulog(fl: Flight, agent: int, path: str | Path, identity: AgentIdentity | None = None,
               rec_utc_t0: float | None = None) -> UlogTrack:
    """Align and check ``path`` against agent ``agent``; MergeError (one line) if it is not its log.

    ``rec_utc_t0``: UTC [s] of flight time 0 (the recording's wall-clock log time), None if unknown.
    """
    if agent not in fl.agents or fl.agents[agent].tel_t.size < 2:
        raise MergeError(f"{path}: agent {agent} has no telemetry in the recording to align with")
    u = read_ulog_track(path)
    checks: list[str] = []
    ident = identity or AgentIdentity()
    if ident.sysid is not None and u.sysid is not None:
        if ident.sysid != u.sysid:
            raise MergeError(f"{path}: ULog of system id {u.sysid}, agent {agent} flies sysid {ident.sysid} "
                             f"({ident.source}): another vehicle")
        checks.append(f"sysid {u.sysid} = agent's")
    if ident.uuid and u.uuid:
        if ident.uuid != u.uuid:
            raise MergeError(f"{path}: ULog of vehicle {u.uuid}, agent {agent} is {ident.uuid}: another vehicle")
        checks.append("vehicle UUID = agent's")
    t_a, x_a = _agent_flight(fl, agent)
    if t_a.size < 2:
        raise MergeError(f"{path}: agent {agent} has no thrust in its telemetry to align with")
    flight_s, ulog_s = float(t_a[-1] - t_a[0]), float(u.t[-1] - u.t[0])
    if ulog_s < MIN_COVERAGE * flight_s:
        raise MergeError(f"{path}: not agent {agent}'s log of this flight: the ULog spans {ulog_s:.1f} s, the agent "
                         f"flew {flight_s:.1f} s (it must cover >= {100 * MIN_COVERAGE:.0f} %)")
    window = None
    if u.utc_start_s is not None and rec_utc_t0 is not None:
        off_utc = u.utc_start_s - rec_utc_t0          # flight time of the ULog's t = 0 by UTC
        lo, hi = off_utc + u.t[0], off_utc + u.t[-1]
        if hi < t_a[0] or lo > t_a[-1]:
            from datetime import datetime

            def iso(x: float) -> str:
                return datetime.fromtimestamp(x, UTC).strftime("%Y-%m-%d %H:%M:%S UTC")

            raise MergeError(f"{path}: ULog recorded {iso(u.utc_start_s + u.t[0])}..{iso(u.utc_start_s + u.t[-1])} "
                             f"(GPS), agent {agent} flew {iso(rec_utc_t0 + t_a[0])}..{iso(rec_utc_t0 + t_a[-1])}: "
                             "another flight")
        window = (off_utc - UTC_TOL_S, off_utc + UTC_TOL_S)
    try:
        off, corr = align_offset(t_a, x_a, u.t, u.u_f, window=window)
    except MergeError as exc:
        raise MergeError(f"{path}: {exc}") from None
    if window is not None:
        checks.append(f"UTC clock agrees within {abs(off - 0.5 * (window[0] + window[1])):.1f} s")
    lo, hi = max(t_a[0], u.t[0] + off), min(t_a[-1], u.t[-1] + off)
    coverage = max(0.0, hi - lo) / max(t_a[-1] - t_a[0], 1e-9)
    sel = (t_a >= lo) & (t_a <= hi)
    xb = np.interp(t_a[sel] - off, u.t, u.u_f)
    xa = x_a[sel]
    gain = float(np.dot(xa, xb) / np.dot(xa, xa)) if np.dot(xa, xa) > 0 else float("nan")
    where = f"{path}: not agent {agent}'s log of this flight"
    if coverage < MIN_COVERAGE:
        raise MergeError(f"{where}: aligned, it covers {100 * coverage:.0f} % of the agent's flight "
                         f"(< {100 * MIN_COVERAGE:.0f} %)")
    if corr < MIN_CORRELATION:
        raise MergeError(f"{where}: thrust correlation {corr:.2f} over the overlap (< {MIN_CORRELATION})")
    if not GAIN_RANGE[0] <= gain <= GAIN_RANGE[1]:
        raise MergeError(f"{where}: ULog thrust is {gain:.2f} x the agent's (outside {GAIN_RANGE[0]}..{GAIN_RANGE[1]})")
    return UlogTrack(agent, str(path), off, corr, u.t + off, u.u_f, np.interp(u.t, u.t_v, u.voltage)
                     if u.t_v.size else np.full(u.t.size, np.nan), coverage, gain, checks, u.thrust_source,
                     u.t_v + off)
