"""fpr-deploy against a real OpenSSH server on 127.0.0.1 (started here).

No systemd in the sandbox: the service manager is the 'command' kind with a fake
manager script (tests/tools/fakesvc.sh) on the "remote" side that runs the
unit's ExecStart in the background; the agent is a stand-in (fake_agent.py)
that declares the real zenoh liveliness token, checked by a real zenoh session.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import stat
import sys
import time
from pathlib import Path

import pytest
import yaml

from tools.deploy.build import build_wheel
from tools.deploy.cli import main

from .sshd import free_port, sshd_available, start_sshd

HERE = Path(__file__).resolve().parent

pytestmark = [pytest.mark.skipif(sshd_available() is not None, reason=str(sshd_available())),
              pytest.mark.filterwarnings("ignore:DSA is deprecated")]


@pytest.fixture(scope="module")
def sshd(tmp_path_factory):
    srv = start_sshd(tmp_path_factory.mktemp("sshd"))
    yield srv
    srv.proc.terminate()
    srv.proc.wait(timeout=10)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    return build_wheel(tmp_path_factory.mktemp("wheel"))


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """Remote-side helpers (fake service manager, stand-in agent) in a temp dir."""
    d = tmp_path_factory.mktemp("remote")
    shutil.copy(HERE / "fakesvc.sh", d / "fakesvc.sh")
    (d / "fakesvc.sh").chmod(0o755)
    shutil.copy(HERE / "fake_agent.py", d / "fake_agent.py")
    yield d
    for pid in d.rglob("*.pid"):   # stop the stand-in agents we started
        try:
            os.kill(int(pid.read_text().strip()), signal.SIGTERM)
        except (ValueError, ProcessLookupError):
            pass


def write_cfg(path: Path, sshd, site: Path, hosts: list[dict], base: int, **extra) -> Path:
    fake = site / "fakesvc.sh"
    cfg = {
        "robot": "test",
        "remote_dir": str(site / "default"),
        "python": sys.executable,
        "pip_args": ["--no-deps", "--no-index"],
        "ssh": {"user": sshd.user, "port": sshd.port, "client_keys": [str(sshd.client_key)],
                "known_hosts": str(sshd.known_hosts), "connect_timeout_s": 5},
        "service": {
            "manager": "command",
            "unit_dir": "{remote_dir}/units",
            "commands": {"daemon_reload": f"{fake} daemon-reload",
                         "enable": f"{fake} enable {{unit_path}}",
                         "restart": f"{fake} restart {{unit_path}}",
                         "is_active": f"{fake} is-active {{unit_path}}"},
            "exec_start": f"{sys.executable} {site / 'fake_agent.py'} --listen tcp/127.0.0.1:{base}{{index}} "
                          f"--key fpr/test/agent/{{index}}/alive --config {{config}}",
        },
        "liveliness": {"kind": "zenoh", "endpoint": f"tcp/127.0.0.1:{base}{{index}}",
                       "key": "fpr/test/agent/{index}/alive", "timeout_s": 20},
        "hosts": hosts,
    }
    cfg.update(extra)
    path.write_text(yaml.safe_dump(cfg))
    return path


def agent_cfg(d: Path, name: str, **content) -> str:
    p = d / f"{name}.yaml"
    p.write_text("# agent config\n" + yaml.safe_dump(content))
    return str(p)


def _exec(unit: str) -> str:
    return next(ln for ln in unit.splitlines() if ln.startswith("ExecStart=")).strip()


def base_port() -> int:
    # ports base*10 + index, index 1..3
    return random.randint(2000, 6400)


def test_deploy_two_pis_then_rollback_one(tmp_path, sshd, wheel, site, capsys):
    base = base_port()
    rd = {n: site / f"deploy1-{n}" for n in ("pi1", "pi2")}
    hosts = [{"name": n, "host": "127.0.0.1", "index": i, "remote_dir": str(rd[n]),
              "agent_config": agent_cfg(tmp_path, n, agent=i, rate_hz=50.0)}
             for i, n in ((1, "pi1"), (2, "pi2"))]
    cfg = write_cfg(tmp_path / "deploy.yaml", sshd, site, hosts, base)
    assert main(["--config", str(cfg), "--wheel", str(wheel), "--release", "r1"]) == 0
    out = capsys.readouterr().out
    assert "deployment of r1: OK on every host" in out
    assert out.count("liveliness token fpr/test/agent/") == 2
    for i, n in ((1, "pi1"), (2, "pi2")):
        cur = rd[n] / "current"
        assert cur.is_symlink() and os.readlink(cur) == str(rd[n] / "releases" / "r1")
        assert (cur / "agent.yaml").read_text() == Path(hosts[i - 1]["agent_config"]).read_text()
        assert (cur / "venv" / "bin" / "fpr-agent").is_file()
        # the robot and gains configs the agent config names travel with the release
        for ref in ("config/robot.yaml", "config/gains.yaml"):
            assert (cur / ref).read_text() == (HERE.parents[1] / ref).read_text()
        unit = (rd[n] / "units" / "fpr-agent.service").read_text()
        assert f"--config {cur}/agent.yaml" in unit and "[Install]" in unit
        assert f"WorkingDirectory={cur}\n" in unit
        assert (rd[n] / "units" / "fpr-agent.service.enabled").exists()
        # its warm standby: a second unit, the same program; both wait on the lock (--standby)
        standby = (rd[n] / "units" / "fpr-agent-standby.service").read_text()
        assert "Description=FPR onboard agent (standby)" in standby
        assert _exec(unit) == _exec(standby) and _exec(unit).endswith(" --standby")
        assert (rd[n] / "units" / "fpr-agent-standby.service.enabled").exists()
        def logs() -> list[str]:
            return [(rd[n] / "units" / f"{u}.log").read_text() for u in ("fpr-agent.service", "fpr-agent-standby.service")]
        end = time.monotonic() + 10
        while not all(t.strip() for t in logs()) and time.monotonic() < end:
            time.sleep(0.1)
        assert sorted("alive on" in t for t in logs()) == [False, True], logs()  # one commands, one waits
        assert any("standby, waiting" in t for t in logs()), logs()
    calls = (site / "calls.log").read_text()
    assert "daemon-reload" in calls and "restart" in calls

    # second release: pi2's new config makes its agent die -> pi2 rolled back, pi1 updated
    Path(hosts[1]["agent_config"]).write_text("agent: 2\ntheta0_deg: 13.0\n")
    cfg = write_cfg(tmp_path / "deploy.yaml", sshd, site, hosts, base,
                    liveliness={"kind": "zenoh", "endpoint": f"tcp/127.0.0.1:{base}{{index}}",
                                "key": "fpr/test/agent/{index}/alive", "timeout_s": 4})
    assert main(["--config", str(cfg), "--wheel", str(wheel), "--release", "r2"]) == 1
    out = capsys.readouterr().out
    assert "deployment of r2: INCOMPLETE" in out, out
    assert "pi1: OK, running release r2" in out, out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("pi2:"))
    assert "ROLLED BACK to" in line and "r1" in line and "liveliness" in line
    assert os.readlink(rd["pi1"] / "current").endswith("r2")
    assert os.readlink(rd["pi2"] / "current").endswith("r1")
    # pi2 runs r1 again and is alive: query its token with a real zenoh session
    import zenoh
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{base}2"]))
    deadline = time.monotonic() + 20
    found = False
    while not found and time.monotonic() < deadline:
        try:
            with zenoh.open(conf) as s:
                found = any(r.ok is not None for r in s.liveliness().get("fpr/test/agent/2/alive", timeout=2))
        except Exception:
            pass
        if not found:
            time.sleep(0.3)
    assert found


def test_unreachable_pi_stops_activation_everywhere(tmp_path, sshd, wheel, site, capsys):
    base = base_port()
    dead_port = free_port()
    rd = site / "deploy2-pi1"
    hosts = [{"name": "pi1", "host": "127.0.0.1", "index": 1, "remote_dir": str(rd),
              "agent_config": agent_cfg(tmp_path, "pi1", agent=1)},
             {"name": "pi3", "host": "127.0.0.1", "port": dead_port, "index": 3,
              "remote_dir": str(site / "deploy2-pi3"), "agent_config": agent_cfg(tmp_path, "pi3", agent=3)}]
    cfg = write_cfg(tmp_path / "deploy.yaml", sshd, site, hosts, base)
    assert main(["--config", str(cfg), "--wheel", str(wheel), "--release", "r1"]) == 1
    out = capsys.readouterr().out
    assert "not activating any host: staging failed on pi3" in out
    pi3 = next(ln for ln in out.splitlines() if ln.strip().startswith("pi3:"))
    assert "NOT updated" in pi3 and f"cannot connect to {sshd.user}@127.0.0.1:{dead_port}" in pi3
    pi1 = next(ln for ln in out.splitlines() if ln.strip().startswith("pi1:"))
    assert "staged but not activated" in pi1
    assert not (rd / "current").exists()           # pi1 was not switched
    assert (rd / "releases" / "r1" / "agent.yaml").exists()
    # --partial: activate the Pis that staged, still exit 1 and name the one that did not
    assert main(["--config", str(cfg), "--wheel", str(wheel), "--release", "r2", "--partial"]) == 1
    out = capsys.readouterr().out
    assert "pi1: OK, running release r2" in out and "pi3: NOT updated" in out
    assert os.readlink(rd / "current").endswith("r2")


def test_wrong_key_and_wrong_host_key_are_one_line(tmp_path, sshd, wheel, site, capsys):
    from tests.tools.sshd import keygen
    keygen(tmp_path / "other")
    hosts = [{"name": "pi1", "host": "127.0.0.1", "index": 1, "remote_dir": str(site / "deploy3"),
              "agent_config": agent_cfg(tmp_path, "pi1", agent=1)}]
    cfg = write_cfg(tmp_path / "d.yaml", sshd, site, hosts, 3000)
    data = yaml.safe_load(cfg.read_text())
    data["ssh"]["client_keys"] = [str(tmp_path / "other")]
    cfg.write_text(yaml.safe_dump(data))
    assert main(["--config", str(cfg), "--wheel", str(wheel)]) == 1
    assert "permission denied" in capsys.readouterr().out
    kh = tmp_path / "kh"
    kh.write_text(f"[127.0.0.1]:{sshd.port} " + " ".join((tmp_path / "other.pub").read_text().split()[:2]) + "\n")
    data["ssh"]["client_keys"] = [str(sshd.client_key)]
    data["ssh"]["known_hosts"] = str(kh)
    cfg.write_text(yaml.safe_dump(data))
    assert main(["--config", str(cfg), "--wheel", str(wheel)]) == 1
    assert "host key not verified" in capsys.readouterr().out


def test_dry_run_prints_every_step_and_touches_nothing(tmp_path, capsys):
    hosts = [{"name": "pi1", "host": "192.0.2.1", "index": 1, "agent_config": agent_cfg(tmp_path, "pi1", agent=1)}]
    cfg = tmp_path / "d.yaml"
    cfg.write_text(yaml.safe_dump({"robot": "fpr1", "remote_dir": str(tmp_path / "never"), "hosts": hosts}))
    assert main(["--config", str(cfg), "--dry-run"]) == 0
    out = capsys.readouterr().out
    for needle in ("build wheel", "connect: ssh 192.0.2.1:22", "-m venv", "pip install", "agent.yaml",
                   "systemctl --user daemon-reload", "systemctl --user enable fpr-agent.service",
                   "systemctl --user restart fpr-agent.service", "ExecStart=", "zenoh liveliness 'fpr/fpr1/agent/1/alive'",
                   "DRY RUN - nothing was changed"):
        assert needle in out, needle
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize("body,needle", [
    (None, "cannot read"),
    ("robot: x\nhosts: []\n", "field 'hosts' = []: at least one host is needed"),
    ("robot: x\nhostz: []\n", "unknown field"),
    ("robot: x\nhosts:\n  - {name: a, host: h, index: 1, agent_config: missing.yaml}\n", "a: agent config"),
    ("robot: x\nservice: {manager: command}\nhosts:\n  - {name: a, host: h, index: 1, agent_config: a.yaml}\n",
     "needs templates"),
    ("robot: x\nhosts:\n  - {name: a, host: h, index: 2, agent_config: a.yaml}\n",
     "is for agent 1, but the host's index is 2"),
    ("robot: x\nhosts:\n  - {name: a, host: h, index: 1, agent_config: b.yaml}\n",
     "field 'rate_hz' = 0.0"),
])
def test_bad_deploy_config_is_one_line(tmp_path, capsys, body, needle):
    (tmp_path / "a.yaml").write_text("agent: 1\n")
    (tmp_path / "b.yaml").write_text("agent: 1\nrate_hz: 0.0\n")
    cfg = tmp_path / "deploy.yaml"
    if body is not None:
        cfg.write_text(body)
    assert main(["--config", str(cfg), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_unknown_host_selection(tmp_path, capsys):
    (tmp_path / "a.yaml").write_text("id: 1\n")
    cfg = tmp_path / "deploy.yaml"
    cfg.write_text("robot: x\nhosts:\n  - {name: a, host: h, index: 1, agent_config: a.yaml}\n")
    assert main(["--config", str(cfg), "--dry-run", "--hosts", "b"]) == 2
    assert "unknown host 'b'" in capsys.readouterr().err


def test_system_unit_lifts_the_realtime_limits_user_unit_does_not():
    from tools.deploy.unit import render_unit

    system = render_unit("FPR agent", "/opt/fpr/current/.venv/bin/fpr-agent --config a.yaml", "/opt/fpr/current", False)
    user = render_unit("FPR agent", "fpr-agent", "/home/pi/fpr/current", True)
    assert "LimitMEMLOCK=infinity\nLimitRTPRIO=99\n" in system and "WantedBy=multi-user.target" in system
    assert "LimitMEMLOCK" not in user and "LimitRTPRIO" not in user and "WantedBy=default.target" in user


TLS_AGENT = '''\
"""Stand-in for fpr-agent on the field bus: the deployed agent config's bus
section (TLS with the installed credentials + the role table), the agent's token."""
import argparse, signal, sys, time
import yaml
from onboard.bus import keys
from onboard.bus.session import Bus
from onboard.bus.config import BusConfig
from onboard.configfile import convert
ap = argparse.ArgumentParser()
ap.add_argument("--config", required=True)
ap.add_argument("--standby", action="store_true")
a = ap.parse_args()
signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
data = yaml.safe_load(open(a.config))
if a.standby:  # the real agent's lock (onboard.runtime.standby): one of the two units commands
    from onboard.runtime.standby import AgentLock, default_lock_path
    lock = AgentLock(default_lock_path(data["bus"]["listen"][0]))
    lock.acquire(wait=True)
bus = Bus(convert(data["bus"], BusConfig, a.config)).open()
bus.token(keys.agent_alive(bus.cfg.robot, data["agent"]))
print("alive on", data["bus"]["listen"], flush=True)
while True:
    time.sleep(1)
'''


@pytest.fixture(scope="module")
def robot_pki(tmp_path_factory):
    from tools.certs.cmdkey import write_command_key
    from tools.certs.pki import init_pki
    from tools.certs.mavkey import write_mavlink_key

    d = tmp_path_factory.mktemp("pki") / "pki"
    init_pki(d, ["gcs", "uav1", "uav2", "uav3", "sim"])
    write_mavlink_key(d / "uav2.mavkey")
    write_command_key(d / "command.key")
    return d


def tls_agent_cfg(d: Path, creds: Path, port: int, index: int = 1, **extra) -> str:
    bus = {"robot": "test", "listen": [f"tls/127.0.0.1:{port}"],
           "tls": {"root_ca": f"{creds}/ca.pem", "cert": f"{creds}/node.pem", "key": f"{creds}/node.key"},
           "access_control": "config/zenoh/field-tls.json5"}
    extra.setdefault("command_key", f"{creds}/command.key")
    return agent_cfg(d, f"pi{index}", agent=index, bus=bus,
                     link={"url": "udp://127.0.0.1:14541", "signing_key": f"{creds}/mavlink.key"}, **extra)


def test_deploy_installs_the_credentials_and_the_agent_comes_up_on_the_field_bus(
        tmp_path, sshd, wheel, site, robot_pki, capsys):
    """The Pi gets ca.pem, its own node.pem / node.key and its MAVLink key (0600,
    folder 0700, never the CA key); its agent opens the TLS + ACL bus with them
    and fpr-deploy's liveliness check reaches it with the ground station's certificate."""
    (site / "tls_agent.py").write_text(TLS_AGENT)
    port = free_port()
    creds = site / "pi1-etc-fpr-tls"
    rd = site / "deploy-tls-pi1"
    hosts = [{"name": "pi1", "host": "127.0.0.1", "index": 1, "remote_dir": str(rd),
              "agent_config": tls_agent_cfg(tmp_path, creds, port)}]
    cfg = write_cfg(tmp_path / "deploy.yaml", sshd, site, hosts, 0,
                    credentials={"pki": str(robot_pki), "dir": str(creds), "mavlink_keys": True},
                    liveliness={"kind": "zenoh", "endpoint": f"tls/127.0.0.1:{port}", "timeout_s": 20})
    data = yaml.safe_load(cfg.read_text())
    data["service"]["exec_start"] = f"{sys.executable} {site / 'tls_agent.py'} --config {{config}}"
    cfg.write_text(yaml.safe_dump(data))
    assert main(["--config", str(cfg), "--wheel", str(wheel), "--release", "t1"]) == 0
    out = capsys.readouterr().out
    assert "deployment of t1: OK on every host" in out and "liveliness token fpr/test/agent/1/alive" in out
    assert stat.S_IMODE(os.stat(creds).st_mode) == 0o700
    want = {"ca.pem": ("ca.pem", 0o644), "node.pem": ("uav2.pem", 0o644), "node.key": ("uav2.key", 0o600),
            "mavlink.key": ("uav2.mavkey", 0o600), "command.key": ("command.key", 0o600)}
    assert sorted(p.name for p in creds.iterdir()) == sorted(want)      # no temporary file, no CA key
    for name, (src, m) in want.items():
        assert (creds / name).read_bytes() == (robot_pki / src).read_bytes()
        assert stat.S_IMODE(os.stat(creds / name).st_mode) == m, name
        assert os.stat(creds / name).st_uid == os.getuid(), name     # owned by the ssh user, who runs the agent
    assert not list(site.rglob("ca.key"))


@pytest.mark.parametrize("case", ["other-agents-cert-in-its-file", "cert_name-of-another-agent"])
def test_wrong_common_name_refused_before_any_pi_is_touched(tmp_path, sshd, site, robot_pki, capsys, case):
    """A certificate the CA signed but for another agent (CN uav3 where the role table
    expects uav2 for agent 1) would leave that agent deaf and mute on the field bus:
    fpr-deploy refuses it against the real sshd before any Pi, this one or the other,
    gets anything."""
    pki = tmp_path / "pki"
    shutil.copytree(robot_pki, pki)
    (pki / "command.key").chmod(0o600)
    hosts = []
    for i in (0, 1):
        creds = site / f"{case}-{i}-tls"
        hosts.append({"name": f"pi{i}", "host": "127.0.0.1", "index": i, "remote_dir": str(site / f"{case}-{i}"),
                      "agent_config": tls_agent_cfg(tmp_path, creds, free_port(), index=i)})
    if case == "other-agents-cert-in-its-file":
        for ext in (".pem", ".key"):
            (pki / f"uav2{ext}").unlink()
            shutil.copy2(pki / f"uav3{ext}", pki / f"uav2{ext}")
    else:
        hosts[1]["cert_name"] = "uav3"
    for h, creds_dir in zip(hosts, (site / f"{case}-0-tls", site / f"{case}-1-tls")):
        text = Path(h["agent_config"]).read_text().replace(str(creds_dir), "/etc/fpr/tls")
        Path(h["agent_config"]).write_text(text)
    cfg = write_cfg(tmp_path / "deploy.yaml", sshd, site, hosts, base_port(),
                    credentials={"pki": str(pki), "command_key": True})
    assert main(["--config", str(cfg), "--release", "t-cn"]) == 2     # refused before the wheel is even built
    err = capsys.readouterr().err.strip()
    assert "pi1: credentials: " in err and "common name 'uav3', expected 'uav2'" in err, err
    assert "lets only 'uav2' publish agent 1's keys" in err and "\n" not in err, err
    for i in (0, 1):   # neither Pi got a release, a credential or a folder
        assert not (site / f"{case}-{i}").exists() and not (site / f"{case}-{i}-tls").exists()


@pytest.mark.parametrize("case, needle", [
    ("foreign-cert", "credentials: "),
    ("wrong-path", "field 'bus.tls.key' = "),
    ("no-mavkey", "credentials: "),
    ("no-command-key", "credentials: "),
    ("config-without-command-key", "field 'command_key' = None: "),
])
def test_bad_credentials_stop_before_any_pi_is_touched(tmp_path, robot_pki, capsys, case, needle):
    from tools.certs.pki import init_pki

    pki = tmp_path / "pki"
    shutil.copytree(robot_pki, pki)
    creds = Path("/etc/fpr/tls")
    extra: dict = {}
    more = ""
    if case == "foreign-cert":
        init_pki(tmp_path / "rogue", ["uav2"])
        (pki / "uav2.pem").write_bytes((tmp_path / "rogue" / "uav2.pem").read_bytes())
        more = "uav2.pem: not signed by the CA"
    if case == "no-mavkey":
        (pki / "uav2.mavkey").unlink()
        more = "uav2.mavkey: cannot read"
    if case == "no-command-key":
        (pki / "command.key").unlink()
        more = "command.key: cannot read"
    if case == "config-without-command-key":
        more = "refuses every command"
    agent = tls_agent_cfg(tmp_path, creds, 7451, **({"command_key": None} if case == "config-without-command-key" else {}))
    if case == "wrong-path":
        text = Path(agent).read_text().replace("/etc/fpr/tls/node.key", "/home/pi/node.key")
        Path(agent).write_text(text)
    cfg = tmp_path / "d.yaml"
    cfg.write_text(yaml.safe_dump({"robot": "test", "remote_dir": str(tmp_path / "never"),
                                   "credentials": {"pki": str(pki), "mavlink_keys": True, **extra},
                                   "hosts": [{"name": "pi1", "host": "192.0.2.1", "index": 1, "agent_config": agent}]}))
    assert main(["--config", str(cfg), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and more in err and "\n" not in err, err
    assert not (tmp_path / "never").exists()


def test_dry_run_shows_the_credential_steps(tmp_path, robot_pki, capsys):
    agent = tls_agent_cfg(tmp_path, Path("/etc/fpr/tls"), 7451)
    cfg = tmp_path / "d.yaml"
    cfg.write_text(yaml.safe_dump({"robot": "test", "remote_dir": str(tmp_path / "never"),
                                   "credentials": {"pki": str(robot_pki), "mavlink_keys": True},
                                   "liveliness": {"endpoint": "tls/{host}:7451"},
                                   "hosts": [{"name": "pi1", "host": "192.0.2.1", "index": 1, "agent_config": agent}]}))
    assert main(["--config", str(cfg), "--dry-run"]) == 0
    out = capsys.readouterr().out
    for needle in ("install credentials: /etc/fpr/tls (mode 0700)", "uav2.key -> /etc/fpr/tls/node.key (mode 0600)",
                   "ca.pem -> /etc/fpr/tls/ca.pem (mode 0644)", "uav2.mavkey -> /etc/fpr/tls/mavlink.key (mode 0600)",
                   "command.key -> /etc/fpr/tls/command.key (mode 0600)"):
        assert needle in out, needle
    assert "ca.key" not in out
