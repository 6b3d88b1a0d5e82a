"""``FPRModel``: the stable public surface of the robot model.

Every method takes the state as arrays and returns arrays; inputs are
validated (sizes, finiteness, quaternion norm) once per call. For the
control loop, :meth:`FPRModel.evaluate` computes J, M, c and g together from
one set of frames.

Which algorithm backs which method:

* ``inertia`` — composite-rigid-body algorithm (spatial vectors, 2.5.3);
  ``inertia_rne`` — recursive Newton–Euler (2.5.2), for cross-checks.
* ``bias`` (= Cν + g), ``coriolis_vector`` (= Cν) — recursive Newton–Euler.
* ``coriolis`` (the matrix C) — Echeandia's algorithm (2.5.3).
* ``gravity`` — static model (2.5.4).

``evaluate`` has two backends with the same results (to ~1e-14, pinned in
``tests/model/test_pinocchio_backend.py``): ``numpy`` (the reference above)
and ``pinocchio`` (:mod:`onboard.model.pinocchio_backend`, compiled CRBA /
RNEA / gravity / frame Jacobians, ~10x faster), chosen by ``backend`` or
``$FPR_MODEL_BACKEND``; ``auto`` (the default) takes Pinocchio when the
``pin`` package is installed (extra ``model-fast``). Every other method is
the numpy reference. An ``FPRModel`` with the Pinocchio backend keeps
Pinocchio's work data: use one model per thread.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.model import dynamics_rne, dynamics_spatial, geometry, kinematics, statics
from onboard.model.geometry import Frames
from onboard.model.params import RobotParams
from onboard.model.rotations import QUAT_NORM_TOL
from onboard.model.state import checked_q, checked_vector

Array = NDArray[np.float64]

#: ``FPRModel._pin_q`` decides on its own float norm only this far inside the quaternion tolerance
_NORM_FAST = QUAT_NORM_TOL - 1e-12


@dataclass(frozen=True)
class ModelTerms:
    """J, M, c and g at one state (the control loop's per-step model)."""

    J: Array  #: (3n, 6+n) Jacobian (2.20)
    M: Array  #: (6+n, 6+n) inertia matrix
    c: Array  #: (6+n,) bias C ν + g (2.25)
    g: Array  #: (6+n,) gravity wrench (2.86)

    @classmethod
    def _make(cls, J: Array, M: Array, c: Array, g: Array) -> "ModelTerms":
        """Construct without the frozen-dataclass ``__setattr__`` per field (the control loop's path)."""
        t = object.__new__(cls)
        t.__dict__.update(J=J, M=M, c=c, g=g)
        return t


#: environment variable choosing the backend of :meth:`FPRModel.evaluate`
BACKEND_ENV = "FPR_MODEL_BACKEND"
BACKENDS = ("auto", "numpy", "pinocchio")


def select_backend(backend: str | None = None) -> str:
    """``numpy`` or ``pinocchio`` for a requested backend (None: ``$FPR_MODEL_BACKEND``, else auto)."""
    from onboard.model import pinocchio_backend

    name = (backend or os.environ.get(BACKEND_ENV, "") or "auto").strip().lower()
    if name not in BACKENDS:
        raise ValueError(f"model backend {name!r}: choose one of {', '.join(BACKENDS)}")
    if name == "auto":
        return "pinocchio" if pinocchio_backend.available() else "numpy"
    if name == "pinocchio" and not pinocchio_backend.available():
        raise ValueError("model backend 'pinocchio' needs the pin package (pip install pin)")
    return name


class FPRModel:
    """Geometry, kinematics and dynamics of an FPR with ``params.n`` legs."""

    def __init__(self, params: RobotParams, backend: str | None = None) -> None:
        self.params = params
        self.n = params.n
        self._sc = dynamics_spatial.spatial_constants(params)
        self.backend = select_backend(backend)
        self._pin = None
        if self.backend == "pinocchio":
            from onboard.model.pinocchio_backend import PinocchioFPR

            self._pin = PinocchioFPR(params)

    def __getstate__(self) -> dict[str, Any]:  # Pinocchio's objects are rebuilt, not pickled
        state = dict(self.__dict__)
        state["_pin"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if self.backend == "pinocchio":
            from onboard.model.pinocchio_backend import PinocchioFPR

            self._pin = PinocchioFPR(self.params)

    # -- state handling -------------------------------------------------
    def frames(self, q: ArrayLike) -> Frames:
        """Validated leg frames at ``q`` (raises ``StateError`` on bad input)."""
        return geometry.frames(self.params, checked_q(q, self.n))

    def _nu(self, nu: ArrayLike, name: str = "nu") -> Array:
        return checked_vector(nu, self.params.dof, name)

    # -- geometry --------------------------------------------------------
    def igm(self, q: ArrayLike) -> Array:
        """Multirotor positions, shape (n, 3) (2.9)."""
        qa = checked_q(q, self.n)
        return geometry.igm(self.params, qa, geometry.frames(self.params, qa))

    def leg_angles(self, p_p: ArrayLike, quat: ArrayLike, p_quads: ArrayLike) -> Array:
        """Leg angles from world positions of the platform and multirotors (2.11)."""
        return geometry.leg_angles_world(self.params, p_p, quat, p_quads)

    def leg_angles_local(self, p_quads_in_platform: ArrayLike) -> Array:
        """Leg angles from multirotor positions in F_p (4.18)."""
        return geometry.leg_angles_local(self.params, p_quads_in_platform)

    # -- kinematics ------------------------------------------------------
    def jacobian(self, q: ArrayLike) -> Array:
        """``J(q)`` with ``v = J ν`` (2.20)."""
        return kinematics.jacobian(self.params, self.frames(q))

    def jacobian_dot(self, q: ArrayLike, nu: ArrayLike) -> Array:
        """``J̇(q, ν)`` (2.23)."""
        return kinematics.jacobian_dot(self.params, self.frames(q), self._nu(nu))

    def inverse_kinematics(self, q: ArrayLike, nu: ArrayLike) -> Array:
        """Multirotor velocities ``v = J ν``, shape (3n,) (2.20)."""
        return self.jacobian(q) @ self._nu(nu)

    def forward_kinematics(self, q: ArrayLike, v: ArrayLike) -> Array:
        """``ν = J⁺ v`` (2.21)."""
        return kinematics.forward_kinematics(self.jacobian(q), checked_vector(v, 3 * self.n, "v"))

    def forward_kinematics_accel(self, q: ArrayLike, nu: ArrayLike, v_dot: ArrayLike) -> Array:
        """``ν̇ = J⁺(v̇ − J̇ν)`` (2.24)."""
        fr, nua = self.frames(q), self._nu(nu)
        J = kinematics.jacobian(self.params, fr)
        Jd = kinematics.jacobian_dot(self.params, fr, nua)
        return kinematics.forward_kinematics_accel(J, Jd, nua, checked_vector(v_dot, 3 * self.n, "v_dot"))

    def actuation_wrench(self, q: ArrayLike, f: ArrayLike) -> Array:
        """``τ = Jᵀ f`` (2.28) for thrusts ``f`` (3n, world frame)."""
        return kinematics.actuation_wrench(self.jacobian(q), checked_vector(f, 3 * self.n, "f"))

    # -- dynamics --------------------------------------------------------
    def inertia(self, q: ArrayLike) -> Array:
        """``M(q)`` by the composite-rigid-body algorithm."""
        return dynamics_spatial.inertia_crba(self.params, self.frames(q), self._sc)

    def inertia_rne(self, q: ArrayLike) -> Array:
        """``M(q)`` by recursive Newton–Euler (independent check)."""
        return dynamics_rne.inertia_rne(self.params, self.frames(q))

    def bias(self, q: ArrayLike, nu: ArrayLike) -> Array:
        """``c(q, ν) = C(q, ν) ν + g(q)`` (2.25–2.26), by recursive Newton–Euler."""
        return dynamics_rne.bias_rne(self.params, self.frames(q), self._nu(nu))

    def coriolis_vector(self, q: ArrayLike, nu: ArrayLike) -> Array:
        """``C(q, ν) ν`` by recursive Newton–Euler with g = 0."""
        return dynamics_rne.bias_rne(self.params, self.frames(q), self._nu(nu), gravity=0.0)

    def coriolis(self, q: ArrayLike, nu: ArrayLike) -> Array:
        """Coriolis matrix ``C(q, ν)`` with ``Ṁ = C + Cᵀ`` (2.65, 2.84)."""
        return dynamics_spatial.coriolis_matrix(self.params, self.frames(q), self._nu(nu), self._sc)

    def inertia_coriolis(self, q: ArrayLike, nu: ArrayLike) -> tuple[Array, Array]:
        """``(M, C)`` together (2.64–2.85), by the backend (Pinocchio or the spatial algorithms)."""
        if self._pin is not None:
            return self._pin.inertia_coriolis(checked_q(q, self.n), self._nu(nu))
        return dynamics_spatial.inertia_coriolis(self.params, self.frames(q), self._nu(nu), self._sc)

    def gravity(self, q: ArrayLike) -> Array:
        """``g(q)`` by the static model (2.86–2.91)."""
        return statics.gravity_static(self.params, self.frames(q))

    def hover_forces(self, q: ArrayLike) -> Array:
        """The quadrotors' thrust vectors holding the robot still at ``q``, (n, 3) in F_0:
        the least-norm ``f`` with ``Jᵀ f = g(q)`` (2.28 at rest), as the controller's
        allocation ``[Jᵀ]†`` (4.27) shares it."""
        qa = checked_q(q, self.params.n)
        f = np.linalg.lstsq(self.jacobian(qa).T, self.gravity(qa), rcond=None)[0]
        return f.reshape(self.params.n, 3)

    def inverse_dynamics(self, q: ArrayLike, nu: ArrayLike, nu_dot: ArrayLike) -> Array:
        """``τ = M ν̇ + c`` (2.25), by recursive Newton–Euler."""
        return dynamics_rne.rne(
            self.params, self.frames(q), self._nu(nu), self._nu(nu_dot, "nu_dot"), self.params.g
        )

    def forward_dynamics(self, q: ArrayLike, nu: ArrayLike, tau: ArrayLike) -> Array:
        """``ν̇ = M⁻¹(τ − c)`` (2.25)."""
        fr, nua = self.frames(q), self._nu(nu)
        M = dynamics_spatial.inertia_crba(self.params, fr, self._sc)
        c = dynamics_rne.bias_rne(self.params, fr, nua)
        return np.linalg.solve(M, checked_vector(tau, self.params.dof, "tau") - c)

    def evaluate(self, q: ArrayLike, nu: ArrayLike) -> ModelTerms:
        """J (2.20), M (2.63), c = Cν + g (2.25), g (2.86) at one state (the backend's)."""
        pin = self._pin
        if pin is None:
            return self.evaluate_reference(q, nu)
        qp = self._pin_q(q)  # q first, then ν: the reference's order of errors
        nua = np.asarray(nu, dtype=float)
        # one float sum (on a list: cheaper than numpy's reduction for ~10 values) finds inf / nan
        if nua.shape != (6 + self.n,) or not math.isfinite(sum(nua.tolist())):
            nua = self._nu(nu)  # raises with the reference message (or a finite overflowing sum)
        J, M, c, g = pin.evaluate_pin(qp, nua)
        return ModelTerms._make(J, M, c, g)

    def _pin_q(self, q: ArrayLike) -> Array:
        """``checked_q`` (2.1) fused with the reordering for Pinocchio: one copy, the same checks and
        errors, the same result to an ulp of ``|q_p|`` (a Python-float norm; near the tolerance,
        ``checked_q`` itself decides)."""
        n = self.n
        qa = np.asarray(q, dtype=float)
        if qa.shape != (7 + n,):
            checked_q(q, n)  # raises with the reference message
        v = qa.tolist()
        if not math.isfinite(sum(v)):
            checked_q(q, n)  # raises with the reference message (or passes: a finite overflowing sum)
        w, x, y, z = v[3:7]
        nrm = math.sqrt(w * w + x * x + y * y + z * z)
        if not abs(nrm - 1.0) < _NORM_FAST:  # past or within rounding of the tolerance (or overflowing)
            return self._pin.pin_q(checked_q(q, n))  # type: ignore[union-attr]  # raises, or the reference
        qp = qa[self._pin._perm]  # type: ignore[union-attr]  # p, x y z w, θ (a copy)
        if nrm != 1.0:
            qp[3:7] = (x / nrm, y / nrm, z / nrm, w / nrm)
        return qp

    def evaluate_reference(self, q: ArrayLike, nu: ArrayLike) -> ModelTerms:
        """J, M, c, g by the pure-numpy reference, sharing one set of frames."""
        fr, nua = self.frames(q), self._nu(nu)
        p = self.params
        return ModelTerms(
            J=kinematics.jacobian(p, fr),
            M=dynamics_spatial.inertia_crba(p, fr, self._sc),
            c=dynamics_rne.bias_rne(p, fr, nua),
            g=statics.gravity_static(p, fr),
        )
