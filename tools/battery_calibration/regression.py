"""Ordinary least squares f_max = a_f V + b_f (eq. C.2) with confidence intervals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["LinearFit", "fit_line"]


@dataclass(frozen=True)
class LinearFit:
    a: float                    # slope a_f [N/V]
    b: float                    # intercept b_f [N]
    a_ci: tuple[float, float]   # confidence interval of a
    b_ci: tuple[float, float]
    r2: float
    residual_std: float         # N
    n: int
    confidence: float
    rho: float = 0.0            # lag-1 autocorrelation of the residuals
    n_eff: float = 0.0          # effective number of independent points used for the intervals

    def predict(self, v):
        return self.a * np.asarray(v, dtype=float) + self.b


def fit_line(x: np.ndarray, y: np.ndarray, confidence: float = 0.95,
             autocorrelated: bool = True) -> LinearFit:
    """OLS of y on x; intervals from Student's t.

    Successive points of a time series (here: bins of a low-passed estimate)
    are correlated, which makes plain OLS intervals too narrow.  With
    ``autocorrelated`` the standard errors are inflated for AR(1) residuals,
    n_eff = n (1 − ρ) / (1 + ρ) with ρ the residuals' lag-1 autocorrelation
    (ρ < 0 is taken as 0), and the t quantile uses n_eff − 2 degrees of freedom.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = x.size
    if n < 3:
        raise ValueError(f"need at least 3 points for a line with intervals, got {n}")
    xm, ym = x.mean(), y.mean()
    sxx = float(np.sum((x - xm) ** 2))
    if sxx <= 0:
        raise ValueError("x has no variation")
    a = float(np.sum((x - xm) * (y - ym)) / sxx)
    b = float(ym - a * xm)
    res = y - (a * x + b)
    sse = float(res @ res)
    sst = float(np.sum((y - ym) ** 2))
    s2 = sse / (n - 2)
    se_a = np.sqrt(s2 / sxx)
    se_b = np.sqrt(s2 * (1.0 / n + xm * xm / sxx))
    rho = 0.0
    if autocorrelated and n > 3 and sse > 0:
        rho = float(np.clip((res[1:] @ res[:-1]) / sse, 0.0, 0.98))
    n_eff = n * (1.0 - rho) / (1.0 + rho)
    infl = np.sqrt(n / n_eff) if n_eff > 0 else np.inf
    dof = max(n_eff - 2.0, 1.0)
    tq = float(stats.t.ppf(0.5 + confidence / 2, dof))
    se_a, se_b = se_a * infl, se_b * infl
    r2 = 1.0 - sse / sst if sst > 0 else 0.0
    return LinearFit(a, b, (a - tq * se_a, a + tq * se_a), (b - tq * se_b, b + tq * se_b),
                     float(r2), float(np.sqrt(s2)), n, confidence, rho, float(n_eff))
