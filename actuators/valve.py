"""Constant-pressure supply and throttling valve (orifice equation, documented defaults)."""
from __future__ import annotations

from dataclasses import dataclass

from . import kernels as K
from .params import param
from .units import psi_to_Pa


@dataclass(frozen=True)
class SupplyParams:
    """An ideal constant-pressure supply and a tank at atmospheric (0 gauge)."""

    supply_Pa: float = param(psi_to_Pa(100.0), "Pa", 0.0, None, "supply pressure, gauge", lo_open=True)
    tank_Pa: float = param(0.0, "Pa", 0.0, None, "tank (return) pressure, gauge")


@dataclass(frozen=True)
class ValveParams:
    """Proportional valve: Q = Cd A sqrt(2 dp / rho).

    Defaults: Cd = 0.61 (sharp-edged orifice, turbulent), rho = 870 kg/m^3 (mineral
    hydraulic oil ISO VG 32 at 40 C), a 20 mm^2 maximum opening (a small proportional
    valve, ~ 20 L/min at 7 bar drop) and a 10 ms first-order pressure response (the valve
    spool plus the line), which the robot's pressure state uses.
    """

    cd: float = param(0.61, "1", 0.0, 1.0, "discharge coefficient", lo_open=True)
    rho_kg_m3: float = param(870.0, "kg/m^3", 1.0, 2000.0, "fluid density")
    area_max_m2: float = param(20e-6, "m^2", 0.0, None, "fully open orifice area", lo_open=True)
    tau_s: float = param(0.010, "s", 0.0, 1.0, "pressure response time constant", lo_open=True)

    def flow(self, dp_Pa, area_m2):
        return K.orifice_flow(dp_Pa, self.cd, area_m2, self.rho_kg_m3)

    def opening_for(self, q_m3_s, dp_Pa):
        """Orifice area (m^2) that passes q at drop dp; > area_max_m2 means the valve saturates."""
        return K.orifice_area(q_m3_s, dp_Pa, self.cd, self.rho_kg_m3)
