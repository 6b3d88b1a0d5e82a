"""Pure failsafe decisions (time is an argument) and loop statistics."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.messages import AgentInfo, Teleop
from onboard.runtime.config import FailsafeConfig
from onboard.runtime.failsafe import Supervisor
from onboard.runtime.types import Estimate
from onboard.control.config import Law
from onboard.runtime.loop import LoopStats

Z = AgentInfo(agent=1, theta_rad=0.7, v_fp_mps=(0.0, 0.0, 0.0))


def sup(**kw):
    return Supervisor(FailsafeConfig(**kw), 3, 0, math.radians(45))


def own(t, age=0.0, stale=False, theta=0.8):
    zeta = AgentInfo(agent=0, theta_rad=theta, v_fp_mps=(0.0, 0.0, 0.0), stamp_s=t)
    return Estimate(zeta, marker_age_s=age, ekf_stale=stale)


def test_comm_mode_hysteresis():
    s = sup(c_resume_s=0.5)
    assert s.comm_mode(0.0, [None, Z, Z]) == "NC"  # starts NC until fresh long enough
    assert s.comm_mode(0.4, [None, Z, Z]) == "NC"
    assert s.comm_mode(0.5, [None, Z, Z]) == "C"
    assert s.comm_mode(0.6, [None, Z, None]) == "NC"  # one stale peer: immediately NC
    assert s.comm_mode(0.7, [None, Z, Z]) == "NC"
    assert s.comm_mode(1.2, [None, Z, Z]) == "C"
    assert s.comm_mode(1.3, [None, Z, Z], requested="NC") == "NC"
    ev = s.take_events()
    assert ev[0] == "NC->C: all peers fresh" and ev[1] == "C->NC: peers [2] stale" and ev[-1] == "C->NC: NC requested"


def test_teleop_hold_latches_current_chi():
    s = sup(teleop_timeout_s=1.0)
    tel = Teleop(v_p_mps=(0.5, 0.0, 0.0), theta_rad=[0.6, 0.7, 0.8], contact_force_n=5.0, controller="impedance")
    ref, fresh = s.reference(0.0, tel, 0.0, own(0.0), [None, None, None])
    assert fresh and ref.chi_d[0] == 0.5 and ref.contact_force_n == 5.0 and ref.law is Law.IMPEDANCE
    ref, fresh = s.reference(1.0, tel, 0.0, own(1.0), [None, None, None])
    assert fresh  # exactly at the limit: still fresh
    ref, fresh = s.reference(1.01, tel, 0.0, own(1.01, theta=0.65), [None, Z, None])
    assert not fresh and ref.chi_d == [0, 0, 0, 0, 0.0, 0.0, 0.65, 0.7, 0.8]
    assert ref.contact_force_n == 0.0 and ref.law is Law.IMPEDANCE  # no push while holding
    ref2, _ = s.reference(3.0, tel, 0.0, own(3.0, theta=0.9), [None, None, None])
    assert ref2.chi_d == ref.chi_d  # latched
    ref3, fresh = s.reference(3.1, tel, 3.05, own(3.1), [None, None, None])
    assert fresh and ref3.chi_d[0] == 0.5
    # default theta: theta0 for every leg when the operator sends none
    ref4, _ = s.reference(3.2, Teleop(), 3.2, own(3.2), [None] * 3)
    assert ref4.chi_d[6:] == pytest.approx([math.radians(45)] * 3)


def test_marker_hold_then_descend_then_resume():
    s = sup(marker_stale_s=0.5, descent_after_s=2.0, descent_rate_mps=0.2)
    assert s.marker(0.0, own(0.0, age=0.1)) == "ok"
    assert s.marker(1.0, own(1.0, age=0.6)) == "hold"
    assert s.marker(2.9, own(2.9, age=2.5)) == "hold"
    assert s.marker(3.0, own(3.0, age=2.6)) == "descend"
    assert s.marker(3.1, None) == "descend"
    assert s.marker(3.2, own(3.2, age=0.0)) == "ok"
    assert s.marker(3.3, own(3.3, stale=True)) == "hold"  # EKF says stale


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 0.02), min_size=1, max_size=400))
def test_loop_stats_percentiles(lateness):
    s = LoopStats(0.004, window=1000)
    t = 0.0
    for late in lateness:
        s.record(t, t + late, t + late + 0.001, overrun=False)
        t += 0.004
    exact = sorted(lateness)[math.ceil(0.99 * len(lateness)) - 1]
    assert s.jitter_p99_s == pytest.approx(exact)
    assert exact <= s.jitter_p99_total_s <= exact + 1e-5 + 1e-12 or exact >= 0.02
    assert s.summary()["ticks"] == len(lateness)
