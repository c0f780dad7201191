"""The baselines: a double-acting, double-rod hydraulic cylinder on throttling valves.

Component form: `CylinderParams` (declared with `param`), the parameter row `CP_*` filled
by `cylinder_row`, the state row `CS_*` (each chamber's pressure) and the compiled
`step_cylinder`, which the robot's step (robot/step_logic.py), the tests and any rig run.
Two valve circuits, charged by the same rules as the bundle (the same supply, return
pressure, oil bulk modulus and valve time constant):
- `servo4` ("cylinder"): a symmetric, critically centred 4-way servo valve. The chamber
  that grows is always fed from the supply, so the supply gives p_s A |v| whatever the
  load, also when the load drives the motion;
- `independent` ("cylinder_independent"): separate meter-in and meter-out valves with
  anti-cavitation check valves from the return line. When the load drives the motion the
  growing chamber refills from the tank and the supply gives nothing; when the cylinder
  drives the load, the meter-out valve is wide open and only the meter-in valve throttles.
  This is the least that any throttling-valve circuit can draw for a cylinder.

Chambers (actuators/chambers.py). Each of A and B holds its own oil, V = V_dead + A x
(B: V_dead + A (stroke - x)), at its own pressure (the state). The oil has the fibers'
bulk modulus (valve.LineParams), so a chamber whose pressure rises draws V dp / beta more
than its displacement, charged at p_s like any supply flow, and the energy stored is given
back to the return (meter-out throttling and returned) when it falls, exactly as the
bundle books its fibers' compression.

Integration. The valve and its force loop make the chamber pressures follow the circuit's
pressure command with the valve time constant tau (the bundle's manifold model); the oil's
continuity then says what flow the valve passed, and that flow is what the ledger charges.
Integrating the continuity equation itself, dp/dt = beta (q - dV/dt) / V, with the robot's
1 ms step would not be stable: the oil column is a stiff spring. The robot's knee cylinder
(A = 1.75e-3 m^2, about 80 cm^3 per chamber at mid-stroke, beta = 1.5 GPa) has a hydraulic
stiffness beta A^2 (1/V_A + 1/V_B) ~ 1.1e8 N/m, 1.8e5 N m/rad at its 4 cm crank: with the
0.36 kg m^2 below the knee that is a 710 rad/s mode, and at the ankle (0.019 kg m^2) a
3,100 rad/s one, omega dt = 3, beyond what any explicit step holds (< 2 even for symplectic
Euler), and the orifice-pressure loop of one chamber is faster still. The
pressure-following model is stable at any step (each update is a first-order lag with
dt/tau = 0.1) and in the limit of rigid oil (beta = inf) it is the former model exactly
(the pressure difference as the same lag; the same forces and the same supply). What it leaves
out is the compliance's effect on the force (the valve is taken to pass whatever flow the
pressure command needs); what it keeps is every joule the compression costs.
The pressure update is explicit (a step's force is that of its start pressures, as before),
and the compression flow of each update is booked in the step that starts at the pressure it
reached, at that pressure. Booked so, the compression work, the sum of p_(k+1) V dp / beta, is
never less than the change of the stored energy V p^2 / (2 beta) (the difference is
V dp^2 / (2 beta) >= 0 a step), so the discretisation can only overstate what the oil holds;
booking it at the pressure it started from would show the valves losing that much more than
the supply gave over a pressurise-and-vent cycle. (That holds at constant volume; the oil that
the displacement carries in or out holds p^2 / (2 beta) per m^3, which the linear oil law's
p q_comp does not book, a term of relative order p / beta ~ 1e-3.)

Sized so that supply pressure times piston area meets the peak force demand with a
margin (default 1.25: 25 % for valve pressure drop and for acceleration peaks the
sizing demand does not see).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import chambers as C
from . import kernels as K
from . import ledger as LG
from .kernels import jit
from .params import check, param
from .valve import LineParams, SupplyParams, ValveParams

DEFAULT_MARGIN = 1.25
CIRCUITS = ("servo4", "independent")
CIRCUIT_SERVO4, CIRCUIT_INDEPENDENT = 0, 1


@dataclass(frozen=True)
class CylinderParams:
    """A double-rod cylinder and its valve circuit.

    Dead volume of each chamber, V_dead = A end_clearance_m + line_volume_m3: 5 mm of bore
    beyond the end of stroke (end cap, cushion and port) and 2 cm^3 of passages between the
    valve and the port, for a valve mounted on the cylinder, as legged robots mount them
    (HyQ, for instance, carries its servo valves on the actuators) to keep the oil column stiff.
    """

    area_m2: float = param(1e-4, "m^2", 0.0, 1.0, "piston annulus area (both sides, double rod)", lo_open=True)
    circuit: int = param(CIRCUIT_SERVO4, "", 0, 1, "0: symmetric 4-way servo valve, 1: independent metering")
    stroke_m: float = param(0.1, "m", 0.0, 2.0, "piston stroke", lo_open=True)
    end_clearance_m: float = param(0.005, "m", 0.0, 0.1, "bore length left in a chamber at its end of stroke")
    line_volume_m3: float = param(2e-6, "m^3", 0.0, 1e-3, "oil between the valve and each port")

    def dead_volume_m3(self) -> float:
        return self.area_m2 * self.end_clearance_m + self.line_volume_m3


# Parameter row of one cylinder (floats), shared by rig and robot.
(CP_AREA, CP_CIRCUIT, CP_TAU, CP_P_TANK, CP_KOIL, CP_VDEAD, CP_STROKE, CP_X0) = range(8)
CP_SIZE = 8
# State row of one cylinder: each chamber's pressure (Pa, gauge) and the change that brought it
# there at the end of the last step, whose compression flow the step books.
CS_INIT, CS_PA, CS_PB, CS_DPA, CS_DPB = range(5)
CS_SIZE = 5


def cylinder_row(c: CylinderParams, supply: SupplyParams, valve: ValveParams, line: LineParams,
                 x0_m: float = 0.0, out=None) -> np.ndarray:
    """The parameter row of `c`; x0_m is the actuator length at which chamber A is smallest
    (the piston at its end of stroke), so x = length - x0_m lies in [0, stroke]."""
    row = np.zeros(CP_SIZE) if out is None else out
    row[:] = 0.0
    row[CP_AREA] = c.area_m2
    row[CP_CIRCUIT] = c.circuit
    row[CP_TAU] = valve.tau_s
    row[CP_P_TANK] = supply.tank_Pa
    row[CP_KOIL] = 0.0 if math.isinf(line.bulk_modulus_Pa) else 1.0 / line.bulk_modulus_Pa
    row[CP_VDEAD] = c.dead_volume_m3()
    row[CP_STROKE] = c.stroke_m
    row[CP_X0] = x0_m
    return row


def new_state(out=None) -> np.ndarray:
    st = np.zeros(CS_SIZE) if out is None else out
    st[:] = 0.0
    return st


def size_area(peak_force_N: float, supply_Pa: float, margin: float = DEFAULT_MARGIN) -> float:
    """Piston area so that supply_Pa * area = margin * peak force."""
    return margin * abs(peak_force_N) / supply_Pa


@jit
def step_cylinder(prm, st, pw, force_demand, length, v, ps, dt):
    """One step of dt: the piston at actuator length `length` (m), speed v (m/s, + extends).

    The chamber pressures (state st) make the force of the step, F = A (p_A - p_B). The flows
    the valves pass are each chamber's displacement and the compression that brought its oil
    to its pressure (the change at the end of the last step), booked at that pressure. Then
    the valve's command, the pressure difference of the demanded force within what the
    supply gives over the return (|dp| <= p_s - p_t), moves the pressures for the next step
    with the valve time constant and the circuit's rule (chambers.servo4_pressures /
    independent_pressures). Writes this step's powers into pw (ledger.W_*); returns
    (force N, d(p_A - p_B)/dt Pa/s), the rate of the pressure difference that a caller may
    mirror (the robot's act: it then holds the p_A - p_B of each step's force).
    """
    area, tau, pt, koil = prm[CP_AREA], prm[CP_TAU], prm[CP_P_TANK], prm[CP_KOIL]
    indep = int(prm[CP_CIRCUIT]) == CIRCUIT_INDEPENDENT
    LG.clear_powers(pw)
    if st[CS_INIT] == 0.0:   # both chambers start at the return pressure
        st[CS_INIT] = 1.0
        st[CS_PA] = pt
        st[CS_PB] = pt
    pa, pb = st[CS_PA], st[CS_PB]
    dp = pa - pb
    lim = ps - pt if ps > pt else 0.0
    dp_cmd = force_demand / area
    if dp_cmd > lim:
        dp_cmd = lim
    if dp_cmd < -lim:
        dp_cmd = -lim
    va, vb = C.chamber_volumes(length - prm[CP_X0], prm[CP_STROKE], area, prm[CP_VDEAD])
    # the flow that compressed (or let expand) each chamber's oil to the pressure it holds now
    qa_c = C.compression_flow(va, pa - st[CS_DPA], pa, koil, dt)
    qb_c = C.compression_flow(vb, pb - st[CS_DPB], pb, koil, dt)
    qa = area * v + qa_c
    qb = -area * v + qb_c
    # the check valve refills only a chamber at the return pressure
    tank_a = indep and pa <= pt
    tank_b = indep and pb <= pt
    sa, mia, moa, ra, ca = C.chamber_valve(ps, pt, pa, qa, tank_a)
    sb, mib, mob, rb, cb = C.chamber_valve(ps, pt, pb, qb, tank_b)
    force = area * dp
    pw[LG.W_SUPPLY] = sa + sb
    pw[LG.W_CHARGE] = ca + cb
    pw[LG.W_METER_IN] = mia + mib
    pw[LG.W_METER_OUT] = moa + mob
    pw[LG.W_RETURNED] = ra + rb
    pw[LG.W_DELIVERED] = dp * area * v   # p dV of both chambers: the fluid work on the piston
    pw[LG.W_COMPRESSION] = pa * qa_c + pb * qb_c
    pw[LG.W_MECH] = force * v
    q_sup = 0.0   # the main supply's flow (the check-valve refill comes from the return line)
    if qa > 0.0 and not tank_a:
        q_sup += qa
    if qb > 0.0 and not tank_b:
        q_sup += qb
    pw[LG.W_FLOW] = q_sup
    # the pressures of the next step: the lag toward the command, by the circuit's rule
    dp_new = dp + dt * (dp_cmd - dp) / tau
    if indep:
        pa1, pb1 = C.independent_pressures(dp_new, pt)
    else:
        pm = 0.5 * (pa + pb)
        pa1, pb1 = C.servo4_pressures(dp_new, pm + dt * (0.5 * (ps + pt) - pm) / tau)
    st[CS_PA], st[CS_PB] = pa1, pb1
    st[CS_DPA], st[CS_DPB] = pa1 - pa, pb1 - pb
    return force, (dp_new - dp) / dt


class Cylinder:
    def __init__(self, params: CylinderParams, source: str | None = None):
        self.p = check(params, source)

    def row(self, supply: SupplyParams, valve: ValveParams = ValveParams(), line: LineParams = LineParams(),
            x0_m: float = 0.0):
        return cylinder_row(self.p, supply, valve, line, x0_m)

    def powers(self, force_N, v_m_s, supply_Pa, tank_Pa=0.0):
        """Steady flow with rigid oil, in closed form (kernels.cylinder_servo4 / _independent):
        (supply, meter_in, meter_out, returned, charge) W for a force at speed v on this circuit."""
        fn = K.cylinder_independent if self.p.circuit == CIRCUIT_INDEPENDENT else K.cylinder_servo4
        return fn(force_N, v_m_s, self.p.area_m2, supply_Pa, tank_Pa)

    def force(self, p_a, p_b):
        return K.cylinder_force(p_a, p_b, self.p.area_m2, self.p.area_m2)
