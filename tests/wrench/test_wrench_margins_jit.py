"""The compiled branch and bound of the margins (onboard/wrench/facets_jit.py, issue 21) against
the numpy reference (onboard/wrench/facets.py ``facet_margins``) and the oracle enumeration
(tests/wrench/enumeration_oracle.py): random robots and configurations at n = 5, 6, 8, feasible
or not, and synthetic sums with segments and points among the polygons. Margins equal to 1e-9
(1e-11 relative for violations of thousands of N m, as test_wrench_margins_fast.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.model import make_q
from onboard.model.rotations import euler_zyx_to_quat
from onboard.wrench import (
    capacity_margin,
    facets_jit,
    make_thrust_set,
    wrench_problem,
    wrench_set,
)
from onboard.wrench.facets import facet_margins
from onboard.wrench.margins import margins_from_hrep

from .conftest import params_with
from .enumeration_oracle import minkowski_hrep_oracle

pytestmark = pytest.mark.skipif(not facets_jit.AVAILABLE, reason="numba is not installed")


def _parts(pb, ws):
    mapped = [P.points @ pb.A[i].T for i, P in enumerate(ws.polygons)]
    planes = [pb.A[i] @ P.basis for i, P in enumerate(ws.polygons)]
    return mapped, planes, [P.dim for P in ws.polygons], [P.z for P in ws.polygons]


def _close(a, b) -> bool:
    return bool(np.allclose(a, b, rtol=1e-11, atol=1e-9))


def _check(parts, p, r_p, oracle: bool = True) -> dict:
    st_: dict = {}
    got = facets_jit.facet_margins_jit(*parts, p, r_p, stats=st_)
    ref = facet_margins(*parts, p, r_p)
    assert (got is None) == (ref is None)
    if got is None:
        return st_
    assert st_["status"] == 0  # the kernel answered (no fallback)
    assert _close(got, ref), (got, ref)
    if oracle:
        h = minkowski_hrep_oracle(*parts)
        assert h.full_dim
        assert _close(got, margins_from_hrep(h, p, r_p))
    return st_


def _case(n, rpy, legs, masses, f_max, tilt, ats):
    p = params_with(n, masses, thrust_max=f_max, tilt_max_deg=tilt)
    q = make_q([0, 0, 0], euler_zyx_to_quat(*np.radians(rpy)), np.radians(legs))
    pb = wrench_problem(p, q)
    return p, q, pb, wrench_set(pb, ats)


@settings(max_examples=25, deadline=None)
@given(n=st.sampled_from([5, 6]), rpy=st.lists(st.floats(-45.0, 45.0), min_size=3, max_size=3), data=st.data(),
       f_max=st.floats(14.0, 32.0), tilt=st.floats(25.0, 45.0))
def test_kernel_equals_reference_and_oracle_n_5_6(n, rpy, data, f_max, tilt) -> None:
    """Random robots (low thrust limits: many infeasible); n_c = 12 at n = 5, 8 at n = 6 (the oracle's E⁵)."""
    legs = data.draw(st.lists(st.floats(12.0, 78.0), min_size=n, max_size=n))
    masses = data.draw(st.lists(st.floats(0.7, 1.5), min_size=n, max_size=n))
    ats = make_thrust_set(f_max, math.radians(tilt), *((8, 16) if n == 6 else (12, 37)))
    _, _, pb, ws = _case(n, rpy, legs, masses, f_max, tilt, ats)
    if ws.hrep is None:  # a leg cannot be balanced: no facets to look at
        return
    _check(_parts(pb, ws), pb.p, pb.r_p)


@pytest.mark.parametrize(("rpy", "legs"), [
    ([10.0, 25.0, 0.0], list(np.linspace(35, 50, 8))),
    ([-20.0, 5.0, 40.0], [30.0, 55.0, 40.0, 60.0, 25.0, 45.0, 50.0, 35.0]),
    ([35.0, -30.0, 10.0], [20.0, 70.0, 40.0, 65.0, 15.0, 45.0, 50.0, 30.0]),
])
def test_kernel_equals_reference_and_oracle_n_8(rpy, legs) -> None:
    p = params_with(8)
    ats = make_thrust_set(p.thrust_max, p.tilt_max, n_c=6, n_sphere=8)
    _, _, pb, ws = _case(8, rpy, legs, [1.02] * 8, p.thrust_max, math.degrees(p.tilt_max), ats)
    _check(_parts(pb, ws), pb.p, pb.r_p)


@pytest.mark.parametrize("n", [5, 6, 8])
def test_kernel_equals_reference_on_the_bench_configuration(n) -> None:
    """The benchmark's robot and configuration (default 17-vertex ATS, inclined platform):
    the kernel against the numpy reference, and ``capacity_margin`` (which takes the kernel)."""
    p = params_with(n)
    ats = make_thrust_set(p.thrust_max, p.tilt_max)
    _, q, pb, ws = _case(n, [10.0, 25.0, 0.0], list(np.linspace(35, 50, n)), [1.02] * n, p.thrust_max,
                         math.degrees(p.tilt_max), ats)
    _check(_parts(pb, ws), pb.p, pb.r_p, oracle=False)
    m = capacity_margin(p, q, ats=ats)
    assert m.feasible
    assert _close((m.zeta, m.zeta_f, m.zeta_tau), facet_margins(*_parts(pb, ws), pb.p, pb.r_p))


def _synthetic(seed: int, dims: list[int], m: int, spread: float):
    """Polygons (``c + P z``, z convex CCW), segments and points in random planes of R⁶."""
    rng = np.random.default_rng(seed)
    mapped, planes, zs = [], [], []
    for d in dims:
        P = rng.normal(size=(6, 2))
        c = 3.0 * rng.normal(size=6)
        if d == 2:
            ang = np.sort(rng.uniform(0.0, 2.0 * math.pi, m))
            z = rng.uniform(2.0, 8.0) * np.stack([rng.uniform(0.5, 1.5) * np.cos(ang),
                                                  rng.uniform(0.5, 1.5) * np.sin(ang)], axis=1)
        elif d == 1:
            z = 4.0 * rng.normal(size=(2, 2))
        else:
            z = rng.normal(size=(1, 2))
        mapped.append(c + z @ P.T)
        planes.append(P)
        zs.append(z if d == 2 else None)
    p = sum(Q.mean(axis=0) for Q in mapped) + spread * rng.normal(size=6)
    return (mapped, planes, list(dims), zs), p


@pytest.mark.parametrize("seed", range(12))
def test_kernel_with_segments_and_points(seed) -> None:
    """Mixed summands (a segment, a point: slices at a thrust-set vertex or edge), small
    polygons (triangles…hexagons), feasible (spread 0.5) and infeasible (spread 8) points."""
    n = 5 + seed % 3
    dims = [2] * n
    if seed % 3 == 1:
        dims[seed % n] = 1
    if seed % 4 == 2:
        dims[(seed + 1) % n] = 0
    parts, p = _synthetic(seed, dims, 3 + seed % 4, 0.5 if seed % 2 else 8.0)
    _check(parts, p, 0.127 if seed % 5 else 1.0)


def test_flat_sum_is_none_like_the_reference() -> None:
    """Coplanar summands (rank < 6): None (every margin 0), as facet_margins."""
    parts, p = _synthetic(3, [2] * 5, 5, 0.5)
    P, zs = parts[1][0], parts[3]
    mapped, planes = [z @ P.T for z in zs], [P] * 5
    assert facets_jit.facet_margins_jit(mapped, planes, [2] * 5, zs, p, 0.127) is None
    assert facet_margins(mapped, planes, [2] * 5, zs, p, 0.127) is None


def test_warm_up_compiles_the_kernel_for_the_robots_that_use_it() -> None:
    from onboard.wrench import warm_up_margins

    assert warm_up_margins(3) == 0.0 and warm_up_margins(5) == 0.0  # their paths are numpy
    assert warm_up_margins(6) > 0.0
    if facets_jit.AVAILABLE:  # compiled (or loaded from the cache): the next call pays nothing
        assert facets_jit._kernel.signatures
