"""PNG plots (cf. thesis Figs 4.7, 4.12, 4.14, 4.17) and one self-contained HTML report."""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

from .flight import Flight
from .metrics import Metrics
from .recording import Recording
from .ulog_merge import UlogTrack

__all__ = ["make_figures", "write_report"]


def _plt():
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def make_figures(fl: Flight, tracks: list[UlogTrack]) -> dict[str, bytes]:
    """name -> PNG bytes, only for what the recording contains."""
    plt = _plt()
    out: dict[str, bytes] = {}
    deg = np.degrees

    def save(name, fig):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100)
        plt.close(fig)
        out[name] = buf.getvalue()

    if fl.ref_t.size or fl.truth_t.size or any(a.info_t.size for a in fl.agents.values()):
        fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
        for k, (name, ref, tru) in enumerate((("roll", fl.ref_roll, fl.truth_roll),
                                               ("pitch", fl.ref_pitch, fl.truth_pitch))):
            ax = axs[k]
            if fl.ref_t.size:
                ax.step(fl.ref_t, deg(ref), "k--", where="post", lw=1, label="reference")
            if fl.truth_t.size:
                ax.plot(fl.truth_t, deg(tru), lw=1, label="truth")
            for i, a in fl.agents.items():
                if a.info_t.size:
                    ax.plot(a.info_t, deg(a.platform_rp[:, k]), lw=0.7, alpha=0.8, label=f"agent {i}")
            ax.set_ylabel(f"platform {name} [deg]")
            ax.legend(fontsize=7, loc="upper right")
        ax = axs[2]
        if fl.ref_t.size and fl.ref_theta.size:
            ax.step(fl.ref_t, deg(np.nanmean(fl.ref_theta, axis=1)), "k--", where="post", lw=1, label="reference")
        if fl.truth_t.size and fl.truth_theta.size:
            ax.plot(fl.truth_t, deg(np.nanmean(fl.truth_theta, axis=1)), lw=1, label="truth (mean)")
        for i, a in fl.agents.items():
            if a.info_t.size:
                ax.plot(a.info_t, deg(a.theta), lw=0.7, alpha=0.8, label=f"θ_{i} estimate")
        ax.set_ylabel("leg angle [deg]")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7, loc="upper right")
        save("tracking", fig)

    tel = [a for a in fl.agents.values() if a.tel_t.size]
    if tel:
        fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
        for a in tel:
            axs[0].plot(a.tel_t, a.thrust_norm, lw=0.8, label=f"agent {a.index}")
            axs[1].plot(a.tel_t, a.f_max, lw=0.8, label=f"agent {a.index} f̂_max")
            axs[2].plot(a.tel_t, a.detection_hz, lw=0.8, label=f"agent {a.index}")
        for tr in tracks:
            axs[0].plot(tr.t, tr.u_f, "--", lw=0.6, label=f"agent {tr.agent} PX4 ULog")
        axs[0].set_ylabel("u_f sent [0..1]")
        axs[1].set_ylabel("f̂_max [N]")
        axs[2].set_ylabel("detections [Hz]")
        axs[2].set_xlabel("t [s]")
        for ax in axs:
            ax.legend(fontsize=7, loc="upper right")
        save("agents", fig)
        fig, ax = plt.subplots(figsize=(9, 3.5), constrained_layout=True)
        for a in tel:
            ax.plot(a.tel_t, a.battery_v, lw=0.8, label=f"agent {a.index} telemetry")
        for tr in tracks:
            ax.plot(tr.t, tr.voltage, "--", lw=0.6, label=f"agent {tr.agent} PX4 ULog")
        ax.set_ylabel("battery [V]")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
        save("battery", fig)
    return out


def _table_html(t) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in t.header)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in t.rows)
    note = f"<p class='note'>{html.escape(t.note)}</p>" if t.note else ""
    return f"<h2>{html.escape(t.title)}</h2><table><tr>{head}</tr>{rows}</table>{note}"


def write_report(path: str | Path, rec: Recording, fl: Flight, met: Metrics, figs: dict[str, bytes],
                 tracks: list[UlogTrack], merge_errors: list[str]) -> Path:
    p = Path(path)
    dur = max((s[-1][0] for s in rec.topics.values() if s), default=rec.t0) - rec.t0
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>FPR flight report</title><style>"
        "body{font-family:sans-serif;max-width:1000px;margin:auto}table{border-collapse:collapse}"
        "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}"
        ".warn{background:#fdd;padding:8px;border:1px solid #c00}.note{color:#555;font-size:90%}"
        "</style></head><body>",
        f"<h1>FPR flight report: {html.escape(fl.robot or '?')}</h1>",
        f"<p>{html.escape(rec.path)}: {rec.messages} messages on {len(rec.topics)} topics, "
        f"{dur:.1f} s, agents {', '.join(str(i) for i in fl.agents) or 'none'}.</p>",
    ]
    if rec.damage:
        parts.append(f"<p class='warn'>Recording damaged: {html.escape(rec.damage)}. "
                     "Everything below is computed from the intact part.</p>")
    for tr in tracks:
        parts.append(f"<p>PX4 ULog {html.escape(tr.path)} merged as agent {tr.agent}: clock offset "
                     f"{tr.offset_s:.3f} s (thrust correlation {tr.correlation:.3f}).</p>")
    for e in merge_errors:
        parts.append(f"<p class='warn'>{html.escape(e)}</p>")
    for t in met.tables:
        parts.append(_table_html(t))
    for n in met.notes:
        parts.append(f"<p class='note'>{html.escape(n)}</p>")
    for name, png in figs.items():
        b64 = base64.b64encode(png).decode()
        parts.append(f"<h2>{html.escape(name)}</h2><img alt='{name}' src='data:image/png;base64,{b64}'>")
    parts.append("</body></html>")
    p.write_text("\n".join(parts), encoding="utf-8")
    return p
