"""Supply, return line, proportional valve and line: the circuit every scheme shares.

Each is a parameter record (declared once with `param`, SI); the compiled component
steps (bundle.step_bundle, cylinder.step_cylinder) take their values.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import kernels as K
from .params import param
from .units import psi_to_Pa


@dataclass(frozen=True)
class SupplyParams:
    """A constant-pressure source and a return line (tank) at gauge pressure tank_Pa.

    tank_Pa > 0 is a charged return: a charge (boost) pump and a back-pressure valve hold
    the return line at p_t, as open-circuit mobile hydraulics do to keep actuators filled.
    Idle fibers then stay taut and exchange oil with it (see bundle.py), and a cylinder's
    anti-cavitation refill comes from it. Default 15 psi (1.03 bar). Every flow drawn from
    the return is paid to the charge pump at p_t, every flow into it is lost across the
    back-pressure valve at p_t; 0 is a vented tank (idle fibers go slack). droop_Pa_s_m3 lets the source lose pressure with the flow it gave
    on the previous step (a pump and line that cannot hold pressure: 0 is ideal).
    """

    supply_Pa: float = param(psi_to_Pa(100.0), "Pa", 0.0, None, "supply pressure, gauge", lo_open=True)
    tank_Pa: float = param(psi_to_Pa(15.0), "Pa", 0.0, psi_to_Pa(100.0), "tank (return) pressure, gauge")
    droop_Pa_s_m3: float = param(0.0, "Pa s/m^3", 0.0, 1e12, "supply pressure lost per m^3/s of flow")


@dataclass(frozen=True)
class ValveParams:
    """Proportional valve: Q = Cd A sqrt(2 dp / rho).

    Defaults: Cd = 0.61 (sharp-edged orifice, turbulent), rho = 870 kg/m^3 (mineral
    hydraulic oil ISO VG 32 at 40 C), a 20 mm^2 maximum opening (a small proportional
    valve, ~ 20 L/min at 7 bar drop) and a 10 ms first-order pressure response (the valve
    spool plus the line), which the pressure state of the robot and the rig uses.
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


@dataclass(frozen=True)
class LineParams:
    """The oil between valve and actuator: its stiffness and the line's compliance.

    bulk_modulus_Pa: effective bulk modulus of the oil in the fibers, 1.5 GPa (mineral oil
    with no free air; the same default as fluid.HydraulicFluid). A newly recruited fiber
    pays the compression of its oil, and pressure changes of the active fibers draw
    V dp / beta. math.inf means incompressible. compliance_m3_Pa: a hose that swells with pressure
    (C dp/dt more flow), 0 for rigid lines.
    """

    bulk_modulus_Pa: float = param(1.5e9, "Pa", 0.0, None, "oil bulk modulus (inf: incompressible)",
                                   lo_open=True)
    compliance_m3_Pa: float = param(0.0, "m^3/Pa", 0.0, 1e-9, "line compliance per muscle")
