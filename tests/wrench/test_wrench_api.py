"""Public API: bad input, explicit infeasibility, sweeps, and checks against the thesis."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from onboard.model import make_q
from onboard.model.rotations import euler_zyx_to_quat
from onboard.wrench import (
    WrenchInputError,
    admissible_leg_range,
    capacity_margin,
    leg_sweep,
    orientation_map,
)

FLAT = [1.0, 0.0, 0.0, 0.0]
INCLINED = euler_zyx_to_quat(math.radians(10), math.radians(25), 0.0)


def q_of(quat, deg, n=3):
    return make_q([0, 0, 0], quat, [math.radians(deg)] * n)


@pytest.mark.parametrize("deg", [0.0, 90.0, -10.0, 95.0, math.nan])
def test_singular_or_bad_leg_angles_are_refused(thesis_params, deg) -> None:
    with pytest.raises(WrenchInputError, match="leg angle|non-finite"):
        capacity_margin(thesis_params, q_of(FLAT, deg))
    if math.isfinite(deg):
        with pytest.raises(WrenchInputError, match="leg angle"):
            leg_sweep(thesis_params, FLAT, theta_deg=[45.0, deg])


def test_bad_params_and_arguments(thesis_params) -> None:
    with pytest.raises(WrenchInputError, match="n >= 3"):
        capacity_margin(dataclasses.replace(thesis_params, n=2), np.zeros(9))
    with pytest.raises(WrenchInputError, match="f_max"):
        capacity_margin(dataclasses.replace(thesis_params, thrust_max=0.0), q_of(FLAT, 45))
    with pytest.raises(WrenchInputError, match="gamma_max"):
        capacity_margin(dataclasses.replace(thesis_params, tilt_max=math.radians(90)), q_of(FLAT, 45))
    with pytest.raises(WrenchInputError, match="7 \\+ n"):
        capacity_margin(thesis_params, np.zeros(5))
    with pytest.raises(WrenchInputError, match="norm"):
        capacity_margin(thesis_params, make_q([0, 0, 0], [2, 0, 0, 0], [0.5] * 3))
    with pytest.raises(WrenchInputError, match="model"):
        capacity_margin(thesis_params, q_of(FLAT, 45), model="matlab")
    with pytest.raises(WrenchInputError, match="step"):
        leg_sweep(thesis_params, FLAT, step_deg=0.0)
    with pytest.raises(WrenchInputError, match="margin"):
        admissible_leg_range(thesis_params, FLAT, which="zeta_x")


def test_feasible_margins_are_positive(thesis_params) -> None:
    m = capacity_margin(thesis_params, q_of(FLAT, 45))
    assert m.feasible and m.reason == ""
    assert m.zeta > 0 and m.zeta_f > 0 and m.zeta_tau > 0
    assert m.as_dict()["feasible"] is True


def test_too_heavy_platform_is_flagged_not_nonsense(thesis_params) -> None:
    heavy = dataclasses.replace(thesis_params, m_p=8.0)  # 8 kg platform on 3 × 25 N
    m = capacity_margin(heavy, q_of(FLAT, 45))
    assert not m.feasible and "outside" in m.reason
    assert m.zeta <= 0 and m.zeta_f <= 0 and m.zeta_tau <= 0


def test_unbalanceable_leg_is_flagged(thesis_params) -> None:
    # a very heavy multirotor at a wide leg angle needs more joint moment than any thrust gives
    p = dataclasses.replace(thesis_params, ms=thesis_params.ms * 30.0)
    m = capacity_margin(p, q_of(FLAT, 5))
    assert not m.feasible and "cannot be balanced" in m.reason
    assert m.zeta == -math.inf and m.as_dict()["zeta_n"] is None


def test_wide_legs_cannot_hold_gravity_moment(thesis_params) -> None:
    # thesis 5.5: below 8 deg the moment margin is zero (static equilibrium infeasible)
    sw = leg_sweep(thesis_params, FLAT)
    assert sw.theta_deg[0] == 1.0 and sw.theta_deg[-1] == 89.0 and sw.theta_deg.shape == (89,)
    assert not sw.feasible[sw.theta_deg < 8].any()
    assert sw.feasible[(sw.theta_deg >= 8)].all()
    r = admissible_leg_range(thesis_params, FLAT, sweep=sw)
    assert r.admissible and (r.low_deg, r.high_deg) == (8.0, 89.0)
    assert r.low_deg <= r.optimum_deg <= r.high_deg


def test_threshold_narrows_the_range(thesis_params) -> None:
    sw = leg_sweep(thesis_params, INCLINED)
    r0 = admissible_leg_range(thesis_params, INCLINED, 0.0, sweep=sw)
    r5 = admissible_leg_range(thesis_params, INCLINED, 5.0, sweep=sw)
    assert r0.low_deg < r5.low_deg <= r5.optimum_deg <= r5.high_deg < r0.high_deg
    assert np.all(sw.zeta[(sw.theta_deg >= r5.low_deg) & (sw.theta_deg <= r5.high_deg)] > 5.0)
    none = admissible_leg_range(thesis_params, INCLINED, 100.0, sweep=sw)
    assert not none.admissible and math.isnan(none.optimum_deg)


# Thesis Table 5.4 (feasibility margins of F_p^s [N] and M_p^s [N m]) and Figs 5.10-5.11.
TABLE_5_4 = {
    ("flat", 15): (4.10, 2.42), ("flat", 45): (8.22, 6.90), ("flat", 75): (5.01, 4.99),
    ("inclined", 15): (3.02, 1.78), ("inclined", 45): (7.07, 6.03), ("inclined", 75): (2.96, 3.04),
}


@pytest.mark.parametrize(("case", "deg"), sorted(TABLE_5_4))
def test_table_5_4(thesis_params, case, deg) -> None:
    quat = FLAT if case == "flat" else INCLINED
    m = capacity_margin(thesis_params, q_of(quat, deg))
    f_ref, m_ref = TABLE_5_4[(case, deg)]
    # within 4 % at 45/75 deg; the wide 15 deg case is within 16 %: the thesis' 15 deg column
    # matches θ = 0.28 rad, not 15 deg (test_wrench_table_5_4.py, docs/performance.md)
    tol = 0.16 if deg == 15 else 0.04
    assert m.zeta_f == pytest.approx(f_ref, rel=tol)
    assert m.zeta_tau == pytest.approx(m_ref, rel=tol)


@pytest.mark.parametrize(
    ("quat", "f_opt", "f_val", "m_opt", "m_val"),
    [(FLAT, 32, 8.66, 48, 6.92), (INCLINED, 32, 8.23, 41, 6.13)],
)
def test_optimal_leg_angles_figs_5_10_5_11(thesis_params, quat, f_opt, f_val, m_opt, m_val) -> None:
    sw = leg_sweep(thesis_params, quat)
    th_f, v_f = sw.optimum("zeta_f")
    th_m, v_m = sw.optimum("zeta_tau")
    assert abs(th_f - f_opt) <= 2 and abs(th_m - m_opt) <= 2  # issue: optima within 2 deg
    assert v_f == pytest.approx(f_val, rel=0.03) and v_m == pytest.approx(m_val, rel=0.03)


def test_orientation_map_small_grid(thesis_params) -> None:
    calls = []
    om = orientation_map(thesis_params, [0.0, 30.0], [0.0], leg_step_deg=5.0, progress=calls.append)
    assert len(calls) == 2
    assert om.opt_theta_deg["zeta_f"].shape == (2, 1)
    # the flat orientation is the best (thesis 5.5)
    assert om.opt_margin["zeta"][0, 0] > om.opt_margin["zeta"][1, 0] > 0
