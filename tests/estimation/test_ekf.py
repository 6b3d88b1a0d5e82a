"""Relative-pose EKF (4.4–4.16): prediction, delayed correction, gating, bad input."""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.estimation.config import EkfConfig
from onboard.estimation.ekf import RelativePoseEKF, omega_matrix
from onboard.estimation.transforms import pose_to_vec, rotvec_of
from onboard.model.rotations import quat_integrate, quat_mul, quat_to_rot

Z0 = np.array([0.8, 0.0, -0.8, 1.0, 0.0, 0.0, 0.0])


def _ready(cfg: EkfConfig | None = None, t0: float = 0.0) -> RelativePoseEKF:
    f = RelativePoseEKF(cfg)
    f.predict(t0, np.zeros(3))
    assert f.correct(t0, Z0) == "candidate"
    assert f.correct(t0, Z0) == "initialized"
    return f


def test_uses_filterpy_and_omega_matches_quaternion_product() -> None:
    f = RelativePoseEKF()
    assert isinstance(f.kf, ExtendedKalmanFilter)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w = rng.normal(size=3)
        assert np.allclose(omega_matrix(w) @ q, 0.5 * quat_mul(q, np.concatenate(([0.0], w))))  # (4.7, 4.8)


def test_gyro_prediction_integrates_rotation() -> None:
    f = _ready()
    w = np.array([0.3, -0.2, 0.5])
    q_true = Z0[3:].copy()
    for k in range(1, 101):
        assert f.predict(k * 0.02, w)
        q_true = quat_integrate(q_true, w, 0.02)
    out = f.output()
    assert np.allclose(out.p, Z0[:3])
    ang = np.linalg.norm(rotvec_of(quat_to_rot(q_true).T @ quat_to_rot(out.q)))
    assert ang < 1e-3 and abs(np.linalg.norm(out.q) - 1.0) < 1e-12
    assert out.P[0, 0] > EkfConfig().p0_pos_m ** 2  # covariance grows without corrections


def test_static_convergence_and_staleness() -> None:
    cfg = EkfConfig()
    f = _ready(cfg)
    rng = np.random.default_rng(1)
    t = 0.0
    for k in range(200):
        t = (k + 1) * 0.02
        f.predict(t, np.zeros(3))
        if k % 2 == 0:
            z = Z0.copy()
            z[:3] += rng.normal(0, 0.04, 3)
            assert f.correct(t, z) in ("accepted", "rejected_gate")
    out = f.output()
    assert np.linalg.norm(out.p - Z0[:3]) < 0.05
    assert not out.stale and out.valid and out.accepted > 80
    assert out.P[0, 0] < cfg.r_pos_m**2 / 4
    t_acc = out.last_accept_s
    f.predict(t_acc + 0.49, np.zeros(3))
    assert not f.output().stale
    f.predict(t_acc + 0.51, np.zeros(3))
    assert f.output().stale and not f.output().valid


def test_delayed_detection_equals_in_order_processing() -> None:
    """A detection applied late (history replay) gives the same state as applying it at its stamp."""
    rng = np.random.default_rng(2)
    gyros = rng.normal(0, 0.3, size=(20, 3))
    z = Z0.copy()
    z[:3] += [0.03, -0.02, 0.01]
    z[3:] = quat_integrate(Z0[3:], [0.02, 0.01, -0.03], 1.0)
    stamp = 0.02 * 7 + 0.005  # between two gyro samples
    a, b = _ready(), _ready()
    for k, w in enumerate(gyros):
        t = (k + 1) * 0.02
        if k == 7:  # in order: the gyro held over (0.14, 0.16] is gyros[7]
            a.predict(stamp, w)
            assert a.correct(stamp, z) == "accepted"
        a.predict(t, w)
        b.predict(t, w)
    assert b.correct(stamp, z) == "accepted"  # 0.235 s late
    oa, ob = a.output(), b.output()
    assert np.allclose(oa.p, ob.p, atol=1e-9) and np.allclose(oa.q, ob.q, atol=1e-9)
    assert np.allclose(oa.P, ob.P, atol=1e-12)


def test_quaternion_sign_continuity() -> None:
    f = _ready()
    for k in range(1, 50):
        f.predict(k * 0.02, np.zeros(3))
        z = Z0.copy()
        if k % 2:
            z[3:] = -z[3:]  # same rotation, other hemisphere
        assert f.correct(k * 0.02, z) == "accepted"
        assert f.output().q[0] > 0.99


def test_gating_rejects_false_detections() -> None:
    rng = np.random.default_rng(3)
    f = _ready()
    rejected = total = 0
    for k in range(1, 3001):
        t = k * 0.02
        f.predict(t, rng.normal(0, 0.01, 3))
        z = Z0.copy()
        z[:3] += rng.normal(0, 0.04, 3)
        z[3:] = quat_integrate(Z0[3:], rng.normal(0, np.radians(3.0) * 50, 3), 0.02)
        if k % 3 == 0:  # injected false detection: 12–80 cm or 12–120° off
            total += 1
            if rng.random() < 0.5:
                d = rng.normal(size=3)
                z[:3] = Z0[:3] + d / np.linalg.norm(d) * rng.uniform(0.12, 0.8)
            else:
                ax = rng.normal(size=3)
                z[3:] = quat_integrate(Z0[3:], ax / np.linalg.norm(ax), np.radians(rng.uniform(12, 120)))
            rejected += f.correct(t, z).startswith("rejected")
        else:
            f.correct(t, z)
    assert rejected >= 0.99 * total, (rejected, total)
    assert f.reinits == 0
    assert np.linalg.norm(f.output().p - Z0[:3]) < 0.03
    assert f.rejected_gate + f.rejected_chi2 == f.rejected


def test_one_false_first_detection_cannot_seed_the_filter() -> None:
    f = RelativePoseEKF()
    far = Z0.copy()
    far[:3] += 0.5
    assert f.correct(0.0, far) == "candidate"
    assert f.correct(0.05, Z0) == "candidate"
    assert f.correct(0.10, Z0) == "initialized"
    assert np.allclose(f.output().p, Z0[:3])


def test_reinitialises_after_a_real_jump_when_stale() -> None:
    f = _ready()
    moved = Z0.copy()
    moved[:3] += [0.3, 0.0, 0.0]
    results = []
    for k in range(1, 60):
        t = k * 0.02
        f.predict(t, np.zeros(3))
        if t > 0.6:
            results.append(f.correct(t, moved))
    assert "reinitialized" in results and f.reinits == 1
    assert np.allclose(f.output().p, moved[:3], atol=0.02)


def test_bad_input_dropped_and_counted() -> None:
    f = _ready()
    f.predict(1.0, np.zeros(3))
    assert not f.predict(0.5, np.zeros(3))  # time going backwards
    assert not f.predict(1.1, [np.nan, 0.0, 0.0])
    assert not f.predict(1.1, [0.0, 0.0])
    assert not f.predict(1.1, [100.0, 0.0, 0.0])
    assert not f.predict(float("inf"), np.zeros(3))
    assert f.correct(1.0, np.full(7, np.nan)) == "dropped_bad_measurement"
    assert f.correct(1.0, np.r_[Z0[:3], 2.0, 0, 0, 0]) == "dropped_bad_measurement"
    assert f.correct(float("nan"), Z0) == "dropped_bad_stamp"
    assert f.correct(0.1, Z0) == "dropped_too_old"
    assert f.drops == {"time_backwards": 1, "gyro_nonfinite": 1, "gyro_bad_shape": 1, "bad_time": 1, "gyro_out_of_range": 1,
                       "bad_measurement": 2, "bad_stamp": 1, "too_old": 1}  # fmt: skip
    out = f.output()
    assert np.all(np.isfinite(out.p)) and np.all(np.isfinite(out.q)) and np.all(np.isfinite(out.P))
    assert out.t_s == 1.0


def test_long_gap_is_substepped() -> None:
    f = _ready()
    w = np.array([0.0, 0.0, 1.0])
    f.predict(0.5, w)  # one call, 25 sub-steps of 20 ms
    ang = 2 * math.acos(min(1.0, abs(float(f.output().q @ Z0[3:]))))
    assert abs(ang - 0.5) < 1e-3


finite = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([math.nan, math.inf, -math.inf]))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from(["g", "z"]), st.floats(-0.1, 0.3), st.lists(finite, min_size=3, max_size=3),
                  st.lists(st.floats(-2, 2), min_size=7, max_size=7)),  # fmt: skip
        max_size=60,
    )
)
def test_property_state_stays_finite(events) -> None:
    f = _ready()
    t = 0.0
    for kind, dt, w, z in events:
        t += dt
        if kind == "g":
            f.predict(t, w)
        else:
            zz = np.asarray(z)
            n = np.linalg.norm(zz[3:])
            if n > 1e-3:
                zz[3:] /= n
            f.correct(t, zz)
        out = f.output()
        assert np.all(np.isfinite(out.p)) and np.all(np.isfinite(out.P))
        assert abs(np.linalg.norm(out.q) - 1.0) < 1e-9
        assert np.allclose(out.P, out.P.T, rtol=1e-9, atol=1e-12 * np.abs(out.P).max())
        assert np.min(np.linalg.eigvalsh(out.P)) > -1e-9 * np.abs(out.P).max()


def test_pose_vec_roundtrip() -> None:
    T = np.eye(4)
    T[:3, :3] = quat_to_rot(np.array([0.0, 1.0, 0.0, 0.0]))
    v = pose_to_vec(T)
    assert v[3] >= 0 and np.isclose(abs(v[4]), 1.0)
