"""Set keys of a YAML config at text level, keeping comments and layout.

Used for the agent's ``camera:`` section (intrinsics, ``body_T_camera``) and
``marker.platform_T_marker``.  The file may be an agent config (keys under
``camera:`` / ``marker:``) or a standalone camera file such as
``config/agents/camera-example.yaml`` (the CameraConfig keys at top level).
The edited text is re-parsed and must equal the old data with exactly the
requested values changed, else the edit is refused (one line, "edit it by
hand"); the write is atomic and ``dry_run`` only returns the diff.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from tools.battery_calibration.config_writer import ConfigWriteError, _rewrite

__all__ = ["ConfigWriteError", "camera_prefix", "fmt_value", "set_keys_text", "write_keys"]

KeyPath = tuple[str, ...]


def _parse(text: str, source: str) -> dict:
    try:
        data = yaml.safe_load(text) if text.strip() else {}
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise ConfigWriteError(f"{source}: not valid YAML" + (f" (line {mark.line + 1})" if mark else "")) from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ConfigWriteError(f"{source}: top level is not a mapping")
    return data


def fmt_value(v: Any) -> str:
    """A YAML flow scalar/list for numbers, strings and sequences of them."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        r = repr(float(round(v, 6)))
        if "e" in r and "." not in r.split("e")[0]:  # YAML 1.1 floats need a dot: 1e-05 -> 1.0e-05
            m, e = r.split("e")
            r = f"{m}.0e{e}"
        return r
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt_value(x) for x in v) + "]"
    return yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip()


def _norm(v: Any) -> Any:
    if isinstance(v, tuple):
        return [_norm(x) for x in v]
    if isinstance(v, list):
        return [_norm(x) for x in v]
    if isinstance(v, float):
        return round(v, 6)
    return v


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip(" "))


def _is_content(line: str) -> bool:
    s = line.strip()
    return bool(s) and not s.startswith("#")


def _block_end(lines: list[str], start: int, parent_indent: int) -> int:
    """First line after ``start`` whose content is indented <= ``parent_indent``."""
    j = start
    while j < len(lines) and (not _is_content(lines[j]) or _indent(lines[j]) > parent_indent):
        j += 1
    while j > start and not lines[j - 1].strip():
        j -= 1
    return j


def _set_one(lines: list[str], path: KeyPath, value: Any) -> None:
    lo, hi, ind, parent_ind = 0, len(lines), 0, -1
    for depth, key in enumerate(path):
        last = depth == len(path) - 1
        pat = re.compile(rf"^ {{{ind}}}{re.escape(key)}\s*:(?P<rest>.*)$")
        found = None
        for j in range(lo, hi):
            if _is_content(lines[j]) and _indent(lines[j]) == ind and pat.match(lines[j]):
                found = j
                break
        if found is None:
            where = hi
            if last:
                lines.insert(where, f"{' ' * ind}{key}: {fmt_value(value)}")
                return
            lines.insert(where, f"{' ' * ind}{key}:")
            found, hi = where, where + 1
        rest = pat.match(lines[found]).group("rest")
        com = re.search(r"\s(#.*)$", rest)
        if last:
            # a block value below the key (list items, mapping) is replaced by the flow value
            end = _block_end(lines, found + 1, ind)
            del lines[found + 1:end]
            pad = "   " if com else ""
            lines[found] = f"{' ' * ind}{key}: {fmt_value(value)}" + (f"{pad}{com.group(1)}" if com else "")
            return
        body = rest.split("#", 1)[0].strip()
        if body:
            raise ConfigWriteError(f"'{'.'.join(path[:depth + 1])}' is a flow value ({body}); edit it by hand")
        end = _block_end(lines, found + 1, ind)
        kids = [_indent(ln) for ln in lines[found + 1:end] if _is_content(ln)]
        parent_ind = ind
        ind = min(kids) if kids else ind + 2
        lo, hi = found + 1, end
        del parent_ind


def _apply(data: dict, path: KeyPath, value: Any) -> None:
    cur = data
    for key in path[:-1]:
        if not isinstance(cur.get(key), dict):
            cur[key] = {}
        cur = cur[key]
    cur[path[-1]] = _norm(value)


def set_keys_text(text: str, updates: dict[KeyPath, Any], source: str = "<config>") -> str:
    """``text`` with each key path set to its value (missing keys and blocks are added)."""
    old = _parse(text, source)
    lines = text.splitlines()
    try:
        for path, value in updates.items():
            _set_one(lines, path, value)
    except ConfigWriteError as exc:
        raise ConfigWriteError(f"{source}: {exc}") from None
    new_text = "\n".join(lines) + "\n"
    want = yaml.safe_load(yaml.safe_dump(old))
    for path, value in updates.items():
        _apply(want, path, value)
    try:
        got = _parse(new_text, source)
    except ConfigWriteError:
        got = None
    if got is None or _norm_tree(got) != _norm_tree(want):
        raise ConfigWriteError(f"{source}: could not update {', '.join('.'.join(p) for p in updates)} safely "
                               "(unusual layout); edit it by hand")
    return new_text


def _norm_tree(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _norm_tree(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_norm_tree(v) for v in x]
    if isinstance(x, float):
        return round(x, 6)
    return x


def camera_prefix(data: dict) -> KeyPath:
    """``()`` for a standalone camera file (CameraConfig keys at top level), else ``("camera",)``."""
    cam_keys = {"fx_px", "fy_px", "cx_px", "cy_px", "source", "width_px", "body_T_camera"}
    if "camera" not in data and cam_keys & set(data):
        return ()
    return ("camera",)


def write_keys(path: str | Path, updates: dict[KeyPath, Any], dry_run: bool = False, check=None) -> str:
    """Apply :func:`set_keys_text` to the file (atomically) unless ``dry_run``; returns the diff.

    ``check(new_text, source)`` may validate the result (raise ConfigWriteError).
    """
    def update(old: str, source: str) -> str:
        new = set_keys_text(old, updates, source)
        if check is not None:
            check(new, source)
        return new

    return _rewrite(path, "config", update, dry_run)


def read_mapping(path: str | Path) -> dict:
    """The parsed top-level mapping of a YAML file (one-line errors)."""
    p = Path(path)
    try:
        return _parse(p.read_text(encoding="utf-8"), str(p))
    except FileNotFoundError:
        raise ConfigWriteError(f"{p}: config not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigWriteError(f"{p}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
