"""Estimation config Structs: defaults (thesis), YAML loading, one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from onboard.configfile import ConfigError, load
from onboard.estimation.config import CameraConfig, EkfConfig, EstimationConfig, MarkerConfig

ROOT = Path(__file__).resolve().parents[2]


def test_defaults_are_thesis_values() -> None:
    c = EstimationConfig()
    assert c.marker.dictionary == "DICT_ARUCO_MIP_36h12" and c.marker.id == 0 and c.marker.size_m == 0.109
    assert c.camera.shape == (480, 640) and c.camera.K[0, 0] == 530.0
    assert c.ekf.stale_after_s == 0.5 and c.ekf.gate_pos_m == 0.10 and c.ekf.gate_rot_deg == 10.0
    assert c.camera.body_T_camera.translation_cm == (8.45, -9.35, 0.79)


def test_example_camera_file_loads() -> None:
    cam = load(ROOT / "config" / "agents" / "camera-example.yaml", CameraConfig)
    assert cam.source == "picamera2" and cam.width_px == 640
    assert np.allclose(cam.body_T_camera.matrix()[:3, 3], [0.0845, -0.0935, 0.0079])


@pytest.mark.parametrize(
    "text,typ,needle",
    [
        ("source: webcam\n", CameraConfig, "field 'source' = 'webcam'"),
        ("fx_px: -3\n", CameraConfig, "field 'fx_px' = -3"),
        ("distortion: [0.1, 0.2]\n", CameraConfig, "field 'distortion'"),
        ("cx_px: 900\n", CameraConfig, "field 'cx_px' = 900"),
        ("body_T_camera: {translation_cm: [1, 2]}\n", CameraConfig, "body_T_camera.translation_cm"),
        ("lens: wide\n", CameraConfig, "field 'lens'"),
        ("dictionary: DICT_9X9\n", MarkerConfig, "field 'dictionary' = 'DICT_9X9'"),
        ("size_m: 0\n", MarkerConfig, "field 'size_m' = 0"),
        ("chi2_prob: 1.5\n", EkfConfig, "field 'chi2_prob' = 1.5"),
        ("stale_after_s: .nan\n", EkfConfig, "field 'stale_after_s'"),
    ],
)
def test_bad_values_name_file_and_field(tmp_path: Path, text: str, typ: type, needle: str) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as ei:
        load(p, typ)
    msg = str(ei.value)
    assert "bad.yaml" in msg and needle in msg and "\n" not in msg
