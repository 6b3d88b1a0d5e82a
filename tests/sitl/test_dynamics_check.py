"""Independent check of the foundation model (thesis 2.5) against MuJoCo.

At random states the onboard model's M(q), c(q, ν) = C ν + g and g(q) must
equal MuJoCo's joint-space inertia (``mj_fullM``) and bias forces
(``qfrc_bias``) mapped to the FPR coordinates, to 1e-9 relative.

Mapping: MuJoCo's free joint has ``qvel = [linear velocity of the body
origin, world frame; angular velocity, body frame]`` (pinned below), which is
ν₁:₆ = [v_p; ᵖω_p] exactly because the platform body origin is P; the hinge
velocities are θ̇. Quadrotors: the onboard model treats them as point masses
at the leg tips (thesis 2.1, 2.5.5: their rotation decouples through the
ball joint). Two consistent treatments are checked: (a) the quadrotors'
rotational inertia set to ~0 (1e-14) and the ball DoFs dropped; (b) the real
inertia, with the ball velocities replaced by the quadrotors' absolute
angular velocities, under which MuJoCo's inertia matrix must become
block-diagonal: M_FPR ⊕ I_quad,1 ⊕ … ⊕ I_quad,n.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from onboard.model import FPRModel, RobotParams
from sitl.plant.mjcf import build_mjcf
from tests.sitl.conftest import skewed_params

REL = 1e-9


class MjFPR:
    """A MuJoCo FPR and the index maps to the FPR coordinates."""

    def __init__(self, params: RobotParams, quad_inertia_scale: float) -> None:
        self.params = params
        self.m = mujoco.MjModel.from_xml_string(build_mjcf(params, quad_inertia_scale=quad_inertia_scale))
        self.d = mujoco.MjData(self.m)
        m, n = self.m, params.n
        self.hq = np.array([m.jnt_qposadr[m.joint(f"hinge{i}").id] for i in range(n)])
        self.hv = np.array([m.jnt_dofadr[m.joint(f"hinge{i}").id] for i in range(n)])
        self.bq = np.array([m.jnt_qposadr[m.joint(f"ball{i}").id] for i in range(n)])
        self.bv = np.array([m.jnt_dofadr[m.joint(f"ball{i}").id] for i in range(n)])
        self.fpr = np.r_[0:6, self.hv]

    def set(self, q: np.ndarray, nu: np.ndarray, ball_quats: np.ndarray, ball_vel: np.ndarray) -> None:
        d = self.d
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[0:7] = q[0:7]
        d.qpos[self.hq] = q[7:]
        for i, a in enumerate(self.bq):
            d.qpos[a : a + 4] = ball_quats[i]
        d.qvel[self.fpr] = nu
        for i, a in enumerate(self.bv):
            d.qvel[a : a + 3] = ball_vel[i]
        mujoco.mj_forward(self.m, d)

    def full_m(self) -> np.ndarray:
        M = np.zeros((self.m.nv, self.m.nv))
        mujoco.mj_fullM(self.m, self.d, M)
        return M


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def _random(rng: np.random.Generator, n: int):
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    q = np.r_[rng.normal(size=3), quat, rng.uniform(0.1, 1.5, n)]
    nu = rng.normal(size=6 + n) * np.r_[np.ones(3), 2 * np.ones(3), np.ones(n)]
    bq = rng.normal(size=(n, 4))
    bq /= np.linalg.norm(bq, axis=1, keepdims=True)
    return q, nu, bq


_CASES = {}


def _case(name: str) -> tuple[FPRModel, MjFPR, MjFPR]:
    if name not in _CASES:
        from onboard.model import load_robot
        from tests.sitl.conftest import ROBOT_YAML

        params = load_robot(ROBOT_YAML) if name == "thesis" else skewed_params(int(name[-1]))
        _CASES[name] = (FPRModel(params), MjFPR(params, 0.0), MjFPR(params, 1.0))
    return _CASES[name]


def test_free_joint_velocity_convention() -> None:
    """qvel[0:3] is the body origin's world velocity, qvel[3:6] the body-frame angular velocity."""
    _, mj, _ = _case("thesis")
    rng = np.random.default_rng(3)
    q, nu, bq = _random(rng, 3)
    mj.set(q, nu, bq, np.zeros((3, 3)))
    v_world = np.zeros(6)
    v_local = np.zeros(6)
    mujoco.mj_objectVelocity(mj.m, mj.d, mujoco.mjtObj.mjOBJ_XBODY, 1, v_world, 0)
    mujoco.mj_objectVelocity(mj.m, mj.d, mujoco.mjtObj.mjOBJ_XBODY, 1, v_local, 1)
    np.testing.assert_allclose(v_world[3:6], nu[0:3], atol=1e-12)  # [angular; linear] layout
    np.testing.assert_allclose(v_local[0:3], nu[3:6], atol=1e-12)


@pytest.mark.parametrize("name", ["thesis", "skewed3", "skewed4", "skewed5"])
@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_inertia_bias_gravity_match_mujoco(name: str, seed: int) -> None:
    """(a) point-mass quadrotors: M, c, g equal MuJoCo's on the FPR DoFs."""
    model, mj, _ = _case(name)
    n = model.n
    q, nu, bq = _random(np.random.default_rng(seed), n)
    mj.set(q, nu, bq, np.zeros((n, 3)))
    terms = model.evaluate(q, nu)
    M_mj = mj.full_m()[np.ix_(mj.fpr, mj.fpr)]
    assert _rel(M_mj, terms.M) < REL, f"M differs: {M_mj - terms.M}"
    c_mj = mj.d.qfrc_bias[mj.fpr].copy()
    assert _rel(c_mj, terms.c) < REL, f"c differs: {c_mj - terms.c}"
    mj.set(q, np.zeros(6 + n), bq, np.zeros((n, 3)))
    g_mj = mj.d.qfrc_bias[mj.fpr].copy()
    assert _rel(g_mj, terms.g) < REL, f"g differs: {g_mj - terms.g}"
    # the Coriolis part alone (c − g), so gravity cannot hide a velocity-term error
    assert _rel(c_mj - g_mj, terms.c - terms.g) < REL


@pytest.mark.parametrize("name", ["thesis", "skewed4"])
@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_inertia_with_quadrotor_rotation_decouples(name: str, seed: int) -> None:
    """(b) real quadrotor inertia: in coordinates [ν; ω_quad,i (absolute, body)]
    MuJoCo's inertia matrix is M_FPR ⊕ I_quad (thesis 2.5.5)."""
    model, _, mj = _case(name)
    n = model.n
    q, nu, bq = _random(np.random.default_rng(seed), n)
    mj.set(q, nu, bq, np.zeros((n, 3)))
    m, d = mj.m, mj.d
    nv = m.nv
    # T maps [ν (6+n); ω_q (3n)] → MuJoCo qvel. Ball velocity (child frame,
    # relative) = ω_q − R_relᵀ ω_leg, with ω_leg in the leg frame.
    N = 6 + n
    T = np.zeros((nv, N + 3 * n))
    T[mj.fpr, np.arange(N)] = 1.0
    fr = model.frames(q)
    for i in range(n):
        R_leg = d.xmat[m.body(f"leg{i}").id].reshape(3, 3)
        R_q = d.xmat[m.body(f"quad{i}").id].reshape(3, 3)
        R_rel = R_leg.T @ R_q
        # ω_leg (leg frame) = ᵖR_liᵀ ᵖω_p + θ̇_i z
        W = np.zeros((3, N))
        W[:, 3:6] = fr.R_l[i].T
        W[2, 6 + i] = 1.0
        b = mj.bv[i]
        T[b : b + 3, :N] = -R_rel.T @ W
        T[b : b + 3, N + 3 * i : N + 3 * i + 3] = np.eye(3)
    Mt = T.T @ mj.full_m() @ T
    expect = np.zeros_like(Mt)
    expect[:N, :N] = model.inertia(q)
    for i in range(n):
        expect[N + 3 * i : N + 3 * i + 3, N + 3 * i : N + 3 * i + 3] = model.params.quad_inertia
    assert _rel(Mt, expect) < REL, f"max abs diff {np.max(np.abs(Mt - expect))}"
