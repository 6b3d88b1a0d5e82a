"""PNG figures (cf. thesis Figs 4.7, 4.12, 4.14, C.1) and one self-contained HTML report.

Every time plot carries the phase markers (script phases or detected
flight / ground segments: dotted lines, names on top, ground time shaded);
every axis is labelled with its unit.  A figure is made from what the
recording holds; what it lacks is said in the figure and in
:func:`missing_channels`.
"""

from __future__ import annotations

import base64
import html
import io
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from .flight import INNOVATION_FIELDS, Flight
from .metrics import DEFAULT_CAMERA_FPS, Metrics, zoh
from .recording import Recording
from .runinfo import RunInfo
from .segments import Segment
from .ulog_merge import UlogTrack

__all__ = ["FIGURE_TITLES", "header_lines", "make_figures", "missing_channels", "write_report"]

FIGURE_TITLES = {
    "tracking": "Platform roll, pitch and leg angles: reference, truth, estimates (cf. Fig. 4.7)",
    "estimate_error": "Onboard estimate minus simulator truth (cf. Fig. 4.12)",
    "trajectory": "Platform trajectory, top and side view",
    "ekf": "EKF: innovation against its χ² gate, marker age",
    "detections": "Successful detections per camera frame (cf. Table 4.8)",
    "loop_timing": "Control loop timing",
    "saturation": "Normalised thrust u_f and saturation",
    "battery": "Battery voltage",
    "f_max": "Max-thrust observer f̂_max against the configured a_f V + b_f (eq. C.2)",
}


def _plt():
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def _chi2_gate(prob: float) -> float:
    """χ²(6) quantile: the EKF's Mahalanobis² gate (onboard/estimation/ekf.py, 6 effective dof)."""
    from scipy.stats import chi2
    return float(chi2.ppf(prob, 6))


def missing_channels(fl: Flight) -> list[str]:
    """Signals a figure wants that the recording does not carry."""
    out = []
    if not any(a.innovation_t.size for a in fl.agents.values()):
        out.append("EKF innovations (Mahalanobis² yᵀS⁻¹y per correction; telemetry field "
                   f"{' / '.join(INNOVATION_FIELDS)}): not recorded — the EKF figure shows the marker age instead")
    if fl.truth_t.size == 0:
        out.append("simulator ground truth (fpr/<robot>/sim/truth): no estimate-minus-truth, truth trajectory")
    if fl.ref_t.size == 0:
        out.append("teleop reference (fpr/<robot>/teleop): no tracking error")
    if not any(a.tel_t.size for a in fl.agents.values()):
        out.append("agent telemetry: no loop timing, saturation, battery, f̂_max, detections")
    elif not any(np.isfinite(a.loop_jitter_s).any() for a in fl.agents.values() if a.loop_jitter_s.size):
        out.append("loop jitter (telemetry loop_jitter_p99_s)")
    out.append("raw ArUco detections and per-frame camera timing are not on the bus (detections are the "
               "agents' 1 s rates)")
    return out


def make_figures(fl: Flight, tracks: list[UlogTrack], phases: list[Segment] | None = None,
                 run: RunInfo | None = None, saturation: float = 0.98,
                 flights: list[Segment] | None = None) -> dict[str, bytes]:
    """name -> PNG bytes, only for what the recording contains."""
    plt = _plt()
    out: dict[str, bytes] = {}
    deg = np.degrees
    run = run or RunInfo()
    phases = phases or []
    flights = flights if flights is not None else phases
    agents = list(fl.agents.values())
    tel = [a for a in agents if a.tel_t.size]

    def marks(axs) -> None:
        """Phase markers on every axis; the names over the first."""
        axs = list(np.atleast_1d(axs))
        for s in flights:
            if not s.in_flight:
                for ax in axs:
                    ax.axvspan(s.t0, s.t1, color="0.85", alpha=0.5, lw=0, zorder=0)
        for k, s in enumerate(phases):
            for ax in axs:
                ax.axvline(s.t0, color="0.4", ls=":", lw=0.8, zorder=1, gid="phase")
            if s.in_flight:
                axs[0].text(s.t0, 1.0, f" {s.name}", transform=axs[0].get_xaxis_transform(), rotation=30,
                            fontsize=6.5, va="bottom", ha="left", color="0.25", clip_on=False)

    def save(name, fig):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90)
        plt.close(fig)
        out[name] = buf.getvalue()

    def legend(ax):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper right")

    # 1. tracking
    if fl.ref_t.size or fl.truth_t.size or any(a.info_t.size for a in agents):
        fig, axs = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True, constrained_layout=True)
        for k, (name, ref, tru) in enumerate((("roll φ_p", fl.ref_roll, fl.truth_roll),
                                               ("pitch ϑ_p", fl.ref_pitch, fl.truth_pitch))):
            ax = axs[k]
            if fl.ref_t.size:
                ax.step(fl.ref_t, deg(ref), "k--", where="post", lw=1, label="reference")
            if fl.truth_t.size:
                ax.plot(fl.truth_t, deg(tru), lw=1, label="truth")
            for a in agents:
                if a.info_t.size:
                    ax.plot(a.info_t, deg(a.platform_rp[:, k]), lw=0.6, alpha=0.7, label=f"agent {a.index} estimate")
            ax.set_ylabel(f"platform {name} [deg]")
            legend(ax)
        ax = axs[2]
        if fl.ref_t.size and fl.ref_theta.size:
            ax.step(fl.ref_t, deg(np.nanmean(fl.ref_theta, axis=1)), "k--", where="post", lw=1, label="reference")
        if fl.truth_t.size and fl.truth_theta.size:
            ax.plot(fl.truth_t, deg(np.nanmean(fl.truth_theta, axis=1)), lw=1, label="truth (mean)")
        for a in agents:
            if a.info_t.size:
                ax.plot(a.info_t, deg(a.theta), lw=0.6, alpha=0.7, label=f"θ_{a.index} estimate")
        ax.set_ylabel("leg angle θ [deg]")
        ax.set_xlabel("t [s]")
        legend(ax)
        marks(axs)
        save("tracking", fig)

    # 2. estimate - truth
    if fl.truth_t.size and any(a.info_t.size for a in agents):
        fig, axs = plt.subplots(3, 1, figsize=(10, 8), sharex=True, constrained_layout=True)
        for a in agents:
            if a.info_t.size == 0:
                continue
            t = a.info_t
            r, ok = zoh(fl.truth_t, fl.truth_roll, t)
            p, _ = zoh(fl.truth_t, fl.truth_pitch, t)
            e = [deg(a.platform_rp[:, 0] - r), deg(a.platform_rp[:, 1] - p)]
            if fl.truth_theta.shape[1] > a.index:
                th, _ = zoh(fl.truth_t, fl.truth_theta[:, a.index], t)
                e.append(deg(a.theta - th))
            for k, x in enumerate(e):
                axs[k].plot(t[ok], x[ok], lw=0.6, label=f"agent {a.index}")
        for ax, lab in zip(axs, ("roll estimate − truth [deg]", "pitch estimate − truth [deg]",
                                 "θ_i estimate − truth [deg]")):
            ax.axhline(0, color="k", lw=0.6)
            ax.set_ylabel(lab)
            legend(ax)
        axs[-1].set_xlabel("t [s]")
        marks(axs)
        save("estimate_error", fig)

    # 3. trajectory: top and side view
    P, src = None, ""
    if fl.truth_t.size:
        P, src = fl.truth_position, "platform P (simulator truth, world frame)"
    if P is not None and P.size:
        fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(13, 4.6), constrained_layout=True)
        for ax, (i, j), title in ((a1, (0, 1), "top view"), (a2, (0, 2), "side view (x–z)"),
                                  (a3, (1, 2), "side view (y–z)")):
            ax.plot(P[:, i], P[:, j], lw=1)
            ax.plot(P[0, i], P[0, j], "go", label="start")
            ax.plot(P[-1, i], P[-1, j], "rs", label="end")
            if j == 2:
                for s in phases:
                    if s.in_flight:
                        k = min(int(np.searchsorted(fl.truth_t, s.t0)), P.shape[0] - 1)
                        ax.plot(P[k, i], P[k, j], ".", color="0.3")
                        ax.annotate(s.name, (P[k, i], P[k, j]), fontsize=6, color="0.3")
            ax.set_xlabel("xyz"[i] + " [m]")
            ax.set_ylabel("xyz"[j] + " [m]")
            ax.set_title(title + (", phase starts marked" if j == 2 and phases else ""), fontsize=9)
        a1.set_aspect("equal", adjustable="datalim")
        a1.legend(fontsize=7)
        fig.suptitle(src, fontsize=9)
        save("trajectory", fig)

    # 4. EKF innovations / marker age, 5. detections
    if tel:
        have_innov = any(a.innovation_t.size for a in agents)
        fig, axs = plt.subplots(2, 1, figsize=(10, 6), sharex=True, constrained_layout=True)
        cfg0 = next(iter(run.agents.values()), None)
        prob = cfg0.chi2_prob if cfg0 is not None and cfg0.chi2_prob else 0.9999
        gate = _chi2_gate(prob)
        ax = axs[0]
        if have_innov:
            for a in agents:
                if a.innovation_t.size:
                    ax.semilogy(a.innovation_t, a.innovation_d2, ".", ms=2, label=f"agent {a.index}")
            ax.axhline(gate, color="r", ls="--", label=f"χ²₆ gate {gate:.1f} (p = {prob:g})")
            ax.set_ylabel("innovation yᵀS⁻¹y [-]")
        else:
            ax.text(0.5, 0.5, f"EKF innovations not recorded\n(χ²₆ gate would be {gate:.1f} at p = {prob:g})",
                    transform=ax.transAxes, ha="center", va="center", color="0.4")
            ax.set_ylabel("innovation yᵀS⁻¹y [-]")
        legend(ax)
        ax = axs[1]
        for a in tel:
            if a.marker_age_s.size == a.tel_t.size:
                ax.plot(a.tel_t, np.where(a.marker_age_s >= 0, a.marker_age_s, np.nan), lw=0.7,
                        label=f"agent {a.index}")
        stale = cfg0.marker_stale_s if cfg0 is not None and cfg0.marker_stale_s else None
        if stale:
            ax.axhline(stale, color="r", ls="--", lw=0.8, label=f"marker_stale_s {stale:g} s")
        ax.set_ylabel("marker age [s]")
        ax.set_xlabel("t [s]")
        legend(ax)
        marks(axs)
        save("ekf", fig)

        fig, axs = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True, constrained_layout=True)
        for a in tel:
            cfg = run.agents.get(a.index)
            fps = cfg.camera_fps if cfg is not None and cfg.camera_fps else DEFAULT_CAMERA_FPS
            axs[0].plot(a.tel_t, 100 * np.clip(a.detection_hz / fps, 0, 1), lw=0.7, label=f"agent {a.index}")
            axs[1].step(a.tel_t, (~a.ekf_stale).astype(float) + 0.02 * a.index, where="post", lw=0.8,
                        label=f"agent {a.index}")
        axs[0].set_ylabel("detections [% of frames]")
        axs[0].set_ylim(-2, 105)
        axs[1].set_ylabel("EKF fresh [0/1]")
        axs[1].set_xlabel("t [s]")
        for ax in axs:
            legend(ax)
        marks(axs)
        save("detections", fig)

        # 6. loop timing
        fig, axs = plt.subplots(3, 1, figsize=(10, 7), sharex=True, constrained_layout=True)
        for a in tel:
            axs[0].plot(a.tel_t, a.loop_hz, lw=0.7, label=f"agent {a.index}")
            (ln,) = axs[1].plot(a.tel_t, 1e3 * a.loop_period_s, lw=0.7, label=f"agent {a.index} mean period")
            if a.loop_jitter_s.size == a.tel_t.size:
                axs[1].plot(a.tel_t, 1e3 * a.loop_jitter_s, ":", lw=0.7, color=ln.get_color(),
                            label=f"agent {a.index} p99 jitter")
            axs[2].step(a.tel_t, a.overruns - (a.overruns[0] if a.overruns.size else 0), where="post", lw=0.8,
                        label=f"agent {a.index}")
        axs[0].set_ylabel("loop rate [Hz]")
        axs[1].set_ylabel("period, jitter [ms]")
        axs[2].set_ylabel("overruns (cumulative) [-]")
        axs[2].set_xlabel("t [s]")
        for ax in axs:
            legend(ax)
        marks(axs)
        save("loop_timing", fig)

        # 7. saturation
        fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
        for a in tel:
            (ln,) = ax.plot(a.tel_t, a.thrust_norm, lw=0.8, label=f"agent {a.index}")
            sat = a.thrust_norm >= saturation
            if sat.any():
                ax.plot(a.tel_t[sat], a.thrust_norm[sat], "x", color=ln.get_color(), ms=4)
        for tr in tracks:
            ax.plot(tr.t, tr.u_f, "--", lw=0.6, label=f"agent {tr.agent} PX4 ULog")
        ax.axhline(saturation, color="r", ls="--", lw=0.8, label=f"saturation u_f = {saturation:g}")
        ax.set_ylabel("u_f sent [0..1]")
        ax.set_xlabel("t [s]")
        legend(ax)
        marks(ax)
        save("saturation", fig)

        # 8. battery
        fig, ax = plt.subplots(figsize=(10, 3.8), constrained_layout=True)
        for a in tel:
            ax.plot(a.tel_t, a.battery_v, lw=0.8, label=f"agent {a.index} telemetry")
        for tr in tracks:
            ax.plot(tr.t, tr.voltage, "--", lw=0.6, label=f"agent {tr.agent} PX4 ULog")
        ax.set_ylabel("battery [V]")
        ax.set_xlabel("t [s]")
        legend(ax)
        marks(ax)
        save("battery", fig)

        # 9. f_max vs a_f V + b_f
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True,
                                     gridspec_kw={"width_ratios": [2, 1]})
        for a in tel:
            (ln,) = a1.plot(a.tel_t, a.f_max, lw=0.8, label=f"agent {a.index} f̂_max")
            cfg = run.agents.get(a.index)
            air = np.ones(a.tel_t.size, bool)
            if flights and any(s.in_flight for s in flights):
                air = np.zeros(a.tel_t.size, bool)
                for s in flights:
                    if s.in_flight:
                        air |= s.mask(a.tel_t)
            a2.plot(a.battery_v[air], a.f_max[air], ".", ms=2, color=ln.get_color(), label=f"agent {a.index} in flight")
            if cfg is not None and cfg.a_f is not None:
                a1.plot(a.tel_t, cfg.a_f * a.battery_v + cfg.b_f, "--", lw=0.7, color=ln.get_color(),
                        label=f"agent {a.index} a_f V + b_f ({cfg.a_f:g} V {cfg.b_f:+g})")
                vv = np.linspace(np.nanmin(a.battery_v), np.nanmax(a.battery_v), 2)
                a2.plot(vv, cfg.a_f * vv + cfg.b_f, "-", lw=0.8, color=ln.get_color())
        a1.set_ylabel("f_max [N]")
        a1.set_xlabel("t [s]")
        a2.set_xlabel("battery [V]")
        a2.set_ylabel("f̂_max [N]")
        a2.set_title("in flight; lines: configured a_f V + b_f", fontsize=8)
        legend(a1)
        marks(a1)
        save("f_max", fig)
    return out


def header_lines(rec: Recording, fl: Flight, run: RunInfo) -> list[tuple[str, str]]:
    """(label, value) of the report header."""
    dur = fl.duration
    agents = ", ".join(str(i) for i in fl.agents) or "none"
    out = [("recorded", run.recorded_utc or "unknown (log times are not wall-clock UTC)"),
           ("report generated", datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC")),
           ("recording", f"{rec.path}: {rec.messages} messages on {len(rec.topics)} topics, {dur:.1f} s"),
           ("robot", f"{fl.robot or '?'}, agents {agents}" + (f", {run.robot_config}" if run.robot_config else ""))]
    for i, a in sorted(run.agents.items()):
        gate = f", EKF gate χ²₆({a.chi2_prob:g}) = {_chi2_gate(a.chi2_prob):.1f}" if a.chi2_prob else ""
        cam = f"camera {a.camera_fps:g} fps" if a.camera_fps else "no camera"
        out.append((f"agent {i} config", (f"sysid {a.sysid}, loop {a.rate_hz:g} Hz, {cam}, "
                                          f"f_max = {a.a_f:g} V {a.b_f:+g} N{gate} ({a.source})")))
    g = run.gains
    if g:
        law = g.get("law", "?")
        grp = g.get(law, {})
        parts = [f"{k} " + "/".join(f"{v[x]:g}" for x in ("kp", "kd", "ki") if x in v)
                 for k, v in grp.items() if isinstance(v, dict)]
        unit = "kp/kd/ki" if law == "pid" else "mass/damping/stiffness"
        if law != "pid":
            parts = [f"{k} " + "/".join(f"{v[x]:g}" for x in ("mass", "damping", "stiffness") if x in v)
                     for k, v in grp.items() if isinstance(v, dict)]
        out.append(("gains", f"law {law} ({unit}): " + "; ".join(parts) + f" ({run.gains_source})"))
    for k, v in run.software.items():
        out.append((k, v))
    for name, kv in run.metadata.items():
        out.append((f"MCAP metadata '{name}'", ", ".join(f"{k}={v}" for k, v in list(kv.items())[:12])))
    if run.attachments:
        out.append(("MCAP attachments", ", ".join(run.attachments)))
    return out


def _table_html(t) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in t.header)
    n = len(t.rows)
    rows = "".join(("<tr class='thesis'>" if k >= n - t.thesis_rows else "<tr>")
                   + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for k, r in enumerate(t.rows))
    note = f"<p class='note'>{html.escape(t.note)}</p>" if t.note else ""
    return f"<h2>{html.escape(t.title)}</h2><table><tr>{head}</tr>{rows}</table>{note}"


def write_report(path: str | Path, rec: Recording, fl: Flight, met: Metrics, figs: dict[str, bytes],
                 tracks: list[UlogTrack], merge_errors: list[str], run: RunInfo | None = None,
                 phases: list[Segment] | None = None, phase_source: str = "") -> Path:
    p = Path(path)
    run = run or RunInfo()
    parts = [
        ("<!doctype html><html><head><meta charset='utf-8'><title>FPR flight report</title><style>"
        "body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse;margin-bottom:4px}"
        "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}td:first-child{text-align:left}"
        "tr.thesis td{background:#f3f3fb;color:#335}.warn{background:#fdd;padding:8px;border:1px solid #c00}"
        ".note{color:#555;font-size:90%}table.hdr td{text-align:left;border:none;padding:1px 8px}"
        "</style></head><body>"),
        f"<h1>FPR flight report: {html.escape(fl.robot or '?')}</h1>",
        "<table class='hdr'>" + "".join(f"<tr><td><b>{html.escape(k)}</b></td><td>{html.escape(v)}</td></tr>"
                                        for k, v in header_lines(rec, fl, run)) + "</table>",
    ]
    if rec.damage:
        parts.append(f"<p class='warn'>Recording damaged: {html.escape(rec.damage)}. "
                     "Everything below is computed from the intact part.</p>")
    if phases:
        parts.append("<h2>Phases</h2><p class='note'>" + html.escape(phase_source) + "</p><table><tr><th>phase</th>"
                     "<th>from [s]</th><th>to [s]</th><th>in flight</th></tr>" + "".join(
                         f"<tr><td>{html.escape(s.name)}</td><td>{s.t0:.1f}</td><td>{s.t1:.1f}</td>"
                         f"<td>{'yes' if s.in_flight else 'no'}</td></tr>" for s in phases) + "</table>")
    for tr in tracks:
        parts.append(f"<p>PX4 ULog {html.escape(tr.path)} merged as agent {tr.agent}: {html.escape(tr.quality())}.</p>")
    for e in merge_errors:
        parts.append(f"<p class='warn'>{html.escape(e)}</p>")
    for t in met.tables:
        parts.append(_table_html(t))
    for n in met.notes + run.notes:
        parts.append(f"<p class='note'>{html.escape(n)}</p>")
    miss = missing_channels(fl)
    if miss:
        parts.append("<h2>Not in the recording</h2><ul>" + "".join(f"<li>{html.escape(x)}</li>" for x in miss)
                     + "</ul>")
    for k, (name, png) in enumerate(figs.items(), 1):
        b64 = base64.b64encode(png).decode()
        title = FIGURE_TITLES.get(name, name)
        parts.append(f"<h2>Figure {k}: {html.escape(title)}</h2><img alt='{name}' "
                     f"src='data:image/png;base64,{b64}'>")
    parts.append("</body></html>")
    p.write_text("\n".join(parts), encoding="utf-8")
    return p

