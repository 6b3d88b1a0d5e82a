"""Battery-dependent maximum-thrust calibration (thesis Appendix C).

From a hover flight log, estimate f_max(t) with the observers of eqs. (C.4)
and (C.6) (:mod:`onboard.estimation.max_thrust`), keep only hover segments,
regress against the battery voltage to f_max = a_f V + b_f (eq. C.2) and write
``battery: {a_f, b_f}`` into an agent's config.  CLI: ``fpr-calibrate-thrust``.

The calibration flight itself (one quadrotor, PD hold without integral term,
OFFBOARD over MAVLink): :mod:`.mavlink_vehicle` (robot and SITL),
:mod:`.sitl_flight` (the simulator's single-quadrotor plant in lockstep),
CLI ``fpr-calibrate-thrust fly`` (:mod:`.fly_cli`).
"""

from .calibrate import CalibrationRefused, CalibrationResult, calibrate
from .hoverlog import HoverLog, LogError
from .log_formats import read_log

__all__ = ["CalibrationRefused", "CalibrationResult", "calibrate", "HoverLog", "LogError", "read_log"]
