"""Decentralized control of the FPR and PX4 setpoints (thesis 3.2–3.3, 4.3, App. C).

Pure math: numpy in, arrays out; no clocks, sockets or globals (time is an
argument). The agent runtime calls :meth:`Controller.step` at 50–250 Hz.

Usage::

    from onboard.model import load_robot
    from onboard.control import Controller, ControlInput, load_gains, make_chi

    params = load_robot("config/robot.yaml")
    ctrl = Controller(params, load_gains("config/gains.yaml"), index=0)
    out = ctrl.step(ControlInput(
        t=t,                                   # seconds, monotonic
        quat_p=quat_p_fp,                      # platform attitude in F_Fp (4.21)
        agents=[zeta_0, zeta_1, None],         # ζ_j (onboard.messages.AgentInfo), None = stale peer
        chi_d=make_chi(v_d, yaw_rate_d, pitch_d, roll_d, theta_d),
        chi_d_dot=make_chi(v_dot_d, yaw_acc_d, pitch_rate_d, roll_rate_d, theta_rate_d),
        yaw_local=px4_yaw_zup, battery_v=volts))
    out.u_f, out.quat       # → the MAVLink link (converts z-up/FLU to NED/FRD)

Inputs (:class:`ControlInput`): the platform attitude ᶠᵖ𝔮_p, every agent's
information vector ζ_j = (θ_j, ᶠᵖv_j, ᶠᵖ𝔮_j, f_t,j) as
:class:`onboard.messages.AgentInfo`
(own entry required, peers ``None`` when stale), teleop χᵈ and χ̇ᵈ (4.25),
desired contact force / interaction wrench, battery voltage, own local yaw,
the scheme (:class:`Mode`: AUTO, C, NC) and optionally the law
(:class:`Law`: PID, IMPEDANCE) for this step.

Outputs (:class:`ControlOutput`): own thrust f_t,iᵈ, u_f, attitude quaternion
(local z-up world, z-up body, w first) and the same in F_Fp, all agents'
thrust vectors f, τ, τ̂_e, the state and reference used, the mode actually
used and flags (saturation, u_f clipping, reference saturation, singular J,
C→NC fallback).

What an agent shares with its peers as ζ_i (4.36): its θ_i and ᶠᵖv_i from the
estimator, its actual attitude ᶠᵖ𝔮_i and ``out.thrust`` of its last step (the
thrust actually commanded). Every agent given the same ζ's computes the same
full f (tested); each keeps only its own share. ``mode`` and ``law`` also
accept their string values ("auto"/"C"/"NC", "pid"/"impedance").

Modules: :mod:`.reference` (4.26), :mod:`.tracking` (3.28–3.29, 4.29),
:mod:`.terms` (J, M, C, c, g), :mod:`.pid` (4.27–4.28), :mod:`.impedance`
(3.25–3.31, 3.43–3.45, 4.33–4.34), :mod:`.observers` (3.8, 3.13, 3.20–3.24),
:mod:`.allocation` (3.32), :mod:`.setpoints` (3.36–3.38, 4.38, C.1–C.2),
:mod:`.config` (``config/gains.yaml``), :mod:`.controller` (the step).

Frames: F_Fp is the flat platform frame (z up, the platform's yaw, 4.2.3);
it is used as the world frame of the model, so ``q = [0₃, ᶠᵖ𝔮_p, θ]`` (4.24).
Nothing here knows NED/FRD.
"""

from onboard.control.config import (
    BatteryThrust,
    ControlGains,
    Law,
    ObserverKind,
    load_gains,
)
from onboard.control.controller import Controller
from onboard.control.interface import ControlInput, ControlInputError, ControlOutput, Mode
from onboard.control.reference import make_chi

__all__ = [
    "BatteryThrust",
    "ControlGains",
    "ControlInput",
    "ControlInputError",
    "ControlOutput",
    "Controller",
    "Law",
    "Mode",
    "ObserverKind",
    "load_gains",
    "make_chi",
]
