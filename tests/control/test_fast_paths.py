"""The control step's scalar-float fast paths equal the public array functions and
the straightforward formulas they replace (exactly where the operations are the
same IEEE operations, to 1e-12 otherwise), and malformed values still fail
with the field's name."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from onboard.control import (
    ControlInput,
    ControlInputError,
    Controller,
    Law,
    Mode,
    allocation,
)
from onboard.control.config import ObserverKind
from onboard.control.impedance import contact_force_estimate, desired_wrench
from onboard.control.reference import teleop_reference
from onboard.control.setpoints import (
    attitude_from_thrust,
    quat_from_rotation,
    rebase_yaw,
    saturate_thrusts,
    setpoint,
)
from onboard.control.terms import (
    LegConstants,
    dynamics_terms,
    frames_and_jacobian,
    jacobian_f,
    terms_from,
)
from onboard.control.tracking import orientation_error, tracking_error
from onboard.model.geometry import frames, leg_rotations
from onboard.model.rotations import (
    body_z_f,
    quat_conj,
    quat_mul,
    quat_to_rot,
    rot_x,
    rot_z,
    yaw_f,
)
from tests.control.conftest import params_for
from tests.control.test_controller import random_input
from tests.control.zeta import RawZeta


def _unit(rng, k: int = 4) -> np.ndarray:
    q = rng.normal(size=k)
    return q / np.linalg.norm(q)


def test_setpoint_equals_its_public_parts(rng) -> None:
    for _ in range(200):
        f = rng.normal(size=3) * rng.uniform(0.1, 20.0)
        leg = _unit(rng, 3)
        beta, yaw_fp, yaw_local = rng.uniform(-math.pi, math.pi, size=3)
        f_max = rng.uniform(5.0, 30.0)
        sp = setpoint(f, leg, beta, yaw_fp, yaw_local, f_max)
        ft, R = attitude_from_thrust(f, leg, beta)
        quat_fp = quat_from_rotation(R)
        quat, yaw = rebase_yaw(quat_fp, math.atan2(R[1, 0], R[0, 0]), yaw_fp, yaw_local)
        thrust = min(ft / f_max, 1.0) * f_max
        np.testing.assert_array_equal(sp.quat_fp, quat_fp)
        np.testing.assert_array_equal(sp.quat, quat)
        np.testing.assert_array_equal(sp.f, R[:, 2] * thrust)
        assert sp.yaw == yaw and sp.thrust == thrust
        assert setpoint(f, leg, beta, yaw_fp, None, f_max).yaw == math.atan2(R[1, 0], R[0, 0])


def test_orientation_error_is_the_vector_part_of_q_inv_qd(rng) -> None:
    """(3.28–3.29) against the model's quaternion product (A.47–A.48)."""
    for _ in range(100):
        q, qd = _unit(rng), _unit(rng)
        err = quat_mul(quat_conj(q), qd)
        expect = err[1:] if err[0] >= 0.0 else -err[1:]
        np.testing.assert_allclose(orientation_error(q, qd), expect, rtol=0, atol=1e-15)
        full = np.concatenate([[0, 0, 0], q, [0.5, 0.6, 0.7]])
        full_d = np.concatenate([[0, 0, 0], qd, [0.4, 0.6, 0.9]])
        eps = tracking_error(full, full_d)
        np.testing.assert_array_equal(eps[3:5], orientation_error(q, qd)[0:2])
        assert eps[5] == 0.0 and np.all(eps[0:3] == 0.0)
        np.testing.assert_array_equal(eps[6:], full_d[7:] - full[7:])


def test_leg_rotations_are_the_product_of_2_8(rng) -> None:
    alpha, theta = rng.uniform(-4, 4, size=5), rng.uniform(-4, 4, size=5)
    R = leg_rotations(alpha, theta)
    for i in range(5):
        expect = rot_z(alpha[i]) @ rot_x(-math.pi / 2) @ rot_z(theta[i])
        np.testing.assert_allclose(R[i], expect, rtol=0, atol=1e-15)


def test_frames_with_a_given_platform_rotation_are_the_same(rng) -> None:
    params = params_for(4)
    q = np.concatenate([[0.1, 0.2, 0.3], _unit(rng), [0.5, 0.6, 0.7, 0.8]])
    a, b = frames(params, q), frames(params, q, quat_to_rot(q[3:7].tolist()))
    for field in dataclasses.fields(a):
        np.testing.assert_array_equal(getattr(a, field.name), getattr(b, field.name))


@pytest.mark.parametrize(
    ("peer", "words"),
    [
        (RawZeta(0.8, np.zeros(3), np.array([np.nan, 0, 0, 1.0])), r"agents\[1\]\.q_fp"),
        (RawZeta(0.8, np.zeros(3), np.array([1.0, 0, 0])), r"agents\[1\]\.q_fp must have 4"),
        (RawZeta(0.8, np.zeros(3), np.array([1.0, 0, 0, 0.5])), r"agents\[1\]\.q_fp .* norm"),
        (RawZeta(0.8, np.zeros(3), thrust_n=math.inf), r"agents\[1\]\.thrust_n"),
        (RawZeta(0.8, np.array([0.0, np.inf, 0.0])), r"agents\[1\]\.v_fp_mps"),
    ],
)
def test_bad_peer_attitude_or_thrust_names_the_field(rng, params3, gains, peer, words) -> None:
    c = Controller(params3, gains, 0)
    inp = random_input(rng, 3, 0.0)
    agents = list(inp.agents)
    agents[1] = peer
    with pytest.raises(ControlInputError, match=words):
        c.step(dataclasses.replace(inp, agents=agents))
    assert np.isfinite(c.step(dataclasses.replace(inp, t=0.01)).u_f)


def test_mode_and_law_given_as_strings_are_accepted(rng, params3, gains) -> None:
    c = Controller(params3, gains, 0)
    inp = random_input(rng, 3, 0.0)
    out = c.step(dataclasses.replace(inp, mode="NC", law="impedance"))
    assert out.mode.value == "NC" and out.law.value == "impedance"
    other = Controller(params3, gains, 0).step(dataclasses.replace(inp, mode=out.mode, law=out.law))
    np.testing.assert_array_equal(out.f, other.f)


# -- issue 21: the fused step against the array functions it replaces -------------------


def test_fused_jacobian_equals_frames_and_jacobian(rng) -> None:
    for n in (3, 4, 6):
        params = params_for(n)
        lc = LegConstants(params)
        for _ in range(100):
            qp = _unit(rng)
            theta = rng.uniform(0.1, 1.5, n)
            R = quat_to_rot(qp.tolist())
            fr, J = frames_and_jacobian(params, np.concatenate([[0.0, 0.0, 0.0], qp, theta]), R)
            J2, l_dir, R_l = jacobian_f(lc, tuple(R.reshape(-1).tolist()), theta.tolist())
            np.testing.assert_allclose(J2, J, rtol=0, atol=1e-15)  # the order of 3-term sums (FMA) only
            np.testing.assert_array_equal(np.array(l_dir), fr.l_dir)
            np.testing.assert_array_equal(np.array(R_l).reshape(n, 3, 3), fr.R_l)
            assert jacobian_f(lc, tuple(R.reshape(-1).tolist()), theta.tolist(), False)[2] == []


def _reference_step(c: Controller, inp: ControlInput):
    """The step of session 4 (before issue 21's fused step) with the public array functions."""
    p, n, i = c.params, c.n, c.index
    x = c._check(inp)
    dt = c._dt(float(inp.t))
    R_p = quat_to_rot(x.quat_p)
    roll = math.atan2(R_p[2, 1], R_p[2, 2])
    pitch = -math.asin(max(-1.0, min(1.0, R_p[2, 0])))
    ref = teleop_reference(np.array(x.chi_d), np.array(x.chi_d_dot), roll, pitch, c.gains.reference)
    mode = Mode.C if (x.peers_ok and x.mode is not Mode.NC) else Mode.NC
    theta = np.array(x.theta) if mode is Mode.C else ref.q_d[7:].copy()
    theta[i] = x.theta[i]
    q = np.array((0.0, 0.0, 0.0, *x.quat_p, *theta.tolist()))
    fr, J = frames_and_jacobian(p, q, R_p)
    V = np.array(x.v).reshape(n, 3)
    if mode is Mode.C:
        v = V.reshape(-1)
    else:
        v = J @ ref.nu_d
        v[3 * i: 3 * i + 3] = V[i]
    nu, singular_fkm = allocation.forward_kinematics(J, v)
    if c._pin is None:
        tm = dynamics_terms(p, fr, J, nu, c._spatial)
    else:
        tm = terms_from(p, fr, J, nu, *c._pin.inertia_coriolis(q, nu))
    if dt > 0.0 or c._first:
        f_app = c._last_f.tolist()
        for j in range(n):
            if x.quats[j] is not None and x.thrust[j] is not None:
                f_app[3 * j: 3 * j + 3] = [zk * x.thrust[j] for zk in body_z_f(x.quats[j])]
        c.observer.update(dt, tm.M @ nu, tm.Ct_nu - tm.g + J.T @ np.array(f_app))
    tau_e_hat = c.observer.estimate
    eps = tracking_error(q, ref.q_d)
    law = x.law if x.law is not None else c.gains.law
    if law is Law.PID:
        tau = tm.M @ c.pid.accel(eps, nu, ref.nu_d, ref.nu_d_dot, dt, c._saturated_prev) + tm.c
    else:
        tau_e_d = desired_wrench(R_p, inp.contact_force, x.wrench_d, n)
        tau = tm.M @ c.impedance.accel(eps, nu, ref.nu_d, ref.nu_d_dot, tau_e_hat, tau_e_d) + tm.c - tau_e_hat
    f_raw, singular = allocation.distribute(J, tau)
    f_all, sat = saturate_thrusts(f_raw.reshape(n, 3), p.thrust_max, p.tilt_max)
    f_max, _ = c._f_max(inp.battery_v)
    sp = setpoint(f_all[i], R_p @ fr.l_dir[i], p.beta, yaw_f(x.quats[i]), inp.yaw_local, f_max)
    f_all[i] = sp.f
    c._last_f = f_all.reshape(-1).copy()
    c._saturated_prev = bool(sat.any())
    c._first = False
    return {
        "thrust": sp.thrust, "u_f": sp.u_f, "quat": sp.quat, "quat_fp": sp.quat_fp, "yaw": sp.yaw, "f_own": sp.f,
        "f": f_all.reshape(-1), "f_raw": f_raw, "saturated": bool(sat[i]), "saturated_any": bool(sat.any()),
        "singular": singular or singular_fkm, "tau": tau, "tau_e_hat": tau_e_hat.copy(),
        "contact_force_est": contact_force_estimate(R_p, tau_e_hat), "q": q, "nu": nu, "q_d": ref.q_d,
        "nu_d": ref.nu_d, "eps": eps, "mode": mode, "law": law, "reference_saturated": ref.saturated,
    }


@pytest.mark.parametrize("backend", ["numpy", "pinocchio"])
@pytest.mark.parametrize("kind", list(ObserverKind))
def test_fused_step_equals_the_array_step(rng, gains, backend, kind) -> None:
    """Controller.step (floats, fused J, no intermediate records) = the array step it replaces,
    every output to 1e-12 (relative) over varied steps: C/NC, PID/impedance, missing peers."""
    import msgspec

    from onboard.model import pinocchio_backend

    if backend == "pinocchio" and not pinocchio_backend.available():
        pytest.skip("pin not installed")
    g = msgspec.structs.replace(gains, observer=msgspec.structs.replace(gains.observer, kind=kind))
    worst = 0.0
    for n in (3, 4):
        params = params_for(n)
        for idx in (0, n - 1):
            fast, ref = Controller(params, g, idx, backend=backend), Controller(params, g, idx, backend=backend)
            for k in range(40):
                inp = random_input(rng, n, 0.004 * k, missing=((idx + 1) % n,) if k % 7 == 3 else ())
                inp = dataclasses.replace(inp, mode=[Mode.AUTO, Mode.C, Mode.NC][(k // 3) % 3],
                                          law=[Law.PID, Law.IMPEDANCE, None][k % 3],
                                          wrench_d=None if k % 5 else rng.normal(0, 1, 6 + n))
                out, expect = fast.step(inp), _reference_step(ref, inp)
                for name, y in expect.items():
                    xv = getattr(out, name)
                    if isinstance(y, np.ndarray):
                        assert type(xv) is np.ndarray and xv.shape == y.shape, name
                        worst = max(worst, float(np.max(np.abs(xv - y) / np.maximum(1.0, np.abs(y)))))
                    elif isinstance(y, float):
                        worst = max(worst, abs(xv - y) / max(1.0, abs(y)))
                    else:
                        assert xv == y, name
            np.testing.assert_allclose(fast.pid.integral, ref.pid.integral, rtol=0, atol=1e-12)
    assert worst <= 1e-12, worst
