"""config/sitl.yaml: loads, documents every field, and bad values get one-line errors."""

from __future__ import annotations

import msgspec
import pytest
import yaml

from onboard.configfile import ConfigError
from sitl.config import SitlConfig, load_sitl_config
from tests.sitl.conftest import SITL_YAML


def _fields(typ: type, prefix: str = "") -> set[str]:
    out = set()
    for f in msgspec.structs.fields(typ):
        t = f.type
        if isinstance(t, type) and issubclass(t, msgspec.Struct):
            out |= _fields(t, f"{prefix}{f.name}.")
        else:
            out.add(f"{prefix}{f.name}")
    return out


def _keys(d: dict, prefix: str = "") -> set[str]:
    out = set()
    for k, v in d.items():
        if isinstance(v, dict):
            out |= _keys(v, f"{prefix}{k}.")
        else:
            out.add(f"{prefix}{k}")
    return out


def test_file_loads_and_matches_the_defaults() -> None:
    assert load_sitl_config(SITL_YAML) == SitlConfig()


def test_every_top_level_section_is_in_the_file() -> None:
    raw = yaml.safe_load(SITL_YAML.read_text())
    documented = _keys(raw)
    for sect in ("physics", "rotors", "battery", "noise", "mavlink", "cameras", "world.wind", "autopilot"):
        missing = {f for f in _fields(SitlConfig) if f.startswith(sect + ".")} - documented
        assert not missing, f"config/sitl.yaml does not show {sorted(missing)}"


@pytest.mark.parametrize(
    "patch, fragment",
    [
        ({"physics": {"timestep": -1}}, "physics.timestep"),
        ({"battery": {"a_f": [8.0], "b_f": [1.0, 2.0]}}, "battery.b_f"),
        ({"battery": {"initial_charge": 2}}, "battery.initial_charge"),
        ({"autopilot": {"rate_hz": 300}}, "autopilot.rate_hz"),
        ({"mavlink": {"local_port_base": 70000}}, "mavlink.local_port_base"),
        ({"rotors": {"time_constant": 0}}, "rotors.time_constant"),
        ({"noise": {"gyro_rad_s": float("nan")}}, "noise.gyro_rad_s"),
        ({"physics": {"bogus": 1}}, "physics.bogus"),
    ],
)
def test_bad_values_name_file_and_field(tmp_path, patch, fragment) -> None:
    p = tmp_path / "sitl.yaml"
    p.write_text(yaml.safe_dump(patch))
    with pytest.raises(ConfigError) as e:
        load_sitl_config(p)
    msg = str(e.value)
    assert "sitl.yaml" in msg and fragment in msg and "\n" not in msg
