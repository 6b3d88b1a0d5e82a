"""config/gains.yaml: thesis tables, and one-line errors on bad values."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from onboard.configfile import ConfigError
from onboard.control import Law, ObserverKind, load_gains
from onboard.control.config import TABLE_C1

from tests.control.conftest import GAINS_YAML


def test_default_gains_are_the_thesis_tables(gains) -> None:
    assert gains.law is Law.PID
    # Table 4.1, decentralized columns ("*" -> 0).
    assert (gains.pid.orientation_xy.kp, gains.pid.orientation_xy.kd, gains.pid.orientation_xy.ki) == (9, 6, 1)
    assert (gains.pid.legs.kp, gains.pid.legs.kd, gains.pid.legs.ki) == (9, 6, 0.5)
    assert (gains.pid.position_xy.kd, gains.pid.position_z.kd, gains.pid.orientation_z.kd) == (9, 8, 6)
    # Table 4.5.
    imp = gains.impedance
    assert (imp.position_xy.mass, imp.position_xy.damping, imp.position_xy.stiffness) == (5, 10, 0)
    assert (imp.orientation_xy.mass, imp.orientation_xy.damping, imp.orientation_xy.stiffness) == (8, 25, 25)
    assert (imp.legs.mass, imp.legs.damping, imp.legs.stiffness) == (5, 20, 15)
    # Table 3.1 observers.
    ob = gains.observer
    assert ob.kind is ObserverKind.FIRST_ORDER
    assert (ob.k_o.position, ob.k_o.orientation, ob.k_o.legs) == (2, 1, 1)
    assert (ob.k_o1.position, ob.k_o2.position, ob.k_os.position, ob.k_ot.position) == (4, 1, 4, 3.2)
    # Table C.1.
    assert [(b.a_f, b.b_f) for b in gains.setpoints.battery] == [(b.a_f, b.b_f) for b in TABLE_C1]


def _write(tmp_path: Path, edit) -> Path:
    raw = yaml.safe_load(GAINS_YAML.read_text())
    edit(raw)
    out = tmp_path / "gains.yaml"
    out.write_text(yaml.safe_dump(raw))
    return out


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda r: r["pid"]["legs"].__setitem__("ki", -1.0), "pid.legs.ki"),
        (lambda r: r["impedance"]["legs"].__setitem__("mass", 0.0), "impedance.legs.mass"),
        (lambda r: r["observer"].__setitem__("kind", "kalman"), "observer.kind"),
        (lambda r: r["reference"].__setitem__("theta_max_deg", 95.0), "reference.theta_max_deg"),
        (lambda r: r["reference"].__setitem__("theta_min_deg", 85.0), "reference.theta_max_deg"),
        (lambda r: r["pid"]["legs"].__setitem__("kq", 1.0), "pid.legs.kq"),
        (lambda r: r.__setitem__("law", "lqr"), "law"),
        (lambda r: r["observer"]["k_o"].__setitem__("legs", float("nan")), "observer.k_o.legs"),
        (lambda r: r["pid"].pop("legs"), "pid.legs"),
    ],
)
def test_bad_gains_name_the_field(tmp_path: Path, edit, field: str) -> None:
    path = _write(tmp_path, edit)
    with pytest.raises(ConfigError) as exc:
        load_gains(path)
    msg = str(exc.value)
    assert f"field '{field}'" in msg and str(path) in msg and "\n" not in msg


def test_gains_yaml_spells_out_every_field() -> None:
    """The shipped file documents the whole schema: no parameter hides in a default."""
    import msgspec

    from onboard.control import ControlGains

    raw = yaml.safe_load(GAINS_YAML.read_text())

    def walk(typ, node, where):
        for f in msgspec.structs.fields(typ):
            assert isinstance(node, dict) and f.name in node, f"{where}{f.name} missing from gains.yaml"
            sub = f.type
            if isinstance(sub, type) and issubclass(sub, msgspec.Struct):
                walk(sub, node[f.name], f"{where}{f.name}.")

    walk(ControlGains, raw, "")
