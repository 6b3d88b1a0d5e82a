"""JSON schemas for MCAP channels, derived from the typed bus messages.

Every bus message is a msgspec Struct; ``msgspec.json.schema`` exports its
JSON Schema with ``$defs`` references. Viewers differ in how they resolve
references, so :func:`json_schema_for` inlines them: the schema written into
the MCAP file is self-contained (Foxglove, PlotJuggler).
"""

from __future__ import annotations

import functools
import json
from typing import Any

import msgspec

__all__ = ["json_schema_for", "inline_refs", "schema_name"]


def inline_refs(schema: dict[str, Any]) -> dict[str, Any]:
    """Replace every ``{"$ref": "#/$defs/X"}`` by the definition of X."""
    defs = schema.get("$defs", {})

    def resolve(node: Any, depth: int = 0) -> Any:
        if depth > 64:
            raise ValueError("schema nesting too deep (recursive message type?)")
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                target = resolve(defs[ref[len("#/$defs/"):]], depth + 1)
                extra = {k: resolve(v, depth + 1) for k, v in node.items() if k != "$ref"}
                return {**target, **extra}
            return {k: resolve(v, depth + 1) for k, v in node.items() if k != "$defs"}
        if isinstance(node, list):
            return [resolve(v, depth + 1) for v in node]
        return node

    return resolve(schema)


def schema_name(typ: type) -> str:
    """Schema name written to MCAP: ``module.QualName`` of the message type."""
    return f"{typ.__module__}.{typ.__qualname__}"


@functools.lru_cache(maxsize=256)
def json_schema_for(typ: type) -> bytes:
    """Self-contained JSON Schema (UTF-8 bytes) of a msgspec Struct type."""
    try:
        raw = msgspec.json.schema(typ)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"cannot derive a JSON schema for {typ!r}: {exc}") from None
    schema = inline_refs(raw)
    schema.setdefault("title", typ.__name__)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return json.dumps(schema, separators=(",", ":")).encode()
