"""The calibration itself: observers (C.4, C.6) → hover samples → fit (C.2)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from onboard.estimation.max_thrust import G, estimate_fmax_acc, estimate_fmax_vel

from .hover import HoverCriteria, Segment, detect_hover, segments
from .hoverlog import HoverLog
from .regression import LinearFit, fit_line

__all__ = ["CalibrationOptions", "CalibrationRefused", "CalibrationResult", "MethodFit",
           "calibrate", "first_order_filter"]

METHODS = {"velocity": "eq. (C.6)", "acceleration": "eq. (C.4)"}


class CalibrationRefused(ValueError):
    """The log cannot give a trustworthy a_f, b_f; the message says why (one line)."""


@dataclass(frozen=True)
class CalibrationOptions:
    K_I: float = 1.0                 # observer gain [1/s]
    method: str = "auto"             # "velocity" (C.6), "acceleration" (C.4) or "auto"
    min_hover_s: float = 5.0         # usable hover needed in total (after settling)
    settle_s: float | None = None    # trimmed at each segment start; default 3/K_I
    min_voltage_span: float = 0.2    # V
    bin_s: float | None = None       # regression on bin means; default max(1 s, 1/K_I)
    confidence: float = 0.95
    require_significant: bool = True  # refuse when a_f's interval contains 0 (or a_f <= 0)
    hover: HoverCriteria = HoverCriteria()


@dataclass
class MethodFit:
    method: str
    fit: LinearFit
    f_hat: np.ndarray          # full-log estimate, N
    bins_v: np.ndarray
    bins_f: np.ndarray


@dataclass
class CalibrationResult:
    a_f: float
    b_f: float
    method: str
    fit: LinearFit
    fits: dict[str, MethodFit]
    segments: list[Segment]
    used_s: float
    voltage_span: tuple[float, float]
    mass: float
    t: np.ndarray
    voltage: np.ndarray
    mask: np.ndarray
    notes: list[str] = field(default_factory=list)

    def summary(self) -> str:
        f = self.fit
        lines = [
            f"a_f = {f.a:.4f} N/V  [{f.a_ci[0]:.4f}, {f.a_ci[1]:.4f}] ({f.confidence:.0%})",
            f"b_f = {f.b:.4f} N    [{f.b_ci[0]:.4f}, {f.b_ci[1]:.4f}]",
            f"R^2 = {f.r2:.4f}, residual std {f.residual_std:.4f} N, {f.n} bins "
            f"(residual autocorrelation {f.rho:.2f}, {f.n_eff:.0f} effective)",
            f"method {self.method} {METHODS[self.method]}, mass {self.mass:g} kg, "
            f"hover used {self.used_s:.1f} s in {len(self.segments)} segment(s), "
            f"V {self.voltage_span[0]:.3f}..{self.voltage_span[1]:.3f} V",
        ]
        for name, mf in self.fits.items():
            if name != self.method:
                lines.append(f"cross-check {name} {METHODS[name]}: a_f = {mf.fit.a:.4f}, "
                             f"b_f = {mf.fit.b:.4f}, R^2 = {mf.fit.r2:.4f}")
        return "\n".join(lines + self.notes)


def first_order_filter(t: np.ndarray, x: np.ndarray, K_I: float) -> np.ndarray:
    """x through the observers' error dynamics (C.5), so V and f̂ lag alike."""
    y = np.empty_like(x)
    y[0] = x[0]
    alpha = -np.expm1(-K_I * np.diff(t))
    for k in range(1, x.size):
        y[k] = y[k - 1] + alpha[k - 1] * (x[k] - y[k - 1])
    return y


def _bins(t: np.ndarray, used: np.ndarray, width: float, *series: np.ndarray) -> list[np.ndarray]:
    """Means of each series over time bins of ``width`` (only fully-used samples)."""
    idx = np.floor((t - t[0]) / width).astype(int)
    idx = idx[used]
    out = []
    for s in series:
        sums = np.bincount(idx, weights=s[used])
        cnt = np.bincount(idx)
        ok = cnt >= max(3, int(0.5 * cnt.max()))
        out.append(sums[ok] / cnt[ok])
    return out


def calibrate(log: HoverLog, mass: float | None = None,
              options: CalibrationOptions = CalibrationOptions()) -> CalibrationResult:
    """Estimate a_f, b_f of eq. (C.2) from a hover log; raises :class:`CalibrationRefused`."""
    src = log.source
    m = mass if mass is not None else log.mass
    if m is None:
        raise CalibrationRefused(f"{src}: the vehicle mass is not in the log; give it (--mass KG)")
    if not (math.isfinite(m) and m > 0):
        raise CalibrationRefused(f"{src}: mass = {m!r}: must be finite and > 0")
    o = options
    have_vel = bool(np.all(np.isfinite(log.v_world)))
    method = o.method
    if method == "auto":
        method = "velocity" if have_vel else "acceleration"
    if method not in METHODS:
        raise CalibrationRefused(f"method = {method!r}: must be velocity, acceleration or auto")
    if method == "velocity" and not have_vel:
        raise CalibrationRefused(f"{src}: method velocity (C.6) needs the vehicle velocity, "
                                 "which the log does not have")
    for name, arr in (("u_f", log.u_f), ("acc_z", log.acc_z), ("voltage", log.voltage), ("quat", log.quat)):
        if not np.all(np.isfinite(arr)):
            raise CalibrationRefused(f"{src}: signal '{name}' has non-finite samples")

    mask, rejected = detect_hover(log, o.hover)
    raw = segments(log.t, mask)
    settle = 3.0 / o.K_I if o.settle_s is None else o.settle_s
    used = np.zeros_like(mask)
    kept: list[Segment] = []
    for s in raw:
        a = s.start + settle
        if s.end - a > 0:
            sel = (log.t >= a) & (log.t <= s.end)
            used |= sel
            kept.append(Segment(a, s.end))
    used_s = sum(s.duration for s in kept)
    if used_s < o.min_hover_s:
        longest = max((s.duration for s in raw), default=0.0)
        flying = (1.0 - rejected.get("thrust_low", 0.0)) * log.duration
        why = ", ".join(f"{k} {v:.0%}" for k, v in sorted(rejected.items(), key=lambda kv: -kv[1])
                        if k != "thrust_low" and v > 0)
        if flying <= 0.0:
            raise CalibrationRefused(
                f"{src}: no usable hover: the vehicle never flew (u_f below {o.hover.u_min:g} "
                f"throughout the {log.duration:.1f} s log)")
        raise CalibrationRefused(
            f"{src}: no usable hover: {used_s:.1f} s of steady hover after {settle:.1f} s settling "
            f"per segment, need {o.min_hover_s:.1f} s (log {log.duration:.1f} s, in flight "
            f"{flying:.1f} s, longest steady hover {longest:.1f} s; in-flight samples rejected as "
            f"{why or 'nothing'})")
    v_used = log.voltage[used]
    span = (float(v_used.min()), float(v_used.max()))
    if span[1] - span[0] < o.min_voltage_span:
        raise CalibrationRefused(
            f"{src}: too little voltage variation during hover: {span[1] - span[0]:.3f} V "
            f"({span[0]:.3f}..{span[1]:.3f} V) < {o.min_voltage_span:.3f} V needed; fly longer")

    v_filt = first_order_filter(log.t, log.voltage, o.K_I)
    estimates: dict[str, np.ndarray] = {}
    estimates["acceleration"] = estimate_fmax_acc(log.t, log.u_f, log.acc_z, m, o.K_I)[0]
    if have_vel:
        gz = -G * log.rotation_33()
        estimates["velocity"] = estimate_fmax_vel(log.t, log.u_f, log.v_body_z(), gz, m, o.K_I)[0]
    width = max(1.0, 1.0 / o.K_I) if o.bin_s is None else o.bin_s
    fits: dict[str, MethodFit] = {}
    for name, f_hat in estimates.items():
        ok = used & np.isfinite(f_hat)
        bv, bf = _bins(log.t, ok, width, v_filt, f_hat)
        if bv.size < 5:
            if name == method:
                raise CalibrationRefused(f"{src}: only {bv.size} regression bins of {width:.1f} s "
                                         "in hover, need 5; fly longer")
            continue
        fits[name] = MethodFit(name, fit_line(bv, bf, o.confidence), f_hat, bv, bf)
    fit = fits[method].fit
    notes: list[str] = list(log.notes)
    if o.require_significant and (fit.a <= 0 or fit.a_ci[0] <= 0 <= fit.a_ci[1]):
        raise CalibrationRefused(
            f"{src}: no significant voltage dependence of f_max: a_f = {fit.a:.3f} N/V, "
            f"{fit.confidence:.0%} interval [{fit.a_ci[0]:.3f}, {fit.a_ci[1]:.3f}] "
            f"(R^2 = {fit.r2:.3f}); thrust does not follow the battery in this log")
    if fit.r2 < 0.8:
        notes.append(f"warning: R^2 = {fit.r2:.3f} is low; check the hover quality")
    return CalibrationResult(fit.a, fit.b, method, fit, fits, kept, used_s, span, float(m),
                             log.t, log.voltage, used, notes)
