"""Write a calibration into YAML configs, keeping the rest of the file.

Two places: ``battery: {a_f, b_f}`` of one agent's config (:func:`write_battery`),
and the controller's per-agent list ``setpoints.battery[i]`` of
``config/gains.yaml`` (:func:`write_gains`, see ``onboard.control.config``).

Text-level edit (no YAML round trip), so comments, key order and formatting
of everything else survive; the result is re-parsed and checked to differ
from the original only in ``battery.a_f`` / ``battery.b_f``.
"""

from __future__ import annotations

import difflib
import os
import re
import tempfile
from pathlib import Path

import yaml

__all__ = ["ConfigWriteError", "update_battery_text", "write_battery", "update_gains_text",
           "write_gains", "diff"]

_TOP = re.compile(r"^battery\s*:(?P<rest>.*)$")
_MARK = "# fpr-calibrate-thrust:"


class ConfigWriteError(ValueError):
    """The config cannot be updated safely (one line)."""


def _fmt(x: float) -> str:
    return repr(round(float(x), 4))


def _parse(text: str, source: str) -> dict:
    try:
        data = yaml.safe_load(text) if text.strip() else {}
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ConfigWriteError(f"{source}: not valid YAML{where}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigWriteError(f"{source}: top level is not a mapping")
    return data


def update_battery_text(text: str, a_f: float, b_f: float, note: str | None = None,
                        source: str = "<config>") -> str:
    """Return ``text`` with ``battery.a_f``/``battery.b_f`` set (block added if absent)."""
    old = _parse(text, source)
    if "battery" in old and old["battery"] is not None and not isinstance(old["battery"], dict):
        raise ConfigWriteError(f"{source}: field 'battery' = {old['battery']!r}: not a mapping")
    lines = text.splitlines()
    content = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if content and content[0].lstrip().startswith("{"):
        if old:
            raise ConfigWriteError(f"{source}: top level is a flow mapping {{...}}; edit it by hand")
        lines = [ln for ln in lines if ln.strip() != "{}"]
    mark_line = f"{_MARK} {note}" if note else None
    start = next((i for i, ln in enumerate(lines) if _TOP.match(ln)), None)
    if start is None:
        block = ["battery:"] + ([f"  {mark_line}"] if mark_line else []) + [
            f"  a_f: {_fmt(a_f)}   # N/V, eq. (C.2)", f"  b_f: {_fmt(b_f)}   # N"]
        while lines and not lines[-1].strip():
            lines.pop()
        new_lines = lines + ([""] if lines else []) + block
    else:
        rest = _TOP.match(lines[start]).group("rest").strip()
        if rest and not rest.startswith("#"):
            # inline (flow) mapping: rewrite as a block with the same other keys
            others = {k: v for k, v in (old.get("battery") or {}).items() if k not in ("a_f", "b_f")}
            body = [f"  {k}: {yaml.safe_dump(v, default_flow_style=True).strip().removesuffix('...').strip()}"
                    for k, v in others.items()]
            repl = ["battery:"] + ([f"  {mark_line}"] if mark_line else []) + [
                f"  a_f: {_fmt(a_f)}   # N/V, eq. (C.2)", f"  b_f: {_fmt(b_f)}   # N"] + body
            new_lines = lines[:start] + repl + lines[start + 1:]
        else:
            end = start + 1
            while end < len(lines) and (not lines[end].strip() or lines[end][:1] in (" ", "\t")):
                end += 1
            while end > start + 1 and not lines[end - 1].strip():
                end -= 1
            body = lines[start + 1:end]
            indents = [len(ln) - len(ln.lstrip()) for ln in body if ln.strip() and not ln.lstrip().startswith("#")]
            ind = " " * (min(indents) if indents else 2)
            body = [ln for ln in body if not ln.strip().startswith(_MARK)]
            after = 0
            for key, val, unit in (("a_f", a_f, "N/V, eq. (C.2)"), ("b_f", b_f, "N")):
                pat = re.compile(rf"^{ind}{key}\s*:\s*(?P<val>[^#]*?)\s*(?P<com>#.*)?$")
                for j, ln in enumerate(body):
                    m = pat.match(ln)
                    if m:
                        com = m.group("com") or f"# {unit}"
                        body[j] = f"{ind}{key}: {_fmt(val)}   {com}"
                        after = j + 1
                        break
                else:
                    body.insert(after, f"{ind}{key}: {_fmt(val)}   # {unit}")
                    after += 1
            if mark_line:
                body.insert(0, f"{ind}{mark_line}")
            new_lines = lines[:start + 1] + body + lines[end:]
    new_text = "\n".join(new_lines) + "\n"
    try:
        new = _parse(new_text, source)
    except ConfigWriteError:
        raise ConfigWriteError(f"{source}: could not update the battery block safely "
                               "(unusual layout); edit it by hand") from None
    bat = new.get("battery") or {}
    if (bat.get("a_f") != round(float(a_f), 4) or bat.get("b_f") != round(float(b_f), 4)
            or {k: v for k, v in new.items() if k != "battery"} != {k: v for k, v in old.items() if k != "battery"}
            or {k: v for k, v in bat.items() if k not in ("a_f", "b_f")}
            != {k: v for k, v in (old.get("battery") or {}).items() if k not in ("a_f", "b_f")}):
        raise ConfigWriteError(f"{source}: could not update the battery block safely "
                               "(unusual layout); edit it by hand")
    return new_text


def diff(old: str, new: str, path: str) -> str:
    return "".join(difflib.unified_diff(old.splitlines(True), new.splitlines(True),
                                        fromfile=f"{path} (current)", tofile=f"{path} (calibrated)"))


def _rewrite(path: str | Path, what: str, update, dry_run: bool) -> str:
    """Read ``path``, apply ``update(text, path_str)``, write it atomically unless
    ``dry_run``; returns the unified diff. ``what`` names the file in errors."""
    p = Path(path)
    try:
        old = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigWriteError(f"{p}: {what} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigWriteError(f"{p}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    new = update(old, str(p))
    d = diff(old, new, str(p))
    if not dry_run and new != old:
        _atomic_write(p, new)
    return d


def write_battery(path: str | Path, a_f: float, b_f: float, note: str | None = None,
                  dry_run: bool = False) -> str:
    """Update the file in place (atomically) unless ``dry_run``; returns the diff."""
    return _rewrite(path, "agent config", lambda text, src: update_battery_text(text, a_f, b_f, note, src), dry_run)


_ITEM_FLOW = re.compile(r"^(?P<ind>\s*)-\s*\{[^}]*\}\s*(?P<com>#.*)?$")


def update_gains_text(text: str, agent: int, a_f: float, b_f: float, source: str = "<gains>") -> str:
    """Set ``setpoints.battery[agent]`` (the controller's list, ``config/gains.yaml``).

    The list's items are edited in place (flow ``- {a_f: .., b_f: ..}`` or block
    style); ``agent`` equal to the list length appends an item.  The result is
    re-parsed and must differ only in that item.
    """
    old = _parse(text, source)
    sp = old.get("setpoints")
    if not isinstance(sp, dict) or not isinstance(sp.get("battery"), list):
        raise ConfigWriteError(f"{source}: no 'setpoints.battery' list to update")
    items = sp["battery"]
    if not 0 <= agent <= len(items):
        raise ConfigWriteError(f"{source}: agent {agent}: 'setpoints.battery' has {len(items)} entries; "
                               f"add the agents before {agent} first")
    lines = text.splitlines()
    top = next((i for i, ln in enumerate(lines) if re.match(r"^setpoints\s*:\s*(#.*)?$", ln)), None)
    if top is None:
        raise ConfigWriteError(f"{source}: 'setpoints' is not a block mapping; edit it by hand")
    end = top + 1
    while end < len(lines) and (not lines[end].strip() or lines[end][:1] in (" ", "\t", "#")):
        end += 1
    bat = next((i for i in range(top + 1, end) if re.match(r"^\s+battery\s*:\s*(#.*)?$", lines[i])), None)
    if bat is None:
        raise ConfigWriteError(f"{source}: 'setpoints.battery' is not a block list; edit it by hand")
    ib = len(lines[bat]) - len(lines[bat].lstrip())
    starts: list[int] = []
    j = bat + 1
    while j < end:
        ln = lines[j]
        s = ln.strip()
        ind = len(ln) - len(ln.lstrip())
        if s and not s.startswith("#"):
            if s.startswith("- ") or s == "-":
                if ind < ib:
                    break
                starts.append(j)
            elif ind <= ib:
                break
        j += 1
    stop = j
    while stop > bat + 1 and not lines[stop - 1].strip():
        stop -= 1
    if len(starts) != len(items):
        raise ConfigWriteError(f"{source}: could not find the items of 'setpoints.battery'; edit it by hand")
    val = f"{{a_f: {_fmt(a_f)}, b_f: {_fmt(b_f)}}}"
    if agent == len(items):
        ind = (len(lines[starts[0]]) - len(lines[starts[0]].lstrip())) if starts else ib + 2
        lines.insert(stop, f"{' ' * ind}- {val}")
    else:
        k = starts[agent]
        m = _ITEM_FLOW.match(lines[k])
        if m:
            com = f"   {m.group('com')}" if m.group("com") else ""
            lines[k] = f"{m.group('ind')}- {val}{com}"
        else:
            nxt = starts[agent + 1] if agent + 1 < len(starts) else stop
            for key, v in (("a_f", a_f), ("b_f", b_f)):
                pat = re.compile(rf"^(?P<pre>\s*(-\s+)?){key}\s*:\s*[^#]*?(?P<com>\s*#.*)?$")
                for q in range(k, nxt):
                    mm = pat.match(lines[q])
                    if mm:
                        lines[q] = f"{mm.group('pre')}{key}: {_fmt(v)}{mm.group('com') or ''}"
                        break
    new_text = "\n".join(lines) + "\n"
    new = _parse(new_text, source)
    want = list(items)
    entry = {"a_f": round(float(a_f), 4), "b_f": round(float(b_f), 4)}
    if agent == len(want):
        want.append(entry)
    else:
        want[agent] = {**want[agent], **entry}
    nsp = new.get("setpoints") or {}
    if (nsp.get("battery") != want or {k: v for k, v in nsp.items() if k != "battery"}
            != {k: v for k, v in sp.items() if k != "battery"}
            or {k: v for k, v in new.items() if k != "setpoints"} != {k: v for k, v in old.items() if k != "setpoints"}):
        raise ConfigWriteError(f"{source}: could not update 'setpoints.battery[{agent}]' safely; edit it by hand")
    return new_text


def write_gains(path: str | Path, agent: int, a_f: float, b_f: float, dry_run: bool = False) -> str:
    """Update ``setpoints.battery[agent]`` of a gains file (atomically) unless ``dry_run``."""
    return _rewrite(path, "gains config", lambda text, src: update_gains_text(text, agent, a_f, b_f, src), dry_run)


def _atomic_write(p: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, p.stat().st_mode & 0o7777)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
