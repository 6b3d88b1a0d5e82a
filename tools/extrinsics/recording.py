"""Calibration samples from a ground-station MCAP recording.

What is read, per agent ``i`` of robot ``r``:

* PX4 attitude: ``fpr/<r>/agent/<i>/telemetry`` (:class:`onboard.messages.AgentTelemetry`,
  ``quat_enu_flu`` at ``stamp_s``, the agent's clock) — recorded today; set
  ``telemetry_hz: 50`` in the agent config for a calibration run.
* Marker poses: ``fpr/<r>/agent/<i>/marker`` (:class:`MarkerObservation`,
  ``ᶜT_M`` at the frame's capture stamp, same clock).  **The agent does not
  publish this channel yet** (only the EKF's result reaches the bus, and
  ``ζ_i``/telemetry do not carry the raw detection); until it does, a
  calibration recording is made on the Pi by ``fpr-calibrate-extrinsics
  record`` (:mod:`.record`: the agent's link, camera and detector).

The attitude is interpolated (slerp) at each marker stamp; marker poses
outside the attitude series are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import msgspec
import numpy as np
from numpy.typing import NDArray

from onboard.bus import keys
from tools.logs.recording import LogReadError, read_recording

from .handeye import attitude_at

Array = NDArray[np.float64]

__all__ = ["AgentSamples", "LogReadError", "MarkerObservation", "SamplesError", "marker_topic", "read_samples"]


class SamplesError(ValueError):
    """The recording does not hold what the calibration needs (one line)."""


class MarkerObservation(msgspec.Struct, forbid_unknown_fields=False, frozen=True):
    """One detection of the platform marker: ``ᶜT_M`` (position m, quaternion w first) at ``stamp_s``."""

    agent: int
    stamp_s: float
    p_cm_m: tuple[float, float, float]
    q_cm: tuple[float, float, float, float]
    marker_id: int = 0
    reproj_err_px: float = 0.0
    seq: int = 0


def marker_topic(robot: str, agent: int) -> str:
    return f"{keys.agent_prefix(robot, agent)}/marker"


@dataclass(frozen=True)
class AgentSamples:
    """Matched samples of one agent: stamps, body attitudes ``R_wb`` (N,3,3), marker poses ``T_cm`` (N,4,4)."""

    agent: int
    t: Array
    R_wb: Array
    T_cm: Array
    attitude_count: int
    marker_count: int


def _quat_to_R(q: Array) -> Array:
    from scipy.spatial.transform import Rotation

    q = np.asarray(q, float)
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()


def read_samples(paths: str | Path | list, agents: list[int], robot: str = "fpr"
                 ) -> tuple[dict[int, AgentSamples], list[str]]:
    """Samples per agent from one or several recordings, and their damage notes (empty when complete)."""
    paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
    topics: dict[str, list] = {}
    notes = []
    for p in paths:
        rec = read_recording(p)
        if rec.damage:
            notes.append(f"{p}: {rec.damage}")
        for k, v in rec.topics.items():
            topics.setdefault(k, []).extend(v)
    path = paths[0] if len(paths) == 1 else f"{len(paths)} recordings"
    out: dict[int, AgentSamples] = {}
    for a in agents:
        tel = topics.get(keys.agent_telemetry(robot, a), [])
        mk = topics.get(marker_topic(robot, a), [])
        if not tel:
            raise SamplesError(f"{path}: no attitude of agent {a} (channel {keys.agent_telemetry(robot, a)})")
        if not mk:
            raise SamplesError(f"{path}: no marker poses of agent {a} (channel {marker_topic(robot, a)}; "
                               "record with: fpr-calibrate-extrinsics record)")
        try:
            ta = np.array([float(d["stamp_s"]) for _t, d in tel])
            qa = np.array([d["quat_enu_flu"] for _t, d in tel], float)
        except (KeyError, TypeError, ValueError):
            raise SamplesError(f"{path}: telemetry of agent {a} without stamp_s/quat_enu_flu (an older agent?)") from None
        order = np.argsort(ta)
        ta, qa = ta[order], qa[order]
        keep = np.concatenate(([True], np.diff(ta) > 0))
        ta, qa = ta[keep], qa[keep]
        if ta.size < 2:
            raise SamplesError(f"{path}: agent {a}: fewer than 2 attitude samples")
        dec = msgspec.convert
        obs = []
        bad = 0
        for _t, d in mk:
            try:
                o = dec(d, MarkerObservation)
            except msgspec.ValidationError:
                bad += 1
                continue
            if ta[0] <= o.stamp_s <= ta[-1] and all(np.isfinite(o.p_cm_m)) and abs(np.linalg.norm(o.q_cm) - 1) < 1e-3:
                obs.append(o)
            else:
                bad += 1
        if not obs:
            raise SamplesError(f"{path}: agent {a}: no marker pose within the attitude series ({bad} dropped)")
        t = np.array([o.stamp_s for o in obs])
        T = np.tile(np.eye(4), (len(obs), 1, 1))
        T[:, :3, :3] = _quat_to_R(np.array([o.q_cm for o in obs]))
        T[:, :3, 3] = np.array([o.p_cm_m for o in obs])
        out[a] = AgentSamples(a, t, attitude_at(ta, qa, t), T, len(tel), len(mk))
    return out, notes
