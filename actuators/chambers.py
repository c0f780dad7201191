"""The oil chambers of a double-acting cylinder: their volumes, pressures and valve flows.

Compiled scalar formulas, each written once (the cylinder step, actuators/cylinder.py, and
the tests call them). Sign conventions (../shared/CONVENTIONS.md): flow > 0 into a chamber;
piston position x > 0 grows chamber A; gauge pressures.

Each chamber holds V = V_dead + A x (A) or V_dead + A (stroke - x) (B) of oil with bulk
modulus beta. Its continuity, q = dV/dt + (V / beta) dp/dt, says what flow its valve must
pass for the chamber to have the pressure the circuit gives it: the displacement A v and
the compression of its oil. The valve takes the flow from the supply (or, through an
anti-cavitation check, from the return line) or sends it to the return; each pressure drop
times its own flow is a ledger term (kernels.valve_split).
"""
from __future__ import annotations

from .kernels import jit, valve_split


@jit
def chamber_volumes(x, stroke, area, v_dead):
    """(V_A, V_B) m^3 at piston position x in [0, stroke] (clamped: the end stops)."""
    if x < 0.0:
        x = 0.0
    if x > stroke:
        x = stroke
    return v_dead + area * x, v_dead + area * (stroke - x)


@jit
def servo4_pressures(dp, p_mean):
    """Chamber pressures of a symmetric, critically centred 4-way servo valve.

    Its P->A and B->T (or P->B and A->T) orifices open together by the same amount, so the
    chambers sit symmetrically about the mean: p_A = p_m + dp/2, p_B = p_m - dp/2, and in
    steady flow p_m = (p_s + p_t)/2 (equal drops on both orifices; Merritt, "Hydraulic
    Control Systems", 1967, ch. 5, the load pressure of a matched, symmetric valve)."""
    return p_mean + 0.5 * dp, p_mean - 0.5 * dp


@jit
def independent_pressures(dp, p_tank):
    """Chamber pressures under independent metering: the chamber that pushes along the force
    holds p_t + |dp|, the other sits at the return pressure p_t (its meter-out valve wide open,
    or its anti-cavitation check open), the least pressure any chamber of the circuit can have."""
    if dp >= 0.0:
        return p_tank + dp, p_tank
    return p_tank, p_tank - dp


@jit
def compression_flow(volume, p_start, p_end, k_oil, dt):
    """Flow (m^3/s) that compresses a chamber's oil from p_start to p_end over dt: V (dp/dt) / beta.

    k_oil = 1/beta (0: rigid oil). Summed over steps it is V (p_end - p_0) / beta exactly."""
    return volume * k_oil * (p_end - p_start) / dt


@jit
def compression_energy(volume, p, p_ref, k_oil):
    """Energy stored in oil compressed from p_ref to p at volume V: V (p^2 - p_ref^2) / (2 beta).

    The step books the compression power p q_comp instead, whose sum is this energy to first
    order in the step (tests/actuators/test_chambers.py checks both against the work p dV)."""
    return 0.5 * volume * (p * p - p_ref * p_ref) * k_oil


@jit
def chamber_valve(p_supply, p_tank, p, q, from_tank):
    """Hydraulic power through one chamber's valve: (supply, meter_in, meter_out, returned, charge) W.

    q > 0 into the chamber at p: from the supply (meter-in, kernels.valve_split), or with
    from_tank from the return line through the anti-cavitation check valve, which the caller
    allows only for a chamber at the return pressure (p = p_t): the charge pump pays p_t q
    and nothing throttles. q < 0 leaves through the meter-out orifice to the return.
    """
    if q > 0.0 and from_tank:
        c = p_tank * q
        return c, 0.0, 0.0, 0.0, c
    s, mi, mo, ret = valve_split(p_supply, p_tank, p, q)
    return s, mi, mo, ret, 0.0
