"""The signals a thrust calibration needs, on one time base, and our CSV / NPZ format.

:class:`HoverLog` is the reader interface: every log format (PX4 ``.ulg``,
the ground station's MCAP recordings, our CSV / NPZ exports) is turned
into one of these, in the thesis' frames (world z-up ENU, body z-up FLU,
Hamilton quaternion w first).  Nothing downstream knows the source format;
:func:`.log_formats.read_log` reads any of them.

Our flight recordings (ground-station MCAP): :mod:`.mcap_log`.  CSV / NPZ layout:
columns / arrays ``t`` [s], ``u_f`` (normalised thrust sent, 0..1),
``acc_z`` (accelerometer body-z specific force [m/s²], ≈ +g in hover),
``qw qx qy qz`` (attitude body-in-world), ``vx vy vz`` (world velocity
[m/s]), ``voltage`` [V]; optional ``z`` (altitude [m]).  In NPZ the
attitude may also be one ``quat`` (N, 4) array and the velocity ``v_world``
(N, 3).  An optional scalar ``mass`` [kg] may be given (NPZ) or a
``# mass: 1.0`` comment line (CSV).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from onboard.model.rotations import quat_to_rot

__all__ = ["HoverLog", "LogError", "read_csv", "read_npz", "write_csv", "write_npz",
           "CSV_COLUMNS"]

CSV_COLUMNS = ["t", "u_f", "acc_z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "voltage"]


class LogError(ValueError):
    """A log is unreadable, of an unknown format, or lacks a needed signal (one line)."""


@dataclass
class HoverLog:
    """Hover-flight signals on one time base (thesis frames)."""

    t: np.ndarray            # (N,) s, strictly increasing
    u_f: np.ndarray          # (N,) normalised collective thrust sent (eq. C.1)
    acc_z: np.ndarray        # (N,) a_acc,z: body-z specific force, m/s^2 (eq. C.3)
    quat: np.ndarray         # (N, 4) body in world, w first
    v_world: np.ndarray      # (N, 3) world (z-up) velocity, m/s
    voltage: np.ndarray      # (N,) battery voltage, V
    z: np.ndarray | None = None   # (N,) altitude, m (optional)
    mass: float | None = None     # kg, if the log knows it
    source: str = "<memory>"
    notes: list[str] = field(default_factory=list)   # reader remarks, shown in the summary

    def __post_init__(self) -> None:
        n = np.asarray(self.t).shape[0] if np.ndim(self.t) == 1 else -1
        if n < 2:
            raise LogError(f"{self.source}: needs a 1-D time vector with >= 2 samples")
        shapes = {"u_f": (n,), "acc_z": (n,), "quat": (n, 4), "v_world": (n, 3), "voltage": (n,)}
        if self.z is not None:
            shapes["z"] = (n,)
        self.t = np.asarray(self.t, dtype=float)
        for name, shape in shapes.items():
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != shape:
                raise LogError(f"{self.source}: signal '{name}' has shape {arr.shape}, expected {shape}")
            setattr(self, name, arr)
        if not np.all(np.isfinite(self.t)) or np.any(np.diff(self.t) <= 0):
            raise LogError(f"{self.source}: time 't' is not finite and strictly increasing")

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def body_z(self) -> np.ndarray:
        """(N, 3) body z axis in the world, R e_z (A.60), of the normalised attitude."""
        q = self.quat / np.linalg.norm(self.quat, axis=1, keepdims=True)
        return np.array([quat_to_rot(qi)[:, 2] for qi in q]).reshape(-1, 3)

    def rotation_33(self) -> np.ndarray:
        """R₃₃ = cos(tilt): world-z component of the body z axis."""
        return self.body_z()[:, 2]

    def v_body_z(self) -> np.ndarray:
        """ᵇv_z = (Rᵀ v)_z = v · (R e_z), the body-z velocity."""
        return np.sum(self.body_z() * self.v_world, axis=1)


def _from_columns(cols: dict[str, np.ndarray], source: str, mass: float | None) -> HoverLog:
    needed = ["t", "u_f", "acc_z"] + ([] if "quat" in cols else ["qw", "qx", "qy", "qz"]) \
        + ([] if "v_world" in cols else ["vx", "vy", "vz"]) + ["voltage"]
    missing = [k for k in needed if k not in cols]
    if missing:
        raise LogError(f"{source}: missing signal(s) {', '.join(missing)} "
                       f"(have: {', '.join(sorted(cols)) or 'none'})")

    def need(name: str) -> np.ndarray:
        if name not in cols:
            raise LogError(f"{source}: missing signal '{name}' (have: {', '.join(sorted(cols)) or 'none'})")
        return np.asarray(cols[name], dtype=float)

    quat = np.asarray(cols["quat"], float) if "quat" in cols else np.stack([need(k) for k in ("qw", "qx", "qy", "qz")], axis=1)
    vel = np.asarray(cols["v_world"], float) if "v_world" in cols else np.stack([need(k) for k in ("vx", "vy", "vz")], axis=1)
    z = np.asarray(cols["z"], float) if "z" in cols else None
    return HoverLog(t=need("t"), u_f=need("u_f"), acc_z=need("acc_z"), quat=quat, v_world=vel,
                    voltage=need("voltage"), z=z, mass=mass, source=source)


def read_csv(path: str | Path) -> HoverLog:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LogError(f"{p}: cannot read as CSV text: {getattr(exc, 'strerror', None) or exc}") from None
    mass = None
    body = []
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("#"):
            key, _, val = s[1:].partition(":")
            if key.strip() == "mass":
                try:
                    mass = float(val)
                except ValueError:
                    raise LogError(f"{p}: bad '# mass:' line: {s!r}") from None
        elif s:
            body.append(line)
    if not body:
        raise LogError(f"{p}: CSV has no header or data")
    reader = csv.reader(io.StringIO("\n".join(body)))
    header = [h.strip() for h in next(reader)]
    rows = list(reader)
    try:
        data = np.array([[float(x) for x in r] for r in rows], dtype=float)
    except ValueError as exc:
        raise LogError(f"{p}: non-numeric CSV value ({exc})") from None
    if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] != len(header):
        raise LogError(f"{p}: CSV rows do not match the header's {len(header)} columns")
    return _from_columns({h: data[:, i] for i, h in enumerate(header)}, str(p), mass)


def read_npz(path: str | Path) -> HoverLog:
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as f:
            cols = {k: f[k] for k in f.files}
    except Exception as exc:  # numpy raises many kinds for corrupt archives
        raise LogError(f"{p}: not a readable NPZ archive: {exc}") from None
    mass = float(cols.pop("mass")) if "mass" in cols else None
    return _from_columns(cols, str(p), mass)


def write_csv(log: HoverLog, path: str | Path) -> None:
    p = Path(path)
    with p.open("w", encoding="utf-8", newline="") as fh:
        if log.mass is not None:
            fh.write(f"# mass: {log.mass!r}\n")
        cols = CSV_COLUMNS + (["z"] if log.z is not None else [])
        fh.write(",".join(cols) + "\n")
        arr = np.column_stack([log.t, log.u_f, log.acc_z, log.quat, log.v_world, log.voltage]
                              + ([log.z] if log.z is not None else []))
        np.savetxt(fh, arr, delimiter=",", fmt="%.9g")


def write_npz(log: HoverLog, path: str | Path) -> None:
    extra = {} if log.mass is None else {"mass": np.float64(log.mass)}
    if log.z is not None:
        extra["z"] = log.z
    np.savez_compressed(path, t=log.t, u_f=log.u_f, acc_z=log.acc_z, quat=log.quat,
                        v_world=log.v_world, voltage=log.voltage, **extra)
