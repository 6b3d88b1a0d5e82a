"""Thesis-style numbers from a flight, per phase, with the thesis' own values beside ours.

Tables 4.2 / 4.3 / 4.7 (tracking RMSE), 4.6 (estimation error), 4.8
(successful detections in %), the max-thrust observer (App. C, eq. C.2),
saturation and loop timing.  Every error column says whether it is an RMS,
a mean or a max.  By default only in-flight samples count
(:func:`.segments.detect_segments`): the robot standing on the ground tracks
nothing, and its near-zero error would flatter the RMSE.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import thesis_tables as tt
from .flight import Flight
from .runinfo import RunInfo
from .segments import Segment, detect_segments, in_flight_mask

__all__ = ["DEFAULT_CAMERA_FPS", "Metrics", "Scope", "Table", "compute_metrics", "zoh"]

#: camera rate assumed for the detection percentage when no agent config says (CameraConfig default)
DEFAULT_CAMERA_FPS = 20.0


@dataclass
class Table:
    title: str
    header: list[str]
    rows: list[list[str]]
    note: str = ""
    thesis_rows: int = 0       # the last rows are the thesis' values (drawn apart in HTML)

    def text(self) -> str:
        cols = [self.header] + self.rows
        w = [max(len(str(r[i])) for r in cols) for i in range(len(self.header))]
        line = lambda r: "  ".join(str(c).ljust(w[i]) for i, c in enumerate(r))
        rows = [line(r) for r in self.rows]
        if self.thesis_rows:
            rows.insert(len(rows) - self.thesis_rows, line(["·" * x for x in w]))
        out = [self.title, line(self.header), line(["-" * x for x in w])] + rows
        if self.note:
            out.append(f"({self.note})")
        return "\n".join(out)


@dataclass
class Metrics:
    tables: list[Table] = field(default_factory=list)
    values: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


@dataclass
class Scope:
    """Which samples count: the analysis window, in flight only (default), the phases."""

    t_from: float = -np.inf
    t_to: float = np.inf
    in_flight_only: bool = True
    flights: list[Segment] = field(default_factory=list)    # detected flight / ground segments
    phases: list[Segment] = field(default_factory=list)     # script phases (or the detected segments)

    def mask(self, t: np.ndarray, phase: Segment | None = None, in_flight: bool | None = None) -> np.ndarray:
        m = (t >= self.t_from) & (t <= self.t_to)
        if self.in_flight_only if in_flight is None else in_flight:
            m &= in_flight_mask(self.flights, t)
        if phase is not None:
            m &= phase.mask(t)
        return m

    @property
    def label(self) -> str:
        return "in flight" if self.in_flight_only else "whole recording"


def zoh(t_src: np.ndarray, x_src: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order hold of x_src at t; returns (values, valid mask: t after the first sample)."""
    idx = np.searchsorted(t_src, t, side="right") - 1
    ok = idx >= 0
    return x_src[np.clip(idx, 0, max(len(t_src) - 1, 0))], ok


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _maxabs(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else float("nan")


def _mean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else float("nan")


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


@dataclass
class TrackingErrors:
    """Errors to the reference at the stamps ``t`` [deg]: roll, pitch, each leg (N, n)."""

    t: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    legs: np.ndarray
    source: str

    def rmse(self, m: np.ndarray) -> tuple[float, float, float]:
        """(roll, pitch, mean over legs of each leg's RMSE) — the thesis' "mean θ_l" (Table 4.2 note)."""
        legs = [_rms(self.legs[m, k]) for k in range(self.legs.shape[1])] if self.legs.size else []
        legs = [x for x in legs if np.isfinite(x)]
        return _rms(self.roll[m]), _rms(self.pitch[m]), float(np.mean(legs)) if legs else float("nan")


def tracking_errors(fl: Flight) -> TrackingErrors | None:
    """Errors to the teleop reference χ^d (held between messages): truth if recorded, else agent 0's estimate."""
    if fl.ref_t.size == 0:
        return None
    deg = np.degrees
    if fl.truth_t.size:
        t, roll, pitch, legs, src = fl.truth_t, fl.truth_roll, fl.truth_pitch, fl.truth_theta, "simulator truth"
    else:
        a = next((a for a in fl.agents.values() if a.info_t.size), None)
        if a is None:
            return None
        t, roll, pitch = a.info_t, a.platform_rp[:, 0], a.platform_rp[:, 1]
        cols = []
        for b in fl.agents.values():
            v, ok = zoh(b.info_t, b.theta, t) if b.info_t.size else (np.full(t.size, np.nan), np.zeros(t.size, bool))
            cols.append(np.where(ok, v, np.nan))
        legs, src = np.column_stack(cols), f"agent {a.index}'s estimate (no ground truth recorded)"
    r, ok = zoh(fl.ref_t, fl.ref_roll, t)
    p, _ = zoh(fl.ref_t, fl.ref_pitch, t)
    ref_th = fl.ref_theta if fl.ref_theta.size else np.full((fl.ref_t.size, 1), np.nan)
    th_ref, _ = zoh(fl.ref_t, ref_th, t)
    n = min(legs.shape[1], th_ref.shape[1]) if legs.ndim == 2 else 0
    e_legs = deg(legs[:, :n] - th_ref[:, :n]) if n else np.zeros((t.size, 0))
    e_legs[~ok] = np.nan
    return TrackingErrors(t, np.where(ok, deg(roll - r), np.nan), np.where(ok, deg(pitch - p), np.nan), e_legs, src)


def _thesis_tracking_rows(ncols: int, first: int) -> list[list[str]]:
    """Rows 'Table 4.x <column>' with roll / pitch / mean θ_l at ``first``.. and '—' elsewhere."""
    rows = []
    for tab in tt.TRACKING_TABLES:
        for k, col in enumerate(tab.columns):
            r = ["—"] * ncols
            r[0] = f"thesis {tab.label(col)}"
            for j, key in enumerate(("roll", "pitch", "theta")):
                r[first + j] = f"{tab.values[key][k]:.1f}"
            rows.append(r)
    return rows


def compute_metrics(fl: Flight, t_from: float | None = None, t_to: float | None = None,
                    saturation: float = 0.98, phases: list[Segment] | None = None,
                    in_flight_only: bool = True, run: RunInfo | None = None) -> Metrics:
    """The report's tables. ``phases``: script phases on the flight clock (default: detected segments)."""
    m = Metrics()
    flights = detect_segments(fl)
    scope = Scope(-np.inf if t_from is None else t_from, np.inf if t_to is None else t_to, in_flight_only,
                  flights, phases if phases else flights)
    if not any(s.in_flight for s in flights):
        m.notes.append("no flight detected (platform never above its ground height, or never armed in "
                       "offboard): 'in flight' means the whole recording")
    deg = np.degrees
    run = run or RunInfo()

    # --- tracking (Tables 4.2, 4.3, 4.7): per phase, then in flight, then the whole recording
    te = tracking_errors(fl)
    if te is not None:
        header = ["phase", "t [s]", "roll RMS [deg]", "pitch RMS [deg]", "mean_l θ_l RMS [deg]",
                  "roll max|e| [deg]", "pitch max|e| [deg]", "samples"]
        rows = []

        def row(name: str, span: str, mask: np.ndarray) -> tuple[float, float, float]:
            r = te.rmse(mask)
            rows.append([name, span, *(_f(x) for x in r), _f(_maxabs(te.roll[mask])), _f(_maxabs(te.pitch[mask])),
                         str(int(mask.sum()))])
            return r

        for ph in scope.phases:
            if scope.in_flight_only and not ph.in_flight:
                continue
            mk = scope.mask(te.t, ph)
            if mk.any():
                row(ph.name, f"{ph.t0:.1f}–{ph.t1:.1f}", mk)
        fl_r = row(f"all ({scope.label})", "", scope.mask(te.t))
        wh_r = row("whole recording (incl. ground)", "", scope.mask(te.t, in_flight=False)) \
            if scope.in_flight_only else fl_r
        m.values.update(rmse_roll_deg=fl_r[0], rmse_pitch_deg=fl_r[1], rmse_theta_deg=fl_r[2],
                        whole_rmse_roll_deg=wh_r[0], whole_rmse_pitch_deg=wh_r[1], whole_rmse_theta_deg=wh_r[2])
        thesis = _thesis_tracking_rows(len(header), 2)
        m.tables.append(Table(
            f"Tracking RMSE against the reference, per phase ({te.source}, {scope.label}), thesis Tables 4.2, 4.3, 4.7",
            header, rows + thesis,
            "RMS = root mean square over the samples, max|e| = largest absolute error; mean_l θ_l RMS = mean over the "
            "legs of each leg's RMSE (the thesis' 'mean θ_l'). Reference: the teleop χ^d held between messages. "
            "Thesis rows: real flights with MOCAP — 4.2 orientation/leg steps, 4.3 precise positioning, "
            "4.7 onboard vision (I pick-up, II contact)", thesis_rows=len(thesis)))
    else:
        m.notes.append("no teleop reference in the recording: tracking RMSE not computed")

    # --- agents' own estimate vs truth (cf. Table 4.6)
    have_truth = fl.truth_t.size > 0
    if have_truth and fl.agents:
        rows = []
        for i, a in fl.agents.items():
            if a.info_t.size == 0 or fl.truth_theta.shape[1] <= i:
                continue
            t = a.info_t
            th, ok = zoh(fl.truth_t, fl.truth_theta[:, i], t)
            r, _ = zoh(fl.truth_t, fl.truth_roll, t)
            p, _ = zoh(fl.truth_t, fl.truth_pitch, t)
            sel = ok & scope.mask(t)
            e = [deg(a.theta - th)[sel], deg(a.platform_rp[:, 0] - r)[sel], deg(a.platform_rp[:, 1] - p)[sel]]
            rows.append([f"agent {i}", *(_f(_rms(x)) for x in e), *(_f(_maxabs(x)) for x in e), str(int(sel.sum()))])
            m.values[f"agent{i}_theta_est_rmse_deg"] = _rms(e[0])
            m.values[f"agent{i}_roll_est_rmse_deg"] = _rms(e[1])
        header = ["agent", "θ_i RMS [deg]", "roll RMS [deg]", "pitch RMS [deg]", "θ_i max|e| [deg]",
                  "roll max|e| [deg]", "pitch max|e| [deg]", "samples"]
        thesis = []
        for u in ("1", "2", "3"):
            v = tt.TABLE_4_6.values[f"{u} EKF"]
            thesis.append([f"thesis Table 4.6 UAV {u} EKF", "—", f"{v[3]:.2f}", f"{v[4]:.2f}", "—", "—", "—", "—"])
        m.tables.append(Table(f"Onboard estimate − simulator truth ({scope.label}), cf. thesis Table 4.6", header,
                              rows + thesis,
                              "ours: θ_i and the platform roll/pitch the agent reconstructs from its EKF (published in "
                              "ζ_i); thesis: EKF relative orientation ᵖq_i of UAV i vs MOCAP — the closest published "
                              "figure, not the same quantity. Raw ArUco detections are not on the bus",
                              thesis_rows=len(thesis)))
        # per phase: each agent's θ_i RMS, and the roll / pitch RMS over every agent's samples
        prow = []
        ests = [a for i, a in fl.agents.items() if a.info_t.size and fl.truth_theta.shape[1] > i]
        errs = []
        for a in ests:
            th, ok = zoh(fl.truth_t, fl.truth_theta[:, a.index], a.info_t)
            r, _ = zoh(fl.truth_t, fl.truth_roll, a.info_t)
            p, _ = zoh(fl.truth_t, fl.truth_pitch, a.info_t)
            errs.append((a.info_t, ok, deg(a.theta - th), deg(a.platform_rp[:, 0] - r), deg(a.platform_rp[:, 1] - p)))
        for ph in scope.phases:
            if scope.in_flight_only and not ph.in_flight:
                continue
            masks = [ok & scope.mask(t, ph) for t, ok, *_ in errs]
            if not any(mk.any() for mk in masks):
                continue
            th_cols = [_f(_rms(e[2][mk])) for e, mk in zip(errs, masks)]
            roll = np.concatenate([e[3][mk] for e, mk in zip(errs, masks)])
            pitch = np.concatenate([e[4][mk] for e, mk in zip(errs, masks)])
            prow.append([ph.name, f"{ph.t0:.1f}–{ph.t1:.1f}", *th_cols, _f(_rms(roll)), _f(_rms(pitch))])
        if len(prow) > 1:                  # one phase: the table above says it
            m.tables.append(Table(
                f"Onboard estimate − simulator truth per phase ({scope.label})",
                ["phase", "t [s]", *(f"θ_{a.index} RMS [deg]" for a in ests), "roll RMS, all agents [deg]",
                 "pitch RMS, all agents [deg]"], prow))
    elif not have_truth:
        m.notes.append("no ground truth (fpr/<robot>/sim/truth) in the recording: estimation error not computed")

    # --- detections (Table 4.8), observer, saturation, loop timing
    rows_det, rows_obs, rows_sat, rows_loop = [], [], [], []
    fps_src = set()
    for i, a in fl.agents.items():
        if a.tel_t.size == 0:
            continue
        sel = scope.mask(a.tel_t)
        if not sel.any():
            continue
        t = a.tel_t[sel]
        cfg = run.agents.get(i)
        fps = cfg.camera_fps if cfg is not None and cfg.camera_fps else DEFAULT_CAMERA_FPS
        fps_src.add(f"{fps:g} fps ({'agent config' if cfg is not None and cfg.camera_fps else 'default'})")
        pct = 100.0 * np.clip(a.detection_hz[sel] / fps, 0.0, 1.0)
        th48 = tt.TABLE_4_8.values.get(str(i + 1))
        rows_det.append([f"agent {i}", _f(_mean(pct), 1), _f(float(np.nanmin(pct)), 1),
                         _f(100.0 * float(np.mean(~a.ekf_stale[sel])), 1),
                         f"{th48[0]:.1f}" if th48 else "—", f"{th48[1]:.1f}" if th48 else "—"])
        m.values[f"agent{i}_detection_pct"] = _mean(pct)
        fm, v = a.f_max[sel], a.battery_v[sel]
        if cfg is not None and cfg.a_f is not None:
            lin = cfg.a_f * v + cfg.b_f                                   # eq. (C.2)
            cfg_cols = [_f(_mean(lin)), _f(_rms(fm - lin))]
        else:
            cfg_cols = ["n/a", "n/a"]
        rows_obs.append([f"agent {i}", _f(_mean(fm)), _f(float(np.nanmin(fm))), _f(float(np.nanmax(fm))), *cfg_cols,
                         _f(float(np.nanmin(v))), _f(float(np.nanmax(v)))])
        m.values[f"agent{i}_f_max_mean_n"] = _mean(fm)
        n_ev, dur = _runs(a.thrust_norm[sel] >= saturation, t)
        rows_sat.append([f"agent {i}", str(n_ev), _f(dur), _f(float(np.nanmax(a.thrust_norm[sel])), 3),
                         _f(_mean(a.thrust_norm[sel]), 3)])
        m.values[f"agent{i}_saturation_events"] = float(n_ev)
        ov = a.overruns[sel]
        jit = a.loop_jitter_s[sel] if a.loop_jitter_s.size == a.tel_t.size else np.full(sel.sum(), np.nan)
        rows_loop.append([f"agent {i}", _f(_mean(a.loop_hz[sel]), 1), _f(float(np.nanmin(a.loop_hz[sel])), 1),
                          _f(1e3 * _mean(a.loop_period_s[sel]), 2),
                          _f(1e3 * float(np.nanmax(jit)) if np.isfinite(jit).any() else float("nan"), 2),
                          str(int(np.nanmax(ov) - np.nanmin(ov))) if ov.size else "0"])
    if rows_det:
        m.tables.append(Table(
            f"Successful detections ({scope.label}), thesis Table 4.8",
            ["agent", "detections mean [% of frames]", "min [%]", "EKF fresh [% of time]",
             "thesis 4.8 Sc. I [%]", "thesis 4.8 Sc. II [%]"], rows_det,
            f"ours: accepted ArUco detections per camera frame, detection_rate_hz / {', '.join(sorted(fps_src))}; "
            "mean and min of the 1 s rate in telemetry. Thesis: detections within 10 cm / 10° of MOCAP, UAV i+1"))
        m.tables.append(Table(
            f"Max-thrust observer f̂_max (App. C) and battery ({scope.label}: on-ground values excluded)",
            ["agent", "f̂_max mean [N]", "f̂_max min [N]", "f̂_max max [N]", "a_f V + b_f mean [N]",
             "f̂_max − (a_f V + b_f) RMS [N]", "V min [V]", "V max [V]"], rows_obs,
            "a_f, b_f: the agent's configured battery calibration (eq. C.2); n/a without its config"))
        m.tables.append(Table(f"Thrust saturation (u_f >= {saturation:g}, {scope.label})",
                              ["agent", "events", "duration [s]", "max u_f", "mean u_f"], rows_sat))
        m.tables.append(Table(f"Control loop timing ({scope.label})",
                              ["agent", "mean rate [Hz]", "min rate [Hz]", "mean period [ms]",
                               "max p99 jitter [ms]", "overruns"], rows_loop,
                              "telemetry: the agent's own loop statistics (1 s windows, its clock)"))
    else:
        m.notes.append("no agent telemetry in the recording")
    if fl.skipped:
        m.notes.append("malformed messages skipped: " + ", ".join(f"{k} {v}" for k, v in fl.skipped.items()))
    return m
