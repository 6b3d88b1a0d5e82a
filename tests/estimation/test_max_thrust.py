"""Max-thrust observer, thesis Appendix C eqs. (C.4)-(C.6), on synthetic hover data."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from onboard.estimation.max_thrust import (
    G, MaxThrustObserver, MaxThrustVelocityObserver, estimate_fmax_acc, estimate_fmax_vel,
    gravity_body_z,
)

A_F, B_F = 8.02, -61.66   # thesis Table C.1, quadrotor 1


def hover_data(seed=0, T=60.0, rate=200.0, m=1.0, acc_noise=0.3, vel_noise=0.01, tilt_deg=3.0):
    """Hover with known f_max(t) = a_f V(t) + b_f: the thrust exactly balances gravity
    on average, with a small vertical oscillation and a tilting attitude."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, T, 1.0 / rate)
    V = 12.4 - 1.0 * t / T
    f_max = A_F * V + B_F
    tilt = np.radians(tilt_deg) * np.sin(0.7 * t)
    c = np.cos(tilt)
    # vertical body velocity oscillation; thrust = m (v̇_bz - g_bz) (C.3 along body z)
    vbz = 0.05 * np.sin(2.0 * t)
    vbz_dot = 0.1 * np.cos(2.0 * t)
    g_bz = -G * c
    thrust = m * (vbz_dot - g_bz)
    u_f = thrust / f_max
    acc_z = thrust / m + rng.normal(0, acc_noise, t.size)
    quat = np.stack([np.cos(tilt / 2), np.sin(tilt / 2), 0 * t, 0 * t], axis=1)
    return dict(t=t, V=V, f_max=f_max, u_f=u_f, acc_z=acc_z, quat=quat,
                v_bz=vbz + rng.normal(0, vel_noise, t.size), g_bz=g_bz, m=m)


def test_gravity_body_z_matches_rotation():
    q = np.array([np.cos(0.2), np.sin(0.2), 0.0, 0.0])   # roll 0.4 rad
    assert gravity_body_z(q) == pytest.approx(-G * np.cos(0.4))
    assert gravity_body_z(np.array([1.0, 0, 0, 0])) == pytest.approx(-G)


@pytest.mark.parametrize("K_I", [0.5, 2.0])
def test_acc_observer_tracks_fmax(K_I):
    d = hover_data()
    f_hat, obs = estimate_fmax_acc(d["t"], d["u_f"], d["acc_z"], d["m"], K_I=K_I)
    settle = d["t"] > 5.0 / K_I
    # first-order lag of a ramp: the estimate trails f_max by slope/K_I
    slope = np.gradient(d["f_max"], d["t"])
    err = f_hat - (d["f_max"] - slope / K_I)
    assert np.sqrt(np.mean(err[settle] ** 2)) < 0.25
    assert obs.accepted == d["t"].size and not obs.dropped


def test_velocity_observer_is_smoother_than_acc():
    d = hover_data(acc_noise=0.5, vel_noise=0.005)
    K_I = 1.0
    fa, _ = estimate_fmax_acc(d["t"], d["u_f"], d["acc_z"], d["m"], K_I=K_I)
    fv, _ = estimate_fmax_vel(d["t"], d["u_f"], d["v_bz"], d["g_bz"], d["m"], K_I=K_I)
    ref = d["f_max"] - np.gradient(d["f_max"], d["t"]) / K_I
    s = d["t"] > 5.0
    rms_a = np.sqrt(np.mean((fa - ref)[s] ** 2))
    rms_v = np.sqrt(np.mean((fv - ref)[s] ** 2))
    assert rms_v < 0.15
    assert rms_v < rms_a


def test_error_dynamics_first_order_C5():
    """A step in f_max decays as exp(-K_I t), eq. (C.5)."""
    K_I, m = 1.5, 1.2
    obs = MaxThrustObserver(K_I=K_I, f_max0=30.0)
    u = 0.4
    t = np.arange(0.0, 3.0, 0.01)
    for tk in t:
        fh = obs.update(float(tk), u, 35.0 * u / m, m)   # true f_max = 35 N
    assert fh - 35.0 == pytest.approx(-5.0 * math.exp(-K_I * t[-1]), rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True, width=32),
                          st.floats(-2, 2), st.floats(allow_nan=True, width=32),
                          st.floats(-5, 5)), min_size=1, max_size=60))
def test_bad_samples_are_dropped_and_estimate_stays_finite(samples):
    obs = MaxThrustObserver(K_I=1.0, f_max0=30.0)
    vobs = MaxThrustVelocityObserver(K_I=1.0, f_max0=30.0)
    for k, (dt, u, a, mass) in enumerate(samples):
        t = k * 0.01 + (dt if math.isfinite(dt) and abs(dt) < 1 else 0.0)
        f1 = obs.update(t, u, a, mass)
        f2 = vobs.update(t, u, a * 0.01, -G, mass)
        assert math.isfinite(f1) and math.isfinite(f2)
    n = len(samples)
    assert obs.accepted + sum(obs.dropped.values()) == n


def test_drop_reasons_are_counted():
    obs = MaxThrustObserver(K_I=1.0)
    assert math.isnan(obs.update(0.0, 0.0, G, 1.0))           # u_f ~ 0
    obs.update(0.1, 0.3, G, 1.0)
    obs.update(0.1, 0.3, G, 1.0)                              # same time
    obs.update(0.2, 0.3, float("nan"), 1.0)
    obs.update(0.3, 0.3, G, -1.0)
    assert obs.dropped == {"u_f_out_of_range": 1, "time_not_increasing": 1, "non_finite": 1,
                           "bad_mass": 1}
    assert obs.estimate == pytest.approx(G / 0.3)


def test_bad_gain_rejected():
    with pytest.raises(ValueError, match="K_I"):
        MaxThrustObserver(K_I=0.0)
    with pytest.raises(ValueError, match="f_max0"):
        MaxThrustVelocityObserver(K_I=1.0, f_max0=float("nan"))
