"""Rows → table (rich), CSV or JSON text."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from typing import Any

FORMATS = ("table", "csv", "json")

#: column headings of the table format (CSV / JSON keep the field names): ``zeta_n`` is
#: the wrench margin ζ in newtons (moments divided by r_p), not "ζ for n legs"
HEADINGS = {"zeta_n": "ζ [N] (moments / r_p)", "zeta_f_n": "ζ_f [N]", "zeta_tau_nm": "ζ_τ [N m]"}


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def render(rows: Sequence[dict[str, Any]], fmt: str, title: str = "") -> str:
    """Render a list of flat dicts (same keys) in ``fmt``."""
    if fmt == "json":
        return json.dumps([{k: _clean(v) for k, v in r.items()} for r in rows], indent=2) + "\n"
    keys = list(rows[0].keys()) if rows else []
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if _clean(v) is None else v) for k, v in r.items()})
        return buf.getvalue()
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    t = Table(title=title or None)
    for k in keys:
        t.add_column(Text(HEADINGS.get(k, k)), justify="right")
    for r in rows:
        t.add_row(*(Text(_fmt(r[k])) for k in keys))  # Text: no rich markup in "[deg]"
    con = Console(file=io.StringIO(), width=200, color_system=None)
    con.print(t)
    return con.file.getvalue()  # type: ignore[attr-defined]


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.4g}" if abs(v) < 1e4 else f"{v:.1f}"
    return str(v)
