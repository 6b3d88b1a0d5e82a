"""Agent configuration (``config/agents/uavN.yaml``), validated on load.

    fpr-agent --config config/agents/uav1.yaml

Unknown fields, bad values and missing files are refused at startup with
one line naming the file, the field and the value (onboard.configfile).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import msgspec

from onboard.bus.config import BusConfig
from onboard.configfile import FieldError, check_finite, load
from onboard.estimation.config import CameraConfig, EkfConfig, EstimationConfig, MarkerConfig
from onboard.link.config import LinkConfig
from onboard.runtime.landing import LandingConfig

__all__ = ["AgentConfig", "BatteryConfig", "FailsafeConfig", "TeleopLimits", "load_agent_config", "estimation_config"]


class BatteryConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """f_max = a_f V + b_f (thesis C.2, Table C.1 per quadrotor)."""

    a_f: float = 8.02    # [N/V]
    b_f: float = -61.66  # [N]

    def __post_init__(self) -> None:
        check_finite("a_f", self.a_f)
        check_finite("b_f", self.b_f)
        if self.a_f <= 0:
            raise FieldError("a_f", self.a_f, "must be > 0 (more voltage, more thrust)")


def _positive(obj: msgspec.Struct, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise FieldError(name, v, "must be a finite number > 0")


#: failsafe.landing "autopilot": the PX4 parameters it rests on (docs/failsafes.md): a lost
#: agent's PX4 takes over within COM_OF_LOSS_T (0.5 s tipped the robot), and holds its
#: corner with position gains at the top of PX4's ranges
MAX_OF_LOSS_T = 0.4
MIN_XY_GAINS = {"MPC_XY_P": 2.0, "MPC_XY_VEL_P_ACC": 5.0}
#: the PX4 parameters :func:`failsafe_design_problems` reads
DESIGN_PARAMS = ("COM_OF_LOSS_T", *MIN_XY_GAINS)


def failsafe_design_problems(fs: "FailsafeConfig", px4: dict[str, float]) -> list[tuple[str, str]]:
    """Where PX4's parameters ``px4`` break the agents' failsafe design (docs/failsafes.md):
    (agent config field, why) pairs; the agent raises them as alerts, ``fpr-deploy
    px4-params`` refuses the first. A parameter not in ``px4`` is not judged."""
    loss = px4.get("COM_OF_LOSS_T", math.nan)
    out: list[tuple[str, str]] = []
    if fs.landing == "autopilot":
        if loss > MAX_OF_LOSS_T:
            out.append(("failsafe.landing", f"COM_OF_LOSS_T {loss:g} s > {MAX_OF_LOSS_T:g} s: "
                                            "a lost agent's leg swings before its PX4 holds it"))
        for name, least in MIN_XY_GAINS.items():
            if px4.get(name, math.inf) < least:
                out.append(("failsafe.landing", f"{name} {px4[name]:g} < {least:g}: "
                                                "a quadrotor in AUTO.LAND cannot hold its corner"))
    elif loss <= fs.peer_lost_s:
        out.append(("failsafe.peer_lost_s", f"COM_OF_LOSS_T {loss:g} s <= peer_lost_s {fs.peer_lost_s:g} s: "
                                            "a lost agent's PX4 would land alone first"))
    return out


class FailsafeConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """Timeouts of the agent's failsafes (all on the agent's own clock)."""

    peer_timeout_s: float = 0.2       # a peer's ζ older than this is stale -> C falls back to NC
    c_resume_s: float = 0.5           # all peers fresh this long before going back to C
    teleop_timeout_s: float = 1.0     # teleop silent -> hold the current χ
    marker_stale_s: float = 0.5       # EKF limit (thesis 4.4): hold last safe reference + alert
    descent_after_s: float = 3.0      # marker stale this long -> controlled descent
    descent_rate_mps: float = 0.3     # platform descent speed while landing
    offboard_wait_s: float = 2.0      # how long an OFFBOARD request waits for the setpoint stream
    #: robot-level failsafes (docs/failsafes.md): a peer silent this long in flight is lost ->
    #: the robot lands as one; above a warm standby's takeover (ζ back after 0.23-0.28 s),
    #: and soon after the lost quadrotor's own AUTO.LAND (COM_OF_LOSS_T 0.3 s)
    peer_lost_s: float = 0.5
    gcs_lost_s: float = 5.0           # no teleop this long in flight -> the robot lands (PX4's data-link loss)
    #: the controller failing this long -> the robot lands (meanwhile the fallback law, ζ invalid)
    controller_fail_s: float = 1.5
    #: how the robot lands in a failsafe: "autopilot" — every agent hands its quadrotor to
    #: its own PX4's AUTO.LAND, as the lost one's PX4 does (needs a horizontal position on
    #: PX4 and MPC_XY_P 2, MPC_XY_VEL_P_ACC 5); "offboard" — the agents descend in OFFBOARD
    #: at MPC_LAND_SPEED (a PX4 without a horizontal position: a lost leg swings, 48-94°)
    landing: Literal["autopilot", "offboard"] = "autopilot"

    def __post_init__(self) -> None:
        _positive(self, *(f for f in self.__struct_fields__ if f != "landing"))
        if self.descent_after_s < self.marker_stale_s:
            raise FieldError("descent_after_s", self.descent_after_s, "must be >= marker_stale_s")


class TeleopLimits(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """The agent's own envelope for the operator's reference (issue 17): a teleop
    beyond it is clamped to it (and the agent says so), whatever the ground station
    let through. The angles are the ground station's configured envelope
    (``config/gcs.yaml`` ``teleop``: roll/pitch ±20°, θ 20..80°; widen both
    together), the contact force its 10 N. The speeds are twice its sticks'
    (v_x/v_y 0.5, v_z 0.3 m/s, yaw rate 0.5 rad/s): a scripted operator adds the
    climb to the sticks, and the scenarios' operators fly up to 0.6 m/s."""

    roll_deg: float = 20.0            # |φ_p^d|
    pitch_deg: float = 20.0           # |ϑ_p^d|
    theta_min_deg: float = 20.0       # every θ_l^d in [theta_min, theta_max]
    theta_max_deg: float = 80.0
    vxy_mps: float = 1.0              # |v_x^d| and |v_y^d| (each, as the GCS's sticks)
    vz_mps: float = 0.6               # |v_z^d|
    yaw_rate_rps: float = 1.0         # |ψ̇_p^d|
    contact_force_n: float = 10.0     # f_c^d <= this
    wrench_force_n: float = 10.0      # each force component of the desired interaction wrench
    wrench_torque_nm: float = 2.0     # each torque component of it

    def __post_init__(self) -> None:
        for name in self.__struct_fields__:
            check_finite(name, getattr(self, name))
        for name in ("roll_deg", "pitch_deg"):
            v = getattr(self, name)
            if not 0.0 < v < 90.0:
                raise FieldError(name, v, "must be in (0, 90) deg")
        if not 0.0 < self.theta_min_deg < 90.0:
            raise FieldError("theta_min_deg", self.theta_min_deg, "must be in (0, 90) deg")
        if not self.theta_min_deg <= self.theta_max_deg < 90.0:
            raise FieldError("theta_max_deg", self.theta_max_deg, f"must be in [theta_min_deg = {self.theta_min_deg:g}, 90) deg")
        for name in ("vxy_mps", "vz_mps", "yaw_rate_rps", "contact_force_n", "wrench_force_n", "wrench_torque_nm"):
            v = getattr(self, name)
            if v < 0.0:
                raise FieldError(name, v, "must be >= 0")


class AgentConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    """One agent (one Raspberry Pi + PX4)."""

    agent: int                                        # 0-based leg index (uav1 -> 0)
    robot_config: str = "config/robot.yaml"
    gains_config: str | None = "config/gains.yaml"    # onboard.control gains (None: placeholder)
    rate_hz: float = 50.0                             # control loop (thesis: 50 Hz)
    telemetry_hz: float = 10.0
    theta0_deg: float = 45.0                          # initial leg angle reference
    #: SCHED_FIFO priority of the loop thread (1..99; 0 = normal scheduling).
    #: Needs root or CAP_SYS_NICE; refused -> a warning, the agent still runs.
    realtime_priority: int = 0
    #: mlockall: no page of the agent is paged out under the loop (refused -> a warning)
    lock_memory: bool = True
    #: threads of numpy's BLAS pool; 1: no hand-over to a worker inside a tick
    blas_threads: int = 1
    link: LinkConfig = msgspec.field(default_factory=LinkConfig)
    bus: BusConfig = msgspec.field(default_factory=BusConfig)
    #: the onboard camera (see config/agents/camera-example.yaml); None: no camera,
    #: the agent runs the clearly labelled placeholder estimator
    camera: CameraConfig | None = None
    marker: MarkerConfig = msgspec.field(default_factory=MarkerConfig)
    ekf: EkfConfig = msgspec.field(default_factory=EkfConfig)
    battery: BatteryConfig = msgspec.field(default_factory=BatteryConfig)
    failsafe: FailsafeConfig = msgspec.field(default_factory=FailsafeConfig)
    landing: LandingConfig = msgspec.field(default_factory=LandingConfig)
    #: the robot's command key (64 hex characters, mode 0600; ``fpr-certs command-key``,
    #: installed by ``fpr-deploy`` as /etc/fpr/tls/command.key): only commands and teleop
    #: signed with it are obeyed (onboard.auth). None: every command and teleop is
    #: refused (an alert says so)
    command_key: str | None = None
    #: the agent's own envelope for teleop references (clamped beyond it)
    teleop_limits: TeleopLimits = msgspec.field(default_factory=TeleopLimits)
    #: the lock file that makes one process command this link (onboard.runtime.standby);
    #: None: ``$XDG_RUNTIME_DIR`` (or the temp dir) ``/fpr-agent-<link url>.lock``. Keep it
    #: out of a release folder: the agents of two releases must share it
    lock_file: str | None = None
    #: a standby kills the agent it stands by if its loop has not ticked for this long
    #: (stopped, deadlocked) and takes over; 0: only when it dies (docs/failsafes.md)
    standby_watchdog_s: float = 0.5

    def __post_init__(self) -> None:
        if not 0 <= self.agent <= 63:
            raise FieldError("agent", self.agent, "must be in 0..63")
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 250.0):
            raise FieldError("rate_hz", self.rate_hz, "must be in 1..250 Hz")
        if not (math.isfinite(self.telemetry_hz) and 0 < self.telemetry_hz <= self.rate_hz):
            raise FieldError("telemetry_hz", self.telemetry_hz, "must be in (0, rate_hz]")
        if not 0 <= self.realtime_priority <= 99:
            raise FieldError("realtime_priority", self.realtime_priority, "must be in 0..99")
        if not (self.standby_watchdog_s == 0 or 0.05 <= self.standby_watchdog_s <= 10):
            raise FieldError("standby_watchdog_s", self.standby_watchdog_s, "must be 0 (off) or in 0.05..10 s")
        if not 1 <= self.blas_threads <= 64:
            raise FieldError("blas_threads", self.blas_threads, "must be in 1..64")
        if not (math.isfinite(self.theta0_deg) and 0 < self.theta0_deg < 90):
            raise FieldError("theta0_deg", self.theta0_deg, "must be in (0, 90) deg")


def estimation_config(cfg: AgentConfig) -> EstimationConfig | None:
    """The estimation pipeline's config, or None without a camera."""
    if cfg.camera is None:
        return None
    return EstimationConfig(camera=cfg.camera, marker=cfg.marker, ekf=cfg.ekf)


def load_agent_config(path: str | Path) -> AgentConfig:
    """Load and validate; ``robot_config`` / ``gains_config`` come back as the files they
    name (a ``config/<name>`` is looked up as :mod:`onboard.configpaths` says)."""
    cfg = load(path, AgentConfig)
    from onboard.configfile import ConfigError
    from onboard.configpaths import resolve, where_looked

    found = {}
    for name in ("robot_config", "gains_config"):
        p = getattr(cfg, name)
        if p is None:
            continue
        f = resolve(p)
        if not f.is_file():
            looked = where_looked(p)
            raise ConfigError(f"{resolve(path)}: field '{name}' = {p!r}: file not found" + (f" ({looked})" if looked else ""))
        found[name] = str(f)
    if cfg.command_key is not None:  # checked at start, one line (the core reads it when made)
        from onboard.auth import key_problem

        why = key_problem(cfg.command_key)
        if why is not None:
            raise ConfigError(f"{resolve(path)}: field 'command_key' = {cfg.command_key!r}: {why}")
    return msgspec.structs.replace(cfg, **found)
