"""Working fluids: what one contraction cycle costs in fluid energy, oil or air.

The cycle (see `energetics.py`): the muscle, full of fluid at atmospheric pressure, is
pressurised while blocked, contracts at constant gauge pressure p while its cavity
grows by dV, and is then vented to atmosphere. Take the energy in as the work that a
reversible source, drawing fluid from the surroundings (atmospheric pressure, ambient
temperature), must do to take the muscle through this cycle. Work from gauge
pressures (the atmosphere pushes on the back of the source's piston as it does on the
muscle) and keep the fluid mass that ends in the muscle as one closed system. Then

    E_fluid = p dV + X(p, V_end)

- p dV is what the fluid does on the moving cavity wall: the ideal muscle work;
- X(p, V) is the work to bring the charge that ends the cycle at (p, V_end) from ambient
  to that state: the compression energy stored in the fluid. Venting throws all of it
  away. V_end is the cavity at the end of the stroke plus the dead (line) volume.

The compression energy X, written once per fluid:
- liquid, bulk modulus beta (p << beta): X = p^2 V / (2 beta);
- ideal gas, isothermal (slow cycle, ambient temperature throughout):
  X = p_abs V ln(p_abs/p_atm) - p V. This is the isothermal compressor work
  p_abs V ln(p_abs/p_atm) less the work p V that the atmosphere gives back. It is also
  the exergy of the vented charge. For small p it tends to p^2 V / (2 p_atm):
  the liquid formula with beta = p_atm;
- ideal gas, adiabatic compressor: the compressor heats the air, which cools back to
  ambient in the lines before it reaches the muscle:
  X = gamma/(gamma-1) p_abs V [(p_abs/p_atm)^((gamma-1)/gamma) - 1] - p V.
  Venting loses the isothermal part of this; the heat of compression is lost in the lines.
- oil with entrained free air (volume fraction x at atmospheric pressure): the oil
  term plus the isothermal gas term of the air that the charge carries.

Not counted: throttling by a fixed-pressure supply as it fills the blocked muscle (the
valve's loss, `kernels.valve_split`), and compressor or pump inefficiency.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from . import kernels as K
from .errors import InputError
from .params import check, param

P_ATM_PA = 101325.0  # standard atmosphere, Pa absolute


@K.jit
def liquid_charge_energy(p, v, beta):
    """Compression energy of a liquid charge of volume v at gauge p: p^2 v / (2 beta), J."""
    return p * p * v / (2.0 * beta)


@K.jit
def gas_charge_energy_isothermal(p, v, p_atm):
    """Isothermal work to make an ideal-gas charge (v at gauge p) from ambient air, J."""
    pa = p + p_atm
    return pa * v * math.log(pa / p_atm) - p * v


@K.jit
def gas_charge_energy_adiabatic(p, v, p_atm, gamma):
    """Adiabatic-compressor work (air aftercooled to ambient) for the same charge, J."""
    pa = p + p_atm
    k = (gamma - 1.0) / gamma
    return pa * v * ((pa / p_atm) ** k - 1.0) / k - p * v


@K.jit
def entrained_air_volume(p, v, x_atm, beta, p_atm):
    """Volume of free air (isothermal) in an oil charge of total volume v at gauge p, m^3.

    x_atm is the air's volume fraction at atmospheric pressure; the oil shrinks by p/beta.
    """
    if x_atm <= 0.0:
        return 0.0
    oil = (1.0 - x_atm) * (1.0 - p / beta)
    air = x_atm * p_atm / (p + p_atm)
    return v * air / (oil + air)


@dataclass(frozen=True)
class HydraulicFluid:
    """Mineral oil: nearly incompressible, optionally with entrained free air.

    bulk_modulus_Pa: 1.5 GPa is mineral hydraulic oil (ISO VG 32, 1.4-1.8 GPa). A lower
    value lumps hose-wall compliance into an effective modulus (hosed lines: 0.5-1 GPa).
    Infinity makes the fluid incompressible.
    """

    bulk_modulus_Pa: float = param(1.5e9, "Pa", 0.0, None, "effective bulk modulus of oil and lines",
                                   lo_open=True)
    air_fraction: float = param(0.0, "1", 0.0, 0.5, "entrained free air, volume fraction at atmospheric pressure")
    atm_Pa: float = param(P_ATM_PA, "Pa", 0.0, None, "ambient pressure, absolute", lo_open=True)
    name = "hydraulic"

    def __post_init__(self):
        check(self)

    def charge_energy(self, p: float, v: float) -> float:
        """X(p, v): compression energy of the charge that fills v at gauge p, J."""
        _check_state(p, v)
        v_air = entrained_air_volume(p, v, self.air_fraction, self.bulk_modulus_Pa, self.atm_Pa)
        e = liquid_charge_energy(p, v - v_air, self.bulk_modulus_Pa)
        if v_air > 0.0:
            e += gas_charge_energy_isothermal(p, v_air, self.atm_Pa)
        return e


@dataclass(frozen=True)
class PneumaticFluid:
    """Air as an ideal gas: `process` is "isothermal" (default) or "adiabatic" (compressor)."""

    process: str = "isothermal"
    gamma: float = param(1.4, "1", 1.0, 1.67, "ratio of specific heats (air 1.4)", lo_open=True)
    atm_Pa: float = param(P_ATM_PA, "Pa", 0.0, None, "ambient pressure, absolute", lo_open=True)
    name = "pneumatic"

    PROCESSES = ("isothermal", "adiabatic")

    def __post_init__(self):
        check(self)
        if self.process not in self.PROCESSES:
            raise InputError("process", self.process, " or ".join(self.PROCESSES))

    def charge_energy(self, p: float, v: float) -> float:
        _check_state(p, v)
        if self.process == "isothermal":
            return gas_charge_energy_isothermal(p, v, self.atm_Pa)
        return gas_charge_energy_adiabatic(p, v, self.atm_Pa, self.gamma)


def _check_state(p, v):
    if not (p >= 0.0) or math.isinf(p):
        raise InputError("pressure_Pa", p, "[0, inf) Pa gauge")
    if not (v >= 0.0) or math.isinf(v):
        raise InputError("volume_m3", v, "[0, inf) m^3")


def fluid_by_name(name: str, **kw):
    """'hydraulic' -> HydraulicFluid(**kw), 'pneumatic' -> PneumaticFluid(**kw)."""
    table = {"hydraulic": HydraulicFluid, "pneumatic": PneumaticFluid}
    if name not in table:
        raise InputError("fluid", name, "hydraulic or pneumatic")
    return table[name](**kw)


__all__ = ["P_ATM_PA", "HydraulicFluid", "PneumaticFluid", "fluid_by_name", "liquid_charge_energy",
           "gas_charge_energy_isothermal", "gas_charge_energy_adiabatic", "entrained_air_volume"]
