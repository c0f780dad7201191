"""The valves' laws: the turbulent orifice, the power split of a throttling valve, and the
recruitment rule that decides how many on/off fiber valves are open.

Sign conventions (../shared/CONVENTIONS.md): flow > 0 into the actuator.
"""
from __future__ import annotations

import math

from .jit_modes import jit, jit_inline


@jit_inline
def recruit(demand, capacity_per_fiber, n_prev, n_max, band):
    """Variable recruitment with a hysteresis band.

    Recruit the fewest fibers whose force at supply pressure meets the demand. Drop a
    level only when the lower level would meet the demand with `band` (a fraction of
    its capacity) to spare, so the count does not chatter at a boundary. The last fiber
    is released only once the demand has turned against the muscle by `band` of one
    fiber's capacity: at a torque reversal the PD term crosses zero many times.
    """
    if capacity_per_fiber <= 0.0:
        return 0
    need = int(math.ceil(demand / capacity_per_fiber - 1e-12)) if demand > 0.0 else 0
    if need > n_max:
        need = n_max
    if need >= n_prev:
        return need
    if need == 0:
        return 0 if demand <= -band * capacity_per_fiber else 1
    keep = int(math.ceil(demand / (capacity_per_fiber * (1.0 - band)) - 1e-12))
    if keep > n_max:
        keep = n_max
    if keep < need:
        keep = need
    return keep if keep < n_prev else n_prev


@jit
def orifice_flow(dp, cd, area, rho):
    """Q = Cd A sqrt(2 |dp| / rho), signed with dp (turbulent orifice)."""
    if area <= 0.0:
        return 0.0
    q = cd * area * math.sqrt(2.0 * abs(dp) / rho)
    return q if dp >= 0.0 else -q


@jit
def orifice_area(q, dp, cd, rho):
    """Valve opening that passes flow |q| at pressure drop |dp| (inverse of orifice_flow)."""
    if q == 0.0:
        return 0.0
    if dp <= 0.0:
        return math.inf
    return abs(q) / (cd * math.sqrt(2.0 * dp / rho))


@jit_inline
def valve_split(p_supply, p_tank, p, q):
    """Hydraulic power through one throttling valve between supply, tank and a chamber at p.

    q > 0: flow from the supply into the chamber (meter-in); q < 0: flow from the chamber
    to the tank (meter-out). Each term is its own pressure drop times its own flow:
    supply = p_s q_in, meter-in throttling = (p_s - p) q_in, meter-out throttling =
    (p - p_t) q_out, returned = p_t q_out (the energy the return line carries away).
    The fluid work on the chamber, p q, is the fiber's or piston's own term, not this
    valve's. Returns (supply, meter_in, meter_out, returned) in W.
    """
    if q >= 0.0:
        return p_supply * q, (p_supply - p) * q, 0.0, 0.0
    qo = -q
    return 0.0, 0.0, (p - p_tank) * qo, p_tank * qo
