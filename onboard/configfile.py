"""Load configuration files (YAML) into typed msgspec Structs.

Every config file of the project goes through :func:`load`, so every bad
file gives the same kind of one-line error naming the file, the field and
the offending value::

    config/robot.yaml: field 'platform.mass' = -0.25: must be > 0

Structs validate their types through msgspec (unknown fields are refused
when the Struct is declared with ``forbid_unknown_fields=True``) and their
semantics in ``__post_init__`` by raising :class:`FieldError`. A default
path ``config/<name>`` is found where :mod:`onboard.configpaths` says
(``$FPR_CONFIG_DIR``, the checkout, the packaged defaults).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, TypeVar

import msgspec
import yaml

from onboard.configpaths import resolve, where_looked

T = TypeVar("T")

__all__ = ["ConfigError", "FieldError", "load", "read_config_text", "convert", "check_finite", "check_positive", "check_nonneg"]


class ConfigError(ValueError):
    """A configuration file is missing, unreadable or invalid (one line)."""


class FieldError(ValueError):
    """Raised by a Struct's ``__post_init__``: ``field`` is relative to it."""

    def __init__(self, field: str, value: Any, reason: str) -> None:
        self.field, self.value, self.reason = field, value, reason
        super().__init__(f"{field} = {value!r}: {reason}")


_PATH_RE = re.compile(r"at `\$(?P<path>[^`]*)`")
_MISSING_RE = re.compile(r"missing required field `(?P<name>[^`]+)`")
_UNKNOWN_RE = re.compile(r"unknown field `(?P<name>[^`]+)`")


def _lookup(raw: Any, path: str) -> Any:
    """Value at a msgspec error path like ``.legs[2].mass`` (or a marker)."""
    cur = raw
    for key, idx in re.findall(r"\.([A-Za-z_][\w-]*)|\[(\d+)\]", path):
        try:
            cur = cur[key] if key else cur[int(idx)]
        except (KeyError, IndexError, TypeError):
            return "<missing>"
    return cur


def _dotted(path: str) -> str:
    return path.lstrip(".") or "<root>"


def convert(raw: Any, typ: type[T], source: str) -> T:
    """Validate already-parsed data ``raw`` as ``typ``; ``source`` names it."""
    try:
        return msgspec.convert(raw, typ, strict=False)
    except msgspec.ValidationError as exc:
        msg = str(exc)
        m = _PATH_RE.search(msg)
        path = m.group("path") if m else ""
        head = msg[: m.start()].rstrip(" -") if m else msg
        if (mm := _MISSING_RE.search(head)) is not None:
            field = _dotted(f"{path}.{mm.group('name')}")
            raise ConfigError(f"{source}: field '{field}' is missing") from None
        if (mu := _UNKNOWN_RE.search(head)) is not None:
            field = _dotted(f"{path}.{mu.group('name')}")
            value = _lookup(raw, f"{path}.{mu.group('name')}")
            raise ConfigError(f"{source}: field '{field}' = {value!r}: unknown field") from None
        cause = exc.__cause__ or exc.__context__
        if isinstance(cause, FieldError):
            field = _dotted(f"{path}.{cause.field}" if cause.field else path)
            raise ConfigError(f"{source}: field '{field}' = {cause.value!r}: {cause.reason}") from None
        value = _lookup(raw, path)
        raise ConfigError(f"{source}: field '{_dotted(path)}' = {value!r}: {head}") from None


def read_config_text(path: str | Path) -> tuple[Path, str]:
    """The file a config path names (:func:`onboard.configpaths.resolve`) and its text."""
    p = resolve(path)
    try:
        return p, p.read_text(encoding="utf-8")
    except OSError as exc:
        looked = where_looked(path)
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}" + (f" ({looked})" if looked else "")) from None


def load(path: str | Path, typ: type[T]) -> T:
    """Read the YAML file ``path`` (a config name is looked up, see :mod:`onboard.configpaths`)
    and validate it as ``typ``."""
    p, text = read_config_text(path)
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ConfigError(f"{p}: not valid YAML{where}: {getattr(exc, 'problem', exc)}") from None
    if raw is None:
        raise ConfigError(f"{p}: file is empty")
    return convert(raw, typ, str(p))


def check_finite(field: str, value: Any) -> None:
    """Raise :class:`FieldError` if ``value`` (number or nested list) has NaN/inf."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, (list, tuple)):
            stack.extend(v)
        elif isinstance(v, (int, float)) and not math.isfinite(v):
            raise FieldError(field, value, "must be finite")


def check_positive(field: str, value: float) -> None:
    """Raise :class:`FieldError` unless ``value`` is finite and > 0."""
    check_finite(field, value)
    if not value > 0:
        raise FieldError(field, value, "must be > 0")


def check_nonneg(field: str, value: float) -> None:
    """Raise :class:`FieldError` unless ``value`` is finite and >= 0."""
    check_finite(field, value)
    if value < 0:
        raise FieldError(field, value, "must be >= 0")
