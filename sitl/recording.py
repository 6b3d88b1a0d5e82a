"""MCAP recording of simulator runs (ground truth, autopilot states, result).

Channels (JSON messages with JSON-Schema schemas, as the ground station's
recorder writes them):

* ``fpr/<robot>/sim/truth`` — :class:`onboard.messages.SimTruth` (the bus'
  own typed message and schema);
* ``fpr/<robot>/sim/autopilot/<i>`` — :class:`AutopilotState`;
* ``fpr/<robot>/sim/scenario`` — the scenario result at the end.

Log and publish times are the **simulator clock** in nanoseconds (lockstep
runs start at 0), so a replay is time-consistent with the simulation.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import msgspec
from mcap.writer import Writer

from onboard.bus import keys
from onboard.messages import SimTruth, json_schema
from sitl.autopilot.autopilot import Autopilot
from sitl.lockstep import Simulation

__all__ = ["AutopilotState", "McapRecorder", "sim_truth_message"]


class AutopilotState(msgspec.Struct, frozen=True):
    """One autopilot as the simulator sees it."""

    t_s: float
    armed: bool
    main_mode: int
    sub_mode: int
    failsafe: bool
    thrust_u: float
    controls: list[float]
    voltage_v: float
    attitude_target: list[float]


def _schema(typ: type) -> bytes:
    (_,), comps = msgspec.json.schema_components([typ], ref_template="#/$defs/{name}")
    out: dict[str, Any] = dict(comps[typ.__name__])
    out["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return json.dumps(out).encode()


def sim_truth_message(sim: Simulation, seq: int = 0) -> SimTruth:
    """The bus' :class:`SimTruth` of the plant now (simulator clock)."""
    pl = sim.plant
    st = pl.state()
    ext = pl.data.xfrc_applied[pl.body_id("platform")]
    return SimTruth(
        stamp_s=st.time_s, seq=seq, t_s=st.time_s, q=st.q.tolist(), nu=st.nu.tolist(),
        quad_pos_m=[tuple(p) for p in st.quad_pos.tolist()], quad_quat=[tuple(q) for q in st.quad_quat.tolist()],
        thrust_n=[float(pl.rotor_thrusts(i).sum()) for i in range(pl.n)],
        external_wrench=tuple(float(x) for x in ext),
    )


def publish_truth(sim: Simulation, bus: Any, robot: str, rate_hz: float) -> str:
    """Publish :func:`sim_truth_message` on ``fpr/<robot>/sim/truth`` every
    ``1/rate_hz`` s of simulated time through ``bus`` (an open
    ``onboard.bus.session.Bus``); returns the key."""
    key = keys.sim_truth(robot)
    pub = bus.publisher(key, SimTruth)
    seq = [0]

    def publish(s: Simulation) -> None:
        pub.put(sim_truth_message(s, seq[0]))
        seq[0] += 1

    sim.every(1.0 / rate_hz, publish)
    return key


class McapRecorder:
    """Writes the simulation to ``path`` at ``rate_hz`` of simulated time."""

    def __init__(self, path: str | Path, robot: str, n: int) -> None:
        self.path = Path(path)
        try:
            self._f = open(self.path, "wb")
        except OSError as exc:
            raise OSError(f"{self.path}: cannot write MCAP: {exc.strerror}") from None
        self.robot = keys.check_robot(robot)
        w = Writer(self._f)
        w.start(profile="", library="fpr-sitl")
        sid = w.register_schema(name="fpr.SimTruth", encoding="jsonschema", data=json.dumps(json_schema(SimTruth)).encode())
        self._truth = w.register_channel(keys.sim_truth(robot), "json", sid)
        aid = w.register_schema(name="fpr.sitl.AutopilotState", encoding="jsonschema", data=_schema(AutopilotState))
        self._ap = [w.register_channel(f"fpr/{robot}/sim/autopilot/{i}", "json", aid) for i in range(n)]
        rid = w.register_schema(name="fpr.sitl.ScenarioResult", encoding="jsonschema", data=b"{}")
        self._result = w.register_channel(f"fpr/{robot}/sim/scenario", "json", rid)
        self._w = w
        self._seq = 0
        self.messages = 0
        self._closed = False

    def _add(self, ch: int, t_s: float, data: bytes) -> None:
        ns = int(round(t_s * 1e9))
        self._w.add_message(channel_id=ch, log_time=ns, data=data, publish_time=ns, sequence=self._seq)
        self._seq += 1
        self.messages += 1

    def record(self, sim: Simulation, autopilots: list[Autopilot]) -> None:
        msg = sim_truth_message(sim, self._seq)
        t = msg.t_s
        self._add(self._truth, t, msgspec.json.encode(msg))
        for i, ap in enumerate(autopilots):
            s = AutopilotState(
                t, ap.armed, int(ap.main_mode), int(ap.sub_mode), ap.failsafe, float(ap.thrust_u),
                ap.controls.tolist(), ap.battery.voltage_v if ap.battery else 0.0, ap.attitude_target.tolist(),
            )
            self._add(self._ap[i], t, msgspec.json.encode(s))

    def attach(self, sim: Simulation, autopilots: list[Autopilot], rate_hz: float = 50.0) -> None:
        sim.every(1.0 / rate_hz, lambda s: self.record(s, autopilots))

    def close(self, t_s: float = 0.0, result: Any = None) -> None:
        if self._closed:
            return
        if result is not None:
            self._add(self._result, t_s, msgspec.json.encode(result))
        self._w.finish()
        self._f.close()
        self._closed = True
