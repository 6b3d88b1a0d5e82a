"""The decentralized controller step: consistency, C/NC choice, anti-windup, bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from onboard.control import (
    ControlInput,
    ControlInputError,
    Controller,
    Law,
    Mode,
    make_chi,
)
from onboard.model import FPRModel
from onboard.model.rotations import euler_zyx_to_quat, quat_from_axis_angle
from tests.control.zeta import RawZeta, zeta

from tests.control.conftest import params_for


def random_input(rng, n: int, t: float, *, missing=(), thrust=True) -> ControlInput:
    agents = []
    for j in range(n):
        if j in missing:
            agents.append(None)
            continue
        agents.append(
            zeta(theta=float(rng.uniform(0.6, 1.1)),
                v=rng.normal(scale=0.2, size=3),
                quat=quat_from_axis_angle(rng.normal(size=3), rng.uniform(0, 0.3)),
                thrust=float(rng.uniform(8, 14)) if thrust else None,
            )
        )
    chi = make_chi(rng.normal(scale=0.2, size=3), rng.normal(scale=0.2), *rng.uniform(-0.1, 0.1, 2), rng.uniform(0.7, 1.0, n))
    chi_dot = make_chi(rng.normal(scale=0.1, size=3), rng.normal(scale=0.1), *rng.normal(scale=0.05, size=2), rng.normal(scale=0.05, size=n))
    return ControlInput(
        t=t,
        quat_p=euler_zyx_to_quat(*rng.uniform(-0.15, 0.15, 2), 0.0),
        agents=agents,
        chi_d=chi,
        chi_d_dot=chi_dot,
        yaw_local=float(rng.uniform(-3, 3)),
        battery_v=float(rng.uniform(11.0, 12.4)),
        contact_force=float(rng.uniform(0, 3)),
    )


@pytest.mark.parametrize("n", [3, 4])
@pytest.mark.parametrize("law", [Law.PID, Law.IMPEDANCE])
def test_every_agent_computes_the_same_full_thrust_vector(rng, gains, n: int, law: Law) -> None:
    params = params_for(n)
    ctrls = [Controller(params, gains, i) for i in range(n)]
    for k in range(30):
        inp = random_input(rng, n, 0.02 * k)
        inp = ControlInput(**{**_fields(inp), "law": law})
        outs = [c.step(inp) for c in ctrls]
        for o in outs[1:]:
            np.testing.assert_allclose(o.f, outs[0].f, rtol=0, atol=1e-9)
            np.testing.assert_allclose(o.tau_e_hat, outs[0].tau_e_hat, atol=1e-9)
        for i, o in enumerate(outs):
            assert o.mode is Mode.C and o.agent == i
            np.testing.assert_allclose(o.f_own, o.f[3 * i : 3 * i + 3])
        # Jᵀ f = τ before saturation (3.32)
        J = FPRModel(params).jacobian(outs[0].q)
        np.testing.assert_allclose(J.T @ outs[0].f_raw, outs[0].tau, atol=1e-8)


def _fields(inp: ControlInput) -> dict:
    return {f: getattr(inp, f) for f in inp.__slots__}


def test_nc_uses_desired_peer_values_through_the_ikm(rng, params3, gains) -> None:
    c = Controller(params3, gains, 1)
    inp = random_input(rng, 3, 0.0, missing=(0, 2))
    out = c.step(inp)
    assert out.mode is Mode.NC and out.fallback
    own = inp.agents[1]
    ref_theta = out.q_d[7:]
    np.testing.assert_allclose(out.q[[7, 9]], ref_theta[[0, 2]])  # θ_jᵈ for peers
    assert out.q[8] == own.theta_rad
    v = FPRModel(params3).inverse_kinematics(out.q, out.nu).reshape(3, 3)
    np.testing.assert_allclose(v[1], own.v_fp_mps, atol=1e-12)  # own measured velocity
    vd = FPRModel(params3).inverse_kinematics(out.q, out.nu_d).reshape(3, 3)
    np.testing.assert_allclose(v[[0, 2]], vd[[0, 2]], atol=1e-12)  # peers: J νᵈ (4.32)


def test_fall_back_to_nc_and_come_back(rng, params3, gains) -> None:
    c = Controller(params3, gains, 0)
    modes = []
    for k in range(9):
        missing = (2,) if 3 <= k < 6 else ()
        out = c.step(random_input(rng, 3, 0.02 * k, missing=missing))
        modes.append((out.mode, out.fallback))
    assert modes[:3] == [(Mode.C, False)] * 3
    assert modes[3:6] == [(Mode.NC, True)] * 3
    assert modes[6:] == [(Mode.C, False)] * 3
    forced = c.step(ControlInput(**{**_fields(random_input(rng, 3, 1.0)), "mode": Mode.NC}))
    assert forced.mode is Mode.NC and not forced.fallback
    as_text = c.step(ControlInput(**{**_fields(random_input(rng, 3, 1.1)), "mode": "NC", "law": "impedance"}))
    assert as_text.mode is Mode.NC and as_text.law is Law.IMPEDANCE


def test_anti_windup_bounds_the_integral(params3, gains) -> None:
    """A constant, unreachable leg error: ∫ε stops at the configured bound."""
    c = Controller(params3, gains, 0)
    theta = np.radians([40, 40, 40])
    agents = [zeta(theta=float(t), v=np.zeros(3), quat=np.array([1.0, 0, 0, 0]), thrust=11.0) for t in theta]
    chi = make_chi([0, 0, 0], 0, math.radians(10), 0, np.radians([60, 60, 60]))
    for k in range(3000):
        out = c.step(ControlInput(t=0.01 * k, quat_p=np.array([1.0, 0, 0, 0]), agents=agents, chi_d=chi, chi_d_dot=np.zeros(9)))
    lim_legs, lim_o = gains.pid.legs.integral_limit, gains.pid.orientation_xy.integral_limit
    np.testing.assert_allclose(np.abs(c.pid.integral[6:]), lim_legs)
    assert abs(c.pid.integral[4]) == pytest.approx(lim_o)
    np.testing.assert_array_equal(c.pid.integral[[0, 1, 2, 5]], 0.0)  # unknown position/yaw
    assert np.all(np.isfinite(out.f))


def test_integral_freezes_while_saturated(params3, gains) -> None:
    tight = dataclasses.replace(params3, thrust_max=5.0)  # far below hover thrust
    c = Controller(tight, gains, 0)
    agents = [zeta(theta=0.7, v=np.zeros(3), quat=np.array([1.0, 0, 0, 0]), thrust=5.0) for _ in range(3)]
    chi = make_chi([0, 0, 0], 0, 0, 0, [0.9, 0.9, 0.9])
    for k in range(50):
        out = c.step(ControlInput(t=0.01 * k, quat_p=np.array([1.0, 0, 0, 0]), agents=agents, chi_d=chi, chi_d_dot=np.zeros(9)))
        assert out.saturated_any and out.thrust <= 5.0 + 1e-12
    # only the very first increment (before any saturation was seen) is integrated
    np.testing.assert_allclose(c.pid.integral[6:], 0.0, atol=0.2 * 0.01 + 1e-12)


def test_battery_voltage_sets_u_f(params3, gains, rng) -> None:
    c = Controller(params3, gains, 2)
    out = c.step(random_input(rng, 3, 0.0))
    assert c.battery.a_f == 8.15 and c.battery.b_f == -62.28
    assert out.u_f == pytest.approx(out.thrust / out.f_max)
    inp = random_input(rng, 3, 0.1)
    low = c.step(ControlInput(**{**_fields(inp), "battery_v": 3.0}))
    assert low.battery_clamped and low.f_max == gains.setpoints.f_max_min
    none = c.step(ControlInput(**{**_fields(inp), "t": 0.2, "battery_v": None}))
    assert none.f_max == params3.thrust_max and not none.battery_clamped
    mid = c.step(ControlInput(**{**_fields(inp), "t": 0.3, "battery_v": 11.6}))
    assert mid.f_max == pytest.approx(8.15 * 11.6 - 62.28)  # (C.2), Table C.1 quadrotor 3


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"chi_d": np.full(9, np.nan)}, "chi_d"),
        ({"chi_d": np.zeros(8)}, "chi_d must have 9"),
        ({"quat_p": np.array([2.0, 0, 0, 0])}, "quat_p"),
        ({"t": float("nan")}, "t must be finite"),
        ({"battery_v": float("inf")}, "battery_v"),
        ({"agents": [None, None, None]}, "own"),
        ({"agents": []}, "all n = 3"),
        ({"wrench_d": np.zeros(3)}, "wrench_d"),
        ({"mode": "central"}, "mode must be one of"),
        ({"law": "lqr"}, "law must be one of"),
    ],
)
def test_bad_input_is_one_clear_error(rng, params3, gains, change, words) -> None:
    c = Controller(params3, gains, 0)
    inp = ControlInput(**{**_fields(random_input(rng, 3, 0.0)), **change})
    with pytest.raises(ControlInputError) as exc:
        c.step(inp)
    assert words in str(exc.value) and "\n" not in str(exc.value)
    # the controller still works afterwards
    assert np.isfinite(c.step(random_input(rng, 3, 0.01)).u_f)


def test_bad_peer_values_are_rejected(rng, params3, gains) -> None:
    c = Controller(params3, gains, 0)
    inp = random_input(rng, 3, 0.0)
    agents = list(inp.agents)
    agents[2] = RawZeta(float("nan"), np.zeros(3))
    with pytest.raises(ControlInputError, match=r"agents\[2\]\.theta_rad"):
        c.step(ControlInput(**{**_fields(inp), "agents": agents}))


def test_time_not_advancing_is_counted_and_harmless(rng, params3, gains) -> None:
    c = Controller(params3, gains, 0)
    c.step(random_input(rng, 3, 1.0))
    before = c.observer.estimate.copy()
    out = c.step(random_input(rng, 3, 0.5))
    assert c.time_not_advancing == 1 and np.all(np.isfinite(out.f))
    np.testing.assert_array_equal(c.observer.estimate, before)
    c.step(random_input(rng, 3, 5.0))
    assert c.dt_clamped == 1


def test_bad_index_is_refused(params3, gains) -> None:
    with pytest.raises(ValueError, match="index 3"):
        Controller(params3, gains, 3)


def test_singular_measured_configuration_gives_finite_flagged_output(params3, gains) -> None:
    """All legs measured at θ = 0 (J exactly singular): finite output, flagged."""
    c = Controller(params3, gains, 0)
    agents = [zeta(theta=0.0, v=np.array([0.1, 0.0, 0.0]), quat=np.array([1.0, 0, 0, 0]), thrust=11.0) for _ in range(3)]
    chi = make_chi([0, 0, 0], 0, 0, 0, [0.9, 0.9, 0.9])
    for k in range(3):
        out = c.step(ControlInput(t=0.01 * k, quat_p=np.array([1.0, 0, 0, 0]), agents=agents, chi_d=chi, chi_d_dot=np.zeros(9)))
        assert out.singular
        assert np.all(np.isfinite(out.f)) and np.isfinite(out.u_f) and abs(np.linalg.norm(out.quat) - 1) < 1e-12
