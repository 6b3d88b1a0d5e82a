"""Input sources: the real SDL device path with a virtual joystick, no gamepad,
keyboard fallback, scripted operator, and the 50 Hz loop over zenoh."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
import zenoh

from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.messages import Teleop
from onboard.configfile import ConfigError

from gcs.bus import GcsLink, loopback_config
from gcs.teleop import (
    GamepadMapping, GamepadSource, KeyboardSource, NoGamepadError, ScriptSource, TeleopConfig,
    TeleopLoop, TeleopShaper, load_script,
)

from .peers import free_port
from .virtual_joystick import VirtualJoystick


def test_no_gamepad_is_a_clear_message() -> None:
    from gcs.teleop.sources import init_sdl

    pg = init_sdl()
    pg.event.pump()
    if pg.joystick.get_count():
        pytest.skip("a joystick is connected to this machine")
    with pytest.raises(NoGamepadError, match=r"no gamepad found .*keyboard.*script"):
        GamepadSource()


def test_virtual_sdl_joystick_drives_the_teleop() -> None:
    vj = VirtualJoystick()
    try:
        m = GamepadMapping(joystick_index=vj.index)
        src = GamepadSource(m)
        assert src.device_name
        sh = TeleopShaper(TeleopConfig())
        vj.axis(m.axes["vx"].index, -1.0)       # right stick fully up (inverted) = forward
        vj.axis(m.axes["yaw_rate"].index, 0.5)
        t = 0.0
        for _ in range(300):
            msg = sh.step(src.poll(t), 0.02, t)
            t += 0.02
        assert msg.v_p_mps[0] == pytest.approx(TeleopConfig().vx.max, rel=1e-3)
        assert msg.yaw_rate_rps < 0  # stick right (+) = negative yaw rate (inverted)
        # a button press nudges the leg angle (Y = theta+)
        th0 = sh.value_targets["theta"]
        vj.button(m.nudges["theta+"].buttons[0], True)
        inp = src.poll(t)
        assert inp.nudges == {"theta": 1}
        vj.button(m.nudges["theta+"].buttons[0], False)
        sh.step(inp, 0.02, t)
        assert sh.value_targets["theta"] == pytest.approx(th0 + TeleopConfig().theta.step)
        # chord back+start = kill, alone: never arm or land
        back, start = m.events["kill"].buttons
        evs = []
        for held in ([back], [back, start], [start], []):
            for b in (back, start):
                vj.button(b, b in held)
            evs += src.poll(t).events
        assert evs == ["kill"]
        src.close()
    finally:
        vj.close()


def test_gamepad_nonfinite_axis_is_dropped_and_counted() -> None:
    vj = VirtualJoystick()
    try:
        src = GamepadSource(GamepadMapping(joystick_index=vj.index))
        inp = src.decode([math.nan, 0, 0, 0, 0, 0], set(), 0.0)
        assert not inp.fresh and src.dropped_nonfinite == 1
        src.close()
    finally:
        vj.close()


def test_gamepad_unplugged_mid_flight_stops_the_sticks() -> None:
    vj = VirtualJoystick()
    src = GamepadSource(GamepadMapping(joystick_index=vj.index))
    sh = TeleopShaper(TeleopConfig(input_timeout_s=0.2))
    vj.axis(GamepadMapping().axes["vx"].index, -1.0)
    t = 0.0
    for _ in range(100):
        msg = sh.step(src.poll(t), 0.02, t)
        t += 0.02
    assert msg.v_p_mps[0] > 0.4
    vj.close()  # unplugged
    for _ in range(300):
        msg = sh.step(src.poll(t), 0.02, t)
        t += 0.02
    assert not src.connected and sh.status.stale
    assert msg.v_p_mps[0] == pytest.approx(0.0, abs=1e-3)
    src.close()


def test_gamepad_mapping_beyond_device_is_refused() -> None:
    vj = VirtualJoystick(naxes=2, nbuttons=4)
    try:
        with pytest.raises(NoGamepadError, match="has 2 axes"):
            GamepadSource(GamepadMapping(joystick_index=vj.index))
    finally:
        vj.close()


def test_keyboard_fallback() -> None:
    kb = KeyboardSource()
    assert kb.press("w", 0.0) and kb.press("t", 0.0) and kb.press("ctrl+a", 0.0)
    assert not kb.press("z", 0.0)
    inp = kb.poll(0.1)
    assert inp.axes["vx"] == 1.0 and inp.nudges == {"theta": 1} and inp.events == ["arm"]
    assert kb.poll(0.2).nudges == {}  # a press is consumed once
    assert kb.poll(1.0).axes["vx"] == 0.0  # released after hold_s


SCRIPT = """
- {t: 0.0, event: arm}
- {t: 0.5, axes: {vx: 1.0}}
- {t: 1.5, axes: {vx: 0.0}, set: {theta: 40}}
- {t: 2.0, nudge: {roll: 2}}
- {t: 3.0, event: land}
"""


def test_scripted_operator(tmp_path: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text(SCRIPT)
    src = ScriptSource(load_script(p))
    sh = TeleopShaper(TeleopConfig())
    events, vmax = [], 0.0
    t = 0.0
    while t < 4.0:
        msg = sh.step(src.poll(t), 0.02, t)
        events += sh.status.events
        vmax = max(vmax, msg.v_p_mps[0])
        t += 0.02
    assert events == ["arm", "land"] and src.finished
    assert vmax > 0.3 and abs(msg.v_p_mps[0]) < 1e-3
    assert math.degrees(msg.theta_rad[0]) == pytest.approx(40, abs=0.5)
    assert math.degrees(msg.roll_rad) == pytest.approx(4, abs=0.2)


@pytest.mark.parametrize(
    "text,match",
    [
        ("- {t: 0, axes: {vq: 1}}", r"axes.vq"),
        ("- {t: 0, axes: {vx: 2}}", r"axes.vx' = 2"),
        ("- {t: 1, event: arm}\n- {t: 0, event: land}", r"non-decreasing"),
        ("- {t: 0, event: fly}", r"unknown event"),
        ("- {t: .nan}", r"'steps\[0\].t'"),
    ],
)
def test_bad_script_is_a_clear_error(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_script(p)


def test_loop_publishes_at_50hz_with_stamp_and_seq_over_zenoh() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    gs = zenoh.open(loopback_config(listen=[ep]))
    agent = zenoh.open(loopback_config(connect=[ep]))
    got: list[Teleop] = []
    codec = Codec(Teleop)
    sub = agent.declare_subscriber(keys.teleop("t"), lambda s: got.append(codec.decode(s.payload.to_bytes())))
    link = GcsLink(gs, "t")
    time.sleep(0.3)
    events: list[str] = []
    kb = KeyboardSource()
    loop = TeleopLoop(TeleopShaper(TeleopConfig()), kb, link.publish_teleop, events.append)
    loop.start()
    kb.press("ctrl+l", time.monotonic())
    end = time.monotonic() + 10
    while len(got) < 40 and time.monotonic() < end:
        time.sleep(0.02)
    loop.stop()
    sub.undeclare()
    link.close()
    agent.close()
    gs.close()
    assert len(got) >= 40
    seqs = [m.seq for m in got]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    stamps = [m.stamp_s for m in got]
    # stamps advance by one period per message on average (the schedule, not a timing assertion on delivery)
    assert (stamps[-1] - stamps[0]) / (seqs[-1] - seqs[0]) == pytest.approx(0.02, rel=0.5)
    assert events == ["land"]
