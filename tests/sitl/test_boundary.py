"""The plant–autopilot boundary (HIL-ready): the built-in autopilot sees the
plant only through sitl.simapi, as a real PX4 would through its simulator
MAVLink API; and only the endpoint module knows NED/FRD."""

from __future__ import annotations

import ast
import re

from tests.sitl.conftest import ROOT

SITL = ROOT / "sitl"


def _imports(path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return out


def test_autopilot_never_imports_the_plant_or_mujoco() -> None:
    for p in (SITL / "autopilot").glob("*.py"):
        bad = {m for m in _imports(p) if m.startswith(("sitl.plant", "mujoco", "sitl.lockstep", "sitl.world"))}
        assert not bad, f"{p.name} imports {bad}"


def test_only_the_endpoint_knows_ned() -> None:
    pat = re.compile(r"\b(ned|frd)\b", re.IGNORECASE)
    offenders = []
    for p in SITL.rglob("*.py"):
        if p.name == "mavlink_endpoint.py":
            continue
        # docstrings may mention the rule; identifiers (names, attributes, functions, arguments) must not
        tree = ast.parse(p.read_text())
        names = (
            {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
            | {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
            | {f.name for f in ast.walk(tree) if isinstance(f, ast.FunctionDef)}
            | {a.arg for a in ast.walk(tree) if isinstance(a, ast.arg)}
        )
        if any(pat.search(n.replace("_", " ")) for n in names):
            offenders.append(p.name)
    assert not offenders, f"NED/FRD identifiers outside the endpoint: {offenders}"
