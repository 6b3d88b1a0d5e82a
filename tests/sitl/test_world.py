"""World: payloads change the plant exactly like a heavier platform, contact
forces are measured, wind pushes, and the loop still flies."""

from __future__ import annotations

import dataclasses

import msgspec
import mujoco
import numpy as np
import pytest

from onboard.model import FPRModel
from sitl.config import BoardConfig, PayloadConfig, WindConfig, WorldConfig
from sitl.scenarios.hover import fly_hover
from sitl.world import attach_world
from tests.sitl.helpers import make_rig


def _cfg(**world):
    base = make_rig().cfg
    return msgspec.structs.replace(base, world=WorldConfig(**world))


def test_payload_equals_a_heavier_platform_in_the_onboard_model() -> None:
    """After attaching m_L at r (F_p), MuJoCo's M and g equal the onboard model
    with m_p + m_L, ms_p + m_L r, I_p + m_L([r]ᵀ[r]) (2.31–2.32) to 1e-9."""
    rig = make_rig()
    pl = rig.plant
    mL, r = 0.4, np.array([0.02, -0.01, -0.12])
    p = rig.params
    p2 = dataclasses.replace(
        p, m_p=p.m_p + mL, ms_p=p.ms_p + mL * r, I_p=p.I_p + mL * (float(r @ r) * np.eye(3) - np.outer(r, r))
    )
    model, model0 = FPRModel(p2), FPRModel(p)
    rng = np.random.default_rng(5)
    idx = pl._fpr_dofs
    nv = pl.model.nv

    def mj_terms(q):
        pl.set_fpr_state(q)  # ball velocities cancel the legs' rotation: quadrotors not spinning
        M = np.zeros((nv, nv))
        mujoco.mj_fullM(pl.model, pl.data, M)
        pl.data.qvel[:] = 0
        mujoco.mj_forward(pl.model, pl.data)
        return M[np.ix_(idx, idx)], pl.data.qfrc_bias[idx].copy()

    for _ in range(5):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        q = np.r_[rng.normal(size=3), quat, rng.uniform(0.2, 1.4, 3)]
        pl.set_platform_load(mL, r)
        M1, g1 = mj_terms(q)
        pl.set_platform_load(0.0, r)
        M0, _ = mj_terms(q)
        # the quadrotors' rotational inertia is in both and cancels in the difference
        dM_ref = model.inertia(q) - model0.inertia(q)
        assert np.linalg.norm((M1 - M0) - dM_ref) / np.linalg.norm(dM_ref) < 1e-9
        assert np.linalg.norm(g1 - model.gravity(q)) / np.linalg.norm(model.gravity(q)) < 1e-9
    pl.set_platform_load(0.0, r)
    assert pl.model.body_mass[pl.body_id("platform")] == pytest.approx(p.m_p)


def test_payload_attached_mid_flight_is_carried() -> None:
    cfg = _cfg(payloads=[PayloadConfig(mass_kg=0.4, attach_s=5.0)])
    rig = make_rig(cfg=cfg)
    world = attach_world(rig.sim, cfg.world)
    res = fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=15.0)
    assert world.payload_mass_kg == pytest.approx(0.4)
    err = res.rmse(t0=12.0)
    assert err["position_m"] < 0.1 and err["roll_deg"] < 2.0 and err["mean_theta_deg"] < 2.0, err
    z = res.window(5.0)[:, 2]
    assert z.min() < res.target_z - 0.005  # it did sag when the load came on


@pytest.mark.parametrize("floor", ["ground", "board"])
def test_contact_force_supports_the_weight(floor: str) -> None:
    if floor == "ground":
        cfg = _cfg()
    else:
        base = make_rig().cfg
        cfg = msgspec.structs.replace(
            base,
            physics=msgspec.structs.replace(base.physics, ground=False),
            world=WorldConfig(board=BoardConfig(center_m=(0.0, 0.0, -0.01), half_size_m=(3.0, 3.0, 0.01))),
        )
    rig = make_rig(cfg=cfg)
    rig.plant.reset_flat(45.0)
    rig.plant.step(1500)  # settle
    total = sum(rig.plant.contact_force(f"quad{i}") for i in range(3))
    weight = rig.params.m_tot * rig.params.g
    np.testing.assert_allclose(total, [0.0, 0.0, weight], atol=0.02 * weight)


def test_wind_pushes_and_the_loop_holds() -> None:
    cfg = _cfg(wind=WindConfig(enabled=True, mean_m_s=(3.0, 0.0, 0.0), gust_std_m_s=1.0))
    rig = make_rig(cfg=cfg)
    world = attach_world(rig.sim, cfg.world)
    res = fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=10.0)
    d = rig.plant.data
    assert d.xfrc_applied[rig.plant.body_id("quad0"), 0] > 0.05  # downwind drag
    assert np.linalg.norm(world.gust) > 0
    err = res.rmse(t0=6.0)
    assert err["position_m"] < 0.15 and err["roll_deg"] < 3.0, err


def test_set_fpr_state_round_trips_and_quadrotors_do_not_spin() -> None:
    rig = make_rig()
    pl = rig.plant
    rng = np.random.default_rng(9)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    q = np.r_[0.1, -0.2, 3.0, quat, 0.7, 0.8, 0.9]
    nu = rng.normal(size=9)
    pl.set_fpr_state(q, nu)
    st = pl.state()
    np.testing.assert_allclose(st.q, q, atol=1e-12)
    np.testing.assert_allclose(st.nu, nu, atol=1e-12)
    for i in range(3):
        np.testing.assert_allclose(pl.hil_state(i).omega_rad_s, 0.0, atol=1e-9)
    # leg tips are where the onboard model puts the quadrotors (2.9), moving at J ν (2.20)
    np.testing.assert_allclose(st.quad_pos, rig.model.igm(q), atol=1e-12)
    v = np.concatenate([pl.hil_state(i).velocity_m_s for i in range(3)])
    np.testing.assert_allclose(v, rig.model.inverse_kinematics(q, nu), atol=1e-10)
