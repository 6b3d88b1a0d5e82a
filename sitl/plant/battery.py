"""Battery of one quadrotor: voltage sag with charge and load, and the true
maximum thrust f_max = a_f V + b_f of thesis Appendix C (C.2)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.config import BatteryConfig


@dataclass
class Battery:
    """Open-circuit voltage linear in the state of charge; terminal voltage
    ``V = V_oc(soc) − R I``; current ``I = P / V`` from the rotor power."""

    cfg: BatteryConfig
    a_f: float
    b_f: float
    soc: float = 1.0
    voltage_v: float = 0.0
    current_a: float = 0.0

    def __post_init__(self) -> None:
        self.soc = self.cfg.initial_charge
        self.voltage_v = self.open_circuit_v()

    def open_circuit_v(self) -> float:
        c = self.cfg
        return c.cells * (c.cell_empty_v + (c.cell_full_v - c.cell_empty_v) * self.soc)

    def f_max(self) -> float:
        """True maximum collective thrust at the present voltage [N] (C.2)."""
        return max(0.0, self.a_f * self.voltage_v + self.b_f)

    def update(self, dt: float, rotor_thrusts_n: list[float] | tuple[float, ...]) -> None:
        """Draw the rotor power for ``dt`` seconds."""
        c = self.cfg
        p = c.power_coefficient * sum(math.pow(max(f, 0.0), 1.5) for f in rotor_thrusts_n)
        v_oc = self.open_circuit_v()
        # V = V_oc − R P / V  →  V² − V_oc V + R P = 0 (larger root)
        disc = v_oc * v_oc - 4.0 * c.internal_resistance_ohm * p
        v = 0.5 * (v_oc + math.sqrt(disc)) if disc > 0 else 0.5 * v_oc
        self.voltage_v = v
        self.current_a = p / v if v > 0 else 0.0
        self.soc = max(0.0, self.soc - self.current_a * dt / (c.capacity_mah * 3.6))
