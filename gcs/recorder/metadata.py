"""What a recording says about itself: MCAP metadata records and attachments.

Metadata records (string maps, shown by Foxglove's and ``mcap info``'s
metadata views):

* ``fpr.software`` — distribution version, git revision of the source tree
  (when run from a checkout), Python, host, start time;
* ``fpr.robot`` — the robot config (``config/robot.yaml``; its path as
  ``robot_config``) flattened to ``dotted.key: value``;
* ``fpr.gains`` — the controller gains (``config/gains.yaml``, thesis Table 4.1;
  its path as ``gains_config``);
* ``fpr.recorder`` — the recorder's own settings.

Attachments: every config file used (as read from disk) and the effective
configs as YAML (defaults filled in, as the programs run them).
"""

from __future__ import annotations

import importlib.metadata
import logging
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
import yaml

__all__ = ["Attachment", "RecordingInfo", "flatten", "software_metadata", "recording_info"]

_log = logging.getLogger("gcs.recorder")


@dataclass(frozen=True)
class Attachment:
    name: str
    media_type: str
    data: bytes


@dataclass
class RecordingInfo:
    """Written at the start of every recording file (rotation repeats it)."""

    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[Attachment] = field(default_factory=list)


def flatten(obj: Any, prefix: str = "") -> dict[str, str]:
    """Nested mappings/lists as ``{"a.b[0]": "1.0"}`` (MCAP metadata is str -> str)."""
    out: dict[str, str] = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(obj, (list, tuple)) and any(isinstance(x, (dict, list, tuple)) for x in obj):
        for i, v in enumerate(obj):
            out.update(flatten(v, f"{prefix}[{i}]"))
    else:
        out[prefix or "value"] = "null" if obj is None else str(list(obj) if isinstance(obj, tuple) else obj)
    return out


def _git_revision() -> str:
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return ""
    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        rev = r.stdout.strip() if r.returncode == 0 else ""
        if rev:
            d = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=5)
            if d.returncode == 0 and d.stdout.strip():
                rev += "-dirty"
        return rev
    except (OSError, subprocess.SubprocessError):
        return ""


def software_metadata() -> dict[str, str]:
    """Version (of the installed distribution), git revision ("" outside a checkout), Python, host."""
    try:
        version = importlib.metadata.version("fpr-ground-station")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    return {
        "package": "fpr-ground-station",
        "version": version,
        "git_revision": _git_revision(),
        "python": sys.version.split()[0],
        "host": platform.node(),
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def _read(path: Path) -> bytes | None:
    try:
        return path.read_bytes()
    except OSError as exc:
        _log.warning("recording metadata: cannot read %s: %s", path, exc.strerror or exc)
        return None


def recording_info(
    robot_config: str = "",
    gains_config: str = "",
    files: list[str] | None = None,
    effective: dict[str, msgspec.Struct] | None = None,
    recorder: msgspec.Struct | None = None,
) -> RecordingInfo:
    """Metadata and attachments of a recording.

    ``robot_config``, ``gains_config``: config names or paths (resolved as every
    program does, :func:`onboard.configpaths.resolve`), flattened into
    ``fpr.robot`` / ``fpr.gains`` and attached; ``files``: more config files to
    attach; ``effective``: ``{name: Struct}`` attached as ``effective/<name>.yaml``.
    A file that cannot be read is skipped with a warning (never stops recording).
    """
    from onboard.configpaths import resolve

    info = RecordingInfo()
    info.metadata["fpr.software"] = software_metadata()
    seen: set[Path] = set()
    for label, key, name in (("fpr.robot", "robot_config", robot_config), ("fpr.gains", "gains_config", gains_config)):
        if not name:
            continue
        path = resolve(name)
        data = _read(path)
        if data is None:
            continue
        try:
            info.metadata[label] = {key: str(path), **flatten(yaml.safe_load(data) or {})}
        except yaml.YAMLError:
            info.metadata[label] = {key: str(path), "error": "not YAML"}
        info.attachments.append(Attachment(f"config/{path.name}", "application/yaml", data))
        seen.add(path.resolve())
    for name in files or []:
        path = resolve(name)
        if path.resolve() in seen:
            continue
        data = _read(path)
        if data is not None:
            seen.add(path.resolve())
            info.attachments.append(Attachment(f"config/{path.name}", "application/yaml", data))
    for name, struct in (effective or {}).items():
        info.attachments.append(Attachment(f"effective/{name}.yaml", "application/yaml", msgspec.yaml.encode(struct)))
    if recorder is not None:
        info.metadata["fpr.recorder"] = flatten(msgspec.to_builtins(recorder))
    return info
