"""``fpr-deploy px4-params``: every parameter exists in the real PX4 build's
metadata with its type, every value is in PX4's range, the files load as
QGroundControl reads them, and bad agent settings are one-line errors."""

from __future__ import annotations

import json
import lzma
import re
import time
import tarfile
from pathlib import Path

import pytest
import yaml

from onboard.link.url import BAUDS
from tools.deploy.cli import main
from tools.deploy.px4params import SERIAL_PORT_PARAMS, parse_qgc, stream_budget

ROOT = Path(__file__).resolve().parents[2]
AGENTS = ROOT / "config" / "agents"
_META = "etc/extras/parameters.json.xz"


@pytest.fixture(scope="module")
def px4_meta() -> dict[str, dict]:
    """name → PX4's parameter metadata (``parameters.json`` of the shared PX4 SITL build)."""
    from sitl.hil.px4_sitl import default_build_spec

    spec = default_build_spec()
    if spec is None:
        pytest.skip("no PX4 SITL build (FPR_PX4 or ../shared/px4/px4_sitl.tar.gz): no parameter metadata")
    spec = Path(spec)
    if spec.is_dir():
        f = next((p for p in (spec / _META, spec / "px4_sitl" / _META) if p.is_file()), None)
        if f is None:
            pytest.skip(f"{spec}: no {_META}")
        raw = f.read_bytes()
    else:
        with tarfile.open(spec) as tar:
            try:
                raw = tar.extractfile(f"px4_sitl/{_META}").read()
            except KeyError:
                pytest.skip(f"{spec}: no px4_sitl/{_META}")
    return {p["name"]: p for p in json.loads(lzma.decompress(raw))["parameters"]}


def _check_value(name: str, value: float, meta: dict) -> None:
    lo, hi = meta.get("min", -float("inf")), meta.get("max", float("inf"))
    assert lo <= value <= hi, f"{name} = {value} outside PX4's [{lo}, {hi}]"
    if "values" in meta:
        assert value in {v["value"] for v in meta["values"]}, f"{name} = {value}: not one of PX4's values"
    if "bitmask" in meta:
        assert int(value) & ~sum(1 << b["index"] for b in meta["bitmask"]) == 0, f"{name} = {value}: unknown bits"


def _write_agent(tmp: Path, name: str, **change) -> Path:
    data = yaml.safe_load((AGENTS / "uav1.yaml").read_text())
    for key, v in change.items():
        sect, _, fld = key.partition("__")
        if fld:
            data.setdefault(sect, {})[fld] = v
        else:
            data[sect] = v
    data["robot_config"] = str(ROOT / "config" / "robot.yaml")
    data["gains_config"] = str(ROOT / "config" / "gains.yaml")
    p = tmp / f"{name}.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _run(tmp: Path, *args: str, capsys=None) -> int:
    return main(["px4-params", *args, "--sitl", str(ROOT / "config" / "sitl.yaml"), "--out", str(tmp / "out")])


def test_shipped_agents_every_name_type_and_value_is_px4s(tmp_path, px4_meta, capsys):
    assert _run(tmp_path, "--agents", str(AGENTS)) == 0
    out = tmp_path / "out"
    assert "3 quadrotor(s)" in capsys.readouterr().out
    for k in (1, 2, 3):
        vid, params = parse_qgc((out / f"uav{k}.params").read_text(), f"uav{k}.params")
        assert vid == k and params["MAV_SYS_ID"] == (k, 6)
        # the shipped configs are SITL ones (loopback UDP): TELEM2 at 921600, with a note
        assert params["MAV_1_CONFIG"][0] == 102 and params["SER_TEL2_BAUD"][0] == 921600
        for name, (value, typ) in params.items():
            if name in SERIAL_PORT_PARAMS:
                # generated per board from its serial ports: a SITL build has none of them
                assert name not in px4_meta, f"{name} is in the SITL metadata: check it there"
                # ... named as PX4 names them: MAV_<n>_CONFIG of an existing MAVLink instance
                # (mavlink module.yaml serial_config), SER_<port>_BAUD (TELEM 2 = TEL2, 102)
                inst = re.fullmatch(r"MAV_(\d)_CONFIG", name)
                assert (inst and f"MAV_{inst[1]}_MODE" in px4_meta) or name == "SER_TEL2_BAUD", name
                continue
            assert name in px4_meta, f"{name}: no such parameter in this PX4"
            meta = px4_meta[name]
            assert typ == {"Int32": 6, "Float": 9}[meta["type"]], f"{name}: QGC would refuse type {typ}"
            _check_value(name, value, meta)
        assert params["MC_BAT_SCALE_EN"][0] == 0 and params["COM_OBL_RC_ACT"][0] == 4
        # the failsafe design (docs/failsafes.md): AUTO.LAND soon, holding the corner
        assert 0 < params["COM_OF_LOSS_T"][0] <= 0.4 and params["COM_FAIL_ACT_T"][0] == 0
        assert params["MPC_XY_P"][0] == 2.0 and params["MPC_XY_VEL_P_ACC"][0] == 5.0
        assert params["GF_ACTION"][0] == 5 and params["GF_MAX_HOR_DIST"][0] > 0 and params["RC_MAP_KILL_SW"][0] == 5
        # step 1: written for the factory system id, only what must be there before the reboot
        vid1, first = parse_qgc((out / f"uav{k}-1-ports.params").read_text())
        assert vid1 == 1 and set(first) == {"MAV_SYS_ID", "MAV_1_CONFIG"} and first["MAV_SYS_ID"][0] == k
    text = (out / "checklist.md").read_text()
    for name in params:
        assert f"| `{name}` |" in text, name
    assert "| `MAV_SYS_ID` | 1 | 2 | 3 |" in text and "udp://127.0.0.1:14540 (SITL)" in text


def test_serial_and_ethernet_follow_the_agent_link(tmp_path, px4_meta, capsys):
    serial = _write_agent(tmp_path, "uav1", link__url="serial:///dev/ttyAMA0:1500000")
    eth = _write_agent(tmp_path, "uav2", agent=1, link__url="udp://:14541", link__sysid=2)
    assert _run(tmp_path, "--agents", str(serial), str(eth), "--kill-channel", "7") == 0
    _, p1 = parse_qgc((tmp_path / "out" / "uav1.params").read_text())
    _, p2 = parse_qgc((tmp_path / "out" / "uav2.params").read_text())
    assert p1["SER_TEL2_BAUD"][0] == 1500000 and p1["SER_TEL2_BAUD"][0] in BAUDS
    assert p1["MAV_1_RATE"][0] == int(0.8 * 1500000 / 10) and p1["RC_MAP_KILL_SW"][0] == 7
    assert "MAV_2_CONFIG" not in p1 and "MAV_1_CONFIG" not in p2
    assert p2["MAV_2_CONFIG"][0] == 1000 and p2["MAV_2_REMOTE_PRT"][0] == 14541 and p2["MAV_2_UDP_PRT"][0] == 14580
    for name, (value, _) in p2.items():
        if name not in SERIAL_PORT_PARAMS:
            _check_value(name, value, px4_meta[name])
    assert "note" not in capsys.readouterr().err   # field links: nothing to fix


def test_stream_budget_is_the_agents_streams_in_mavlink2_frames():
    # ATTITUDE_QUATERNION: 48-byte payload + 12 framing, at 100 Hz; signed: + 13
    assert stream_budget({"ATTITUDE_QUATERNION": 100.0}, signed=False) == 100 * 60
    assert stream_budget({"ATTITUDE_QUATERNION": 100.0}, signed=True) == 100 * 73


@pytest.mark.parametrize("change, args, needle", [
    ({"failsafe__landing": "offboard"}, (), "field 'failsafe.peer_lost_s' = 0.5: COM_OF_LOSS_T 0.3 s <= "
     "peer_lost_s 0.5 s"),
    ({"link__url": "serial:///dev/ttyAMA0:57600"}, (), "field 'link.streams_hz': the agent's streams need"),
    ({"link__url": "serial:///dev/ttyAMA0:921600"}, ("--link", "ethernet"), "--link ethernet, but the agent's link.url"),
    ({}, ("--kill-channel", "3"), "--kill-channel 3: must be 5..18"),
    ({}, ("--fence-horizontal", "0"), "--fence-horizontal 0: must be in (0, 10000]"),
    ({}, ("--land-speed", "0.5"), "--land-speed 0.5: must be in [0.6, 2] m/s"),
    ({"link__sysid": 251}, (), "field 'link.sysid' = 251: PX4's MAV_SYS_ID must be 1..250"),
    ({"battery__b_f": -95.0}, (), "field 'battery': f_max = -3.6 N at 11.4 V (a_f V + b_f, C.2) does not lift"),
    ({}, ("--hover-cell-v", "2.5"), "--hover-cell-v 2.5: must be in [3.0, 4.35] V"),
])
def test_bad_settings_are_one_line(tmp_path, capsys, change, args, needle):
    f = _write_agent(tmp_path, "uav1", **change)
    assert _run(tmp_path, "--agents", str(f), *args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fpr-deploy px4-params: ") and needle in err and "\n" not in err, err
    assert not (tmp_path / "out").exists()


def test_two_quadrotors_on_one_sysid_refused(tmp_path, capsys):
    a = _write_agent(tmp_path, "uav1")
    b = _write_agent(tmp_path, "uav2", agent=1)   # link.sysid 1 as uav1's
    assert _run(tmp_path, "--agents", str(a), str(b)) == 2
    err = capsys.readouterr().err
    assert "field 'link.sysid' = 1: also uav1's" in err and err.count("\n") == 1


def test_missing_agents_folder(tmp_path, capsys):
    assert _run(tmp_path, "--agents", str(tmp_path / "nope")) == 2
    assert "no such file or folder" in capsys.readouterr().err


def test_parse_qgc_refuses_what_qgc_refuses():
    with pytest.raises(ValueError, match="QGC expects 5"):
        parse_qgc("1\t1\tMAV_SYS_ID\t1\n")
    with pytest.raises(ValueError, match="vehicle id 2, earlier lines 1"):
        parse_qgc("1\t1\tA\t1\t6\n2\t1\tB\t1\t6\n")


def test_real_px4_boots_with_them_and_uses_each(tmp_path, capsys):
    """Real PX4 SITL booted with the generated uav2.params (all but the board's serial
    ones): `param show` reports every value as set, and each as used by a module of this
    build (PX4's "x": a parameter nothing reads would do nothing)."""
    from sitl.hil.px4_sitl import Px4Build, Px4Error, Px4Sitl, default_build_spec
    from tests.ports import port_free, random_base

    spec = default_build_spec()
    if spec is None:
        pytest.skip("no PX4 SITL build (FPR_PX4 or ../shared/px4/px4_sitl.tar.gz)")
    assert _run(tmp_path, "--agents", str(AGENTS)) == 0
    _, params = parse_qgc((tmp_path / "out" / "uav2.params").read_text())
    want = {k: v for k, (v, _) in params.items() if k not in SERIAL_PORT_PARAMS}
    for _ in range(50):
        tcp, udp = random_base(4, step=4), random_base(8, step=8)
        if port_free(tcp) and all(port_free(udp + i) for i in range(8)):
            break
    got: dict[str, str] = {}
    with Px4Build.resolve(spec) as build:
        px4 = Px4Sitl(build, 1, params=[want], workdir=tmp_path / "px4", tcp_port_base=tcp,
                      mavlink_local_base=udp, mavlink_remote_base=udp + 4)
        with px4:
            px4.start()
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and len(got) < len(want):
                for k in want:
                    try:
                        out = px4.command(0, "param", "show", k)
                    except Px4Error:
                        break
                    m = re.search(rf"^(x?)\s*\*?\s*{k} \[\d+,\d+\] : (\S+)$", out, re.M)
                    if m and float(m[2]) == pytest.approx(want[k], rel=1e-6):
                        got[k] = m[1]
                time.sleep(0.2)
    assert set(got) == set(want), f"not set in PX4: {sorted(set(want) - set(got))}"
    assert all(used == "x" for used in got.values()), f"unused in PX4: {[k for k, u in got.items() if u != 'x']}"


def test_hover_throttle_is_the_share_of_the_robot_over_the_calibrated_f_max(tmp_path):
    """MPC_THR_HOVER: the quadrotor's vertical share of the robot's weight over its own
    f_max = a_f V + b_f (C.2) at --cells x --hover-cell-v, not PX4's 0.5 (a failsafe
    AUTO.LAND starts from it: at 0.5 it first climbed and tipped the robot)."""
    from onboard.model import load_robot
    from sitl.hil.params import vertical_hover_thrust

    f = _write_agent(tmp_path, "uav1", battery={"a_f": 8.0, "b_f": -60.0})
    assert _run(tmp_path, "--agents", str(f), "--hover-cell-v", "3.9") == 0
    _vid, table = parse_qgc((tmp_path / "out" / "uav1.params").read_text())
    want = vertical_hover_thrust(load_robot(ROOT / "config" / "robot.yaml"), 0) / (8.0 * 3 * 3.9 - 60.0)
    assert table["MPC_THR_HOVER"][0] == pytest.approx(want, abs=5e-4) and 0.25 < want < 0.45
