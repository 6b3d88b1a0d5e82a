"""The control step's scalar-float fast paths equal the public array functions and
the straightforward formulas they replace (exactly where the operations are the
same IEEE operations, to 1e-12 otherwise), and malformed values still fail
with the field's name."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tests.control.zeta import RawZeta
from onboard.control import ControlInput, ControlInputError, Controller
from onboard.control.setpoints import attitude_from_thrust, quat_from_rotation, rebase_yaw, setpoint
from onboard.control.tracking import orientation_error, tracking_error
from onboard.model.geometry import frames, leg_rotations
from onboard.model.rotations import quat_conj, quat_mul, quat_to_rot, rot_x, rot_z
from tests.control.conftest import params_for
from tests.control.test_controller import random_input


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
