"""PNG plots (matplotlib, Agg backend): sets (paper Figs 7–8), sweeps (Fig. 9), maps (thesis 5.13–5.14)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from onboard.wrench import LegSweep, OrientationMap  # noqa: E402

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


def plot_sweep(path: Path, sweeps: Sequence[LegSweep], labels: Sequence[str], title: str) -> None:
    """ζ, ζ_f, ζ_τ against the leg angle (paper Fig. 9, thesis Figs 5.10–5.11); infeasible → 0."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    names = (("zeta", "ζ [N]"), ("zeta_f", "ζ_f [N]"), ("zeta_tau", "ζ_τ [N m]"))
    for sw, lab in zip(sweeps, labels):
        for ax, (k, yl) in zip(axes, names):
            m = np.where(sw.feasible, sw.margin(k), 0.0)
            (line,) = ax.plot(sw.theta_deg, m, label=lab)
            th, v = sw.optimum(k)
            if np.isfinite(th):
                ax.plot([th], [v], "o", color=line.get_color())
                ax.annotate(f"{th:.0f}°, {v:.2f}", (th, v), textcoords="offset points", xytext=(4, 4), fontsize=8)
            ax.set_xlabel("leg angle θ [deg]")
            ax.set_ylabel(yl)
            ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_map(path: Path, om: OrientationMap, title: str) -> None:
    """Optimal leg angle and margin over roll/pitch for ζ_f and ζ_τ (thesis Figs 5.13–5.14)."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 9))
    ext = [om.pitch_deg[0], om.pitch_deg[-1], om.roll_deg[0], om.roll_deg[-1]]
    for col, (k, unit) in enumerate((("zeta_f", "N"), ("zeta_tau", "N m"))):
        for row, (data, lab) in enumerate(((om.opt_theta_deg[k], "optimal θ [deg]"), (om.opt_margin[k], f"max {k} [{unit}]"))):
            ax = axes[row, col]
            d = np.where(np.isfinite(data), data, np.nan)
            im = ax.imshow(d, origin="lower", extent=ext, aspect="auto", cmap="viridis")
            fig.colorbar(im, ax=ax, label=lab)
            ax.set_xlabel("pitch [deg]")
            ax.set_ylabel("roll [deg]")
            ax.set_title(f"{k}: {lab}")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
