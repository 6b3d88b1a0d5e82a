"""Thesis Table 5.2: decomposed available wrench sets at q of eq. (5.25)."""

from __future__ import annotations

import numpy as np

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
