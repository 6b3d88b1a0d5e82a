"""PNG plots (matplotlib, Agg backend): sets (paper Figs 7–8), sweeps (Fig. 9), maps (thesis 5.13–5.14)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from scipy.spatial import ConvexHull

from onboard.wrench import LegSweep, OrientationMap
from onboard.wrench.api import MARGIN_NAMES

COLORS = ("tab:red", "tab:green", "tab:blue", "tab:orange", "tab:purple", "tab:brown")


def _hull(ax, pts: np.ndarray, color: str, label: str) -> None:
    h = ConvexHull(pts)
    tri = Poly3DCollection(pts[h.simplices], alpha=0.25, facecolor=color, edgecolor=color, linewidths=0.2)
    ax.add_collection3d(tri)
    ax.scatter(*pts[h.vertices].T, s=2, color=color, label=label)


def _finish3d(ax, pts: list[np.ndarray], unit: str, title: str) -> None:
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")
    ax.set_zlabel(f"z [{unit}]")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=7)


def plot_sets(
    path: Path,
    labels: Sequence[str],
    forces: Sequence[np.ndarray],
    moments: Sequence[np.ndarray],
    title: str,
    points: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    margins: Sequence[tuple[tuple[np.ndarray, np.ndarray, float] | None, tuple[np.ndarray, np.ndarray, float] | None]]
    | None = None,
) -> None:
    """Force and moment sets side by side, one colour per configuration."""
    fig = plt.figure(figsize=(12, 5.5))
    axf = fig.add_subplot(1, 2, 1, projection="3d")
    axm = fig.add_subplot(1, 2, 2, projection="3d")
    for k, (lab, F, M) in enumerate(zip(labels, forces, moments)):
        c = COLORS[k % len(COLORS)]
        _hull(axf, F, c, lab)
        _hull(axm, M, c, lab)
        if points is not None:
            axf.scatter(*points[k][0], marker="*", s=60, color=c)
            axm.scatter(*points[k][1], marker="*", s=60, color=c)
        if margins is not None:  # paper Fig. 8: segment to the nearest facet
            for ax, nb in zip((axf, axm), margins[k]):
                if nb is None:
                    continue
                p0, p1, d = nb
                ax.plot(*np.c_[p0, p1], color="orange", lw=2)
                ax.scatter(*p1, marker="x", s=40, color="blue")
                ax.text(*p1, f" {d:.2f}", fontsize=7)
    _finish3d(axf, list(forces), "N", "available force (F_0)")
    _finish3d(axm, list(moments), "N m", "available moment (F_p)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


#: axis labels of the three margins (paper eqs. 20-22): ζ is the wrench margin with the
#: moments divided by the platform radius r_p, hence in newtons (not "ζ of n legs")
MARGIN_LABELS = {"zeta": "ζ wrench margin [N] (moments / r_p)", "zeta_f": "ζ_f force margin [N]",
                 "zeta_tau": "ζ_τ moment margin [N m]"}


def sweep_figure(sweeps: Sequence[LegSweep], labels: Sequence[str], title: str):
    """ζ, ζ_f, ζ_τ against the leg angle (paper Fig. 9, thesis Figs 5.10–5.11).

    Negative margins (infeasible: gravity cannot be held with that margin) are
    drawn at their value, as the table prints them, below a line at 0 and on a
    shaded band; only an empty set (margin −∞) leaves a gap.
    """
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for sw, lab in zip(sweeps, labels):
        for ax, k in zip(axes, MARGIN_NAMES):
            m = np.asarray(sw.margin(k), dtype=float)
            m = np.where(np.isfinite(m), m, np.nan)
            (line,) = ax.plot(sw.theta_deg, m, label=lab)
            bad = ~np.asarray(sw.feasible, dtype=bool)
            if bad.any():
                ax.plot(sw.theta_deg[bad], m[bad], "x", ms=3, color=line.get_color())
            th, v = sw.optimum(k)
            if np.isfinite(th):
                ax.plot([th], [v], "o", color=line.get_color())
                ax.annotate(f"{th:.0f}°, {v:.2f}", (th, v), textcoords="offset points", xytext=(4, 4), fontsize=8)
    for ax, k in zip(axes, MARGIN_NAMES):
        ax.axhline(0.0, color="k", lw=0.8)
        lo = ax.get_ylim()[0]
        if lo < 0:
            ax.axhspan(lo, 0.0, color="tab:red", alpha=0.08, lw=0, label="infeasible (< 0)")
            ax.set_ylim(bottom=lo)
        ax.set_xlabel("leg angle θ [deg]")
        ax.set_ylabel(MARGIN_LABELS[k])
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_sweep(path: Path, sweeps: Sequence[LegSweep], labels: Sequence[str], title: str) -> None:
    """:func:`sweep_figure` as a PNG."""
    fig = sweep_figure(sweeps, labels, title)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def cell_edges(centres: np.ndarray) -> np.ndarray:
    """Edges of the cells around grid ``centres`` (midpoints; the end cells as wide as their neighbour)."""
    c = np.asarray(centres, dtype=float).ravel()
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def map_figure(om: OrientationMap, title: str):
    """Optimal leg angle and margin over roll/pitch for ζ_f and ζ_τ (thesis Figs 5.13–5.14).

    Cells span their grid edges (:func:`cell_edges`), so a value is drawn
    centred on the roll/pitch it was computed at. Margins use a diverging
    colormap centred at 0 (red < 0 < blue); orientations with no feasible leg
    angle (margin −∞) are grey.
    """
    from matplotlib.colors import CenteredNorm

    fig, axes = plt.subplots(2, 2, figsize=(11, 9))
    xe, ye = cell_edges(om.pitch_deg), cell_edges(om.roll_deg)
    for col, k in enumerate(("zeta_f", "zeta_tau")):
        for row in range(2):
            ax = axes[row, col]
            if row == 0:
                d = np.where(np.isfinite(om.opt_theta_deg[k]), om.opt_theta_deg[k], np.nan)
                cmap, norm, lab = plt.get_cmap("viridis").with_extremes(bad="0.75"), None, "optimal θ [deg]"
            else:
                d = np.where(np.isfinite(om.opt_margin[k]), om.opt_margin[k], np.nan)
                fin = d[np.isfinite(d)]
                half = float(np.max(np.abs(fin))) if fin.size and np.max(np.abs(fin)) > 0 else 1.0
                cmap, norm = plt.get_cmap("RdBu").with_extremes(bad="0.75"), CenteredNorm(0.0, half)
                lab = "max " + MARGIN_LABELS[k]
            im = ax.pcolormesh(xe, ye, np.ma.masked_invalid(d), cmap=cmap, norm=norm, shading="flat")
            fig.colorbar(im, ax=ax, label=lab)
            ax.set_xlabel("pitch [deg]")
            ax.set_ylabel("roll [deg]")
            what = "optimal equal leg angle" if row == 0 else "margin at that angle"
            ax.set_title(f"{MARGIN_LABELS[k].split(' [')[0]}: {what} (grey: infeasible)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_map(path: Path, om: OrientationMap, title: str) -> None:
    """:func:`map_figure` as a PNG."""
    fig = map_figure(om, title)
    fig.savefig(path, dpi=120)
    plt.close(fig)
