"""One calibration run: a hover log → the fit → summary, plot and config updates.

The back end of both command lines (``fpr-calibrate-thrust LOG`` in
:mod:`.cli`, ``fpr-calibrate-thrust fly --calibrate`` in :mod:`.fly_cli`),
so neither calls the other's ``main``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

from .calibrate import CalibrationOptions, CalibrationRefused, calibrate
from .config_writer import ConfigWriteError, write_battery, write_gains
from .hoverlog import HoverLog

__all__ = ["Outputs", "run_calibration"]


@dataclass(frozen=True)
class Outputs:
    """Where a calibration's result goes besides stdout."""

    plot: Path | None = None        # estimate / regression / residual figure (PNG)
    config: Path | None = None      # agent config: battery {a_f, b_f}
    gains: Path | None = None       # gains YAML: setpoints.battery[agent]
    agent: int | None = None        # 0-based agent index for ``gains``
    dry_run: bool = False           # print the config changes only

    def __post_init__(self) -> None:
        if self.gains is not None and (self.agent is None or self.agent < 0):
            raise ValueError("--gains needs --agent I (0-based agent index)")


def run_calibration(hl: HoverLog, mass: float | None, options: CalibrationOptions, outputs: Outputs,
                    source_name: str, prog: str = "fpr-calibrate-thrust") -> int:
    """Calibrate ``hl``, print the summary, write the outputs; 0, or 2 with a one-line reason on stderr."""

    def fail(msg: str) -> int:
        print(f"{prog}: {msg}", file=sys.stderr)
        return 2

    try:
        res = calibrate(hl, mass, options)
    except CalibrationRefused as exc:
        damage = [n.removeprefix("note: ") for n in hl.notes if "recording damaged" in n]
        return fail(f"{exc}" + "".join(f"; {d}" for d in damage))
    print(res.summary())
    if outputs.plot:
        try:
            from .plot import plot_calibration
            plot_calibration(res, outputs.plot)
            print(f"plot written to {outputs.plot}")
        except OSError as exc:
            return fail(f"cannot write plot {outputs.plot}: {exc.strerror or exc}")
    note = f"{source_name}, {res.method}, R^2 {res.fit.r2:.4f}, {datetime.now(timezone.utc):%Y-%m-%d}"
    targets: list[tuple[Path, Callable[[], str]]] = []
    if outputs.config:
        targets.append((outputs.config, lambda: write_battery(outputs.config, res.a_f, res.b_f, note,
                                                              dry_run=outputs.dry_run)))
    if outputs.gains:
        targets.append((outputs.gains, lambda: write_gains(outputs.gains, outputs.agent, res.a_f, res.b_f,
                                                           dry_run=outputs.dry_run)))
    for path, write in targets:
        try:
            d = write()
        except ConfigWriteError as exc:
            return fail(str(exc))
        if outputs.dry_run:
            print(f"dry run: would change {path}:\n{d}" if d else f"dry run: {path} already up to date")
        else:
            print(f"updated {path}")
    return 0
