"""Our own flight logs: one agent's telemetry from a ground-station MCAP recording.

The recorder (:mod:`gcs.recorder`) writes every bus message as JSON; the
channel ``fpr/<robot>/agent/<i>/telemetry`` carries
:class:`onboard.messages.AgentTelemetry`, whose vehicle-state fields are
already in the thesis' z-up frames (converted by the agent's link, never NED
here).  Mapping to :class:`.hoverlog.HoverLog` (thesis App. C):

==============  ====================  ===========================================
HoverLog        AgentTelemetry        meaning
==============  ====================  ===========================================
``t``           ``stamp_s``           agent clock (log time if the stamps are unusable)
``u_f``         ``thrust_norm``       normalised thrust sent to PX4 (C.1)
``acc_z``       ``acc_z_mps2``        body-z specific force, ≈ +g in hover (C.3)
``quat``        ``quat_enu_flu``      FLU body in ENU, w first
``v_world``     ``v_enu_mps``         EKF world velocity (C.6)
``voltage``     ``battery_v``         battery voltage (C.2)
``z``           ``p_enu_m[2]``        altitude (hover detection)
==============  ====================  ===========================================

Recordings made by agents older than these fields are refused with the
missing field names.  A truncated recording (crashed recorder) is read with
the crash-tolerant :class:`gcs.recorder.recovery.RecoveryReader` up to the
damage; the log's ``notes`` say where it stopped.  The mass is not in the
telemetry: it comes from ``--mass`` or from the robot config (the
quadrotor's own mass m_b,i, what a single-quadrotor calibration hover lifts).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import msgspec
import numpy as np

from .hoverlog import HoverLog, LogError

__all__ = ["read_mcap", "telemetry_agents", "REQUIRED_FIELDS", "MIN_RATE_HZ", "robot_mass"]

#: telemetry fields the calibration needs (the last four were added for it)
REQUIRED_FIELDS = ("stamp_s", "thrust_norm", "battery_v", "quat_enu_flu", "acc_z_mps2", "v_enu_mps", "p_enu_m")
#: below this telemetry rate the summary suggests a faster ``telemetry_hz``
MIN_RATE_HZ = 20.0


def _scan(path: Path):
    """(reader, iterator of (robot, agent, log_time_s, raw bytes)) for telemetry channels."""
    from onboard.bus.keys import parse_agent_key
    from gcs.recorder.recovery import UnreadableRecording, open_recording

    try:
        reader = open_recording(path)
    except UnreadableRecording as exc:
        raise LogError(str(exc)) from None

    def gen():
        for rm in reader.messages():
            parsed = parse_agent_key(rm.topic)
            if parsed is None or parsed[2] != "telemetry":
                continue
            yield parsed[0], parsed[1], rm.message.log_time * 1e-9, rm.message.data

    return reader, gen()


def telemetry_agents(path: str | Path) -> dict[int, int]:
    """Agent index -> number of telemetry messages in the (intact part of the) recording."""
    _, it = _scan(Path(path))
    out: dict[int, int] = {}
    for _, i, _, _ in it:
        out[i] = out.get(i, 0) + 1
    return out


def robot_mass(robot_config: str | Path, agent: int) -> float:
    """m_b,i of quadrotor ``agent`` from a robot YAML (``quadrotors.masses``)."""
    from onboard.configfile import ConfigError
    from onboard.model.params import load_robot_config

    try:
        cfg = load_robot_config(robot_config)
    except (ConfigError, OSError) as exc:
        raise LogError(f"{robot_config}: cannot take the mass from it: {exc}") from None
    masses = cfg.quadrotors.masses
    if not 0 <= agent < len(masses):
        raise LogError(f"{robot_config}: no quadrotor {agent} (robot has {len(masses)}); give --mass KG")
    return float(masses[agent])


def read_mcap(path: str | Path, agent: int | None = None, robot_config: str | Path | None = None,
              mass: float | None = None) -> HoverLog:
    """One agent's telemetry channel as a :class:`HoverLog` (see the module table).

    ``agent`` may be omitted when the recording holds a single agent.  The
    mass is ``mass`` if given, else quadrotor ``agent``'s mass from
    ``robot_config`` if given, else unknown (the calibration then asks for it).
    """
    from onboard.messages import AgentTelemetry

    p = Path(path)
    src = str(p)
    if not p.exists():
        raise LogError(f"{p}: no such file")
    reader, it = _scan(p)
    dec = msgspec.json.Decoder(AgentTelemetry)
    rows: list[tuple[float, ...]] = []
    counts: dict[int, int] = {}
    robots: set[str] = set()
    missing: set[str] = set()
    invalid = 0
    link_down = 0
    try:
        for robot, i, log_t, data in it:
            counts[i] = counts.get(i, 0) + 1
            if agent is not None and i != agent:
                continue
            robots.add(robot)
            try:
                raw = json.loads(data)
            except (ValueError, UnicodeDecodeError):
                invalid += 1
                continue
            if not isinstance(raw, dict):
                invalid += 1
                continue
            gone = [k for k in REQUIRED_FIELDS if k not in raw]
            if gone:
                missing.update(gone)
                continue
            try:
                m = dec.decode(data)
            except (msgspec.ValidationError, msgspec.DecodeError, ValueError):
                invalid += 1
                continue
            if not m.link_ok:
                link_down += 1
                continue
            rows.append((m.stamp_s, log_t, m.thrust_norm, m.acc_z_mps2, *m.quat_enu_flu, *m.v_enu_mps,
                         m.battery_v, m.p_enu_m[2], float(i)))
    except Exception as exc:  # a record the recovery reader could not frame
        raise LogError(f"{p}: unreadable MCAP recording: {type(exc).__name__}: {exc}") from None
    rep = reader.report
    if rep.messages == 0 and not rep.complete:
        raise LogError(f"{p}: no intact MCAP record ({rep.reason})")
    if not counts:
        raise LogError(f"{p}: the recording has no agent telemetry channel (fpr/<robot>/agent/<i>/telemetry)")
    if agent is None:
        if len(counts) > 1:
            have = ", ".join(f"{k} ({v} msgs)" for k, v in sorted(counts.items()))
            raise LogError(f"{p}: telemetry of several agents ({have}); choose one with --agent I")
        agent = next(iter(counts))
        rows = [r for r in rows if int(r[-1]) == agent]
    elif agent not in counts:
        raise LogError(f"{p}: no telemetry of agent {agent} (agents present: "
                       f"{', '.join(str(k) for k in sorted(counts))})")
    if len(robots) > 1:
        raise LogError(f"{p}: agent {agent} telemetry of several robots ({', '.join(sorted(robots))})")
    if missing and not rows:
        raise LogError(f"{p}: agent {agent} telemetry lacks {', '.join(sorted(missing))} "
                       "(recorded by an agent older than these AgentTelemetry fields); "
                       "fly the calibration with a current agent or use the PX4 .ulg")
    if len(rows) < 2:
        why = f"{link_down} with the PX4 link down, {invalid} invalid" if (link_down or invalid) else "none usable"
        raise LogError(f"{p}: agent {agent} has {len(rows)} usable telemetry samples ({why})")

    a = np.asarray(rows, dtype=float)
    a = a[np.argsort(a[:, 1], kind="stable")]          # arrival order (recorder log time)
    notes: list[str] = []
    stamps = a[:, 0]
    if np.all(np.isfinite(stamps)) and np.ptp(stamps) > 0:
        t = stamps                                      # the agent's own clock: no network jitter
    else:
        t = a[:, 1]
        notes.append("note: telemetry stamps unusable, using the recorder's log time")
    keep = np.ones(t.size, dtype=bool)                  # drop duplicates / out-of-order samples
    last = -math.inf
    for k in range(t.size):
        if t[k] <= last:
            keep[k] = False
        else:
            last = t[k]
    a, t = a[keep], t[keep]
    if t.size < 2:
        raise LogError(f"{p}: agent {agent} has fewer than 2 telemetry samples with increasing stamps")
    if missing:
        notes.append(f"note: some agent {agent} telemetry samples lack {', '.join(sorted(missing))}; skipped")
    if invalid or (~keep).any():
        notes.append(f"note: skipped {invalid} invalid and {int((~keep).sum())} duplicate/out-of-order "
                     "telemetry samples")
    if link_down:
        notes.append(f"note: skipped {link_down} telemetry samples with the PX4 link down")
    rate = (t.size - 1) / (t[-1] - t[0])
    if rate < MIN_RATE_HZ:
        notes.append(f"note: telemetry at {rate:.1f} Hz (< {MIN_RATE_HZ:g} Hz); for calibration flights "
                     "set telemetry_hz: 50 in the agent config")
    if not rep.complete:
        notes.append(f"note: recording damaged, read up to byte {rep.bytes_ok} of {rep.file_size} "
                     f"({rep.reason}); calibrated on the intact part ({t[-1] - t[0]:.1f} s)")
    if mass is None and robot_config is not None:
        mass = robot_mass(robot_config, agent)
        notes.append(f"mass {mass:g} kg: quadrotor {agent} of {robot_config}")
    quat = a[:, 4:8]
    flip = np.cumprod(np.where(np.sum(quat[1:] * quat[:-1], axis=1) < 0, -1.0, 1.0))
    quat[1:] *= flip[:, None]                           # sign continuity (q and -q alike)
    hl = HoverLog(t=t - t[0], u_f=a[:, 2], acc_z=a[:, 3], quat=quat, v_world=a[:, 8:11],
                  voltage=a[:, 11], z=a[:, 12], mass=mass, source=f"{src} (agent {agent})", notes=notes)
    return hl
