"""The agent's typed messages: one msgspec Struct per bus message.

These are the agent's own types (the information vector ζ_i is
:class:`AgentInfo`, the operator's reference :class:`Teleop`, ...), used by
the pure packages, the agent core and the ground station alike; no I/O here.
Each Struct is, at once, the wire codec (msgpack by default, JSON for logs
and tools, see :mod:`onboard.bus.codec`), the validation of what arrives
(types, fixed lengths, finite numbers, unit quaternions, schema version —
a bad payload never becomes a message) and the JSON Schema written into
MCAP channels (:func:`json_schema`).

Conventions
-----------
- Every message carries ``v`` (schema version, :data:`SCHEMA_VERSION`) and
  a tag field ``msg`` naming its type, so a payload of another type or
  another version is refused on decode (then dropped and counted).
- ``stamp_s`` is the *sender's* clock in seconds (monotonic or simulator
  time). It is informative only: staleness is always judged on the
  receiver's clock at arrival (unsynchronised Raspberry Pis).
- ``seq`` counts up per sender and key; receivers drop duplicates and
  out-of-order samples.
- Frames are the thesis' z-up frames (never NED): velocities and attitudes
  of :class:`AgentInfo` are expressed in the flat platform frame F_Fp
  (thesis sec. 4.2.3). Quaternions are Hamilton, w first.
- ``agent`` is the 0-based leg index ``i`` into the model arrays (thesis
  index i+1); it is also the ``<i>`` of the keys (:mod:`onboard.bus.keys`).
- Units are in the field names (``_rad``, ``_mps``, ``_n``, ``_v``, ``_s``).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import msgspec

__all__ = [
    "SCHEMA_VERSION",
    "BusMessage",
    "AgentInfo",
    "AgentTelemetry",
    "Teleop",
    "Command",
    "CommandAck",
    "SimTruth",
    "MESSAGE_TYPES",
    "json_schema",
    "AgentState",
    "CommandAction",
    "AckResult",
    "CommMode",
    "ControllerKind",
]

#: Version of every schema below. Bump it on any incompatible change;
#: receivers refuse (drop and count) messages of another version.
SCHEMA_VERSION = 1

#: Largest accepted deviation of a quaternion's norm from 1.
QUAT_TOL = 1e-3

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Wrench = tuple[float, float, float, float, float, float]

AgentState = Literal["link_down", "ready", "armed", "offboard", "landing", "disarmed"]
CommandAction = Literal["arm", "offboard", "land", "disarm", "kill"]
AckResult = Literal["accepted", "rejected", "failed"]
CommMode = Literal["C", "NC"]
ControllerKind = Literal["motion", "impedance"]


def _finite(name: str, value: Any) -> None:
    """Every float in ``value`` (nested tuples, lists, dicts) is finite. Scalars are
    judged inline by :meth:`BusMessage.__post_init__`, its only caller.

    A flat tuple or list of numbers takes one C-level pass (``math.isfinite`` over it):
    a message's validation is ~6 of them per agent tick, and the general walk cost a
    third of the tick's Python calls.
    """
    if type(value) is tuple or type(value) is list:
        try:
            ok = all(map(math.isfinite, value))
        except (TypeError, OverflowError):  # nested, strings, an int beyond float: the walk below
            pass
        else:
            if not ok:
                raise ValueError(f"{name} must be finite, got {value!r}")
            return
    stack = [value]
    while stack:
        x = stack.pop()
        if isinstance(x, float):
            if not math.isfinite(x):
                raise ValueError(f"{name} must be finite, got {value!r}")
        elif isinstance(x, (tuple, list)):
            stack.extend(x)
        elif isinstance(x, dict):
            stack.extend(x.values())


def _unit(name: str, q: Quat) -> None:
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if abs(n - 1.0) > QUAT_TOL:
        raise ValueError(f"{name} must be a unit quaternion (w first), norm is {n:.6g}")


#: length of a signature (HMAC-SHA256, onboard.auth) and the range of a session id
SIG_BYTES = 32
_SESSION_MAX = 2**63


def _signature(session: int, sig: bytes) -> None:
    if not 0 <= session < _SESSION_MAX:
        raise ValueError(f"session must be in [0, 2**63), got {session}")
    if sig and len(sig) != SIG_BYTES:
        raise ValueError(f"sig must be {SIG_BYTES} bytes (or empty), got {len(sig)}")


def _within(name: str, value: Any, limit: float) -> None:
    """Every number in ``value`` (a number or a sequence) has ``|x| <= limit``."""
    xs = value if isinstance(value, (tuple, list)) else (value,)
    if any(abs(x) > limit for x in xs):
        raise ValueError(f"{name} must be within ±{limit:g}, got {value!r}")


#: physical plausibility of ζ (far beyond any FPR's reach; the core checks the
#: robot's own limits): a peer's ζ outside these is dropped and counted on decode
ZETA_MAX_SPEED_MPS = 20.0
ZETA_MAX_THRUST_N = 200.0
#: agent indices on the wire (a robot of more legs than this is not an FPR)
MAX_AGENTS = 64

#: physical plausibility of a teleop reference (far beyond any FPR's reach)
_TELEOP_LIMITS: tuple[tuple[str, float], ...] = (
    ("v_p_mps", 20.0), ("yaw_rate_rps", 10.0), ("pitch_rad", math.pi / 2), ("roll_rad", math.pi / 2),
    ("a_p_mps2", 100.0), ("yaw_acc_rps2", 100.0), ("pitch_rate_rps", 20.0), ("roll_rate_rps", 20.0),
    ("theta_rate_rps", 20.0), ("wrench_d", 1000.0), ("contact_force_n", 1000.0),
)


class BusMessage(
    msgspec.Struct,
    kw_only=True,
    forbid_unknown_fields=True,
    tag_field="msg",
    tag=lambda name: f"fpr.{name}",
):
    """Common header of every bus message (version, sender stamp, sequence)."""

    v: int = SCHEMA_VERSION
    stamp_s: float = 0.0
    seq: int = 0

    def __post_init__(self) -> None:
        if self.v != SCHEMA_VERSION:
            raise ValueError(f"schema version {self.v} != {SCHEMA_VERSION}")
        if self.seq < 0:
            raise ValueError(f"seq must be >= 0, got {self.seq}")
        for name in self.__struct_fields__:  # _finite, its scalar cases inline (~13 fields, every tick)
            x = getattr(self, name)
            t = type(x)
            if t is float:
                if not math.isfinite(x):
                    raise ValueError(f"{name} must be finite, got {x!r}")
            elif t is not int and t is not bool and t is not str:
                _finite(name, x)
        self._check()

    def _check(self) -> None:
        """Message-specific semantic checks (override)."""


class AgentInfo(BusMessage):
    """Information vector ζ_i shared at control rate, eq. (4.36).

    ζ_i = [θ_i, ^{Fp}v_i, ^{Fp}q_i, f^d_{t,i}]: the C-controller (4.27) needs
    θ_j and ^{Fp}v_j of every peer (eq. 4.31); the decentralized momentum
    observer (4.35) also needs ^{Fp}q_j and f^d_{t,j} to build ^{Fp}f_j (4.37).
    """

    agent: int
    theta_rad: float                     # leg angle θ_i (4.18)
    v_fp_mps: Vec3                       # ^{Fp}v_i, quadrotor velocity in F_Fp (4.23)
    q_fp: Quat = (1.0, 0.0, 0.0, 0.0)    # ^{Fp}q_i, quadrotor attitude in F_Fp (4.36)
    thrust_n: float = 0.0                # f^d_{t,i}, last thrust magnitude commanded (4.30)
    #: roll and pitch of the platform in F_Fp as computed by this agent (4.21);
    #: identical on every agent in theory, so GCS and peers can cross-check.
    platform_rp_rad: tuple[float, float] = (0.0, 0.0)
    #: False while the marker/EKF estimate is stale: peers treat ζ_i as absent.
    valid: bool = True
    #: this agent is landing (commanded, or a failsafe): the robot lands as one, so a
    #: peer that sees it lands too (onboard.runtime.core, docs/failsafes.md)
    landing: bool = False
    #: landing: this agent felt the ground (its descent stopped); the agents ramp
    #: their thrust down together once every fresh peer says so (onboard.runtime.landing)
    touchdown: bool = False
    #: landing: its quadrotor is in its PX4's hands (AUTO.LAND: this agent is lost to it,
    #: or one of its peers is): a peer that sees it hands its own to AUTO.LAND too
    #: (failsafe.landing "autopilot", docs/failsafes.md)
    autopilot_land: bool = False

    def _check(self) -> None:
        # finite is not enough: a forged v = 1e200 m/s made two controllers raise
        # every tick (issue 17); what no FPR can do is dropped and counted on decode
        if not 0 <= self.agent < MAX_AGENTS:
            raise ValueError(f"agent must be in 0..{MAX_AGENTS - 1}, got {self.agent}")
        if not 0.0 <= self.theta_rad <= math.pi:
            raise ValueError(f"theta_rad must be an angle between two vectors, in [0, pi], got {self.theta_rad}")
        vx, vy, vz = self.v_fp_mps
        if not vx * vx + vy * vy + vz * vz <= ZETA_MAX_SPEED_MPS * ZETA_MAX_SPEED_MPS:
            raise ValueError(f"v_fp_mps must be at most {ZETA_MAX_SPEED_MPS:g} m/s, got {self.v_fp_mps}")
        _unit("q_fp", self.q_fp)
        if not 0.0 <= self.thrust_n <= ZETA_MAX_THRUST_N:
            raise ValueError(f"thrust_n must be in [0, {ZETA_MAX_THRUST_N:g}] N, got {self.thrust_n}")
        _within("platform_rp_rad", self.platform_rp_rad, math.pi / 2)

    def fits(self, n: int) -> bool:
        """Whether a controller of a robot of ``n`` legs can use this ζ (see :meth:`misfit`)."""
        return self.misfit(n) is None

    def misfit(self, n: int) -> str | None:
        """Why a controller of a robot of ``n`` legs cannot use this ζ, or None:
        an agent index beyond the robot, or a leg angle outside the workspace
        (0, π/2) where J is singular (decoding only refuses what is no angle)."""
        if self.agent >= n:
            return f"agent {self.agent} of a {n}-leg robot"
        if not 0.0 < self.theta_rad < math.pi / 2:
            return f"theta_rad {self.theta_rad:.6g} outside (0, pi/2)"
        return None


class AgentTelemetry(BusMessage):
    """Estimator, controller and link state of one agent (GCS, MCAP logs)."""

    agent: int
    state: AgentState
    # PX4 / MAVLink link
    link_ok: bool = False
    px4_mode: str = ""                   # e.g. "OFFBOARD", "POSCTL", "" if unknown
    armed: bool = False
    battery_v: float = 0.0
    battery_remaining: float = -1.0      # 0..1, -1 unknown
    mc_bat_scale_en: int = -1            # PX4 param, -1 unknown (1 = double compensation!)
    link_rx_dropped: int = 0             # MAVLink messages dropped (wrong sysid, garbage)
    # estimation
    f_max_n: float = 0.0                 # battery-dependent max thrust estimate (C.1-C.6)
    detection_rate_hz: float = 0.0       # ArUco detections per second
    marker_age_s: float = -1.0           # since last accepted detection, -1 never
    ekf_stale: bool = True
    ekf_innovation_d2: float = -1.0      # Mahalanobis² yᵀS⁻¹y of the last marker correction (χ² gate), -1 none
    estimator: str = ""                   # what makes ζ_i: the estimator's label (ArUco + EKF, or the placeholder)
    # control
    comm_mode: CommMode = "NC"
    controller: ControllerKind = "motion"
    peers_fresh: list[int] = []
    holding: bool = False                # holding last safe reference (failsafe)
    teleop_fresh: bool = False
    thrust_norm: float = 0.0             # last normalised thrust sent to PX4 (0..1)
    # vehicle state as converted by the link (z-up: world ENU, body FLU), for the
    # battery thrust calibration from our own logs (thesis App. C, eqs. C.3-C.6).
    # Added with defaults (schema v1 stays: older payloads decode to these values).
    quat_enu_flu: Quat = (1.0, 0.0, 0.0, 0.0)  # PX4 attitude, FLU body in ENU, w first
    acc_z_mps2: float = 0.0              # accelerometer body-z specific force (≈ +g in hover) (C.3)
    v_enu_mps: Vec3 = (0.0, 0.0, 0.0)    # EKF world velocity (C.6)
    p_enu_m: Vec3 = (0.0, 0.0, 0.0)      # EKF world position (altitude check)
    # loop statistics (receiver-independent: the agent's own clock)
    loop_rate_hz: float = 0.0
    loop_period_mean_s: float = 0.0
    loop_jitter_p99_s: float = 0.0
    loop_overruns: int = 0
    bus_rx_dropped: int = 0              # zenoh payloads dropped (malformed, stale, dup)
    alerts: list[str] = []
    land_reason: str = ""                # why the agent is landing ("" if it is not)
    #: inputs the core refused, "<kind>_<reason>" -> count (command_unsigned,
    #: teleop_bad_signature, command_replayed, teleop_misfit, info_misfit, ...)
    refused: dict[str, int] = {}
    teleop_clamped: int = 0              # teleop references clamped to the agent's envelope

    def _check(self) -> None:
        if self.agent < 0:
            raise ValueError(f"agent must be >= 0, got {self.agent}")
        _unit("quat_enu_flu", self.quat_enu_flu)


class Teleop(BusMessage):
    """Operator reference: χ^d, χ̇^d (eq. 4.25), desired interaction wrench.

    χ = [^{Fp}v_p, ^{Fp}ψ̇_p, ^{Fp}ϑ_p, ^{Fp}φ_p, θ_l] (4.25), stored as named
    fields; :meth:`chi` and :meth:`chi_dot` give the vectors in that order.
    """

    v_p_mps: Vec3 = (0.0, 0.0, 0.0)              # ^{Fp}v_p^d
    yaw_rate_rps: float = 0.0                    # ^{Fp}ψ̇_p^d
    pitch_rad: float = 0.0                       # ^{Fp}ϑ_p^d
    roll_rad: float = 0.0                        # ^{Fp}φ_p^d
    theta_rad: list[float] = []                  # θ_l^d, one per leg (n)
    # χ̇^d, from the operator-side low-pass filter (sec. 4.3.1)
    a_p_mps2: Vec3 = (0.0, 0.0, 0.0)             # ^{Fp}v̇_p^d
    yaw_acc_rps2: float = 0.0                    # ^{Fp}ψ̈_p^d
    pitch_rate_rps: float = 0.0
    roll_rate_rps: float = 0.0
    theta_rate_rps: list[float] = []             # θ̇_l^d (n)
    #: desired interaction wrench on the platform τ_e^d = [f (F_Fp), m (F_p)] (3.26)
    wrench_d: Wrench = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    #: desired contact force f_c^d along the platform normal (3.43) [N]
    contact_force_n: float = 0.0
    controller: ControllerKind = "motion"
    #: "auto": C when every peer's ζ is fresh, else NC; or force one.
    comm_mode: Literal["auto", "C", "NC"] = "auto"
    #: the ground station's session (random per process; 0: unsigned) and the
    #: HMAC-SHA256 of the rest under the robot's command key (onboard.auth)
    session: int = 0
    sig: bytes = b""

    def _check(self) -> None:
        _signature(self.session, self.sig)
        if self.theta_rate_rps and len(self.theta_rate_rps) != len(self.theta_rad):
            raise ValueError(
                f"theta_rate_rps has {len(self.theta_rate_rps)} entries, theta_rad {len(self.theta_rad)}"
            )
        # finite is not enough: a reference no operator can mean (1e308 m/s) makes
        # the controller's arithmetic overflow; such a message is dropped and counted
        for name, limit in _TELEOP_LIMITS:
            _within(name, getattr(self, name), limit)
        if any(not 0.0 < t < math.pi / 2 for t in self.theta_rad):
            raise ValueError(f"theta_rad must be in (0, pi/2) (J is singular at the ends), got {self.theta_rad}")
        if self.contact_force_n < 0.0:
            raise ValueError(f"contact_force_n must be >= 0, got {self.contact_force_n}")
        if len(self.theta_rad) > MAX_AGENTS:
            raise ValueError(f"theta_rad has {len(self.theta_rad)} entries, at most {MAX_AGENTS}")

    def fits(self, n: int) -> bool:
        """Whether this reference is for a robot of ``n`` legs (see :meth:`misfit`)."""
        return self.misfit(n) is None

    def misfit(self, n: int) -> str | None:
        """Why this reference cannot drive a robot of ``n`` legs, or None.

        ``theta_rad`` (and ``theta_rate_rps``) hold one leg angle per leg, or
        none at all (the agent's nominal angle); 2 angles for a 3-leg robot
        are schema-valid but crashed all three controllers (issue 17).
        """
        if self.theta_rad and len(self.theta_rad) != n:
            return f"theta_rad has {len(self.theta_rad)} leg angles for a {n}-leg robot"
        if self.theta_rate_rps and len(self.theta_rate_rps) != n:
            return f"theta_rate_rps has {len(self.theta_rate_rps)} entries for a {n}-leg robot"
        return None

    def chi(self) -> list[float]:
        """χ^d in the order of eq. (4.25)."""
        return [*self.v_p_mps, self.yaw_rate_rps, self.pitch_rad, self.roll_rad, *self.theta_rad]

    def chi_dot(self) -> list[float]:
        """χ̇^d in the order of eq. (4.25)."""
        rates = self.theta_rate_rps or [0.0] * len(self.theta_rad)
        return [*self.a_p_mps2, self.yaw_acc_rps2, self.pitch_rate_rps, self.roll_rate_rps, *rates]


class Command(BusMessage):
    """Ground-station command; every addressed agent answers a CommandAck."""

    id: int                                       # unique per GCS session, echoed in the ack
    action: CommandAction
    targets: list[int] = []                       # agent indices; empty = every agent
    #: as Teleop's: the ground station's session and the signature (onboard.auth);
    #: ``id`` is unique within a session, ``seq`` grows with every send (a re-send too)
    session: int = 0
    sig: bytes = b""

    def _check(self) -> None:
        _signature(self.session, self.sig)
        if any(not 0 <= t < MAX_AGENTS for t in self.targets):
            raise ValueError(f"targets must be in 0..{MAX_AGENTS - 1}, got {self.targets}")
        if self.id < 0:
            raise ValueError(f"id must be >= 0, got {self.id}")

    def fits(self, n: int) -> bool:
        """Whether every target is an agent of a robot of ``n`` legs."""
        return self.misfit(n) is None

    def misfit(self, n: int) -> str | None:
        bad = [t for t in self.targets if t >= n]
        return f"targets {bad} are not agents of a {n}-leg robot" if bad else None

    def addresses(self, agent: int) -> bool:
        return not self.targets or agent in self.targets


class CommandAck(BusMessage):
    """Answer of one agent to a :class:`Command` (same ``id``)."""

    id: int
    agent: int
    action: CommandAction
    result: AckResult
    state: AgentState                             # agent state after handling
    reason: str = ""
    session: int = 0                              # the command's session (ids are unique per session)


class SimTruth(BusMessage):
    """Simulator ground truth on fpr/<robot>/sim/** (never read by agents).

    ``q`` and ``nu`` follow the model: q = [p_p, q_p (w first), θ] and
    ν = [v_p (world), ω_p (platform body), θ̇], z-up world frame.
    """

    t_s: float                                    # simulation time
    q: list[float]                                # 7 + n
    nu: list[float]                               # 6 + n
    quad_pos_m: list[Vec3] = []                   # quadrotor CoM positions, world
    quad_quat: list[Quat] = []                    # quadrotor attitudes, world, w first
    thrust_n: list[float] = []                    # actual rotor thrust magnitudes
    external_wrench: Wrench = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # applied on the platform, world
    extra: dict[str, float] = {}

    def _check(self) -> None:
        if len(self.q) < 10 or len(self.nu) != len(self.q) - 1:
            raise ValueError(f"q/nu lengths {len(self.q)}/{len(self.nu)} are not 7+n/6+n")
        _unit("q[3:7]", tuple(self.q[3:7]))  # type: ignore[arg-type]


MESSAGE_TYPES: tuple[type[BusMessage], ...] = (
    AgentInfo,
    AgentTelemetry,
    Teleop,
    Command,
    CommandAck,
    SimTruth,
)


def json_schema(typ: type[BusMessage]) -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of one message type, self-contained (for MCAP)."""
    (schema,), components = msgspec.json.schema_components([typ], ref_template="#/$defs/{name}")
    out = dict(components[typ.__name__])
    others = {k: v for k, v in components.items() if k != typ.__name__}
    if others:
        out["$defs"] = others
    out["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    out["$id"] = f"fpr.{typ.__name__}.v{SCHEMA_VERSION}"
    del schema
    return out
