"""The hydraulic cylinder's force and the power split of its two valve circuits."""
from __future__ import annotations

from .jit_modes import jit


@jit
def cylinder_force(p_a, p_b, area_a, area_b):
    """Double-acting cylinder: F = p_a A_a - p_b A_b (positive extends)."""
    return p_a * area_a - p_b * area_b


@jit
def cylinder_servo4(force, v, area, p_supply, p_tank):
    """Symmetric double-rod cylinder on a critically centred 4-way servo valve.

    The P->A and B->T orifices open together by the same amount, so their pressure drops
    are equal: p_s - p_in = p_out - p_t, and p_in - p_out = F_m / area with F_m = F sign(v)
    the force along the motion. The expanding chamber is always fed from the supply:
    q = area |v| at p_s whatever the load (a load that drives the motion still draws
    supply flow). Returns (supply, meter_in, meter_out, returned, charge = 0) in W; their balance
    with the mechanical power F v is checked by the tests, not built in.
    """
    q = area * abs(v)
    fm = force if v >= 0.0 else -force
    p_in = 0.5 * (p_supply + p_tank + fm / area)
    p_out = 0.5 * (p_supply + p_tank - fm / area)
    return p_supply * q, (p_supply - p_in) * q, (p_out - p_tank) * q, p_tank * q, 0.0


@jit
def cylinder_independent(force, v, area, p_supply, p_tank):
    """Independent meter-in / meter-out valves with anti-cavitation refill from the tank.

    Resistive load (F v >= 0): the meter-out valve opens fully (the leaving chamber sits at
    p_t) and the meter-in valve throttles the supply down to p_t + F_m / area. Assisting
    load (F v < 0): the supply valve stays shut; the expanding chamber refills from the tank
    through its check valve at p_t and the meter-out valve holds back the load, throttling
    p_t + |F| / area down to p_t. This is the least a throttling-valve circuit can draw for
    a cylinder. Returns (supply, meter_in, meter_out, returned, charge) in W: the refill is
    drawn from the return line at p_t (charge, p_t q), the leaving flow goes to it (returned).
    """
    q = area * abs(v)
    fm = force if v >= 0.0 else -force
    if fm >= 0.0:
        p_in = p_tank + fm / area
        return p_supply * q, (p_supply - p_in) * q, 0.0, p_tank * q, 0.0
    return p_tank * q, 0.0, -fm * abs(v), p_tank * q, p_tank * q
