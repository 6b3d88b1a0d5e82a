"""Envelope protection in flight (issue 8 item 2, paper sec. 5.1).

The paper's simulations crashed when the capacity margin ζ reached zero as
the legs were swept wide (paper 5.1, Figs 11–12). Here the same thing is
flown in lockstep SITL (MuJoCo plant, built-in PX4-like autopilots) by the
shipped agents (their core with the decentralized C-controller of
``onboard/control``, deployed config/gains.yaml) and the real ground-station
shaping: a scripted operator
holds the "θ−" button, :class:`gcs.teleop.TeleopShaper` turns it into χᵈ, χ̇ᵈ
(4.25) at 50 Hz on the simulator clock, and the agents fly that reference.

Sensing: ground truth with the 4.4.1 noise (2 cm / 2° on the relative pose,
cameras off), as in the other decentralized scenarios.

* Without the envelope the legs go down to the controller's own reference
  limit θ_min = 15° (ζ = 3.4 N statically) and the robot loses control:
  attitude and leg-angle errors of tens of degrees, legs folding through the
  platform, thrusts saturated.
* With :class:`gcs.envelope.Envelope` on the real margin
  (:func:`gcs.envelope.wrench_margin_fn`, ζ of ``onboard.wrench``) and
  ``THRESHOLD`` the same operator input is clamped where ζ = THRESHOLD
  (θ ≈ 20° flat, ≈ 26° inclined: the limit depends on the orientation, which
  no fixed θ_min captures) and the robot holds attitude, legs and altitude.

Both of the paper's orientation cases are flown: flat, and inclined
(φ = 10°, ϑ = 25°, paper sec. 4), tilted by the operator before the sweep.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from gcs.envelope import wrench_margin_fn
from gcs.teleop import Script, TeleopConfig, ValueAxis
from gcs.teleop.script import ScriptStep
from onboard.model import FPRModel, load_robot
from sitl.config import load_sitl_config
from sitl.scenarios.runner import Criteria, Scenario, TeleopScript, fly_scenario

ROOT = Path(__file__).resolve().parents[2]

#: ζ threshold [N], measured in this SITL (4.4.1 noise, C-controller, flat
#: platform, legs swept wide at 4°/s and held): the robot lost control with
#: the legs held where ζ = 3.4 N (θ = 15°, the controller's own θ_min) and
#: ζ = 4.0 N (θ = 16.2°); at ζ = 5 N (θ = 18.2°) it held but one leg dipped
#: to 4°; at 6 N (θ = 20°) errors stay at the Table 4.2 level. 6 N is 1.5× the
#: largest margin seen to fail, ≈ 17 % of the weight m_tot g = 34.3 N.
THRESHOLD = 6.0
RATE_HZ = 50.0
SWEEP_START_S = 4.0  #: after the climb (3 s) has settled
DURATION_S = 22.0
TILT_S = 4.0  #: time given to the tilt before the leg sweep (inclined case)
#: the agents' own envelope (AgentConfig.teleop_limits, issue 17) as wide as the
#: operator's here, so that only the ground station's envelope protects
WIDE_AGENTS = {"teleop_limits": {"roll_deg": 30.0, "pitch_deg": 30.0, "theta_min_deg": 5.0, "theta_max_deg": 85.0}}


@contextlib.contextmanager
def wide_agents():
    """The scenario runner's agents with :data:`WIDE_AGENTS`."""
    import sitl.scenarios.runner as runner

    real = runner.lockstep_agents

    def wide(*a, agent_overrides=None, **kw):
        return real(*a, agent_overrides={**WIDE_AGENTS, **(agent_overrides or {})}, **kw)

    with mock.patch.object(runner, "lockstep_agents", wide):
        yield


def operator_script(incline_deg: tuple[float, float] = (0.0, 0.0)) -> Script:
    """Optionally tilt the platform to (roll, pitch) first (paper's inclined case),
    then hold θ− (1° per press, auto-repeat every 0.25 s: 4°/s) from 45° towards 5°."""
    t1 = SWEEP_START_S
    steps = []
    if incline_deg != (0.0, 0.0):
        steps.append(ScriptStep(t=t1, set={"roll": incline_deg[0], "pitch": incline_deg[1]}))
        t1 += TILT_S
    steps += [ScriptStep(t=t1 + 0.25 * k, nudge={"theta": -1}) for k in range(40)]
    return Script(steps=[*steps, ScriptStep(t=DURATION_S + (t1 - SWEEP_START_S), end=True)])


@dataclass
class Flight:
    t: np.ndarray  #: controller steps [s]
    rows: np.ndarray  #: [x, y, z, roll, pitch, yaw, θ...] (deg, m), ground truth
    targets: np.ndarray  #: [roll_d, pitch_d, θ_d...] (deg) as flown
    saturated: np.ndarray  #: agents with saturated thrust, per step
    margin_cmd: np.ndarray  #: ζ at the commanded χᵈ (what the envelope guards)
    limited_steps: int  #: shaper steps the envelope cut back
    theta_cmd_min: float  #: smallest commanded θ [deg]
    z0: float  #: platform height when the sweep starts [m]

    def after(self, t0: float) -> np.ndarray:
        return self.t >= t0

    def errors(self) -> dict[str, np.ndarray]:
        n = self.rows.shape[1] - 6
        return {
            "roll": np.abs(self.rows[:, 3] - self.targets[:, 0]),
            "pitch": np.abs(self.rows[:, 4] - self.targets[:, 1]),
            "theta": np.max(np.abs(self.rows[:, 6:] - self.targets[:, 2 : 2 + n]), axis=1),
        }


def fly_sweep(envelope_on: bool, incline_deg: tuple[float, float] = (0.0, 0.0), seed: int = 11) -> Flight:
    """The shipped agents fly the operator's sweep through the ground station's shaping."""
    model = FPRModel(load_robot(ROOT / "config" / "robot.yaml"))
    cfg = load_sitl_config(ROOT / "config" / "sitl.yaml")
    # the operator may ask for any leg angle in (0, 90)°: only the envelope protects
    wide = ValueAxis(initial=0.0, min=-30.0, max=30.0, step=2.0, rate_limit=10.0, cutoff_hz=1.0)
    tcfg = TeleopConfig(rate_hz=RATE_HZ, n_legs=model.n, roll=wide, pitch=wide,
                        theta=ValueAxis(initial=45.0, min=5.0, max=85.0, step=1.0, rate_limit=10.0, cutoff_hz=1.0))
    duration = DURATION_S + (TILT_S if incline_deg != (0.0, 0.0) else 0.0)
    sc = Scenario(
        name="envelope-sweep", controller="C", duration_s=duration, theta_deg=45.0, climb_m=0.75, climb_time_s=3.0,
        seed=seed, gains=str(ROOT / "config" / "gains.yaml"),
        ground_station=TeleopScript(script=operator_script(incline_deg).steps, teleop=tcfg,
                                    envelope_threshold_n=THRESHOLD if envelope_on else None),
        criteria=Criteria(after_s=1.0),
    )
    with wide_agents():
        res = fly_scenario(sc, model, cfg)[0]
    assert res.armed_ok, res.operator_failure
    margin = wrench_margin_fn(model.params)
    t = np.asarray(res.times_s)
    rows = np.asarray(res.rows)
    tg = np.asarray(res.targets)
    m_cmd = np.array([margin(math.radians(d[0]), math.radians(d[1]), np.radians(d[2:])) for d in tg])
    return Flight(
        t=t, rows=rows, targets=tg, saturated=np.asarray(res.saturated), margin_cmd=m_cmd,
        limited_steps=res.envelope_limited_steps, theta_cmd_min=float(tg[:, 2:].min()),
        z0=float(rows[np.searchsorted(t, SWEEP_START_S), 2]),
    )


CASES = {"flat": (0.0, 0.0), "inclined": (10.0, 25.0)}


@pytest.fixture(scope="module")
def flights() -> dict[tuple[str, bool], Flight]:
    return {(c, on): fly_sweep(on, inc) for c, inc in CASES.items() for on in (False, True)}


@pytest.mark.parametrize("case", CASES)
def test_without_envelope_the_sweep_loses_control(flights, case) -> None:
    f = flights[case, False]
    assert f.limited_steps == 0
    # the operator's request goes where ζ < 0 (the paper-5.1 situation); the
    # controller clips the legs at its θ_min = 15°, where ζ is still ~3 N
    assert f.margin_cmd.min() < 0.0
    late = f.after(SWEEP_START_S)
    roll_err = np.abs(f.rows[:, 3] - f.targets[:, 0])
    pitch_err = np.abs(f.rows[:, 4] - f.targets[:, 1])
    lost = late & ((roll_err > 30.0) | (pitch_err > 30.0))
    assert lost.any(), "expected a loss of control"
    # a leg folds through the platform plane or beyond the vertical: no longer a flying FPR
    th = f.rows[late, 6:]
    assert np.any((th < 0.0) | (th > 90.0))
    t_lost = f.t[np.argmax(lost)]
    assert f.saturated[f.t >= t_lost].astype(bool).mean() > 0.2  # thrusts saturated much of the time
    assert np.abs(f.rows[late, 2] - f.z0).max() > 0.5  # altitude not held


@pytest.mark.parametrize("case", CASES)
def test_with_envelope_the_same_sweep_is_clamped_and_flies(flights, case) -> None:
    f = flights[case, True]
    assert f.limited_steps > 0  # the operator kept pushing θ− into the envelope
    assert f.margin_cmd.min() >= THRESHOLD - 0.05  # ζ at the commanded χᵈ, at every control step
    assert f.theta_cmd_min > 16.0  # stopped above the controller's own limit (15°)
    assert np.all(np.isfinite(f.rows))
    late = f.after(SWEEP_START_S)
    e = f.errors()
    assert e["roll"][late].max() < 12.0 and e["pitch"][late].max() < 12.0
    assert e["theta"][late].max() < 12.0
    assert float(np.sqrt(np.mean(e["theta"][late] ** 2))) < 5.0
    th = f.rows[late, 6:]
    assert th.min() > 8.0 and th.max() < 60.0
    assert np.abs(f.rows[late, 2] - f.z0).max() < 0.3  # altitude held
    assert f.saturated[late].astype(bool).mean() < 0.05  # at most brief saturation


def test_envelope_limit_depends_on_orientation(flights) -> None:
    """Tilted, the same ζ threshold stops the legs earlier (paper Fig. 9: the
    admissible range shrinks when inclined) — a fixed θ_min cannot do this."""
    assert flights["inclined", True].theta_cmd_min > flights["flat", True].theta_cmd_min + 3.0


def test_scenario_file_passes_only_with_the_envelope(monkeypatch) -> None:
    """config/scenarios/envelope-sweep-C.yaml through the scenario runner: the
    operator asks for θ = 5°; with its envelope the criteria pass, without it
    (same file, ``envelope_threshold_n: null``) margin and saturation fail."""
    import msgspec

    from onboard.model import FPRModel
    from sitl.scenarios.runner import load_scenario, run_scenario

    monkeypatch.chdir(ROOT)
    sc = load_scenario(ROOT / "config" / "scenarios" / "envelope-sweep-C.yaml")
    assert sc.ground_station is not None and sc.ground_station.envelope_threshold_n == THRESHOLD
    off = msgspec.structs.replace(sc, ground_station=msgspec.structs.replace(sc.ground_station,
                                                                             envelope_threshold_n=None))
    model = FPRModel(load_robot(ROOT / "config" / "robot.yaml"))
    cfg = load_sitl_config(ROOT / "config" / "sitl.yaml")
    with wide_agents():
        r_on, r_off = run_scenario(sc, model, cfg), run_scenario(off, model, cfg)
    assert r_on.passed, [(c.name, c.value, c.limit) for c in r_on.criteria]
    assert not r_off.passed
    failed = {c.name for c in r_off.criteria if not c.passed}
    assert {"margin at the command [N] at least", "saturated fraction at most", "height min [m] at least"} <= failed


if __name__ == "__main__":  # print the figures for docs / the report
    for c, inc in CASES.items():
        for on in (False, True):
            f = fly_sweep(on, inc)
            e = f.errors()
            late = f.after(SWEEP_START_S)
            rms = {k: float(np.sqrt(np.mean(v[late] ** 2))) for k, v in e.items()}
            print(f"{c} envelope={on}: theta_cmd_min={f.theta_cmd_min:.1f} zeta_cmd_min={f.margin_cmd.min():.2f}"
                  f" limited={f.limited_steps} max err roll/pitch/theta={e['roll'][late].max():.1f}/"
                  f"{e['pitch'][late].max():.1f}/{e['theta'][late].max():.1f}"
                  f" rms={rms['roll']:.1f}/{rms['pitch']:.1f}/{rms['theta']:.1f}"
                  f" theta_min={f.rows[late, 6:].min():.1f} sat={f.saturated[late].astype(bool).mean():.2f}"
                  f" dz={np.abs(f.rows[late, 2] - f.z0).max():.2f}")
