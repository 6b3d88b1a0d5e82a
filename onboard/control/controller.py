"""The decentralized controller of one agent (thesis 4.3).

Every agent runs the whole robot's law and keeps its own share (4.3.2):

1. teleop reference qᵈ, νᵈ, ν̇ᵈ from χᵈ, χ̇ᵈ (4.26), saturated away from
   singular legs;
2. the robot state (4.24): ``q = [0₃, ᶠᵖ𝔮_p, θ]``, ``ν = J⁺ v`` (2.21) from the
   multirotor velocities; peers' θ_j, v_j are their shared ζ_j in the
   **C** scheme, or their desired values θ_jᵈ, ``v_jᵈ = J_j νᵈ`` (4.32) in the
   **NC** scheme; ``Mode.AUTO`` picks C when every peer is present;
3. J, M, C, c, g at that state (:mod:`onboard.control.terms`);
4. the wrench observer with the applied wrench ``τ = Jᵀ f`` rebuilt from the
   agents' attitudes and thrust commands (4.35–4.37);
5. the law — PID computed torque (4.27–4.28) or impedance (4.33–4.34) —
   giving τ and all thrusts ``f = [Jᵀ]† τ``;
6. saturation of every agent's thrust to the available set, then the own
   setpoint: thrust, attitude (3.36–3.38), yaw re-basing (4.38), u_f (C.1).

Pure: no clocks, time is ``ControlInput.t``. The state carried between steps
is the PID integral, the observer and the last commands.
"""

from __future__ import annotations

import math
from typing import NamedTuple, TypeVar

import numpy as np
from numpy.typing import NDArray

from onboard.control import allocation, terms
from onboard.control.config import BatteryThrust, ControlGains, Law
from onboard.control.impedance import ImpedanceLaw, contact_force_estimate_f, desired_wrench
from onboard.control.interface import (
    ControlInput,
    ControlInputError,
    ControlOutput,
    Mode,
    as_vector,
)
from onboard.control.observers import WrenchObserver, make_observer
from onboard.control.pid import PidLaw
from onboard.control.reference import reference_f
from onboard.control.setpoints import saturate_f, setpoint_f
from onboard.control.tracking import orientation_error_f
from onboard.model import dynamics_spatial
from onboard.model.geometry import Frames
from onboard.model.model import select_backend
from onboard.model.params import RobotParams
from onboard.model.rotations import QUAT_NORM_TOL, body_z_f, quat_to_rot_f, roll_pitch_f, yaw_f

Array = NDArray[np.float64]

__all__ = ["Controller"]

_ZERO_V = (0.0, 0.0, 0.0)  # ᶠᵖv_j of a missing peer

Quat = tuple[float, float, float, float]  #: (w, x, y, z) as plain floats
E = TypeVar("E", Mode, Law)


class _Parsed(NamedTuple):
    quat_p: Quat  #: normalised ᶠᵖ𝔮_p
    chi_d: list[float]  #: χᵈ (6+n) as plain floats
    chi_d_dot: list[float]
    theta: list[float]  #: (n,) θ_j (0 where missing)
    v: list[float]  #: (3n,) ᶠᵖv_j stacked (0 where missing)
    quats: list[Quat | None]  #: normalised ᶠᵖ𝔮_j (plain floats) or None
    thrust: list[float | None]
    wrench_d: Array | None
    mode: Mode
    law: Law | None
    peers_ok: bool  #: every agent's ζ_j is present


def _floats(x: object, size: int) -> list[float] | None:
    """``x`` as ``size`` plain floats (a tuple of floats as is, else through numpy), or None."""
    if type(x) is tuple and len(x) == size:
        for c in x:
            if type(c) is not float:
                break
        else:
            return list(x)
    a = np.asarray(x, dtype=float)
    return a.tolist() if a.shape == (size,) else None


def _unit_quat(x: object, name: str) -> Array:
    a = as_vector(x, 4, name)
    nrm = math.sqrt(float(a @ a))
    if abs(nrm - 1.0) > QUAT_NORM_TOL:
        raise ControlInputError(f"{name} {a.tolist()} has norm {nrm:.6g}, too far from 1")
    return a / nrm


def _normalised(x: object) -> Quat | None:
    """``x / |x|`` as plain floats if ``x`` is a 4-vector within QUAT_NORM_TOL of unit norm, else None.

    A non-finite entry gives a NaN or inf norm and fails the test. A tuple of
    four floats (ζ_j's ``q_fp``) skips the array conversion: the same floats,
    the same arithmetic.
    """
    fast = type(x) is tuple and len(x) == 4
    if fast:
        w, x1, y, z = x  # type: ignore[misc]
        fast = type(w) is float and type(x1) is float and type(y) is float and type(z) is float
    if not fast:
        a = np.asarray(x, dtype=float)
        if a.shape != (4,):
            return None
        w, x1, y, z = a.tolist()
    nrm = math.sqrt(w * w + x1 * x1 + y * y + z * z)
    if not abs(nrm - 1.0) <= QUAT_NORM_TOL:  # (NaN compares False)
        return None
    return (w / nrm, x1 / nrm, y / nrm, z / nrm)


def _enum(cls: type[E], value: object) -> E:
    """``cls(value)``, skipping the Enum lookup when ``value`` already is a member."""
    return value if type(value) is cls else cls(value)  # type: ignore[return-value]


class Controller:
    """Decentralized controller of agent ``index`` (0-based) of a robot.

    Parameters
    ----------
    params:
        Robot parameters (``onboard.model.load_robot``); n, β, thrust limits.
    gains:
        ``config/gains.yaml`` (:func:`onboard.control.load_gains`).
    index:
        This agent's index, ``0 <= index < n``.
    battery:
        ``f_max = a_f V + b_f`` of this quadrotor (C.2). Default: entry
        ``index`` of ``gains.setpoints.battery`` (Table C.1), or none (then
        ``f_max = params.thrust_max``) if the list is shorter.
    backend:
        where M and C come from (:func:`onboard.model.model.select_backend`:
        ``numpy`` — :func:`onboard.model.dynamics_spatial.inertia_coriolis`,
        the reference —, ``pinocchio`` — its CRBA and Coriolis matrix, the same
        factorisation (2.84), equal to 1e-14 —, or ``auto``/None:
        ``$FPR_MODEL_BACKEND``, else Pinocchio when the ``pin`` package is
        installed). Pinocchio's M, C take 9 µs instead of 33 µs of a step
        (docs/performance.md, issue 21).
    """

    def __init__(
        self,
        params: RobotParams,
        gains: ControlGains,
        index: int,
        battery: BatteryThrust | None = None,
        backend: str | None = None,
    ) -> None:
        n = params.n
        if not 0 <= index < n:
            raise ValueError(f"agent index {index} out of range for n = {n} legs")
        self.params = params
        self._spatial = dynamics_spatial.spatial_constants(params)
        self._legs = terms.LegConstants(params)
        self.backend = select_backend(backend)
        self._pin = self._make_pin()
        self.gains = gains
        self.index = index
        self.n = n
        if battery is None and index < len(gains.setpoints.battery):
            battery = gains.setpoints.battery[index]
        self.battery = battery
        self.pid = PidLaw(gains.pid, n)
        self.impedance = ImpedanceLaw(gains.impedance, n)
        self.observer: WrenchObserver = make_observer(gains.observer, n)
        self.dt_clamped = 0  #: steps whose Δt exceeded ``observer.max_dt``
        self.time_not_advancing = 0  #: steps with t <= previous t
        self.reset()

    def _make_pin(self):  # PinocchioFPR | None (an optional import)
        if self.backend != "pinocchio":
            return None
        from onboard.model.pinocchio_backend import PinocchioFPR

        return PinocchioFPR(self.params)

    def __getstate__(self) -> dict[str, object]:  # Pinocchio's objects are rebuilt, not pickled
        state = dict(self.__dict__)
        state["_pin"] = None
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._pin = self._make_pin()

    def reset(self) -> None:
        """Forget integral, observer and last commands (e.g. before take-off)."""
        self.pid.reset()
        self.observer.reset()
        self._t_prev: float | None = None
        self._last_f = np.zeros(3 * self.n)
        self._last_thrust = 0.0
        self._saturated_prev = False
        self._first = True

    # ------------------------------------------------------------------
    def _check(self, inp: ControlInput) -> _Parsed:
        """Validate ``inp`` and return its arrays (quaternions normalised).

        Fast path: shapes, then one finiteness test over everything; only
        if that fails does the detailed check run to name the bad field.
        """
        parsed = self._parse(inp)
        if parsed is None:
            self._explain(inp)  # raises with the field's name
            raise ControlInputError("malformed control input")  # pragma: no cover
        return parsed

    def _parse(self, inp: ControlInput) -> _Parsed | None:
        n = self.n
        agents = inp.agents
        if len(agents) != n:
            return None
        v: list[float] = []
        th: list[float] = []
        quats: list[Quat | None] = [None] * n
        thrust: list[float | None] = [None] * n
        present = 0
        try:
            flat = [float(inp.t), float(inp.contact_force)]  # every number that must be finite
            if inp.yaw_local is not None:
                flat.append(float(inp.yaw_local))
            if inp.battery_v is not None:
                flat.append(float(inp.battery_v))
            for j, a in enumerate(agents):
                if a is None:
                    v += _ZERO_V
                    th.append(0.0)
                    continue
                present += 1
                vj = _floats(a.v_fp_mps, 3)
                thj = a.theta_rad
                if type(thj) is not float:
                    ta = np.asarray(thj, dtype=float)
                    if ta.shape != ():
                        return None
                    thj = float(ta)
                quats[j] = qj = _normalised(a.q_fp)
                if vj is None or qj is None:
                    return None
                v += vj
                th.append(thj)
                thrust[j] = ft = float(a.thrust_n)
                flat.append(ft)
            chi_d = _floats(inp.chi_d, 6 + n)
            chi_d_dot = _floats(inp.chi_d_dot, 6 + n)
            qp = _normalised(inp.quat_p)  # a non-finite entry fails its norm test
            wrench_d = None if inp.wrench_d is None else np.asarray(inp.wrench_d, dtype=float)
        except (TypeError, ValueError, AttributeError):
            return None
        if quats[self.index] is None or qp is None or chi_d is None or chi_d_dot is None:
            return None
        if wrench_d is not None and (wrench_d.shape != (6 + n,) or not np.isfinite(wrench_d).all()):
            return None
        flat += v
        flat += th
        flat += chi_d
        flat += chi_d_dot
        if not math.isfinite(sum(flat)) and not all(map(math.isfinite, flat)):
            return None  # a finite sum proves every term finite; an infinite one may be overflow
        try:
            mode = _enum(Mode, inp.mode)
            law = None if inp.law is None else _enum(Law, inp.law)
        except ValueError:
            return None
        return _Parsed(qp, chi_d, chi_d_dot, th, v, quats, thrust, wrench_d, mode, law, present == n)

    def _explain(self, inp: ControlInput) -> None:
        """Detailed validation: raise :class:`ControlInputError` naming the bad field."""
        n = self.n
        try:
            t = float(inp.t)
        except (TypeError, ValueError):
            raise ControlInputError(f"t must be a number, got {inp.t!r}") from None
        if not math.isfinite(t):
            raise ControlInputError(f"t must be finite, got {inp.t!r}")
        _unit_quat(inp.quat_p, "quat_p")
        as_vector(inp.chi_d, 6 + n, "chi_d")
        as_vector(inp.chi_d_dot, 6 + n, "chi_d_dot")
        agents = list(inp.agents)
        if len(agents) != n:
            raise ControlInputError(f"agents must list all n = {n} agents (None for a missing peer), got {len(agents)}")
        for j, a in enumerate(agents):
            if a is None:
                continue
            for name in ("theta_rad", "v_fp_mps", "q_fp", "thrust_n"):
                if not hasattr(a, name):
                    raise ControlInputError(f"agents[{j}] must be a zeta (onboard.messages.AgentInfo) or None, "
                                            f"got {type(a).__name__} without {name}")
            if not math.isfinite(a.theta_rad):
                raise ControlInputError(f"agents[{j}].theta_rad must be finite, got {a.theta_rad!r}")
            as_vector(a.v_fp_mps, 3, f"agents[{j}].v_fp_mps")
            _unit_quat(a.q_fp, f"agents[{j}].q_fp")
            if not math.isfinite(a.thrust_n):
                raise ControlInputError(f"agents[{j}].thrust_n must be finite, got {a.thrust_n!r}")
        if agents[self.index] is None:
            raise ControlInputError(f"agents[{self.index}] (own) must be present")
        for name in ("yaw_local", "battery_v", "contact_force"):
            val = getattr(inp, name)
            if val is not None and not math.isfinite(val):
                raise ControlInputError(f"{name} must be finite, got {val!r}")
        if inp.wrench_d is not None:
            as_vector(inp.wrench_d, 6 + n, "wrench_d")
        try:
            Mode(inp.mode)
        except ValueError:
            raise ControlInputError(f"mode must be one of {[m.value for m in Mode]}, got {inp.mode!r}") from None
        try:
            None if inp.law is None else Law(inp.law)
        except ValueError:
            raise ControlInputError(f"law must be one of {[m.value for m in Law]} or None, got {inp.law!r}") from None

    def _dt(self, t: float) -> float:
        if self._t_prev is None:
            self._t_prev = t
            return 0.0
        dt = t - self._t_prev
        if dt <= 0.0:
            self.time_not_advancing += 1
            return 0.0
        self._t_prev = t
        if dt > self.gains.observer.max_dt:
            self.dt_clamped += 1
            dt = self.gains.observer.max_dt
        return dt

    def _f_max(self, voltage: float | None) -> tuple[float, bool]:
        if voltage is None or self.battery is None:
            return self.params.thrust_max, False
        sp = self.gains.setpoints
        f = self.battery.f_max(voltage)  # (C.2)
        if f < sp.f_max_min:
            return sp.f_max_min, True
        if f > sp.f_max_max:
            return sp.f_max_max, True
        return f, False

    # ------------------------------------------------------------------
    def step(self, inp: ControlInput) -> ControlOutput:
        """One control step; raises :class:`ControlInputError` on malformed input.

        Scalar and 3-vector work runs on plain floats, the 9x9 algebra in numpy;
        the results equal the array functions named in the comments
        (``tests/control/test_fast_paths.py``, docs/performance.md).
        """
        p, n, i = self.params, self.n, self.index
        x = self._check(inp)
        dt = self._dt(float(inp.t))

        # 1. Reference (4.26) at the measured roll/pitch of the platform.
        Rf = quat_to_rot_f(x.quat_p)  # R_p (A.60), row-major floats
        roll, pitch = roll_pitch_f(x.quat_p)  # (4.21)
        q_d_l, nu_d_l, nu_d_dot_l, ref_saturated = reference_f(x.chi_d, x.chi_d_dot, roll, pitch, self.gains.reference)
        nu_d = np.array(nu_d_l)

        # 2. Scheme and state (4.24, 4.31–4.32).
        wanted = x.mode
        mode = Mode.C if (x.peers_ok and wanted is not Mode.NC) else Mode.NC
        fallback = mode is Mode.NC and wanted is not Mode.NC
        if mode is Mode.C:
            theta = x.theta
        else:
            theta = q_d_l[7:]  # θ_jᵈ for the peers
            theta[i] = x.theta[i]
        qw, qx, qy, qz = x.quat_p
        q = np.array((0.0, 0.0, 0.0, qw, qx, qy, qz, *theta))  # [0₃, ᶠᵖ𝔮_p, θ] (4.24)
        J, l_dir, R_l = terms.jacobian_f(self._legs, Rf, theta, self._pin is None)  # (2.8, 2.20)
        if mode is Mode.C:
            v = np.array(x.v)
        else:
            v = J @ nu_d  # ᶠᵖvᵈ = J νᵈ (4.32)
            v[3 * i : 3 * i + 3] = x.v[3 * i : 3 * i + 3]
        nu, singular_fkm = allocation.forward_kinematics(J, v)  # (2.21)
        R_p = None if self._pin is not None and x.law is not Law.IMPEDANCE else np.array(Rf).reshape(3, 3)
        if self._pin is None:
            R_la = np.array(R_l).reshape(n, 3, 3)
            l_dir_a = R_la[:, :, 0]
            fr = Frames(R_p=R_p, R_l=R_la, r_pa=p.r_pa, l_dir=l_dir_a, y_dir=R_la[:, :, 1], r_pb=p.r_pa + p.l * l_dir_a)
            M, C = dynamics_spatial.inertia_coriolis(p, fr, nu, self._spatial)
        else:
            M, C = self._pin.inertia_coriolis_pin(np.array((0.0, 0.0, 0.0, qx, qy, qz, qw, *theta)), nu)
        g = p.g * M[:, 2]  # gravity wrench (terms.terms_from)
        c = C @ nu + g  # Cν + g (2.25)

        # 3. Observer (4.35) with the applied wrench rebuilt from attitudes/thrusts (4.37).
        if dt > 0.0 or self._first:
            f_app = self._last_f.tolist()  # peers without attitude/thrust: own last computation
            for j in range(n):
                qj = x.quats[j]
                ft = x.thrust[j]
                if qj is not None and ft is not None:
                    zx, zy, zz = body_z_f(qj)
                    f_app[3 * j : 3 * j + 3] = (zx * ft, zy * ft, zz * ft)  # ᶠᵖR_j [0, 0, f_t,j] (4.37)
            beta = C.T @ nu - g + J.T @ np.array(f_app)  # Cᵀν − g + τ (3.6)
            self.observer.update(dt, M @ nu, beta)  # first call: 𝒫(t₀)
        tau_e_hat = self.observer.estimate

        # 4. Law (4.27–4.28 or 4.33–4.34).
        e0, e1, _ = orientation_error_f(x.quat_p, q_d_l[3:7])
        eps = np.array([0.0, 0.0, 0.0, e0, e1, 0.0, *[b - a for a, b in zip(theta, q_d_l[7:])]])  # (4.29)
        law = x.law if x.law is not None else self.gains.law
        if law is Law.PID:
            u = self.pid.accel(eps, nu, nu_d, np.array(nu_d_dot_l), dt, self._saturated_prev)
            tau = M @ u + c  # (4.27)
        else:
            if R_p is None:
                R_p = np.array(Rf).reshape(3, 3)
            tau_e_d = desired_wrench(R_p, inp.contact_force, x.wrench_d, n)  # (3.43–3.44)
            u = self.impedance.accel(eps, nu, nu_d, np.array(nu_d_dot_l), tau_e_hat, tau_e_d)
            tau = M @ u + c - tau_e_hat  # (4.33)
        f_raw, singular = allocation.distribute(J, tau)  # (3.32)

        # 5. Saturation of every agent's thrust, own setpoint.
        fl = f_raw.tolist()
        f_rows, sat = saturate_f([fl[k : k + 3] for k in range(0, 3 * n, 3)], p.thrust_max, p.tilt_max)
        f_max, batt_clamped = self._f_max(inp.battery_v)
        lx, ly, lz = l_dir[i]  # unit A_iB_i in F_p, then in F_Fp: R_p ᵖl_i
        leg_dir = (Rf[0] * lx + Rf[1] * ly + Rf[2] * lz, Rf[3] * lx + Rf[4] * ly + Rf[5] * lz,
                   Rf[6] * lx + Rf[7] * ly + Rf[8] * lz)
        own_quat = x.quats[i]
        assert own_quat is not None
        thrust, u_f, quat, quat_fp, yaw, f_own, u_f_clipped = setpoint_f(
            f_rows[i], leg_dir, p.beta, yaw_f(own_quat), inp.yaw_local, f_max
        )
        f_rows[i] = f_own
        f_flat = np.array(f_rows).reshape(-1)
        self._last_f = f_flat.copy()
        self._last_thrust = thrust
        saturated_any = any(sat)
        self._saturated_prev = saturated_any
        self._first = False
        fe0, fe1, fe2 = tau_e_hat[0:3].tolist()
        return ControlOutput._fast(
            inp.t, i, mode, law, fallback, thrust, u_f, f_max, np.array(quat), np.array(quat_fp), yaw,
            np.array(f_own), f_flat, f_raw, sat[i], saturated_any, u_f_clipped, batt_clamped, ref_saturated,
            singular or singular_fkm, tau, tau_e_hat.copy(),
            contact_force_estimate_f((Rf[2], Rf[5], Rf[8]), (fe0, fe1, fe2)),  # (3.45)
            q, nu, np.array(q_d_l), nu_d, eps,
        )
