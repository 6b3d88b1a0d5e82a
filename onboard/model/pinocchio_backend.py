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

``M`` = CRBA (symmetric), ``c = C ν + g`` = RNEA with ``ν̇ = 0`` (2.25),
``g = g₀ M e_z`` (gravity is an upward acceleration of the translating base,
2.39; equal to the static model 2.86), ``J`` = the tips' translational
Jacobians in world axes, from the joint Jacobians that the WORLD-convention
CRBA leaves in ``data.J`` (no separate pass, :attr:`PinocchioFPR.fast`). The pure-numpy model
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
        nv = model.nv
        lo = np.tril_indices(nv, -1)
        self._lower = lo
        self._lower_flat = lo[0] * nv + lo[1]  # M's lower triangle ← its upper (CRBA fills the upper)
        self._upper_flat = lo[1] * nv + lo[0]
        self._g0 = float(params.g)
        self._frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self._crba, self._rnea = pin.crba, pin.rnea
        self._grav, self._jac = pin.computeGeneralizedGravity, pin.computeJointJacobians
        self._place, self._fjac = pin.updateFramePlacements, pin.getFrameJacobian
        self._cor = pin.computeCoriolisMatrix
        self._world = getattr(getattr(pin, "Convention", None), "WORLD", None)
        #: the fast path of :meth:`evaluate_pin` (no copies, no symmetrisation, no separate
        #: joint-Jacobian pass) holds for this Pinocchio (:meth:`_bindings_fast`)
        self.fast = self._world is not None and self._bindings_fast()

    def _probe_state(self) -> tuple[Array, Array]:
        """A generic Pinocchio state ``(q, ν)`` (no symmetry, θ_i distinct) for the binding probes."""
        quat = np.array([0.1, -0.2, 0.3, 0.9])
        q = np.r_[0.1, -0.2, 0.3, quat / np.linalg.norm(quat), 0.3 + 0.1 * np.arange(self.n)]
        return q, np.linspace(-0.5, 0.7, self.model.nv)

    def _bindings_fast(self) -> bool:
        """True if, on a fresh ``Data`` at a generic state, this Pinocchio's bindings return
        ``crba`` (both conventions) as a symmetric array of its own (pin 3: ``make_symmetric``, a copy),
        ``rnea`` and ``computeCoriolisMatrix`` as arrays of their own, and WORLD-convention
        ``crba`` leaves the joint Jacobians ``data.J`` that ``computeJointJacobians`` computes
        (its documented by-product), bit for bit."""
        model = self.model
        qp, nu = self._probe_state()
        try:
            d = model.createData()
            M = self._crba(model, d, qp, self._world)
            J = [self._fjac(model, d, f, self._frame).copy() for f in self.tips]
            c = self._rnea(model, d, qp, nu, self._zero)
            C = self._cor(model, d, qp, nu)
            M_local = self._crba(model, d, qp)  # the default (LOCAL) convention, for inertia_coriolis_pin
            if any(np.shares_memory(x, y) for x, y in ((M, d.M), (c, d.tau), (C, d.C), (M_local, d.M))):
                return False
            d2 = model.createData()
            self._jac(model, d2, qp)
            J2 = [self._fjac(model, d2, f, self._frame) for f in self.tips]
        except Exception:  # noqa: BLE001  # another Pinocchio: the general path
            return False
        return (np.array_equal(M, M.T) and np.array_equal(M_local, M_local.T)
                and all(np.array_equal(a, b) for a, b in zip(J, J2)))

    def evaluate(self, q: Array, nu: Array) -> tuple[Array, Array, Array, Array]:
        """``(J, M, c, g)`` at ``q = [p_p, q_p (w first), θ]``, ``ν`` (validated by the caller)."""
        return self.evaluate_pin(q[self._perm], nu)

    def pin_q(self, q: Array) -> Array:
        """Pinocchio's configuration of a thesis ``q`` (a copy)."""
        return q[self._perm]

    def evaluate_pin(self, qp: Array, nu: Array) -> tuple[Array, Array, Array, Array]:
        """:meth:`evaluate` with Pinocchio's configuration ``qp`` (:meth:`pin_q`).

        Fast path (:attr:`fast`): one WORLD-convention CRBA gives M (2.63, symmetric, a fresh
        array) and the joint Jacobians, from which the tips' translational Jacobians J (2.20)
        are read; one RNEA gives c (2.25); g = g₀ M e_z. No copies.
        """
        if not self.fast:
            return self._evaluate_general(qp, nu)
        model, data = self.model, self.data
        M = self._crba(model, data, qp, self._world)  # M (2.63), and data.J
        fj, frame = self._fjac, self._frame
        J = np.concatenate([fj(model, data, f, frame)[0:3] for f in self.tips])  # world axes (2.20)
        c = self._rnea(model, data, qp, nu, self._zero)  # C ν + g (2.25)
        # gravity acts as an upward acceleration of the base (2.39): g(q) = g₀ M e_z (= 2.86); M = Mᵀ
        return J, M, c, self._g0 * M[2]

    def _evaluate_general(self, qp: Array, nu: Array) -> tuple[Array, Array, Array, Array]:
        """:meth:`evaluate_pin` for any Pinocchio >= 3 (copies, symmetrisation, a joint-Jacobian pass)."""
        model, data = self.model, self.data
        M = self._crba(model, data, qp).copy()  # upper triangle (2.63)
        Mf = M.reshape(-1)
        Mf[self._lower_flat] = Mf[self._upper_flat]
        c = self._rnea(model, data, qp, nu, self._zero).copy()  # C ν + g (2.25)
        g = self._g0 * M[:, 2]  # (2.39, = 2.86)
        self._jac(model, data, qp)  # joint Jacobians and placements
        fj, frame = self._fjac, self._frame
        J = np.empty((3 * self.n, model.nv))
        for i, f in enumerate(self.tips):  # the tips' translational Jacobians, world axes (2.20)
            J[3 * i: 3 * i + 3] = fj(model, data, f, frame)[0:3]
        return J, M, c, g

    def inertia_coriolis(self, q: Array, nu: Array) -> tuple[Array, Array]:
        """``(M, C)`` with ``Ṁ = C + Cᵀ`` (2.64–2.85): Pinocchio's Coriolis matrix is the
        same factorisation as Echeandia & Wensing's (2.84), equal to rounding."""
        return self.inertia_coriolis_pin(q[self._perm], nu)

    def inertia_coriolis_pin(self, qp: Array, nu: Array) -> tuple[Array, Array]:
        """:meth:`inertia_coriolis` with Pinocchio's configuration ``qp`` (:meth:`pin_q`)."""
        model, data = self.model, self.data
        if self.fast:  # fresh, symmetric arrays (:meth:`_bindings_fast`)
            return self._crba(model, data, qp), self._cor(model, data, qp, nu)
        M = self._crba(model, data, qp).copy()
        Mf = M.reshape(-1)
        Mf[self._lower_flat] = Mf[self._upper_flat]
        return M, self._cor(model, data, qp, nu).copy()
