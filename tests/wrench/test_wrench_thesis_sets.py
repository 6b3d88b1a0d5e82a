"""Thesis Table 5.2: decomposed available wrench sets at q of eq. (5.25)."""

from __future__ import annotations

import numpy as np
import pytest

from onboard.model import make_q
from onboard.wrench import default_thrust_set, wrench_problem
from onboard.wrench.sets import force_projection, moment_projection
from onboard.wrench.thrust_set import _hrep_and_edges


def test_table_5_2_counts_and_leg_moment_range(thesis_params) -> None:
    q = make_q([0, 0, 0], [1, 0, 0, 0], [0.785] * 3)  # (5.25): flat, legs 45°
    ats = default_thrust_set(thesis_params)
    pb = wrench_problem(thesis_params, q)
    F = force_projection(pb, ats)
    M = moment_projection(pb, ats)
    assert F.shape[0] == 17  # F_p: 17 vertices
    assert M.shape[0] == 170  # M_p: 170 vertices
    assert _hrep_and_edges(M)[0].shape[0] == 150  # M_p: 150 half-spaces
    # M_l: each leg's joint moment from 0 to about -25 N m (clockwise)
    for i in range(3):
        mom = ats.vertices @ pb.u[i]
        assert mom.max() == 0.0 and -26.0 < mom.min() < -25.0


def test_nearest_boundary_matches_margins_and_lies_on_the_static_set(thesis_params) -> None:
    from onboard.wrench import capacity_margin, checked_q, wrench_set
    from onboard.wrench.sets import nearest_boundary, static_force_set

    # the paper's inclined quaternion (norm 1.0005): normalised like the API does
    q = checked_q(thesis_params, make_q([0, 0, 0], [0.973, 0.085, 0.216, -0.019], [0.7, 0.8, 0.9]))
    ws = wrench_set(wrench_problem(thesis_params, q), default_thrust_set(thesis_params))
    m = capacity_margin(thesis_params, q)
    p0, p1, d = nearest_boundary(ws, "force")
    assert np.isclose(d, m.zeta_f) and np.isclose(np.linalg.norm(p1 - p0), m.zeta_f)
    assert np.isclose(nearest_boundary(ws, "moment")[2], m.zeta_tau)
    F = static_force_set(ws)
    from scipy.spatial import ConvexHull

    h = ConvexHull(F)
    assert np.max(h.equations[:, :3] @ p1 + h.equations[:, 3]) == pytest.approx(0.0, abs=1e-7)  # on the boundary
    assert np.max(h.equations[:, :3] @ p0 + h.equations[:, 3]) == pytest.approx(-m.zeta_f, abs=1e-7)
