"""The baselines: a double-acting, double-rod hydraulic cylinder on throttling valves.

Component form: `CylinderParams`, the pressure-difference state (the caller's), and the
compiled `step_cylinder`. Two valve circuits, charged by the same rules as the bundle
(the same supply, return pressure and valve time constant):
- `servo4` ("cylinder"): a symmetric, critically centred 4-way servo valve. The chamber
  that grows is always fed from the supply, so the supply gives p_s A |v| whatever the
  load, also when the load drives the motion;
- `independent` ("cylinder_independent"): separate meter-in and meter-out valves with
  anti-cavitation check valves from the return line. When the load drives the motion the
  growing chamber refills from the tank and the supply gives nothing; when the cylinder
  drives the load, the meter-out valve is wide open and only the meter-in valve throttles.
  This is the least that any throttling-valve circuit can draw for a cylinder.

Sized so that supply pressure times piston area meets the peak force demand with a
margin (default 1.25: 25 % for valve pressure drop and for acceleration peaks the
sizing demand does not see).
"""
from __future__ import annotations

from dataclasses import dataclass

from . import kernels as K
from . import ledger as LG
from .kernels import jit
from .params import check, param

DEFAULT_MARGIN = 1.25
CIRCUITS = ("servo4", "independent")
CIRCUIT_SERVO4, CIRCUIT_INDEPENDENT = 0, 1


@dataclass(frozen=True)
class CylinderParams:
    area_m2: float = param(1e-4, "m^2", 0.0, 1.0, "piston annulus area (both sides, double rod)", lo_open=True)
    circuit: int = param(CIRCUIT_SERVO4, "", 0, 1, "0: symmetric 4-way servo valve, 1: independent metering")


def size_area(peak_force_N: float, supply_Pa: float, margin: float = DEFAULT_MARGIN) -> float:
    """Piston area so that supply_Pa * area = margin * peak force."""
    return margin * abs(peak_force_N) / supply_Pa


@jit
def step_cylinder(area, circuit, tau, pw, force_demand, dp, v, ps, pt):
    """One step: pressure-difference state dp (Pa), piston speed v (m/s, positive extends).

    The valve commands the pressure difference that makes the demanded force, within what
    the supply can give over the return (|dp| <= p_s - p_t). Writes this step's powers into
    pw (ledger.W_*) and returns (force N, d(dp)/dt Pa/s) for the caller to integrate.
    """
    LG.clear_powers(pw)
    lim = ps - pt
    dp_cmd = force_demand / area
    if dp_cmd > lim:
        dp_cmd = lim
    if dp_cmd < -lim:
        dp_cmd = -lim
    force = area * dp
    if circuit == CIRCUIT_INDEPENDENT:
        s, mi, mo, ret, chg = K.cylinder_independent(force, v, area, ps, pt)
    else:
        s, mi, mo, ret, chg = K.cylinder_servo4(force, v, area, ps, pt)
    pw[LG.W_CHARGE] = chg
    pw[LG.W_SUPPLY] = s
    pw[LG.W_METER_IN] = mi
    pw[LG.W_METER_OUT] = mo
    pw[LG.W_RETURNED] = ret
    pw[LG.W_DELIVERED] = force * v   # (p_a - p_b) A v: the fluid work on the piston
    pw[LG.W_MECH] = force * v
    pw[LG.W_FLOW] = area * abs(v) if (circuit == CIRCUIT_SERVO4 or force * v >= 0.0) else 0.0
    return force, (dp_cmd - dp) / tau


class Cylinder:
    def __init__(self, params: CylinderParams, source: str | None = None):
        self.p = check(params, source)

    def powers(self, force_N, v_m_s, supply_Pa, tank_Pa=0.0):
        """(supply, meter_in, meter_out, returned, charge) W for a force at speed v on this circuit."""
        fn = K.cylinder_independent if self.p.circuit == CIRCUIT_INDEPENDENT else K.cylinder_servo4
        return fn(force_N, v_m_s, self.p.area_m2, supply_Pa, tank_Pa)

    def force(self, p_a, p_b):
        return K.cylinder_force(p_a, p_b, self.p.area_m2, self.p.area_m2)
