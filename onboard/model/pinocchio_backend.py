"""Optional Pinocchio backend for :meth:`FPRModel.evaluate` (J, M, c, g at compiled speed).

The FPR as a Pinocchio kinematic tree (thesis 2.3, 2.5; Table B.1 inertias):

* base: a ``JointModelTranslation`` (``q = p_p``, velocity ``v_p`` in the world
  frame) carrying a massless body, then a ``JointModelSpherical``
  (``q`` = the platform quaternion, x, y, z, w; velocity ``ᵖω_p``) carrying the
  platform (m_p, ms_p, I_Op). The generalised velocity is then exactly the
  thesis' ``ν₁:₆ = [v_p (world); ᵖω_p]`` (2.2): no change of coordinates.
* leg i: a revolute joint about z at ``ᵖr_PAi`` with rotation
  ``Rz(α_i) Rx(−π/2)`` (2.8 at θ = 0), carrying the composite leg + multirotor
  body (m_i, ms_i, I_i of 2.36–2.42, in F_li).
* an operational frame at each leg tip B_i (``ˡⁱ[l, 0, 0]``) for ``J`` (2.20).

``M`` = CRBA (upper triangle, symmetrised), ``c = C ν + g`` = RNEA with
``ν̇ = 0`` (2.25), ``g`` = ``computeGeneralizedGravity`` (2.86), ``J`` = the
tips' translational Jacobians in world axes. The pure-numpy model
(:mod:`onboard.model.dynamics_spatial`, :mod:`dynamics_rne`, :mod:`statics`)
stays the reference; ``tests/model/test_pinocchio_backend.py`` pins this one to it.

Requires the ``pin`` package (``pip install 'fpr-ground-station[model-fast]'``;
wheels for x86_64 and aarch64, glibc >= 2.28, e.g. 64-bit Raspberry Pi OS).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from onboard.model.params import RobotParams

Array = NDArray[np.float64]


def available() -> bool:
    """True if Pinocchio (the ``pin`` package) can be imported."""
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        return False
    return True


def _inertia(pin, m: float, ms: Array, I_origin: Array):  # type: ignore[no-untyped-def]
    """Pinocchio inertia from mass, first moment and inertia at the body origin (2.47)."""
    c = ms / m if m > 0 else np.zeros(3)
    I_com = I_origin - m * (float(c @ c) * np.eye(3) - np.outer(c, c))  # parallel axes
    return pin.Inertia(float(m), c, I_com)


class PinocchioFPR:
    """The FPR tree in Pinocchio and the per-step terms (same conventions as :class:`FPRModel`)."""

    def __init__(self, params: RobotParams) -> None:
        import pinocchio as pin

        self._pin = pin
        n = params.n
        model = pin.Model()
        model.gravity = pin.Motion(np.array([0.0, 0.0, -params.g, 0.0, 0.0, 0.0]))
        jt = model.addJoint(0, pin.JointModelTranslation(), pin.SE3.Identity(), "platform_translation")
        jr = model.addJoint(jt, pin.JointModelSpherical(), pin.SE3.Identity(), "platform_rotation")
        model.appendBodyToJoint(jr, _inertia(pin, params.m_p, params.ms_p, params.I_p), pin.SE3.Identity())
        self.tips = []
        for i in range(n):
            a = float(params.alpha[i])
            Rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
            Rx = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # Rx(−π/2)
            place = pin.SE3(Rz @ Rx, np.asarray(params.r_pa[i], float))
            jl = model.addJoint(jr, pin.JointModelRZ(), place, f"leg{i}")
            model.appendBodyToJoint(jl, _inertia(pin, params.m[i], params.ms[i], params.I[i]), pin.SE3.Identity())
            fid = model.addFrame(pin.Frame(f"tip{i}", jl, 0, pin.SE3(np.eye(3), np.array([params.l, 0.0, 0.0])),
                                           pin.FrameType.OP_FRAME))
            self.tips.append(fid)
        self.model = model
        self.data = model.createData()
        self.n = n
        #: q (thesis order, w first) -> Pinocchio's [p (3), x y z w (4), θ (n)]
        self._perm = np.r_[0:3, 4:7, 3, 7:7 + n]
        self._zero = np.zeros(model.nv)
        self._lower = np.tril_indices(model.nv, -1)
        self._frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self._crba, self._rnea = pin.crba, pin.rnea
        self._grav, self._jac = pin.computeGeneralizedGravity, pin.computeJointJacobians
        self._place, self._fjac = pin.updateFramePlacements, pin.getFrameJacobian

    def evaluate(self, q: Array, nu: Array) -> tuple[Array, Array, Array, Array]:
        """``(J, M, c, g)`` at ``q = [p_p, q_p (w first), θ]``, ``ν`` (validated by the caller)."""
        model, data = self.model, self.data
        qp = q[self._perm]
        M = self._crba(model, data, qp).copy()  # upper triangle (2.63)
        lo = self._lower
        M[lo] = M.T[lo]
        c = self._rnea(model, data, qp, nu, self._zero).copy()  # C ν + g (2.25)
        g = self._grav(model, data, qp).copy()  # (2.86)
        self._jac(model, data, qp)
        self._place(model, data)
        fj, frame = self._fjac, self._frame
        J = np.concatenate([fj(model, data, f, frame)[0:3] for f in self.tips])  # (2.20)
        return J, M, c, g
