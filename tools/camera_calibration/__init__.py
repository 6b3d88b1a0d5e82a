"""``fpr-calibrate-camera``: ChArUco intrinsics of an agent's camera (issue 20).

:mod:`.charuco` the board and its detection, :mod:`.intrinsics` the pure
calibration (per-view RMS, outlier rejection, coverage), :mod:`.config_edit`
the text-level edit of the agent's ``camera:`` section, :mod:`.live` views from
the agent's camera source, :mod:`.cli` the program.
"""
