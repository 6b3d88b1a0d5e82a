"""ATS discretisation vs thesis Table 5.1 and the continuous set (5.7, 5.24)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.wrench import WrenchInputError, exact_volume, make_thrust_set, preset_thrust_set
from onboard.wrench.thrust_set import deserno_sphere

GAMMA = math.radians(35.0)


@pytest.mark.parametrize(("nv", "n_c", "n_s", "coverage"), [(17, 12, 4, 0.903), (38, 24, 13, 0.964)])
def test_presets_match_table_5_1(nv: int, n_c: int, n_s: int, coverage: float) -> None:
    ts = preset_thrust_set(25.0, GAMMA, nv)
    assert (ts.n_vertices, ts.n_c, ts.n_s) == (nv, n_c, n_s)
    assert abs(ts.coverage - coverage) <= 0.005  # within half a percentage point
    assert ts.n_triangles == 2 * nv - 4  # simplicial count: 30 for 17 vertices (Table 5.1)


def test_halfspace_counts_after_merging_coplanar_facets() -> None:
    # 17: the 4 cap points form a horizontal square and 4 symmetric trapezoids → 25;
    # 38: no coplanar triangles → 72 (thesis: 30 / 69, see docs/performance.md).
    assert preset_thrust_set(25.0, GAMMA, 17).n_halfspaces == 25
    assert preset_thrust_set(25.0, GAMMA, 38).n_halfspaces == 72


def test_exact_volume_formula() -> None:
    f, g = 25.0, GAMMA
    h = f * (1 - math.cos(g))
    assert exact_volume(f, g) == pytest.approx(2 / 3 * math.pi * f**2 * h)
    # spherical sector by numerical integration in spherical coordinates
    th = np.linspace(0, g, 20001)
    vol = 2 * math.pi * f**3 / 3 * np.trapezoid(np.sin(th), th)
    assert exact_volume(f, g) == pytest.approx(vol, rel=1e-8)


@pytest.mark.parametrize("nv", [17, 38])
def test_vertices_inside_continuous_set_and_hrep_consistent(nv: int) -> None:
    ts = preset_thrust_set(25.0, GAMMA, nv)
    V = ts.vertices
    r = np.linalg.norm(V, axis=1)
    assert np.all(r <= 25.0 + 1e-9)
    assert np.all(V[:, 2] >= r * math.cos(GAMMA) - 1e-9)  # cone (5.7)
    assert np.all(ts.A @ V.T <= ts.b[:, None] + 1e-9)
    assert np.allclose(np.linalg.norm(ts.A, axis=1), 1.0)
    # every facet holds at least three vertices; every vertex is on >= 3 facets
    on = np.abs(ts.A @ V.T - ts.b[:, None]) < 1e-8
    assert np.all(on.sum(axis=1) >= 3) and np.all(on.sum(axis=0) >= 3)
    # random points of the continuous set outside the polytope exist, inside ones are kept
    assert ts.contains(np.zeros(3)) and not ts.contains(np.array([0.0, 0.0, 25.1]))
    assert ts.volume < ts.exact_volume


def test_deserno_count_is_close_to_request() -> None:
    for n in (37, 100, 161, 500):
        assert abs(deserno_sphere(n).shape[0] - n) <= 0.05 * n + 2


@pytest.mark.parametrize("f_max", [0.0, -1.0, math.nan, math.inf])
def test_bad_thrust_limit(f_max: float) -> None:
    with pytest.raises(WrenchInputError, match="f_max"):
        make_thrust_set(f_max, GAMMA)


@pytest.mark.parametrize("gamma_deg", [0.0, 90.0, -5.0, 120.0, math.nan])
def test_bad_tilt_limit(gamma_deg: float) -> None:
    with pytest.raises(WrenchInputError, match="gamma_max"):
        make_thrust_set(25.0, math.radians(gamma_deg))


def test_bad_preset_and_counts() -> None:
    with pytest.raises(WrenchInputError, match="preset"):
        preset_thrust_set(25.0, GAMMA, 20)
    with pytest.raises(WrenchInputError, match="n_c"):
        make_thrust_set(25.0, GAMMA, n_c=2)
