"""Synthetic hover flights with a known f_max(t) = a_f V(t) + b_f (for tests and demos).

A point-mass quadrotor (independent of the observer's equations: drag, motor
lag, attitude tracking lag, ground contact, sensor noise) flown by the PD hold
of :mod:`.controller`: idle on the ground, take off, hover, land.  The battery
voltage falls linearly with noise; the produced thrust is u_f · f_max(V).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .controller import PDGains, pd_hover_setpoint
from .hoverlog import HoverLog

__all__ = ["SyntheticTruth", "simulate_hover_flight"]

G = 9.81


@dataclass(frozen=True)
class SyntheticTruth:
    a_f: float = 8.02      # thesis Table C.1, quadrotor 1
    b_f: float = -61.66
    mass: float = 1.0
    v_start: float = 12.45
    v_end: float = 11.45


def _quat_to_rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def simulate_hover_flight(truth: SyntheticTruth = SyntheticTruth(), hover_s: float = 120.0,
                          rate_hz: float = 200.0, seed: int = 0, altitude: float = 1.5,
                          acc_noise: float = 0.3, vel_noise: float = 0.01,
                          volt_noise: float = 0.01, f_max_nominal: float | None = None,
                          gains: PDGains = PDGains(), gust: float = 0.05) -> HoverLog:
    """Simulate ground idle (2 s), take-off (3 s), hover (``hover_s``), landing (3 s)."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz
    phases = (2.0, 3.0, hover_s, 3.0, 1.0)
    total = sum(phases)
    n = int(round(total * rate_hz))
    t = np.arange(n) * dt
    m = truth.mass
    f_nom = f_max_nominal or (truth.a_f * truth.v_start + truth.b_f)
    p = np.zeros(3)
    v = np.zeros(3)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    thrust = 0.0
    tau_motor, tau_att, drag = 0.03, 0.05, 0.15
    out_u, out_acc, out_q, out_v, out_V, out_z = (np.empty(n) for _ in range(6))
    out_q, out_v = np.empty((n, 4)), np.empty((n, 3))
    wind = np.zeros(3)
    t1, t2, t3 = phases[0], phases[0] + phases[1], phases[0] + phases[1] + phases[2]
    for k in range(n):
        tk = t[k]
        V = truth.v_start + (truth.v_end - truth.v_start) * min(max((tk - t2) / hover_s, 0.0), 1.0)
        f_max = truth.a_f * V + truth.b_f
        if tk < t1:
            z_ref, active = 0.0, False
        elif tk < t2:
            z_ref, active = altitude * (tk - t1) / phases[1], True
        elif tk < t3:
            z_ref, active = altitude, True
        else:
            z_ref, active = max(altitude * (1 - (tk - t3) / phases[3]), -0.2), tk < t3 + phases[3]
        R = _quat_to_rot(q)
        if active:
            sp = pd_hover_setpoint(p, v, np.array([0.0, 0.0, z_ref]), 0.0, m, f_nom, gains, R[:, 2])
            u, q_des = sp.u_f, sp.quat
        else:
            u, q_des = 0.0, np.array([1.0, 0.0, 0.0, 0.0])
        # attitude tracks the setpoint with a lag, plus small jitter
        q = q + (dt / tau_att) * (q_des * np.sign(q_des @ q) - q) + rng.normal(0, 2e-4, 4)
        q /= np.linalg.norm(q)
        thrust += (dt / tau_motor) * (u * f_max - thrust)
        R = _quat_to_rot(q)
        wind += dt * (-wind / 2.0) + rng.normal(0, gust * np.sqrt(dt), 3)
        f_world = R[:, 2] * thrust - drag * (v - wind) + np.array([0.0, 0.0, -m * G])
        acc = f_world / m
        on_ground = p[2] <= 0.0 and acc[2] <= 0.0
        if on_ground:
            acc = np.zeros(3)
            v = np.zeros(3)
        else:
            v = v + acc * dt
            p = p + v * dt
            if p[2] < 0.0:
                p[2], v[:] = 0.0, 0.0
        spec = R.T @ (acc + np.array([0.0, 0.0, G]))   # accelerometer: specific force, body
        out_u[k] = u
        out_acc[k] = spec[2] + rng.normal(0, acc_noise)
        out_q[k] = q
        out_v[k] = v + rng.normal(0, vel_noise, 3)
        out_V[k] = V + rng.normal(0, volt_noise)
        out_z[k] = p[2] + rng.normal(0, 0.005)
    return HoverLog(t=t, u_f=out_u, acc_z=out_acc, quat=out_q, v_world=out_v, voltage=out_V,
                    z=out_z, mass=m, source=f"<synthetic seed {seed}>")
