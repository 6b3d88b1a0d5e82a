"""The thesis' published flight results, printed beside ours in the report.

Values transcribed from the FPR thesis, chapter 4.4 (experimental validation
on real flights, MOCAP ground truth).  All RMSE in degrees unless stated;
Table 4.8 in percent of successful detections (detection error < 10 cm and
< 10°).  Keys are the robot states of our tables: ``roll`` (ϕ_p), ``pitch``
(ϑ_p), ``theta`` (mean over the legs of the RMSE of θ_l).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["TABLE_4_2", "TABLE_4_3", "TABLE_4_6", "TABLE_4_7", "TABLE_4_8", "TRACKING_TABLES", "ThesisTable"]


@dataclass(frozen=True)
class ThesisTable:
    number: str                                  # "4.2"
    caption: str                                 # short, ours
    columns: tuple[str, ...]                     # the thesis' column headings
    values: dict[str, tuple[float, ...]]         # row key -> one value per column
    unit: str = "deg"

    def label(self, column: str) -> str:
        return f"Table {self.number} {column}"


#: Table 4.2: RMSE, configuring platform orientation and leg angles (Scenario I of 4.4.1)
TABLE_4_2 = ThesisTable(
    "4.2", "RMSE, orientation and leg-angle steps (4.4.1 Scenario I)",
    ("C-controller", "NC-controller", "Centralized"),
    {"roll": (4.1, 5.0, 2.5), "pitch": (2.9, 4.2, 3.3), "theta": (2.8, 3.8, 2.1)})

#: Table 4.3: RMSE during precise positioning by teleoperation (4.4.1 Scenario II); success 5/7, 6/7
TABLE_4_3 = ThesisTable(
    "4.3", "RMSE, precise positioning by teleoperation (4.4.1 Scenario II)",
    ("C-controller", "NC-controller"),
    {"roll": (2.4, 2.1), "pitch": (2.1, 1.8), "theta": (1.8, 1.6)})

#: Table 4.6: RMSE of ArUco detection / EKF output on the relative pose of UAV i (x, y, z in m; angles in deg)
TABLE_4_6 = ThesisTable(
    "4.6", "RMSE of the relative pose p_i, q_i: ArUco detection and EKF",
    ("x [m]", "y [m]", "z [m]", "roll [deg]", "pitch [deg]", "yaw [deg]"),
    {"1 ArUco": (0.036, 0.023, 0.038, 2.078, 2.968, 3.728),
     "1 EKF": (0.017, 0.012, 0.026, 1.272, 1.571, 3.305),
     "2 ArUco": (0.037, 0.041, 0.044, 2.627, 1.822, 1.942),
     "2 EKF": (0.019, 0.026, 0.029, 1.302, 1.407, 1.363),
     "3 ArUco": (0.037, 0.051, 0.040, 3.644, 2.691, 1.678),
     "3 EKF": (0.014, 0.033, 0.023, 3.048, 1.128, 0.891)},
    unit="m / deg")

#: Table 4.7: RMSE of the configuration with onboard vision (4.4.2: I load pick-up, II contact)
TABLE_4_7 = ThesisTable(
    "4.7", "RMSE with onboard vision (4.4.2: I pick-up, II contact)",
    ("Scenario I", "Scenario II"),
    {"roll": (5.4, 4.6), "pitch": (5.9, 5.9), "theta": (5.4, 5.3)})

#: Table 4.8: successful detection rate [%] of UAV 1..3 (our agent i is UAV i+1)
TABLE_4_8 = ThesisTable(
    "4.8", "Successful detections [% of frames]", ("Scenario I", "Scenario II"),
    {"1": (93.1, 95.3), "2": (88.3, 89.4), "3": (88.7, 91.2)}, unit="%")

#: the tables whose rows are roll / pitch / theta RMSE, in the order printed
TRACKING_TABLES = (TABLE_4_2, TABLE_4_3, TABLE_4_7)


def tracking_columns() -> list[tuple[str, str, int]]:
    """(heading, row key table, column index) of every thesis tracking column."""
    return [(f"T{t.number} {c}", t.number, k) for t in TRACKING_TABLES for k, c in enumerate(t.columns)]
