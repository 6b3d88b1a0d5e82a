"""Writing a_f, b_f into YAML configs keeps everything else (comments included)."""

from __future__ import annotations

import pytest
import yaml
from hypothesis import given, settings, strategies as st

from tools.battery_calibration.config_writer import (
    ConfigWriteError, update_battery_text, update_gains_text, write_battery,
)

keys = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=8).filter(lambda k: k != "battery")
scalars = st.one_of(st.integers(-1000, 1000), st.floats(-1e3, 1e3, allow_nan=False), st.booleans(),
                    st.text(alphabet="abcxyz ", max_size=6))
docs = st.dictionaries(keys, st.one_of(scalars, st.dictionaries(keys, scalars, max_size=3),
                                       st.lists(scalars, max_size=3)), max_size=5)


def _flow(v) -> str:
    out = yaml.safe_dump(v, default_flow_style=True, width=10**6).strip()
    return out.removesuffix("...").strip()


@settings(max_examples=40, deadline=None)
@given(doc=docs, battery=st.one_of(st.none(), st.dictionaries(st.sampled_from(["a_f", "b_f", "v_min"]),
                                                               st.floats(-100, 100, allow_nan=False))),
       flow=st.booleans(), a=st.floats(0.1, 20, allow_nan=False), b=st.floats(-100, 0, allow_nan=False))
def test_only_a_f_and_b_f_change(doc, battery, flow, a, b):
    d = dict(doc)
    if battery is not None:
        d["battery"] = battery
    # top level in block style (as config files are); nested values flow or block
    if flow:
        body = "".join(f"{_flow(k)}: {_flow(v)}\n" for k, v in d.items())
    else:
        body = yaml.safe_dump(d, default_flow_style=False, sort_keys=False)
    text = "# header comment\n" + body
    new = update_battery_text(text, a, b, "note")
    got = yaml.safe_load(new)
    assert got["battery"]["a_f"] == round(a, 4) and got["battery"]["b_f"] == round(b, 4)
    assert {k: v for k, v in got.items() if k != "battery"} == doc
    assert new.startswith("# header comment\n")
    # idempotent apart from the note
    assert yaml.safe_load(update_battery_text(new, a, b, "note")) == got


def test_refusals_are_one_line(tmp_path):
    with pytest.raises(ConfigWriteError, match="not valid YAML"):
        update_battery_text("a: [1,\n", 1, 2)
    with pytest.raises(ConfigWriteError, match="not a mapping"):
        update_battery_text("battery: 3\n", 1, 2)
    with pytest.raises(ConfigWriteError, match="flow mapping"):
        update_battery_text("{id: 1}\n", 1, 2)
    assert yaml.safe_load(update_battery_text("# c\n{}\n", 1, 2)) == {"battery": {"a_f": 1, "b_f": 2}}
    with pytest.raises(ConfigWriteError, match="top level is not a mapping"):
        update_battery_text("- 1\n- 2\n", 1, 2)
    with pytest.raises(ConfigWriteError, match="agent config not found"):
        write_battery(tmp_path / "nope.yaml", 1, 2)
    with pytest.raises(ConfigWriteError, match="has 1 entries"):
        update_gains_text("setpoints:\n  battery:\n    - {a_f: 1, b_f: 2}\n", 3, 1, 2)
    with pytest.raises(ConfigWriteError, match="no 'setpoints.battery' list"):
        update_gains_text("x: 1\n", 0, 1, 2)


def test_dry_run_writes_nothing(tmp_path):
    p = tmp_path / "a.yaml"
    p.write_text("id: 3\n")
    d = write_battery(p, 8.0, -61.0, dry_run=True)
    assert "+battery:" in d and p.read_text() == "id: 3\n"
    write_battery(p, 8.0, -61.0)
    assert yaml.safe_load(p.read_text()) == {"id": 3, "battery": {"a_f": 8.0, "b_f": -61.0}}
