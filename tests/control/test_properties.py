"""Property tests over random inputs: finite outputs, thrust within limits, unit quaternion."""

from __future__ import annotations

import math

import msgspec
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onboard.control import ControlInput, Controller, Law, Mode, ObserverKind, load_gains, make_chi
from onboard.model.rotations import quat_from_axis_angle, quat_to_rot
from tests.control.zeta import RawZeta, zeta

from tests.control.conftest import GAINS_YAML, params_for

GAINS = load_gains(GAINS_YAML)
PARAMS = {n: params_for(n) for n in (3, 4)}

small = st.floats(-3.0, 3.0, allow_nan=False)


@st.composite
def quats(draw, max_angle=1.2):
    axis = np.array([draw(st.floats(-1, 1)), draw(st.floats(-1, 1)), draw(st.floats(0.1, 1))])
    return quat_from_axis_angle(axis, draw(st.floats(0.0, max_angle)))


@st.composite
def agent(draw):
    return zeta(theta=draw(st.floats(0.02, 1.55)),
        v=np.array([draw(small) for _ in range(3)]),
        quat=draw(quats()),
        thrust=draw(st.one_of(st.none(), st.floats(0.0, 40.0))),
    )


@st.composite
def inputs(draw, n):
    agents = [draw(agent()) for _ in range(n)]
    for j in range(n):
        if draw(st.booleans()) and draw(st.booleans()):
            agents[j] = None  # some peers stale
    own = draw(st.integers(0, n - 1))
    if agents[own] is None:
        agents[own] = draw(agent())
    chi = make_chi(
        [draw(small) for _ in range(3)],
        draw(small),
        draw(st.floats(-1.5, 1.5)),
        draw(st.floats(-1.5, 1.5)),
        [draw(st.floats(-0.5, 2.0)) for _ in range(n)],  # also far outside (θ_min, θ_max)
    )
    chi_dot = make_chi([draw(small) for _ in range(3)], draw(small), draw(small), draw(small), [draw(small) for _ in range(n)])
    inp = ControlInput(
        t=0.0,
        quat_p=draw(quats(max_angle=0.8)),
        agents=agents,
        chi_d=chi,
        chi_d_dot=chi_dot,
        yaw_local=draw(st.one_of(st.none(), st.floats(-10, 10))),
        battery_v=draw(st.one_of(st.none(), st.floats(0.0, 30.0))),
        contact_force=draw(st.floats(-20, 20)),
        mode=draw(st.sampled_from(list(Mode))),
        law=draw(st.sampled_from([Law.PID, Law.IMPEDANCE])),
    )
    return own, inp


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), n=st.sampled_from([3, 4]), kind=st.sampled_from(list(ObserverKind)))
def test_outputs_are_finite_and_within_limits(data, n, kind) -> None:
    params = PARAMS[n]
    gains = msgspec.structs.replace(GAINS, observer=msgspec.structs.replace(GAINS.observer, kind=kind))
    own, inp = data.draw(inputs(n))
    c = Controller(params, gains, own)
    fields = {f: getattr(inp, f) for f in inp.__slots__}
    for k in range(3):  # a few steps so integrals and observers move
        out = c.step(ControlInput(**{**fields, "t": 0.02 * k}))
        arrays = [out.quat, out.quat_fp, out.f, out.f_raw, out.f_own, out.tau, out.tau_e_hat, out.q, out.nu, out.eps]
        assert all(np.all(np.isfinite(a)) for a in arrays)
        assert all(math.isfinite(x) for x in (out.thrust, out.u_f, out.f_max, out.yaw, out.contact_force_est))
        assert abs(np.linalg.norm(out.quat) - 1.0) < 1e-9 and abs(np.linalg.norm(out.quat_fp) - 1.0) < 1e-9
        assert 0.0 <= out.u_f <= 1.0
        assert 0.0 <= out.thrust <= min(params.thrust_max, out.f_max) + 1e-9
        fj = out.f.reshape(n, 3)
        mag = np.linalg.norm(fj, axis=1)
        assert np.all(mag <= params.thrust_max + 1e-9)
        tilt = np.arctan2(np.hypot(fj[:, 0], fj[:, 1]), fj[:, 2])
        assert np.all(tilt[mag > 1e-9] <= params.tilt_max + 1e-9)
        # the commanded attitude really points the thrust along f_own
        if out.thrust > 1e-9:
            np.testing.assert_allclose(quat_to_rot(out.quat_fp)[:, 2] * out.thrust, out.f_own, atol=1e-9)
        assert out.mode in (Mode.C, Mode.NC)
        if any(a is None for a in inp.agents):
            assert out.mode is Mode.NC
        lo, hi = gains.reference.theta_min, gains.reference.theta_max
        assert np.all(out.q_d[7:] >= lo - 1e-12) and np.all(out.q_d[7:] <= hi + 1e-12)
