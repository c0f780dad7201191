"""The supply as a component: a pump, a gas-charged accumulator and a relief valve on one node.

The default supply of every run is the ideal constant-pressure source (valve.SupplyParams).
This one makes the supply pressure a state that droops with demand:

- a pump of flow Q_max, fixed displacement, or pressure-compensated: its flow falls
  linearly from Q_max at the compensator setting p_c to 0 at p_c + band (a swashplate
  compensator's characteristic); shaft power p Q / eta (eta the overall efficiency; 1 is
  an ideal pump), from a reservoir at 0 gauge;
- a gas-charged accumulator: gas volume V0 at the precharge p0 (absolute P0 = p0 + P_atm),
  compressed polytropically, P V^n = P0 V0^n (n = 1 isothermal, 1.4 adiabatic nitrogen; a
  1 s gait cycle is far shorter than a steel shell's thermal time constant of about a
  minute, so 1.4 is the default). It holds oil only above the precharge;
- a direct-acting relief valve that cracks at p_r and passes the full pump flow at
  p_r + override (a linear pressure-override characteristic), to the reservoir;
- the oil in the lines between them, V_line, with the fibers' bulk modulus.

Integration: backward Euler on the node's continuity,
    V_oil(p1) - V_oil(p) = dt (Q_pump(p1) - Q_relief(p1) - Q_demand),
V_oil the oil held by accumulator and lines, solved for p1 by bracketed regula falsi
(kernels.illinois; the residual is monotonic in p1). An explicit step would not do: below the
precharge the node is the lines' oil alone (V_line / beta ~ 3e-13 m^3/Pa), whose pressure moves
by Q dt beta / V_line ~ MPa per millisecond.

Ledger (SA_* accumulators, J): every term of a step is booked at the pressure p at its start,
the pressure the actuators were charged at (their ps), so that the actuators' own supply
term is the `to_actuators` here, and pump_shaft = pump_loss + relief_loss + stored +
to_actuators closes exactly while the node's continuity holds. `stored` is the left sum of
p dV_oil; its independent check is the gas law, `stored_energy` (accumulator and line oil),
which it meets to O(dp) per step. A demand the emptied node cannot meet (pressure at 0) is
counted in `starved_s` and breaks the closure, as it should.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import ledger as LG
from .errors import InputError
from .kernels import illinois, jit, jit_inline
from .params import check, param
from .valve import LineParams

P_ATM_PA = 101325.0


@dataclass(frozen=True)
class PumpSupplyParams:
    """Defaults for the robot's 300 psi (2.07 MPa) circuit: a 40 L/min fixed-displacement pump,
    a relief valve holding 300 psi (the classic constant-pressure circuit of a fixed pump: the
    relief sets the pressure and dumps what the actuators do not take), a 1 L accumulator
    precharged to 70 % of it, and half a litre of oil in the lines."""

    pump_flow_m3_s: float = param(40.0 / 60000.0, "m^3/s", 0.0, 0.1, "pump flow at full displacement",
                                  lo_open=True)
    compensator_Pa: float = param(math.inf, "Pa", 0.0, None,
                                  "pressure-compensator setting (inf: fixed displacement)", lo_open=True)
    compensator_band_Pa: float = param(1e5, "Pa", 0.0, None, "pressure rise over which the compensator "
                                       "takes the flow from full to none", lo_open=True)
    efficiency: float = param(1.0, "1", 0.0, 1.0, "overall efficiency of the pump and of the charge pump "
                              "that holds the return line (shaft = p Q / efficiency)", lo_open=True)
    precharge_Pa: float = param(1.45e6, "Pa", 0.0, None, "accumulator gas precharge, gauge", lo_open=True)
    gas_volume_m3: float = param(1e-3, "m^3", 0.0, 1.0, "accumulator gas volume at precharge", lo_open=True)
    polytropic_n: float = param(1.4, "1", 1.0, 1.67, "gas polytropic exponent (1 isothermal, 1.4 adiabatic)")
    relief_crack_Pa: float = param(2.0684e6, "Pa", 0.0, None, "relief valve cracking pressure, gauge",
                                   lo_open=True)
    relief_override_Pa: float = param(1e5, "Pa", 0.0, None,
                                      "rise above cracking at which the relief passes the full pump flow",
                                      lo_open=True)
    line_volume_m3: float = param(5e-4, "m^3", 0.0, 0.1, "oil in the lines between pump, accumulator "
                                  "and valves", lo_open=True)


# Parameter row
(SP_QMAX, SP_PCOMP, SP_BAND, SP_ETA, SP_P0, SP_V0, SP_N, SP_CRACK, SP_OVERRIDE, SP_VLINE, SP_KOIL) = range(11)
SP_SIZE = 11
# State row: the node pressure (gauge), and the time the node was emptied
SS_P, SS_STARVED = range(2)
SS_SIZE = 2
# Accumulators (J; starved in s)
SUPPLY_TERMS = ("pump_shaft", "pump_loss", "relief_loss", "stored", "to_actuators", "starved_s")
SA_PUMP, SA_PUMP_LOSS, SA_RELIEF, SA_STORED, SA_DEMAND, SA_STARVED = range(6)
SA_SIZE = len(SUPPLY_TERMS)


def check_supply(s: PumpSupplyParams, source: str | None = "supply") -> PumpSupplyParams:
    check(s, source)
    if s.precharge_Pa >= s.relief_crack_Pa:
        raise InputError("precharge_Pa", s.precharge_Pa, f"< relief_crack_Pa = {s.relief_crack_Pa:g} Pa", source,
                         "an accumulator precharged above the relief setting never holds oil")
    return s


def supply_row(s: PumpSupplyParams, line: LineParams = LineParams(), out=None) -> np.ndarray:
    check_supply(s)
    row = np.zeros(SP_SIZE) if out is None else out
    row[SP_QMAX] = s.pump_flow_m3_s
    row[SP_PCOMP] = s.compensator_Pa
    row[SP_BAND] = s.compensator_band_Pa
    row[SP_ETA] = s.efficiency
    row[SP_P0] = s.precharge_Pa
    row[SP_V0] = s.gas_volume_m3
    row[SP_N] = s.polytropic_n
    row[SP_CRACK] = s.relief_crack_Pa
    row[SP_OVERRIDE] = s.relief_override_Pa
    row[SP_VLINE] = s.line_volume_m3
    row[SP_KOIL] = 0.0 if math.isinf(line.bulk_modulus_Pa) else 1.0 / line.bulk_modulus_Pa
    return row


def new_state(prm, out=None) -> np.ndarray:
    """The node at its dead-head steady state: the pump running, nothing drawn (charged)."""
    st = np.zeros(SS_SIZE) if out is None else out
    st[:] = 0.0
    st[SS_P] = steady_pressure(prm, 0.0)
    return st


@jit
def pump_flow(prm, p):
    """Pump delivery (m^3/s) at p: full, or cut back linearly by the compensator above p_c."""
    q = prm[SP_QMAX]
    pc = prm[SP_PCOMP]
    if p <= pc:
        return q
    f = 1.0 - (p - pc) / prm[SP_BAND]
    return q * f if f > 0.0 else 0.0


@jit
def relief_flow(prm, p):
    """Relief flow (m^3/s): 0 up to cracking, then rising to the full pump flow at crack + override."""
    if p <= prm[SP_CRACK]:
        return 0.0
    return prm[SP_QMAX] * (p - prm[SP_CRACK]) / prm[SP_OVERRIDE]


@jit
def gas_volume(prm, p):
    """Accumulator gas volume (m^3) at gauge p: V0 (P0 / P)^(1/n) above the precharge, else V0."""
    if p <= prm[SP_P0]:
        return prm[SP_V0]
    return prm[SP_V0] * ((prm[SP_P0] + P_ATM_PA) / (p + P_ATM_PA)) ** (1.0 / prm[SP_N])


@jit
def oil_volume(prm, p):
    """Oil the node holds above its empty, unpressurised state (m^3): the accumulator's, plus
    the lines' compression V_line p / beta (gauge p >= 0)."""
    return prm[SP_V0] - gas_volume(prm, p) + prm[SP_VLINE] * prm[SP_KOIL] * p


@jit
def stored_energy(prm, p):
    """Hydraulic energy held at gauge p (J), the gas law's: the work of the oil at gauge pressure,
    integral of p dV_oil from empty. Gas: W = (P V - P0 V0)/(n - 1) done on it (P0 V0 ln(V0/V)
    isothermal), less the atmosphere's P_atm (V0 - V); lines: V_line p^2 / (2 beta)."""
    e_line = 0.5 * prm[SP_VLINE] * prm[SP_KOIL] * p * p
    if p <= prm[SP_P0]:
        return e_line
    v0, n = prm[SP_V0], prm[SP_N]
    P0, P = prm[SP_P0] + P_ATM_PA, p + P_ATM_PA
    v = gas_volume(prm, p)
    if n == 1.0:
        w = P0 * v0 * math.log(v0 / v)
    else:
        w = (P * v - P0 * v0) / (n - 1.0)
    return w - P_ATM_PA * (v0 - v) + e_line


@jit
def _residual(prm, p1, v_start, q_demand, dt):
    return oil_volume(prm, p1) - v_start - dt * (pump_flow(prm, p1) - relief_flow(prm, p1) - q_demand)


@jit
def _solve(prm, p, q_demand, dt):
    """Backward-Euler node pressure after dt; (p1, unmet m^3) with unmet > 0 only when the node,
    emptied to 0 gauge, still falls short of the demand."""
    v0 = oil_volume(prm, p)
    g_lo = _residual(prm, 0.0, v0, q_demand, dt)
    if g_lo >= 0.0:
        return 0.0, g_lo
    hi = (p if p > prm[SP_CRACK] else prm[SP_CRACK]) + prm[SP_OVERRIDE]
    g_hi = _residual(prm, hi, v0, q_demand, dt)
    while g_hi < 0.0:
        hi *= 2.0
        g_hi = _residual(prm, hi, v0, q_demand, dt)
    # stop at a zero residual or a bracket within 1e-13 of its upper end; after 200 iterations
    # the last iterate stands (the residual is monotonic, so it is inside the bracket)
    x, _, _ = illinois(_residual_args, (prm, v0, q_demand, dt), 0.0, hi, g_lo, g_hi, 0.0, 0.0, 1e-13, 200)
    return x, 0.0


@jit_inline
def _residual_args(p1, args):
    prm, v_start, q_demand, dt = args
    return _residual(prm, p1, v_start, q_demand, dt)


@jit
def step_supply(prm, st, acc, q_demand, dt):
    """Advance the node over dt under the actuators' demand q_demand (m^3/s, drawn at st[SS_P]).

    Books the step into acc (SA_*) at the start pressure and returns the new pressure."""
    p = st[SS_P]
    p1, unmet = _solve(prm, p, q_demand, dt)
    qp = pump_flow(prm, p1)
    qr = relief_flow(prm, p1)
    hyd = p * qp * dt
    acc[SA_PUMP] += hyd / prm[SP_ETA]
    acc[SA_PUMP_LOSS] += hyd * (1.0 / prm[SP_ETA] - 1.0)
    acc[SA_RELIEF] += p * qr * dt
    acc[SA_STORED] += p * (oil_volume(prm, p1) - oil_volume(prm, p))
    acc[SA_DEMAND] += p * q_demand * dt
    if unmet > 0.0:
        st[SS_STARVED] += dt
        acc[SA_STARVED] += dt
    st[SS_P] = p1
    return p1


@jit
def demand_flow(pw, ps):
    """The main supply's flow (m^3/s) in a component step's powers: every supply term is p_s
    times its flow, the charge pump's p_t flow apart (ledger.W_CHARGE)."""
    return (pw[LG.W_SUPPLY] - pw[LG.W_CHARGE]) / ps if ps > 0.0 else 0.0


def steady_pressure(prm, q_demand: float) -> float:
    """Node pressure at which pump, relief and a constant demand balance (no accumulator flow)."""
    lo, hi = 0.0, max(prm[SP_CRACK], prm[SP_PCOMP] if math.isfinite(prm[SP_PCOMP]) else 0.0) \
        + prm[SP_OVERRIDE] + prm[SP_BAND]

    def f(p):
        return pump_flow(prm, p) - relief_flow(prm, p) - q_demand
    if f(lo) < 0.0:
        return 0.0
    while f(hi) > 0.0:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def charge_shaft_J(charge_J: float, s: PumpSupplyParams) -> float:
    """The charge pump's shaft energy: the actuators' charge term (p_t q, the oil lifted from
    the reservoir to the return line's p_t) over the same efficiency the main pump is charged
    at, so that every flow the circuit draws costs p Q / efficiency."""
    return charge_J / s.efficiency


def totals(acc) -> dict:
    return {name: float(acc[i]) for i, name in enumerate(SUPPLY_TERMS)}


def closure_rel(t: dict) -> float:
    """|pump shaft - (pump loss + relief + stored + to actuators)| over the pump shaft energy."""
    rhs = t["pump_loss"] + t["relief_loss"] + t["stored"] + t["to_actuators"]
    return abs(t["pump_shaft"] - rhs) / max(abs(t["pump_shaft"]), 1e-300)
