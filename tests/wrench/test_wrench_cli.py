"""``fpr-wrench`` end to end: formats, plots, bad input, both robot configs."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from tools.wrench.cli import main

from .conftest import PAPER, THESIS


def run(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("cfg", [THESIS, PAPER])
def test_margin_json_both_configs(capsys, cfg: Path) -> None:
    rc, out, _ = run(capsys, "margin", "--config", str(cfg), "--legs", "45", "--rpy", "10", "25", "0", "--format", "json")
    assert rc == 0
    row = json.loads(out)[0]
    assert row["feasible"] is True and 5.0 < row["zeta_f_n"] < 9.0 and row["zeta_tau_nm"] > 4.0


def test_ats_table(capsys) -> None:
    rc, out, _ = run(capsys, "ats")
    assert rc == 0 and "90.45" in out and "96.51" in out


def test_sweep_csv_and_plot(capsys, tmp_path: Path) -> None:
    png = tmp_path / "sweep.png"
    rc, out, _ = run(capsys, "sweep", "--step", "5", "--format", "csv", "--plot", str(png), "--model", "paper-literal")
    assert rc == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert [float(r["theta_deg"]) for r in rows] == [5.0 * k for k in range(1, 18)]
    assert rows[0]["feasible"] == "False" and rows[8]["feasible"] == "True"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_map_writes_csv_and_png(capsys, tmp_path: Path) -> None:
    out_csv, png = tmp_path / "map.csv", tmp_path / "map.png"
    rc, _, _ = run(capsys, "map", "--max", "20", "--step", "10", "--leg-step", "10", "--workers", "2",
                   "--format", "csv", "--output", str(out_csv), "--plot", str(png), "--no-progress")
    assert rc == 0
    rows = list(csv.DictReader(out_csv.open()))
    assert len(rows) == 9 and {r["roll_deg"] for r in rows} == {"0.0", "10.0", "20.0"}
    flat = rows[0]
    assert float(flat["max_zeta_f"]) > float(rows[-1]["max_zeta_f"]) > 0
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("static", [False, True])
def test_sets_plot(capsys, tmp_path: Path, static: bool) -> None:
    png = tmp_path / "sets.png"
    args = ["sets", "--legs", "25", "65", "--plot", str(png), "--format", "json"]
    rc, out, _ = run(capsys, *(args + (["--static"] if static else [])))
    assert rc == 0 and png.exists()
    assert all(r["force_vertices"] > 10 for r in json.loads(out))


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["margin", "--legs", "90"], "singular"),
        (["margin", "--legs", "30", "40"], "1 or n = 3"),
        (["margin", "--config", "missing.yaml"], "missing.yaml"),
        (["sweep", "--step", "0"], "step"),
        (["map", "--step", "-1"], "step"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, args, msg) -> None:
    rc, _, err = run(capsys, *args)
    assert rc == 2 and msg in err and err.count("\n") == 1


def test_check_against_thesis(capsys) -> None:
    rc, out, _ = run(capsys, "check", "--format", "json")
    assert rc == 0
    rows = {r["item"]: r for r in json.loads(out)}
    assert abs(rows["Table 5.1 ATS 17 coverage [%]"]["diff_pct"]) < 1
    assert rows["Fig. 5.1x flat moment optimum [deg]"]["ours"] == 48.0
    rc, out, _ = run(capsys, "check")
    assert "optimum [deg]" in out  # units survive the table renderer


def test_check_at_the_case_angles_in_radians(capsys) -> None:
    rc, out, _ = run(capsys, "check", "--case-angles", "rad", "--format", "json")
    assert rc == 0
    rows = [r for r in json.loads(out) if r["item"].startswith("Table 5.4")]
    assert len(rows) == 12 and all("rad)" in r["item"] for r in rows)
    assert max(abs(r["diff_pct"]) for r in rows) <= 3.0  # thesis Table 5.4 reproduced


def test_map_on_dask_equals_in_process(capsys, tmp_path: Path) -> None:
    """--workers 2 runs the map on a Dask LocalCluster (tools/wrench/jobs.py): same rows as in process."""
    args = ["map", "--max", "10", "--step", "10", "--leg-step", "10", "--format", "csv", "--no-progress"]
    rc1, one, _ = run(capsys, *args, "--workers", "1")
    rc2, two, _ = run(capsys, *args, "--workers", "2")
    assert rc1 == rc2 == 0
    assert one == two and len(one.splitlines()) == 1 + 4


def test_design_sweep(capsys) -> None:
    """fpr-wrench design: one row per (l, r, n, f_max, gamma); a wider tilt limit gives more
    margin (here the tilt cone binds, not f_max: 20 and 25 N give the same ζ), the same on
    Dask (2 workers) as in process."""
    args = ["design", "--gamma", "25", "35", "--f-max", "20", "25", "--n", "3", "--max", "10", "--step", "10",
            "--leg-step", "5", "--threshold", "1.0", "--format", "csv", "--no-progress"]
    rc, out, _ = run(capsys, *args, "--workers", "1")
    assert rc == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert [(float(r["f_max_n"]), float(r["gamma_deg"])) for r in rows] == [(20, 25), (20, 35), (25, 25), (25, 35)]
    z = [float(r["zeta_opt_mean_n"]) for r in rows]
    assert z[1] > z[0] > 0 and z[3] > z[2] > 0
    assert all(0.0 <= float(r["admissible_fraction"]) <= 1.0 for r in rows)
    rc2, out2, _ = run(capsys, *args, "--workers", "2")
    assert rc2 == 0 and out2 == out


def test_design_refuses_a_bad_design(capsys) -> None:
    rc, _, err = run(capsys, "design", "--n", "2", "--workers", "1", "--no-progress")
    assert rc == 2 and "n" in err and err.count("\n") == 1
