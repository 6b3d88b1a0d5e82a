"""Thesis-style numbers from a flight (Tables 4.2, 4.3, 4.6, 4.7, 4.8 and more)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .flight import Flight

__all__ = ["Table", "Metrics", "compute_metrics", "zoh"]


@dataclass
class Table:
    title: str
    header: list[str]
    rows: list[list[str]]
    note: str = ""

    def text(self) -> str:
        cols = [self.header] + self.rows
        w = [max(len(str(r[i])) for r in cols) for i in range(len(self.header))]
        line = lambda r: "  ".join(str(c).ljust(w[i]) for i, c in enumerate(r))  # noqa: E731
        out = [self.title, line(self.header), line(["-" * x for x in w])] + [line(r) for r in self.rows]
        if self.note:
            out.append(f"({self.note})")
        return "\n".join(out)


@dataclass
class Metrics:
    tables: list[Table] = field(default_factory=list)
    values: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def zoh(t_src: np.ndarray, x_src: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order hold of x_src at t; returns (values, valid mask: t after the first sample)."""
    idx = np.searchsorted(t_src, t, side="right") - 1
    ok = idx >= 0
    return x_src[np.clip(idx, 0, max(len(t_src) - 1, 0))], ok


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _f(x: float, nd: int = 2) -> str:
    return "n/a" if not np.isfinite(x) else f"{x:.{nd}f}"


def _runs(mask: np.ndarray, t: np.ndarray) -> tuple[int, float]:
    if not mask.any():
        return 0, 0.0
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    dt = np.median(np.diff(t)) if t.size > 1 else 0.0
    dur = sum(float(t[e - 1] - t[s]) + dt for s, e in zip(starts, ends))
    return len(starts), dur


def compute_metrics(fl: Flight, t_from: float | None = None, t_to: float | None = None,
                    saturation: float = 0.98) -> Metrics:
    m = Metrics()
    lo = -np.inf if t_from is None else t_from
    hi = np.inf if t_to is None else t_to
    deg = np.degrees
    have_ref = fl.ref_t.size > 0
    have_truth = fl.truth_t.size > 0

    # --- tracking (Tables 4.2, 4.3, 4.7): platform roll/pitch, mean leg angle vs the reference
    if have_ref:
        rows = []
        if have_truth:
            t = fl.truth_t
            sel = (t >= lo) & (t <= hi)
            r, ok = zoh(fl.ref_t, fl.ref_roll, t)
            p, _ = zoh(fl.ref_t, fl.ref_pitch, t)
            th_ref, _ = zoh(fl.ref_t, np.nanmean(fl.ref_theta, axis=1) if fl.ref_theta.size else np.full(fl.ref_t.size, np.nan), t)
            sel &= ok
            th = np.nanmean(fl.truth_theta, axis=1) if fl.truth_theta.size else np.full(t.size, np.nan)
            e = [deg(fl.truth_roll - r)[sel], deg(fl.truth_pitch - p)[sel], deg(th - th_ref)[sel]]
            rows.append(["simulator truth"] + [_f(_rms(x)) for x in e] + [str(int(sel.sum()))])
            m.values.update(rmse_roll_deg=_rms(e[0]), rmse_pitch_deg=_rms(e[1]), rmse_theta_deg=_rms(e[2]))
        for i, a in fl.agents.items():
            if a.info_t.size == 0:
                continue
            t = a.info_t
            r, ok = zoh(fl.ref_t, fl.ref_roll, t)
            p, _ = zoh(fl.ref_t, fl.ref_pitch, t)
            sel = ok & (t >= lo) & (t <= hi)
            # mean leg angle: every agent's latest θ at this agent's stamps
            ths = []
            for b in fl.agents.values():
                if b.info_t.size:
                    v, okb = zoh(b.info_t, b.theta, t)
                    ths.append(np.where(okb, v, np.nan))
            th = np.nanmean(np.array(ths), axis=0)
            th_ref, _ = zoh(fl.ref_t, np.nanmean(fl.ref_theta, axis=1) if fl.ref_theta.size else np.full(fl.ref_t.size, np.nan), t)
            e = [deg(a.platform_rp[:, 0] - r)[sel], deg(a.platform_rp[:, 1] - p)[sel], deg(th - th_ref)[sel]]
            rows.append([f"agent {i} estimate"] + [_f(_rms(x)) for x in e] + [str(int(sel.sum()))])
            if not have_truth and "rmse_roll_deg" not in m.values:
                m.values.update(rmse_roll_deg=_rms(e[0]), rmse_pitch_deg=_rms(e[1]), rmse_theta_deg=_rms(e[2]))
        m.tables.append(Table("Tracking RMSE against the reference (cf. thesis Tables 4.2, 4.3, 4.7)",
                              ["source", "roll [deg]", "pitch [deg]", "mean θ [deg]", "samples"], rows,
                              "reference: teleop χ^d held between messages"))
    else:
        m.notes.append("no teleop reference in the recording: tracking RMSE not computed")

    # --- estimation error against ground truth (cf. Table 4.6)
    if have_truth and fl.agents:
        rows = []
        for i, a in fl.agents.items():
            if a.info_t.size == 0 or fl.truth_theta.shape[1] <= i:
                continue
            t = a.info_t
            sel = (t >= lo) & (t <= hi)
            th, ok = zoh(fl.truth_t, fl.truth_theta[:, i], t)
            r, _ = zoh(fl.truth_t, fl.truth_roll, t)
            p, _ = zoh(fl.truth_t, fl.truth_pitch, t)
            sel &= ok
            e = [deg(a.theta - th)[sel], deg(a.platform_rp[:, 0] - r)[sel], deg(a.platform_rp[:, 1] - p)[sel]]
            rows.append([f"agent {i}"] + [_f(_rms(x)) for x in e])
            m.values[f"agent{i}_theta_est_rmse_deg"] = _rms(e[0])
        m.tables.append(Table("Onboard estimate error against simulator truth (cf. Table 4.6)",
                              ["agent", "θ_i [deg]", "roll [deg]", "pitch [deg]"], rows,
                              "EKF-based estimates as published in ζ_i; raw detections are not on the bus"))
    elif not have_truth:
        m.notes.append("no ground truth (fpr/<robot>/sim/truth) in the recording: estimation error not computed")

    # --- detections (Table 4.8), observer, saturation, loop timing
    rows_det, rows_obs, rows_sat, rows_loop = [], [], [], []
    for i, a in fl.agents.items():
        if a.tel_t.size == 0:
            continue
        sel = (a.tel_t >= lo) & (a.tel_t <= hi)
        if not sel.any():
            continue
        t = a.tel_t[sel]
        rows_det.append([f"agent {i}", _f(float(np.nanmean(a.detection_hz[sel])), 1),
                         _f(100.0 * float(np.mean(~a.ekf_stale[sel])), 1)])
        fm = a.f_max[sel]
        rows_obs.append([f"agent {i}", _f(float(np.nanmean(fm))), _f(float(np.nanmin(fm))),
                         _f(float(np.nanmax(fm))), _f(float(np.nanmin(a.battery_v[sel]))),
                         _f(float(np.nanmax(a.battery_v[sel])))])
        n_ev, dur = _runs(a.thrust_norm[sel] >= saturation, t)
        rows_sat.append([f"agent {i}", str(n_ev), _f(dur), _f(float(np.nanmax(a.thrust_norm[sel])), 3)])
        m.values[f"agent{i}_saturation_events"] = float(n_ev)
        ov = a.overruns[sel]
        rows_loop.append([f"agent {i}", _f(float(np.nanmean(a.loop_hz[sel])), 1),
                          _f(float(np.nanmin(a.loop_hz[sel])), 1),
                          _f(1e3 * float(np.nanmean(a.loop_period_s[sel])), 2),
                          str(int(np.nanmax(ov) - np.nanmin(ov))) if ov.size else "0"])
    if rows_det:
        m.tables.append(Table("Detections (cf. Table 4.8)", ["agent", "mean rate [Hz]", "EKF fresh [% of time]"],
                              rows_det))
        m.tables.append(Table("Max-thrust observer (App. C) and battery", ["agent", "mean f̂_max [N]",
                              "min", "max", "V min", "V max"], rows_obs))
        m.tables.append(Table(f"Thrust saturation (u_f >= {saturation:g})",
                              ["agent", "events", "duration [s]", "max u_f"], rows_sat))
        m.tables.append(Table("Control loop timing", ["agent", "mean rate [Hz]", "min rate [Hz]",
                              "mean period [ms]", "overruns"], rows_loop))
    else:
        m.notes.append("no agent telemetry in the recording")
    if fl.skipped:
        m.notes.append("malformed messages skipped: " + ", ".join(f"{k} {v}" for k, v in fl.skipped.items()))
    return m
