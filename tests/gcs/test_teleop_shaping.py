"""Teleop shaping with synthetic axis input: dead zone, expo, rate limit,
low-pass with derivative (thesis 4.3.1), value clamps, NaN, envelope."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.configfile import ConfigError, convert
from onboard.model.rotations import quat_to_rot, rot_x, rot_y

from gcs.envelope import Envelope, platform_quat
from gcs.teleop import (
    LowPassDerivative, OperatorInput, RateLimiter, TeleopConfig, TeleopShaper, dead_zone, expo,
)
from gcs.teleop.inputs import ChordDecoder

DT = 0.02


@settings(max_examples=50, deadline=None)
@given(x=st.floats(-1, 1), w=st.floats(0, 0.5))
def test_dead_zone_properties(x: float, w: float) -> None:
    y = float(dead_zone(x, w))
    assert -1.0 <= y <= 1.0
    if abs(x) <= w:
        assert y == 0.0
    else:
        assert math.copysign(1, y) == math.copysign(1, x)
    assert float(dead_zone(1.0, w)) == pytest.approx(1.0)
    # continuous at the edge: just past the dead zone gives a small output
    assert abs(float(dead_zone(w + 1e-6, w))) < 1e-4


@settings(max_examples=50, deadline=None)
@given(x=st.floats(-1, 1), e=st.floats(0, 1))
def test_expo_keeps_range_sign_and_monotonic(x: float, e: float) -> None:
    y = float(expo(x, e))
    assert abs(y) <= 1.0 + 1e-12 and (y == 0 or math.copysign(1, y) == math.copysign(1, x))
    assert float(expo(min(x + 0.01, 1.0), e)) >= y - 1e-12
    assert abs(y) <= abs(x) + 1e-12  # softer near centre


def test_rate_limiter_bounds_each_step() -> None:
    r = RateLimiter([1.0], [0.0])
    ys = [float(r.step([10.0], DT)[0]) for _ in range(100)]
    assert max(np.diff([0.0, *ys])) <= 1.0 * DT + 1e-12
    assert ys[-1] == pytest.approx(2.0)


def test_lowpass_derivative_is_the_derivative_and_no_overshoot() -> None:
    f = LowPassDerivative([2.0], damping=1.0)
    ys, yds = [], []
    for _ in range(300):
        y, yd = f.step([1.0], 0.005)
        ys.append(y[0])
        yds.append(yd[0])
    ys, yds = np.array(ys), np.array(yds)
    assert ys[-1] == pytest.approx(1.0, abs=1e-4)
    assert ys.max() <= 1.0 + 1e-9  # critically damped: no overshoot on a step
    num = np.gradient(ys, 0.005)
    assert np.max(np.abs(num[5:-5] - yds[5:-5])) < 0.02 * np.max(yds)
    assert yds[0] < 1.0  # derivative continuous, no jump to infinity at the step


def test_lowpass_tracks_sine_and_its_derivative() -> None:
    """At the default 2 Hz cutoff and 50 Hz: a 0.2 Hz sine is followed with the
    filter's group delay 2ζ/ω, and ẏ is the sine's derivative (within the
    sampling ripple of the zero-order hold)."""
    f = LowPassDerivative([2.0])
    t = np.arange(0, 6, DT)
    w = 2 * np.pi * 0.2
    out = np.array([np.concatenate(f.step([np.sin(w * ti)], DT)) for ti in t])
    tail = slice(len(t) // 4, None)
    lag = 2 * 1.0 / (2 * np.pi * 2.0) - DT / 2  # each output is the state one step after its input
    assert np.max(np.abs(out[tail, 0] - np.sin(w * (t[tail] - lag)))) < 0.015
    assert np.max(np.abs(out[tail, 1] - w * np.cos(w * (t[tail] - lag)))) < 0.03 * w
    num = np.gradient(out[:, 0], DT)
    assert np.max(np.abs(num[tail][1:-1] - out[tail, 1][1:-1])) < 0.01 * w


def test_lowpass_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match="cutoff_hz"):
        LowPassDerivative([0.0])
    with pytest.raises(ValueError, match="dt"):
        LowPassDerivative([1.0]).step([0.0], 0.0)


def _run(shaper: TeleopShaper, inp: OperatorInput, steps: int):
    msg = None
    for k in range(steps):
        msg = shaper.step(inp if k == 0 else OperatorInput(axes=inp.axes, fresh=inp.fresh), DT, stamp_s=k * DT)
    return msg


def test_full_stick_gives_max_velocity_filtered_with_derivative() -> None:
    cfg = TeleopConfig()
    sh = TeleopShaper(cfg)
    msgs = [sh.step(OperatorInput(axes={"vx": 1.0, "yaw_rate": -1.0}), DT, k * DT) for k in range(400)]
    m = msgs[-1]
    assert m.v_p_mps[0] == pytest.approx(cfg.vx.max, rel=1e-3)
    assert m.yaw_rate_rps == pytest.approx(-cfg.yaw_rate.max, rel=1e-3)
    vx = np.array([x.v_p_mps[0] for x in msgs])
    ax = np.array([x.a_p_mps2[0] for x in msgs])
    assert np.max(np.diff(vx)) / DT <= cfg.vx.rate_limit + 1e-6  # rate limit holds after the filter
    assert np.max(np.abs(np.gradient(vx, DT)[3:-3] - ax[3:-3])) < 0.1 * cfg.vx.rate_limit
    assert [x.seq for x in msgs] == list(range(400))
    assert msgs[10].stamp_s == pytest.approx(10 * DT)


def test_stick_inside_dead_zone_commands_nothing() -> None:
    sh = TeleopShaper(TeleopConfig())
    m = _run(sh, OperatorInput(axes={"vx": 0.04, "vy": -0.03}), 50)
    assert m.v_p_mps == (0.0, 0.0, 0.0)


def test_value_setpoints_nudged_clamped_and_identical_legs() -> None:
    cfg = TeleopConfig()
    sh = TeleopShaper(cfg)
    m = _run(sh, OperatorInput(nudges={"theta": -100, "roll": 3}), 800)
    assert m.theta_rad == pytest.approx([math.radians(cfg.theta.min)] * cfg.n_legs, abs=1e-4)
    assert m.roll_rad == pytest.approx(math.radians(3 * cfg.roll.step), abs=1e-4)
    assert len(set(m.theta_rad)) == 1 and len(m.theta_rate_rps) == cfg.n_legs
    m = _run(sh, OperatorInput(values={"pitch": 99.0, "force": 4.0}), 800)
    assert m.pitch_rad == pytest.approx(math.radians(cfg.pitch.max), abs=1e-4)
    assert m.wrench_d[2] == pytest.approx(4.0, abs=1e-3)
    m = _run(sh, OperatorInput(events=["reset_values"]), 800)
    assert m.roll_rad == pytest.approx(0.0, abs=1e-4)
    assert m.theta_rad[0] == pytest.approx(math.radians(cfg.theta.initial), abs=1e-4)


def test_nan_input_is_dropped_and_counted() -> None:
    sh = TeleopShaper(TeleopConfig())
    _run(sh, OperatorInput(axes={"vx": 1.0}), 200)
    before = sh.step(OperatorInput(axes={"vx": 1.0}), DT, 0.0).v_p_mps[0]
    m = sh.step(OperatorInput(axes={"vx": math.nan}), DT, 0.0)
    m2 = sh.step(OperatorInput(values={"theta": math.inf}), DT, 0.0)
    assert sh.status.dropped_nonfinite == 2
    assert all(math.isfinite(x) for x in (*m.v_p_mps, *m2.theta_rad))
    assert m.v_p_mps[0] == pytest.approx(before, abs=1e-3)  # last good stick held


def test_stale_input_stops_rate_axes() -> None:
    sh = TeleopShaper(TeleopConfig(input_timeout_s=0.2))
    _run(sh, OperatorInput(axes={"vx": 1.0}), 200)
    m = _run(sh, OperatorInput(fresh=False), 300)
    assert sh.status.stale and m.v_p_mps[0] == pytest.approx(0.0, abs=1e-4)


def test_toggles() -> None:
    sh = TeleopShaper(TeleopConfig())
    m = sh.step(OperatorInput(events=["toggle_controller", "toggle_comm"]), DT, 0.0)
    assert m.controller == "impedance" and m.comm_mode == "C"
    assert sh.status.events == ["toggle_controller", "toggle_comm"]


def test_teleop_config_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match=r"'vx.dead_zone' = 1.5"):
        convert({"vx": {"max": 1.0, "dead_zone": 1.5}}, TeleopConfig, "gcs.yaml")
    with pytest.raises(ConfigError, match=r"'theta.initial'"):
        convert({"theta": {"initial": 90, "min": 20, "max": 80}}, TeleopConfig, "gcs.yaml")


# --- envelope protection -------------------------------------------------------------

def stand_in_margin(roll: float, pitch: float, theta: np.ndarray) -> float:
    """STAND-IN margin for tests (not the wrench capability): positive inside a
    box of leg angle / tilt, reaching zero at θ = 25° or |tilt| = 25°."""
    return float(min(np.min(theta) - math.radians(25), math.radians(25) - math.hypot(roll, pitch)))


def test_platform_quat_matches_ry_rx() -> None:
    r, p = 0.3, -0.2
    assert np.allclose(quat_to_rot(platform_quat(r, p)), rot_y(p) @ rot_x(r))


def test_envelope_clamps_sweep_margin_never_below_threshold() -> None:
    """The commanded leg-angle sweep that drives the margin to zero is stopped at the threshold."""
    thr = math.radians(5)
    env = Envelope(stand_in_margin, threshold=thr)
    sh = TeleopShaper(TeleopConfig(), envelope=env)
    margins, thetas, limited = [], [], []
    for k in range(1500):
        inp = OperatorInput(nudges={"theta": -1} if k % 10 == 0 else {})  # operator keeps pressing "wider"
        m = sh.step(inp, DT, k * DT)
        margins.append(stand_in_margin(m.roll_rad, m.pitch_rad, np.array(m.theta_rad)))
        thetas.append(m.theta_rad[0])
        limited.append(sh.status.limited)
    assert min(margins) >= thr - 1e-3
    assert math.degrees(thetas[-1]) == pytest.approx(30.0, abs=0.2)  # stopped at margin = threshold
    assert any(limited) and sh.status.margin >= thr
    # without the envelope, the same sweep reaches zero margin
    sh2 = TeleopShaper(TeleopConfig())
    low = min(stand_in_margin(0, 0, np.array(sh2.step(OperatorInput(nudges={"theta": -1} if k % 10 == 0 else {}), DT, 0).theta_rad))
              for k in range(1500))
    assert low < 0


def test_envelope_bisection_and_outside_start() -> None:
    env = Envelope(lambda r, p, th: 1.0 - abs(r), threshold=0.5)
    res = env.clamp(np.array([0.0, 0.0, 1.0]), np.array([2.0, 0.0, 1.0]))
    assert res.limited and res.roll_rad == pytest.approx(0.5, abs=1e-3) and res.margin >= 0.5
    res = env.clamp(np.array([0.8, 0, 1.0]), np.array([0.7, 0, 1.0]))  # outside, improving: allowed
    assert not res.limited and res.roll_rad == pytest.approx(0.7)
    res = env.clamp(np.array([0.8, 0, 1.0]), np.array([0.9, 0, 1.0]))  # outside, worse: held
    assert res.limited and res.roll_rad == pytest.approx(0.8)
    nan_env = Envelope(lambda r, p, th: math.nan, threshold=0.0)
    assert nan_env.clamp(np.zeros(3), np.ones(3)).limited


def test_chord_decoder_kill_never_sends_arm_or_land() -> None:
    d = ChordDecoder({"arm": [7], "land": [6], "kill": [6, 7], "offboard": [7, 5]})
    seq = [[7], [6, 7], [6], [], [7], [], [6], [], [7], [7, 5], [7], []]
    assert [d.update(s) for s in seq] == [[], ["kill"], [], [], [], ["arm"], [], ["land"], [], ["offboard"], [], []]


def test_envelope_with_real_capacity_margin_stops_leg_sweep() -> None:
    """The paper-5.1 situation with the real ζ (onboard.wrench): sweeping the
    legs wide drives ζ towards 0; with the envelope the command stops at the threshold."""
    from pathlib import Path

    from onboard.model import load_robot

    from gcs.envelope import wrench_margin_fn
    from gcs.teleop import ValueAxis

    params = load_robot(Path(__file__).resolve().parents[2] / "config" / "robot.yaml")
    fn = wrench_margin_fn(params)
    thr = 2.0
    cfg = TeleopConfig(theta=ValueAxis(initial=40.0, min=2.0, max=85.0, step=5.0, rate_limit=20.0))
    sh = TeleopShaper(cfg, envelope=Envelope(fn, threshold=thr))
    sweep = [OperatorInput(nudges={"theta": -1} if k % 5 == 0 else {}) for k in range(200)]
    margins = []
    for k, inp in enumerate(sweep):
        m = sh.step(inp, DT, k * DT)
        if k % 10 == 0:
            margins.append(fn(m.roll_rad, m.pitch_rad, np.array(m.theta_rad)))
    assert fn(0, 0, np.radians([5.0] * 3)) < thr  # the sweep's end would be below threshold
    assert min(margins) >= thr - 0.05
    assert math.degrees(m.theta_rad[0]) > 5.0
