"""fpr-calibrate-thrust (thesis App. C) on synthetic truth and on a real PX4 log."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import yaml

from tools.battery_calibration import CalibrationRefused, calibrate, read_log
from tools.battery_calibration.calibrate import CalibrationOptions
from tools.battery_calibration.cli import main
from tools.battery_calibration.controller import PDGains, pd_hover_setpoint
from tools.battery_calibration.hoverlog import write_csv, write_npz
from tools.battery_calibration.px4_ulog import ned_frd_to_enu_flu_quat
from tools.battery_calibration.synthetic import SyntheticTruth, simulate_hover_flight

from .conftest import TRUTH


@pytest.mark.parametrize("method", ["velocity", "acceleration"])
def test_synthetic_hover_recovers_af_bf_within_3_percent(hover_log, method):
    res = calibrate(hover_log, options=CalibrationOptions(method=method))
    assert res.a_f == pytest.approx(TRUTH.a_f, rel=0.03)
    assert res.b_f == pytest.approx(TRUTH.b_f, rel=0.03)
    assert res.fit.r2 > 0.99
    lo, hi = res.fit.a_ci
    assert lo < res.a_f < hi and hi - lo < 0.5
    assert res.used_s > 100.0   # take-off, ground idle and landing were excluded
    assert set(res.fits) == {"velocity", "acceleration"}


def test_other_seed_and_truth():
    truth = SyntheticTruth(a_f=8.22, b_f=-64.01, mass=1.028, v_start=12.5, v_end=11.7)
    log = simulate_hover_flight(truth, hover_s=60.0, rate_hz=100.0, seed=7)
    res = calibrate(log)
    assert res.a_f == pytest.approx(truth.a_f, rel=0.03)
    assert res.b_f == pytest.approx(truth.b_f, rel=0.03)


def test_refuses_without_voltage_variation():
    truth = SyntheticTruth(v_start=12.0, v_end=11.95)
    log = simulate_hover_flight(truth, hover_s=20.0, rate_hz=100.0, seed=2)
    with pytest.raises(CalibrationRefused, match="too little voltage variation"):
        calibrate(log)


def test_refuses_without_hover():
    log = simulate_hover_flight(hover_s=2.0, rate_hz=100.0, seed=3)
    with pytest.raises(CalibrationRefused, match="no usable hover"):
        calibrate(log)


def test_refuses_without_mass(hover_log):
    import dataclasses
    log = dataclasses.replace(hover_log, mass=None)
    with pytest.raises(CalibrationRefused, match="--mass"):
        calibrate(log)


def test_cli_csv_npz_plot_and_config(tmp_path, hover_log, capsys):
    npz, csv = tmp_path / "hover.npz", tmp_path / "hover.csv"
    write_npz(hover_log, npz)
    write_csv(hover_log, csv)
    cfg = tmp_path / "agent1.yaml"
    original = "# agent 1 of the FPR\nid: 1  # index\nbattery:\n  a_f: 7.0  # old value\n  b_f: -50.0\ncamera: {fx: 500.0}\n"
    cfg.write_text(original)
    png = tmp_path / "cal.png"
    # dry run: prints the diff, leaves the file alone
    assert main([str(npz), "--config", str(cfg), "--dry-run", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "dry run" in out and "+  a_f: " in out and "-  a_f: 7.0" in out
    assert cfg.read_text() == original
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # real run on the CSV export
    assert main([str(csv), "--config", str(cfg)]) == 0
    text = cfg.read_text()
    data = yaml.safe_load(text)
    assert data["battery"]["a_f"] == pytest.approx(TRUTH.a_f, rel=0.03)
    assert data["battery"]["b_f"] == pytest.approx(TRUTH.b_f, rel=0.03)
    assert data["id"] == 1 and data["camera"] == {"fx": 500.0}
    assert "# agent 1 of the FPR" in text and "# old value" in text and "fpr-calibrate-thrust:" in text


def test_real_px4_log_is_read_in_thesis_frames(px4_log):
    log = read_log(px4_log)
    assert log.duration == pytest.approx(30.9, abs=0.5)
    # on the ground before take-off: specific force +g along body z (z-up), u_f ~ 0
    assert np.median(log.acc_z[log.t < 10]) == pytest.approx(9.81, abs=0.1)
    assert np.max(log.u_f[log.t < 10]) < 0.05
    # the take-off goes up (ENU z) to about 2.2 m; hover thrust near MPC_THR_HOVER 0.5
    assert log.z.max() == pytest.approx(2.2, abs=0.2)
    assert 0.4 < np.median(log.u_f[(log.t > 21) & (log.t < 23)]) < 0.6
    assert np.allclose(np.linalg.norm(log.quat, axis=1), 1.0)
    assert np.all(log.rotation_33() > 0.9)
    assert log.voltage[0] == pytest.approx(16.2, abs=0.01) and log.voltage.min() < 15.85


def test_real_px4_log_is_refused_with_the_reason(px4_log, capsys):
    """The sample is a 31 s SITL flight: ~0.7 s of steady hold, far too little hover."""
    assert main([str(px4_log), "--mass", "1.5"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no usable hover" in err and "longest steady hover 0.7 s" in err


def test_real_px4_log_has_no_battery_effect(px4_log):
    """Relaxing every hover test shows why no calibration can come out of it: PX4's
    simulated battery (SIM_BAT_DRAIN) only drains a number, the simulated motors
    do not depend on it, so f_max is flat and the slope is not significant."""
    from tools.battery_calibration.hover import HoverCriteria
    o = CalibrationOptions(K_I=2.0, min_hover_s=1.0, min_voltage_span=0.0, settle_s=0.5, bin_s=0.5,
                           hover=HoverCriteria(v_z_max=1.2, v_xy_max=3.0, du_max=1.0))
    with pytest.raises(CalibrationRefused, match="no significant voltage dependence"):
        calibrate(read_log(px4_log), 1.5, o)
    res = calibrate(read_log(px4_log), 1.5, CalibrationOptions(
        K_I=2.0, min_hover_s=1.0, min_voltage_span=0.0, settle_s=0.5, bin_s=0.5,
        require_significant=False, hover=o.hover))
    assert res.fit.a_ci[0] < 0 < res.fit.a_ci[1]
    # f_max = m g / u_hover ~ 1.5 * 9.81 / 0.49
    assert np.median(res.fits["velocity"].bins_f) == pytest.approx(30.0, rel=0.05)


@pytest.mark.parametrize("content,name,needle", [
    (None, "missing.ulg", "no such file"),
    (b"", "empty.ulg", "file is empty"),
    (b"this is not a log at all" * 10, "garbage.ulg", "not a ULog"),
    (b"\x89MCAP0\r\n" + b"\0" * 64, "rec.mcap", "no intact MCAP record"),
    (b"PK\x03\x04garbage", "bad.npz", "not a readable NPZ"),
    (b"t,u_f\n0,0.5\n1,0.5\n", "short.csv", "missing signal(s) acc_z, qw"),
    (b"t,u_f,acc_z\n0,x,9\n", "bad.csv", "non-numeric"),
    (b"\x00\x01binary", "data.bin", "unknown log format"),
])
def test_bad_files_give_one_line_errors(tmp_path, capsys, content, name, needle):
    p = tmp_path / name
    if content is not None:
        p.write_bytes(content)
    assert main([str(p), "--mass", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and str(p) in err


def test_truncated_ulog_gives_one_line_error(tmp_path, px4_log, capsys):
    p = tmp_path / "cut.ulg"
    p.write_bytes(px4_log.read_bytes()[:60_000])
    assert main([str(p), "--mass", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(p) in err


def test_cli_help_runs_as_a_program():
    r = subprocess.run([sys.executable, "-m", "tools.battery_calibration.cli", "--help"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "C.2" in r.stdout


def test_pd_hover_controller_equilibrium_and_tilt_limit():
    m, f_nom = 1.0, 38.0
    sp = pd_hover_setpoint(np.array([0, 0, 1.5]), np.zeros(3), np.array([0, 0, 1.5]), 0.3, m, f_nom)
    assert sp.u_f == pytest.approx(m * 9.81 / f_nom)
    assert sp.quat[0] == pytest.approx(np.cos(0.15)) and sp.quat[3] == pytest.approx(np.sin(0.15))
    far = pd_hover_setpoint(np.array([-50.0, 0, 1.5]), np.zeros(3), np.array([0, 0, 1.5]), 0.0, m, f_nom,
                            PDGains(tilt_max_deg=20.0))
    w, x, y, z = far.quat
    tilt = np.degrees(np.arccos(1 - 2 * (x * x + y * y)))
    assert tilt == pytest.approx(20.0, abs=1e-6)
    # below the reference: more thrust (P), sinking: more thrust (D), no integral memory
    low = pd_hover_setpoint(np.array([0, 0, 1.0]), np.array([0, 0, -0.2]), np.array([0, 0, 1.5]), 0.0, m, f_nom)
    assert low.u_f > sp.u_f


def test_px4_attitude_conversion():
    # PX4 identity: FRD body aligned with NED (nose north) -> FLU nose along ENU +y (yaw 90 deg)
    q = ned_frd_to_enu_flu_quat(np.array([1.0, 0, 0, 0]))
    assert np.allclose(np.abs(q), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)])
    # PX4 yaw 90 deg (nose east) -> ENU yaw 0 (nose along +x)
    qe = ned_frd_to_enu_flu_quat(np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]))
    assert np.allclose(np.abs(qe), [1, 0, 0, 0], atol=1e-12)
    # PX4 roll +10 deg (right wing down) -> FLU: left-hand y axis goes up -> roll +10 about x too
    a = np.radians(10)
    qr = ned_frd_to_enu_flu_quat(np.array([np.cos(np.pi / 4 + 0), 0, 0, np.sin(np.pi / 4)]))
    assert qr.shape == (4,)
    qroll = ned_frd_to_enu_flu_quat(np.array([np.cos(a / 2), np.sin(a / 2), 0, 0]))
    w, x, y, z = qroll
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    # FRD nose north, rolled right: body FLU x = ENU +y (north), body z tilts toward east (+x ENU)
    assert np.allclose(R[:, 0], [0, 1, 0], atol=1e-12)
    assert R[0, 2] == pytest.approx(np.sin(a)) and R[2, 2] == pytest.approx(np.cos(a))


def test_confidence_intervals_cover_the_truth_most_of_the_time():
    """95 % intervals (AR(1)-corrected) on independent flights: most contain a_f."""
    truth = SyntheticTruth(v_end=11.95)
    hits = 0
    for seed in range(20, 26):
        res = calibrate(simulate_hover_flight(truth, hover_s=40.0, seed=seed))
        hits += res.fit.a_ci[0] < truth.a_f < res.fit.a_ci[1]
        assert res.fit.n_eff < res.fit.n   # the bins are correlated, and that is accounted for
    assert hits >= 4


def test_cli_updates_the_controllers_gains_list(tmp_path, hover_log, capsys):
    """config/gains.yaml's setpoints.battery[i] (onboard.control.config) gets agent i's values."""
    from pathlib import Path

    from onboard.configfile import convert
    from onboard.control.config import SetpointConfig

    src = Path(__file__).resolve().parents[2] / "config" / "gains.yaml"
    gains = tmp_path / "gains.yaml"
    gains.write_text(src.read_text())
    npz = tmp_path / "h.npz"
    write_npz(hover_log, npz)
    assert main([str(npz), "--gains", str(gains), "--agent", "1", "--dry-run"]) == 0
    assert gains.read_text() == src.read_text()
    assert main([str(npz), "--gains", str(gains), "--agent", "1"]) == 0
    new = yaml.safe_load(gains.read_text())
    old = yaml.safe_load(src.read_text())
    bat = new["setpoints"]["battery"]
    assert bat[0] == old["setpoints"]["battery"][0] and bat[2] == old["setpoints"]["battery"][2]
    assert bat[1]["a_f"] == pytest.approx(TRUTH.a_f, rel=0.03)
    assert {k: v for k, v in new.items() if k != "setpoints"} == {k: v for k, v in old.items() if k != "setpoints"}
    # the controller's own config type still loads it
    sp = convert(new["setpoints"], SetpointConfig, str(gains))
    assert sp.battery[1].a_f == bat[1]["a_f"] and sp.battery[1].b_f == bat[1]["b_f"]
    cfg_text = gains.read_text()
    assert cfg_text.count("#") == src.read_text().count("#")   # comments kept
    assert main([str(npz), "--gains", str(gains)]) == 2
    assert "--agent" in capsys.readouterr().err


def test_ulog_cut_before_the_flight(tmp_path, px4_log, capsys):
    p = tmp_path / "early.ulg"
    p.write_bytes(px4_log.read_bytes()[:600_000])    # ends ~10 s in, still on the ground
    assert main([str(p), "--mass", "1"]) == 2
    assert "the vehicle never flew" in capsys.readouterr().err
