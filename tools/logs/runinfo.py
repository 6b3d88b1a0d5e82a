"""What flew: configuration, gains, software — from the recording's metadata, else the run's config files.

Sources, first found wins, each named in the report:

1. MCAP metadata records and attachments (the ground station may write the
   robot config, gains, software version, git revision and the effective
   configs; read if present, never required);
2. a configuration directory: ``--config DIR``, else ``config/`` beside the
   recording (the layout ``fpr-sitl demo`` leaves: ``config/uavN.yaml``,
   ``config/gcs.yaml``);
3. the analysing tool's own version and git revision (marked as such).
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

__all__ = ["AgentRunConfig", "RunInfo", "gather_run_info", "read_mcap_extras"]

#: a log time above this is wall-clock UTC (after 2001), not a monotonic clock
UTC_MIN_S = 1e9


@dataclass
class AgentRunConfig:
    index: int
    source: str
    sysid: int | None = None
    a_f: float | None = None          # f_max = a_f V + b_f (C.2)
    b_f: float | None = None
    camera_fps: float | None = None
    chi2_prob: float | None = None    # EKF gate probability (χ²(6) quantile)
    marker_stale_s: float | None = None
    gains_config: str | None = None
    robot_config: str | None = None
    rate_hz: float | None = None


@dataclass
class RunInfo:
    recorded_utc: str = ""                      # first message, ISO, or "" (monotonic log clock)
    utc_t0: float | None = None                 # UTC [s] of flight time 0
    agents: dict[int, AgentRunConfig] = field(default_factory=dict)
    gains: dict[str, Any] = field(default_factory=dict)        # law -> group -> {kp, kd, ki}
    gains_source: str = ""
    robot_config: str = ""
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[str] = field(default_factory=list)
    software: dict[str, str] = field(default_factory=dict)     # version / git revision, with source
    notes: list[str] = field(default_factory=list)


def read_mcap_extras(path: str | Path) -> tuple[dict[str, dict[str, str]], dict[str, bytes]]:
    """Metadata records and attachments of an MCAP (empty when absent or unreadable)."""
    meta: dict[str, dict[str, str]] = {}
    att: dict[str, bytes] = {}
    try:
        from mcap.reader import make_reader
        with open(path, "rb") as fh:
            r = make_reader(fh)
            for m in r.iter_metadata():
                meta.setdefault(m.name, {}).update(dict(m.metadata))
            fh.seek(0)
            r = make_reader(fh)
            for a in r.iter_attachments():
                att[a.name] = bytes(a.data)
    except Exception:   # noqa: BLE001, S110 - a damaged summary: no extras, the messages are read elsewhere
        pass
    return meta, att


def _git_revision(where: Path) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(where), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=False)
        dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def _from_agent_config(cfg, source: str) -> AgentRunConfig:
    est = getattr(cfg, "ekf", None)
    return AgentRunConfig(
        index=int(cfg.agent), source=source, sysid=getattr(cfg.link, "sysid", None) if cfg.link else None,
        a_f=cfg.battery.a_f, b_f=cfg.battery.b_f,
        camera_fps=cfg.camera.fps if cfg.camera is not None else None,
        chi2_prob=getattr(est, "chi2_prob", None) if est is not None else None,
        marker_stale_s=cfg.failsafe.marker_stale_s, gains_config=cfg.gains_config, robot_config=cfg.robot_config,
        rate_hz=cfg.rate_hz)


def _agent_yaml(data: bytes, source: str) -> AgentRunConfig | None:
    import msgspec

    from onboard.runtime.config import AgentConfig
    try:
        cfg = msgspec.yaml.decode(data, type=AgentConfig)
    except (msgspec.ValidationError, msgspec.DecodeError, ValueError):
        return None
    return _from_agent_config(cfg, source)


def _gains(path: str) -> dict[str, Any]:
    from onboard.control.config import load_gains
    g = load_gains(path)
    out: dict[str, Any] = {"law": str(getattr(g.law, "value", g.law))}
    for law in ("pid", "impedance"):
        grp = getattr(g, law, None)
        if grp is None:
            continue
        import msgspec
        out[law] = msgspec.to_builtins(grp)
    return out


def gather_run_info(recording: str | Path, utc_t0: float | None, config_dir: Path | None = None) -> RunInfo:
    """Everything the report header says about the run (missing parts noted, never an error)."""
    from onboard.configfile import ConfigError
    from onboard.runtime.config import load_agent_config

    info = RunInfo()
    if utc_t0 is not None and utc_t0 > UTC_MIN_S:
        info.utc_t0 = utc_t0
        info.recorded_utc = datetime.fromtimestamp(utc_t0, UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    meta, att = read_mcap_extras(recording)
    info.metadata, info.attachments = meta, sorted(att)
    for name, data in sorted(att.items()):
        if name.endswith((".yaml", ".yml")):
            a = _agent_yaml(data, f"attachment {name}")
            if a is not None:
                info.agents.setdefault(a.index, a)
    for rec_name, kv in meta.items():
        for k, v in kv.items():
            lk = k.lower()
            if "git" in lk or "revision" in lk or "version" in lk:
                info.software.setdefault(k, f"{v} (MCAP metadata '{rec_name}')")
            if lk in ("robot_config", "robot"):
                info.robot_config = info.robot_config or v
    d = config_dir if config_dir is not None else Path(recording).resolve().parent / "config"
    if not info.agents and d.is_dir():
        for f in sorted(d.glob("*.y*ml")):
            try:
                head = f.read_text(encoding="utf-8", errors="replace")
            except OSError:
                continue
            if "\nagent:" not in "\n" + head or "link:" not in head:
                continue
            try:
                cfg = load_agent_config(f)
            except (ConfigError, OSError) as exc:
                info.notes.append(f"agent config not used: {str(exc)[:160]}")
                continue
            info.agents.setdefault(int(cfg.agent), _from_agent_config(cfg, str(f)))
    if not info.agents:
        info.notes.append("no agent configuration in the recording or beside it (--config DIR): "
                          "sysid, a_f/b_f, camera rate and EKF gate unknown, defaults used where stated")
    for a in info.agents.values():
        info.robot_config = info.robot_config or (a.robot_config or "")
        if a.gains_config and not info.gains:
            try:
                info.gains, info.gains_source = _gains(a.gains_config), a.gains_config
            except (ConfigError, OSError) as exc:
                info.notes.append(f"gains not read: {str(exc)[:160]}")
    gains_att = next((n for n in att if n.endswith("gains.yaml")), None)
    if not info.gains and gains_att is not None:
        import tempfile
        with tempfile.TemporaryDirectory() as tmp:
            f = Path(tmp) / "gains.yaml"
            f.write_bytes(att[gains_att])
            try:
                info.gains, info.gains_source = _gains(str(f)), f"MCAP attachment {gains_att}"
            except (ConfigError, OSError) as exc:
                info.notes.append(f"gains attachment not read: {str(exc)[:160]}")
    try:
        from importlib.metadata import version
        info.software.setdefault("fpr-ground-station (analysing tool)", version("fpr-ground-station"))
    except Exception:   # noqa: BLE001, S110 - not installed: only the git revision
        pass
    rev = _git_revision(Path(__file__).resolve().parent)
    if rev:
        info.software.setdefault("git revision (analysing tool)", rev)
    return info
