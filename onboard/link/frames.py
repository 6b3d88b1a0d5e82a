"""z-up (thesis) <-> NED/FRD (PX4) conversions: the ONLY onboard module that knows NED.

Convention of MAVROS, so PX4 users recognise it:

- world ENU <-> NED: ``(x, y, z)_NED = (y, x, -z)_ENU``  (matrix ``T``)
- body FLU <-> FRD:  ``(x, y, z)_FRD = (x, -y, -z)_FLU`` (matrix ``B``)
- attitude: ``R_NED_FRD = T R_ENU_FLU B`` (both maps are their own inverse),
  i.e. with Hamilton quaternions (w first)
  ``q_NED_FRD = q_T ⊗ q_ENU_FLU ⊗ q_B`` where ``q_T`` is π about (1,1,0)/√2
  and ``q_B`` is π about x. In ZYX Euler angles this is
  ``(roll, pitch, yaw)_NED = (roll, -pitch, π/2 - yaw)_ENU``.

Every function is pure (floats in, floats out) and works on plain tuples so
the link can call it at 250 Hz without numpy overhead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = [
    "enu_to_ned",
    "ned_to_enu",
    "flu_to_frd",
    "frd_to_flu",
    "q_enu_flu_to_ned_frd",
    "q_ned_frd_to_enu_flu",
    "euler_enu_to_ned",
    "euler_ned_to_enu",
    "thrust_up_to_px4",
]

_A = 1.0 / math.sqrt(2.0)

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def enu_to_ned(v: Sequence[float]) -> Vec3:
    """World vector ENU -> NED: (y, x, -z)."""
    return (float(v[1]), float(v[0]), -float(v[2]))


def ned_to_enu(v: Sequence[float]) -> Vec3:
    """World vector NED -> ENU (the same swap: T is an involution)."""
    return (float(v[1]), float(v[0]), -float(v[2]))


def flu_to_frd(v: Sequence[float]) -> Vec3:
    """Body vector FLU -> FRD: (x, -y, -z). Also for body rates."""
    return (float(v[0]), -float(v[1]), -float(v[2]))


def frd_to_flu(v: Sequence[float]) -> Vec3:
    """Body vector FRD -> FLU (B is an involution)."""
    return (float(v[0]), -float(v[1]), -float(v[2]))


def _convert(q: Sequence[float]) -> Quat:
    # q_T ⊗ q ⊗ q_B, expanded: q_T = (0, a, a, 0), q_B = (0, 1, 0, 0);
    # result (up to the irrelevant global sign) = a (w+z, x+y, x-y, w-z).
    w, x, y, z = (float(c) for c in q)
    out = (_A * (w + z), _A * (x + y), _A * (x - y), _A * (w - z))
    if out[0] < 0.0:  # keep w >= 0 (same rotation, canonical sign)
        out = (-out[0], -out[1], -out[2], -out[3])
    return out


def q_enu_flu_to_ned_frd(q: Sequence[float]) -> Quat:
    """Attitude FLU-in-ENU (thesis, z-up) -> FRD-in-NED (PX4), w first."""
    return _convert(q)


def q_ned_frd_to_enu_flu(q: Sequence[float]) -> Quat:
    """Attitude FRD-in-NED (PX4) -> FLU-in-ENU (z-up), w first.

    ``R_ENU_FLU = T R_NED_FRD B`` since ``T = T⁻¹`` and ``B = B⁻¹``, so the
    same expansion applies.
    """
    return _convert(q)


def euler_enu_to_ned(roll: float, pitch: float, yaw: float) -> Vec3:
    """ZYX Euler angles of a FLU-in-ENU attitude -> FRD-in-NED angles."""
    return (roll, -pitch, _wrap(math.pi / 2.0 - yaw))


def euler_ned_to_enu(roll: float, pitch: float, yaw: float) -> Vec3:
    """ZYX Euler angles of a FRD-in-NED attitude -> FLU-in-ENU angles."""
    return (roll, -pitch, _wrap(math.pi / 2.0 - yaw))


def thrust_up_to_px4(thrust_norm: float) -> float:
    """Collective thrust along +z FLU, normalised 0..1 -> PX4's 0..1 (along -z FRD).

    The direction flip is implicit in PX4's definition of SET_ATTITUDE_TARGET
    ``thrust`` (a positive collective), so only the range is enforced here.
    """
    if not math.isfinite(thrust_norm):
        return 0.0
    return min(1.0, max(0.0, float(thrust_norm)))


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))
