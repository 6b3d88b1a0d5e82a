"""PNG figure of a calibration (cf. thesis Figs C.1, C.2) plus the residuals."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .calibrate import METHODS, CalibrationResult

__all__ = ["plot_calibration"]


def plot_calibration(res: CalibrationResult, path: str | Path) -> Path:
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    p = Path(path)
    fig, axs = plt.subplots(3, 1, figsize=(8, 10), constrained_layout=True)
    ax = axs[0]
    for name, mf in res.fits.items():
        ax.plot(res.t, mf.f_hat, lw=0.8, label=f"f̂_max {name} {METHODS[name]}")
    for s in res.segments:
        ax.axvspan(s.start, s.end, color="tab:green", alpha=0.12)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("f̂_max [N]")
    lo, hi = np.percentile(np.concatenate([mf.f_hat[res.mask] for mf in res.fits.values()]), [0.5, 99.5])
    ax.set_ylim(lo - 0.2 * (hi - lo + 1e-3), hi + 0.2 * (hi - lo + 1e-3))
    ax2 = ax.twinx()
    ax2.plot(res.t, res.voltage, color="k", lw=0.6, alpha=0.6, label="V")
    ax2.set_ylabel("battery [V]")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("Max-thrust estimate and battery voltage (used hover shaded)")

    mf = res.fits[res.method]
    f = res.fit
    ax = axs[1]
    ax.plot(mf.bins_v, mf.bins_f, "o", ms=3, label="hover bins")
    vv = np.linspace(mf.bins_v.min(), mf.bins_v.max(), 50)
    ax.plot(vv, f.predict(vv), "r-", label=f"f_max = {f.a:.3f} V {f.b:+.3f}  (R² {f.r2:.4f})")
    ax.set_xlabel("battery voltage (filtered like f̂) [V]")
    ax.set_ylabel("f̂_max [N]")
    ax.legend(fontsize=8)
    ax.set_title("Linear regression, eq. (C.2)")

    ax = axs[2]
    ax.axhline(0.0, color="k", lw=0.5)
    ax.plot(mf.bins_v, mf.bins_f - f.predict(mf.bins_v), "o", ms=3)
    ax.set_xlabel("battery voltage [V]")
    ax.set_ylabel("residual [N]")
    ax.set_title(f"Residuals (std {f.residual_std:.4f} N)")
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p
