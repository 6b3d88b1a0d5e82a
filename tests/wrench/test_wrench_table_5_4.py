"""Why Table 5.4 at θ = 15° is 12–16 % above our margins (docs/performance.md, "Wrench capability").

Pinned findings:

* not a thrust-set artefact: with robot.yaml (Table B.1), γ_max = 35° and
  θ = 15°, even a near-continuous ATS (and a slightly larger one that
  contains the continuous set) stays 7–16 % below the thesis' 15° column;
* no single physical parameter (γ_max, m_p) fits the 15° column without
  breaking the optima or the "infeasible under 8°" remark of thesis 5.5;
* the thesis' numbers are reproduced (all 12 within 3 %) if its case study
  used the leg angles 0.28 / 0.785 / 1.30 rad (16.04°, 44.98°, 74.48°).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from onboard.model import make_q
from onboard.model.rotations import euler_zyx_to_quat
from onboard.wrench import capacity_margin, leg_sweep, make_thrust_set
from onboard.wrench.thrust_set import deserno_sphere

from .test_wrench_api import TABLE_5_4

FLAT = [1.0, 0.0, 0.0, 0.0]
INCLINED = euler_zyx_to_quat(math.radians(10), math.radians(25), 0.0)
QUATS = {"flat": FLAT, "inclined": INCLINED}
CASE_RAD = {15: 0.28, 45: 0.785, 75: 1.30}


def margins(params, case, theta_rad, ats=None):
    m = capacity_margin(params, make_q([0, 0, 0], QUATS[case], [theta_rad] * 3), ats)
    assert m.feasible
    return m.zeta_f, m.zeta_tau


@pytest.fixture(scope="module")
def fine_ats(thesis_params):
    """Inscribed ATS with a 360-gon cone circle and ~360 cap points (coverage > 99.8 %)."""
    return make_thrust_set(thesis_params.thrust_max, thesis_params.tilt_max, 360, 4000)


def test_near_continuous_thrust_set_cannot_reach_the_15_deg_column(thesis_params, fine_ats) -> None:
    assert fine_ats.coverage > 0.998
    # circumscribed cone (its 360-gon contains the circle) and 1 % more thrust:
    # contains the continuous set (checked on its boundary), so its margins
    # bound those of the exact ATS (5.7) from above
    f, g = thesis_params.thrust_max, thesis_params.tilt_max
    g_out = math.atan(math.tan(g) / math.cos(math.pi / 360))
    outer = make_thrust_set(f, g_out, 360, 4000).scaled(1.01)
    sph = deserno_sphere(20000)
    th = np.r_[sph[sph[:, 0] <= g, 0], np.full(720, g)]
    ph = np.r_[sph[sph[:, 0] <= g, 1], np.linspace(0, 2 * math.pi, 720, endpoint=False)]
    rim = f * np.c_[np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)]
    cone = np.linspace(0.05, 1.0, 20)[:, None, None] * rim[None, th >= g - 1e-12]  # lateral surface
    assert np.all(outer.contains(np.vstack([rim, cone.reshape(-1, 3)])))
    for case in ("flat", "inclined"):
        ours = margins(thesis_params, case, math.radians(15), outer)
        ref = TABLE_5_4[(case, 15)]
        assert ours[0] < 0.90 * ref[0] and ours[1] < 0.95 * ref[1]
    # the flat force margin is set by the cone near the legs' azimuths, where the
    # 12-gon has vertices: 17 vertices already give it within 0.02 %
    assert margins(thesis_params, "flat", math.radians(15))[0] == pytest.approx(
        margins(thesis_params, "flat", math.radians(15), fine_ats)[0], rel=2e-4
    )


def test_table_5_4_is_reproduced_at_the_case_angles_in_radians(thesis_params) -> None:
    for (case, deg), ref in TABLE_5_4.items():
        ours = margins(thesis_params, case, CASE_RAD[deg])
        tol = 0.03 if deg != 75 else 0.005
        assert ours == pytest.approx(ref, rel=tol), (case, deg, ours)


@pytest.mark.parametrize(("case", "deg"), sorted(k for k in TABLE_5_4 if k[1] != 45))
def test_15_and_75_columns_each_point_at_one_leg_angle(thesis_params, case, deg) -> None:
    """Both margins of a column reach the thesis value at nearly the same angle."""
    th = np.arange(deg - 3.0, deg + 3.0, 0.05)
    sw = leg_sweep(thesis_params, QUATS[case], theta_deg=th)
    ref = TABLE_5_4[(case, deg)]
    hit_f = th[np.argmin(np.abs(sw.zeta_f - ref[0]))]
    hit_m = th[np.argmin(np.abs(sw.zeta_tau - ref[1]))]
    assert abs(hit_f - hit_m) <= 0.25
    want = math.degrees(CASE_RAD[deg])
    assert abs(hit_f - want) <= 0.3 and abs(hit_m - want) <= 0.3


def test_a_larger_tilt_limit_fits_15_deg_but_overshoots_the_optima(thesis_params) -> None:
    p = dataclasses.replace(thesis_params, tilt_max=math.radians(37.1))
    for case in ("flat", "inclined"):
        assert margins(p, case, math.radians(15)) == pytest.approx(TABLE_5_4[(case, 15)], rel=0.02)
    _, inc_force_opt = leg_sweep(p, INCLINED).optimum("zeta_f")
    _, inc_moment_opt = leg_sweep(p, INCLINED).optimum("zeta_tau")
    assert inc_force_opt > 1.03 * 8.23 and inc_moment_opt > 1.03 * 6.13  # Fig. 5.11: 8.23 N, 6.13 N m


def test_a_lighter_platform_fits_15_deg_but_makes_7_deg_feasible(thesis_params) -> None:
    m_p = 0.177
    p = dataclasses.replace(thesis_params, m_p=m_p, ms_p=thesis_params.ms_p * (m_p / thesis_params.m_p))
    assert margins(p, "flat", math.radians(15)) == pytest.approx(TABLE_5_4[("flat", 15)], rel=0.02)
    sw = leg_sweep(p, FLAT, theta_deg=[7.0])
    assert sw.feasible[0]  # thesis 5.5: "under 8 deg ... zero"
    base = leg_sweep(thesis_params, FLAT, theta_deg=[7.0, 8.0])
    assert not base.feasible[0] and base.feasible[1]


def test_paper_parameters_narrow_the_gap(paper_params) -> None:
    for (case, deg), ref in TABLE_5_4.items():
        ours = margins(paper_params, case, math.radians(deg))
        assert ours == pytest.approx(ref, rel=0.065 if deg == 15 else 0.035)
