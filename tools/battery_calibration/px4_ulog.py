"""PX4 ``.ulg`` reader for the thrust calibration (via pyulog).

Topics used: ``battery_status`` (voltage), ``sensor_combined``
(accelerometer, the time base), ``vehicle_attitude`` (q), the normalised
thrust ``vehicle_thrust_setpoint`` (or ``actuator_controls_0`` control[3]
in PX4 < 1.14) and, if present, ``vehicle_local_position`` (velocity,
altitude) for eq. (C.6) and hover detection.

PX4 logs in NED / FRD. The conversion to the thesis' z-up frames is the
agents' link layer's own (:mod:`onboard.link.frames`, the one module that
knows NED/FRD on the agent side, MAVROS convention of DESIGN.md); this
reader only applies it row by row.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from onboard.link.frames import frd_to_flu, ned_to_enu, q_ned_frd_to_enu_flu

from .hoverlog import HoverLog, LogError

__all__ = ["read_ulog", "ned_frd_to_enu_flu_quat"]

def ned_frd_to_enu_flu_quat(q_ned_frd: np.ndarray) -> np.ndarray:
    """PX4 attitudes (FRD body in NED, w first), shape (N, 4) → FLU body in ENU."""
    return np.array([q_ned_frd_to_enu_flu(q) for q in np.atleast_2d(q_ned_frd)]).reshape(np.shape(q_ned_frd))


def _ned_to_enu_rows(v: np.ndarray) -> np.ndarray:
    return np.array([ned_to_enu(row) for row in v]).reshape(v.shape)


def _frd_to_flu_rows(v: np.ndarray) -> np.ndarray:
    return np.array([frd_to_flu(row) for row in v]).reshape(v.shape)


def _topic(ulog, name: str, source: str, required: bool = True):
    try:
        return ulog.get_dataset(name).data
    except (KeyError, IndexError, ValueError):
        if required:
            have = sorted({d.name for d in ulog.data_list})
            raise LogError(f"{source}: ULog has no '{name}' topic (needed for the thrust "
                           f"calibration; {len(have)} topics present)") from None
        return None


def _field(data: dict, name: str, topic: str, source: str) -> np.ndarray:
    if name not in data:
        raise LogError(f"{source}: ULog topic '{topic}' has no field '{name}'")
    return np.asarray(data[name], dtype=float)


def _hold(t_src: np.ndarray, x_src: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order hold (value most recently published)."""
    idx = np.clip(np.searchsorted(t_src, t, side="right") - 1, 0, len(t_src) - 1)
    return x_src[idx]


def read_ulog(path: str | Path, voltage_field: str = "voltage_filtered_v") -> HoverLog:
    """Read a PX4 ULog into a :class:`HoverLog` on the accelerometer's time base."""
    src = str(path)
    try:
        from pyulog import ULog
    except ImportError:
        raise LogError(f"{src}: reading .ulg needs pyulog (pip install 'fpr-ground-station[tools]')") from None
    try:
        ulog = ULog(str(path))
    except Exception as exc:  # pyulog raises bare Exceptions / struct errors on corrupt files
        raise LogError(f"{src}: corrupt or unreadable ULog: {exc}") from None

    if not ulog.data_list:
        raise LogError(f"{src}: ULog has no logged data (empty, or truncated after its header)")
    sc = _topic(ulog, "sensor_combined", src)
    att = _topic(ulog, "vehicle_attitude", src)
    bat = _topic(ulog, "battery_status", src)
    thr = _topic(ulog, "vehicle_thrust_setpoint", src, required=False)
    if thr is not None:
        t_u = _field(thr, "timestamp", "vehicle_thrust_setpoint", src)
        xyz = np.stack([_field(thr, f"xyz[{i}]", "vehicle_thrust_setpoint", src) for i in range(3)], axis=1)
        u = _frd_to_flu_rows(xyz)[:, 2]   # collective thrust along +z FLU
    else:
        ac = _topic(ulog, "actuator_controls_0", src, required=False)
        if ac is None:
            raise LogError(f"{src}: ULog has neither 'vehicle_thrust_setpoint' nor "
                           "'actuator_controls_0' (the normalised thrust u_f is needed)")
        t_u = _field(ac, "timestamp", "actuator_controls_0", src)
        u = _field(ac, "control[3]", "actuator_controls_0", src)
    lp = _topic(ulog, "vehicle_local_position", src, required=False)

    t_acc = _field(sc, "timestamp", "sensor_combined", src)
    if "accelerometer_timestamp_relative" in sc:
        rel = np.asarray(sc["accelerometer_timestamp_relative"], dtype=float)
        t_acc = t_acc + np.where(np.abs(rel) < 1e6, rel, 0.0)
    acc = np.stack([_field(sc, f"accelerometer_m_s2[{i}]", "sensor_combined", src) for i in range(3)], axis=1)
    acc_z = _frd_to_flu_rows(acc)[:, 2]

    t_att = _field(att, "timestamp", "vehicle_attitude", src)
    q_px4 = np.stack([_field(att, f"q[{i}]", "vehicle_attitude", src) for i in range(4)], axis=1)
    t_bat = _field(bat, "timestamp", "battery_status", src)
    if voltage_field not in bat:
        voltage_field = "voltage_v"
    volt = _field(bat, voltage_field, "battery_status", src)

    series = [("sensor_combined", t_acc), ("vehicle_attitude", t_att), ("battery_status", t_bat),
              ("thrust setpoint", t_u)]
    if lp is not None:
        t_lp = _field(lp, "timestamp", "vehicle_local_position", src)
        series.append(("vehicle_local_position", t_lp))
    for name, ts in series:
        if ts.size < 2:
            raise LogError(f"{src}: ULog topic '{name}' has fewer than 2 samples")
    lo = max(ts[0] for _, ts in series)
    hi = min(ts[-1] for _, ts in series)
    keep = (t_acc >= lo) & (t_acc <= hi)
    keep[1:] &= np.diff(t_acc) > 0
    if keep.sum() < 2:
        raise LogError(f"{src}: the needed topics do not overlap in time")
    t = t_acc[keep]

    q = ned_frd_to_enu_flu_quat(q_px4)
    # sign continuity before interpolating the components
    flip = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0))
    q[1:] *= flip[:, None]
    quat = np.stack([np.interp(t, t_att, q[:, i]) for i in range(4)], axis=1)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)

    if lp is not None:
        v_ned = np.stack([_field(lp, k, "vehicle_local_position", src) for k in ("vx", "vy", "vz")], axis=1)
        v_enu = _ned_to_enu_rows(v_ned)
        v_world = np.stack([np.interp(t, t_lp, v_enu[:, i]) for i in range(3)], axis=1)
        z = np.interp(t, t_lp, -_field(lp, "z", "vehicle_local_position", src))
    else:
        v_world = np.full((t.size, 3), np.nan)
        z = None

    return HoverLog(t=(t - t[0]) * 1e-6, u_f=_hold(t_u, u, t), acc_z=acc_z[keep], quat=quat,
                    v_world=v_world, voltage=np.interp(t, t_bat, volt), z=z, mass=None, source=src)
