"""fpr-wrench plots: negative margins drawn at their value, map cells on their grid edges, labels."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from onboard.wrench import LegSweep, OrientationMap, leg_sweep
from tools.wrench.output import render
from tools.wrench.plots import (
    MARGIN_LABELS,
    cell_edges,
    map_figure,
    plot_map,
    plot_sweep,
    sweep_figure,
)


def _sweep() -> LegSweep:
    th = np.array([20.0, 30.0, 40.0, 50.0])
    return LegSweep(th, np.array([-2.8, 1.0, 2.0, -np.inf]), np.array([-1.0, 3.0, 4.0, -np.inf]),
                    np.array([-0.5, 0.2, 0.4, -np.inf]), np.array([False, True, True, False]))


def test_sweep_draws_negative_margins_at_their_value(tmp_path):
    fig = sweep_figure([_sweep()], ["level"], "t")
    y = fig.axes[0].lines[0].get_ydata()
    assert y[0] == -2.8 and np.isnan(y[3])     # −2.8 as the table says; an empty set is a gap
    assert fig.axes[0].get_ylim()[0] <= -2.8
    assert fig.axes[0].get_ylabel() == MARGIN_LABELS["zeta"] and "r_p" in MARGIN_LABELS["zeta"]
    plt.close(fig)
    plot_sweep(tmp_path / "s.png", [_sweep()], ["level"], "t")
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


def test_cell_edges():
    assert np.allclose(cell_edges(np.array([-10.0, 0.0, 10.0])), [-15, -5, 5, 15])
    assert np.allclose(cell_edges(np.array([0.0, 1.0, 3.0])), [-0.5, 0.5, 2.0, 4.0])


def test_map_cells_centred_on_the_grid_and_diverging_margin(tmp_path):
    roll, pitch = np.array([-10.0, 0.0, 10.0]), np.array([-20.0, 0.0, 20.0])
    marg = np.array([[-np.inf, 1.0, 2.0], [0.5, 3.0, 1.5], [1.0, 2.0, -np.inf]])
    th = np.where(np.isfinite(marg), 45.0, np.nan)
    om = OrientationMap(roll, pitch, {"zeta_f": th, "zeta_tau": th}, {"zeta_f": marg, "zeta_tau": marg / 2},
                        th, th)
    fig = map_figure(om, "t")
    mesh = fig.axes[0].collections[0]
    xy = mesh.get_coordinates()          # (rows+1, cols+1, 2) cell corners
    assert np.allclose(xy[0, :, 0], [-30, -10, 10, 30]) and np.allclose(xy[:, 0, 1], [-15, -5, 5, 15])
    m = fig.axes[2].collections[0]       # margin of zeta_f (row 1, col 0)
    assert m.norm.vcenter == 0.0 and m.get_cmap().name.startswith("RdBu")
    assert m.get_array().mask[0, 0] and m.get_array()[1, 1] == 3.0   # infeasible cell masked (grey)
    plt.close(fig)
    plot_map(tmp_path / "m.png", om, "t")
    assert (tmp_path / "m.png").read_bytes()[:4] == b"\x89PNG"


def test_real_sweep_with_an_infeasible_angle_is_drawn_negative(thesis_params):
    sw = leg_sweep(thesis_params, (1.0, 0.0, 0.0, 0.0), 5.0)
    neg = np.isfinite(sw.zeta) & (sw.zeta < 0)
    assert neg.any()
    fig = sweep_figure([sw], ["level"], "t")
    y = np.asarray(fig.axes[0].lines[0].get_ydata(), dtype=float)
    assert np.nanmin(y) == np.min(sw.zeta[neg]) < 0
    plt.close(fig)


def test_table_heading_names_the_margin():
    out = render([{"theta_deg": 45.0, "zeta_n": -2.8, "zeta_f_n": 1.0, "zeta_tau_nm": 0.5, "feasible": False}], "table")
    assert "ζ [N] (moments / r_p)" in out and "zeta_n" not in out and "-2.8" in out
    assert "zeta_n" in render([{"zeta_n": 1.0}], "csv")
