"""The fast paths of the model (constant linear maps instead of block-by-block
assembly) equal the straightforward formulas of ``spatial_reference`` on random
inputs: exactly for the cross-product matrices, to 1e-12 (relative to
max(1, |x|)) for everything that sums products in a different order.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.model import dynamics_spatial as ds
from onboard.model import kinematics, vec
from onboard.model.geometry import frames
from tests.model import spatial_reference as ref
from tests.model.conftest import params_for, random_state

TOL = 1e-12


def assert_close(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape
    err = np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)), initial=0.0)
    assert err <= TOL, err


@pytest.mark.parametrize("shape", [(3,), (5, 3), (2, 4, 3)])
def test_skew_rows_is_exact(shape) -> None:
    v = np.random.default_rng(1).normal(size=shape) * 10.0
    np.testing.assert_array_equal(vec.skew_rows(v), ref.skew(v))
    b = np.array([0.3, -1.2, 2.0])
    assert_close((vec.skew_rows(v) @ b[:, None])[..., 0], vec.cross(v, b))


@pytest.mark.parametrize("shape", [(6,), (4, 6), (2, 3, 6)])
def test_cross_matrices_are_exact(shape) -> None:
    rng = np.random.default_rng(2)
    v, f = rng.normal(size=shape) * 5.0, rng.normal(size=shape) * 5.0
    np.testing.assert_array_equal(ds.cross_motion(v), ref.cross_motion(v))
    np.testing.assert_array_equal(ds.cross_force(v), ref.cross_force(v))
    np.testing.assert_array_equal(ds.cross_force_bar(f), ref.cross_force_bar(f))
    # (2.70): (f x̄*) v = (v x*) f
    lhs = (ds.cross_force_bar(f) @ v[..., None])[..., 0]
    assert_close(lhs, (ds.cross_force(v) @ f[..., None])[..., 0])


def test_coriolis_factor_matches_formula() -> None:
    rng = np.random.default_rng(3)
    v, I = rng.normal(size=(7, 6)), rng.normal(size=(7, 6, 6))  # any Ĩ, symmetric or not
    assert_close(ds.coriolis_factor(v, I), ref.coriolis_factor(v, I))


@pytest.mark.parametrize("n", [3, 4, 6])
def test_spatial_constants_and_transforms(n: int) -> None:
    params = params_for(n)
    sc = ds.spatial_constants(params)
    I_p, I_l = ref.inertias(params)
    np.testing.assert_array_equal(sc.I_p, I_p)
    np.testing.assert_array_equal(sc.I_l, I_l)
    rng = np.random.default_rng(n)
    for _ in range(5):
        q, nu = random_state(rng, n, theta_range=(-3.0, 3.0))
        fr = frames(params, q)
        assert_close(ds.leg_motion_transforms(fr, sc), ref.leg_motion_transforms(params, fr))
        # B̃ is linear in ṽ for a fixed body: the precomputed maps give B̃(ṽ, Ĩ) (2.68).
        v = rng.normal(size=(n, 6))
        B_l = (v[:, None, :] @ sc.leg_map)[:, 0, :36].reshape(n, 6, 6)
        assert_close(B_l, ref.coriolis_factor(v, I_l))
        assert_close((v[0] @ sc.B_p_map).reshape(6, 6), ref.coriolis_factor(v[0], I_p))


@settings(max_examples=40, deadline=None)
@given(n=st.integers(min_value=3, max_value=7), seed=st.integers(min_value=0, max_value=2**31 - 1))
def test_inertia_coriolis_matches_reference(n: int, seed: int) -> None:
    params = params_for(n)
    sc = ds.spatial_constants(params)
    rng = np.random.default_rng(seed)
    q, nu = random_state(rng, n, theta_range=(-3.0, 3.0))
    nu *= rng.uniform(0.1, 10.0)
    fr = frames(params, q)
    M_ref, C_ref = ref.inertia_coriolis(params, fr, nu)
    M, C = ds.inertia_coriolis(params, fr, nu, sc)
    assert_close(M, M_ref)
    assert_close(C, C_ref)
    np.testing.assert_array_equal(ds.inertia_crba(params, fr, sc), M)  # one code path for M
    np.testing.assert_array_equal(ds.inertia_coriolis(params, fr, nu)[1], C)  # constants computed on the fly


def test_jacobian_matches_formula() -> None:
    """J row block i = [1₃, -R_p [ᵖr_PBi]x, l R_p ᵖy_i at column 6+i] (2.19–2.20)."""
    rng = np.random.default_rng(5)
    for n in (3, 5):
        params = params_for(n)
        for _ in range(5):
            q, _ = random_state(rng, n, theta_range=(-3.0, 3.0))
            fr = frames(params, q)
            J_ref = np.zeros((3 * n, 6 + n))
            for i in range(n):
                J_ref[3 * i : 3 * i + 3, 0:3] = np.eye(3)
                J_ref[3 * i : 3 * i + 3, 3:6] = -fr.R_p @ ref.skew(fr.r_pb[i])
                J_ref[3 * i : 3 * i + 3, 6 + i] = params.l * fr.R_p @ fr.y_dir[i]
            assert_close(kinematics.jacobian(params, fr), J_ref)
