"""HTML summary of a campaign (:mod:`sitl.campaign`): pass rates, metric
distributions, the worst runs and how to reproduce each of them.

Self-contained HTML (inline SVG histograms, no script, no external asset).
"""

from __future__ import annotations

import html
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["summary", "render_report", "write_report"]


def _f(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def _truthy(x: Any) -> bool:
    return x is True or str(x).lower() in ("true", "1")


def summary(rows: list[dict[str, Any]], metrics: list[str]) -> dict[str, Any]:
    """Pass rate, per-grid-point pass rates and metric quantiles of ``rows``."""
    n = len(rows)
    passed = sum(_truthy(r.get("passed")) for r in rows)
    errors = sum(bool(r.get("error")) for r in rows)
    by_grid: dict[str, list[bool]] = defaultdict(list)
    for r in rows:
        by_grid[str(r.get("grid_point", 0))].append(_truthy(r.get("passed")))
    stats = {}
    for m in metrics:
        v = np.array([_f(r.get(m)) for r in rows], dtype=float)
        v = v[np.isfinite(v)]
        if v.size:
            q = np.quantile(v, [0.0, 0.05, 0.5, 0.95, 1.0])
            stats[m] = {"n": int(v.size), "mean": float(v.mean()), "min": float(q[0]), "p5": float(q[1]),
                        "median": float(q[2]), "p95": float(q[3]), "max": float(q[4]), "values": v}
    return {
        "runs": n, "passed": passed, "pass_rate": passed / n if n else math.nan, "errors": errors,
        "grid": {g: (sum(v), len(v)) for g, v in sorted(by_grid.items(), key=lambda kv: int(kv[0]))},
        "metrics": stats,
    }


def _hist_svg(values: np.ndarray, bins: int = 20, w: int = 320, h: int = 80) -> str:
    lo, hi = float(values.min()), float(values.max())
    if hi <= lo:
        hi = lo + 1e-9
    counts, _ = np.histogram(values, bins=bins, range=(lo, hi))
    top = max(int(counts.max()), 1)
    bw = w / bins
    bars = "".join(
        f'<rect x="{i * bw:.1f}" y="{h - 14 - (h - 18) * c / top:.1f}" width="{bw - 1:.1f}" '
        f'height="{(h - 18) * c / top:.1f}" fill="#4a7bb7"/>' for i, c in enumerate(counts)
    )
    return (f'<svg width="{w}" height="{h}" xmlns="http://www.w3.org/2000/svg">{bars}'
            f'<text x="0" y="{h - 2}" font-size="10">{lo:.3g}</text>'
            f'<text x="{w}" y="{h - 2}" font-size="10" text-anchor="end">{hi:.3g}</text></svg>')


def _worst(rows: list[dict[str, Any]], key: str | None, k: int = 10) -> list[dict[str, Any]]:
    def rank(r: dict[str, Any]) -> tuple[int, float]:
        v = _f(r.get(key)) if key else math.nan
        return (0 if not _truthy(r.get("passed")) else 1, -(v if math.isfinite(v) else -math.inf))

    return sorted(rows, key=rank)[:k]


def render_report(result: Any, metrics: list[str], campaign_file: str | None = None) -> str:
    """The HTML page of a :class:`sitl.campaign.CampaignResult`."""
    spec, rows = result.spec, result.rows
    s = summary(rows, metrics)
    e = html.escape
    key = spec.worst_by or (metrics[0] if metrics else None)
    pcols = [p.column for p in spec.parameters]
    rate = result.sim_s / result.wall_s if result.wall_s > 0 else math.nan
    out = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>campaign {e(spec.name)}</title>",
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}th{background:#eee}"
        ".fail{color:#b00}.pass{color:#070}code{background:#f4f4f4}</style></head><body>",
        f"<h1>Campaign {e(spec.name)}</h1>",
        f"<p>Base scenario <code>{e(spec.scenario)}</code>, robot <code>{e(spec.robot)}</code>, "
        f"simulator <code>{e(spec.sitl)}</code>; campaign seed {spec.seed}.</p>",
        f"<p><b>{s['passed']} / {s['runs']} runs passed ({100 * s['pass_rate']:.1f} %)</b>, "
        f"{s['errors']} with errors; {result.sim_s:.1f} scenario-s in {result.wall_s:.1f} wall-s on "
        f"{result.n_workers} worker(s): {rate:.2f} scenario-s per wall-s"
        + (f" ({result.skipped} runs resumed from the file)" if result.skipped else "") + ".</p>",
    ]
    if len(s["grid"]) > 1:
        grids = [p for p in spec.parameters if p.dist == "grid"]
        out.append("<h2>Pass rate per grid point</h2><table><tr><th>grid point</th>"
                   + "".join(f"<th>{e(p.column)}</th>" for p in grids) + "<th>passed</th><th>rate</th></tr>")
        first = {}
        for r in rows:
            first.setdefault(str(r.get("grid_point", 0)), r)
        for g, (ok, n) in s["grid"].items():
            r0 = first[g]
            out.append(f"<tr><td>{e(g)}</td>" + "".join(f"<td>{e(str(r0.get(p.column)))}</td>" for p in grids)
                       + f"<td>{ok}/{n}</td><td>{100 * ok / n:.0f} %</td></tr>")
        out.append("</table>")
    out.append("<h2>Metrics</h2><table><tr><th>metric</th><th>n</th><th>mean</th><th>min</th><th>p5</th>"
               "<th>median</th><th>p95</th><th>max</th><th>distribution</th></tr>")
    for m, st in s["metrics"].items():
        out.append(f"<tr><td>{e(m)}</td><td>{st['n']}</td>" + "".join(
            f"<td>{st[k]:.4g}</td>" for k in ("mean", "min", "p5", "median", "p95", "max"))
            + f"<td>{_hist_svg(st['values'])}</td></tr>")
    out.append("</table>")
    cmd = f"fpr-sitl campaign {e(campaign_file or '<campaign file>')} --rerun"
    out.append(f"<h2>Worst runs</h2><p>Failed runs first, then by <code>{e(str(key))}</code>. "
               f"Each run is reproducible from the campaign seed and its index: <code>{cmd} RUN</code>.</p>")
    out.append("<table><tr><th>run</th><th>result</th>" + "".join(f"<th>{e(c)}</th>" for c in pcols)
               + "".join(f"<th>{e(m)}</th>" for m in metrics) + "<th>failed criteria / error</th></tr>")
    for r in _worst(rows, key):
        ok = _truthy(r.get("passed"))
        why = r.get("error") or r.get("failed_criteria") or ""
        out.append(
            f"<tr><td>{e(str(r.get('run')))}</td><td class='{'pass' if ok else 'fail'}'>{'PASS' if ok else 'FAIL'}</td>"
            + "".join(f"<td>{e(_fmt(r.get(c)))}</td>" for c in pcols)
            + "".join(f"<td>{e(_fmt(r.get(m)))}</td>" for m in metrics)
            + f"<td style='text-align:left'>{e(str(why))}</td></tr>")
    out.append("</table></body></html>")
    return "\n".join(out)


def _fmt(v: Any) -> str:
    f = _f(v)
    if math.isfinite(f) and not isinstance(v, bool) and str(v).lower() not in ("true", "false"):
        return f"{f:.4g}" if not float(f).is_integer() or abs(f) < 1e6 else str(int(f))
    return "" if v is None else str(v)


def write_report(result: Any, metrics: list[str], path: Path, campaign_file: str | None = None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_report(result, metrics, campaign_file), encoding="utf-8")
    return path
