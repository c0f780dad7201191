"""Every physics formula of the project, written once as a scalar numba kernel.

The numpy paths in `actuators/`, the plain-Python reference callbacks and the
compiled MuJoCo callbacks in `robot/` all call these functions; nothing else
re-derives them. Arguments are plain floats in SI (and coefficient arrays for
the measured fits), so the same code compiles into a `numba.cfunc`.

Sign conventions (../shared/CONVENTIONS.md): strain eps = (l0 - l)/l0 > 0 when
the muscle contracts; tension > 0; flow > 0 into the actuator.
"""
from __future__ import annotations

import math

import numba

jit = numba.njit(cache=True, fastmath=False, nogil=True)

# Angle at which a McKibben muscle produces no force at rest: cos^2 = 1/3.
MAGIC_ANGLE_RAD = math.acos(1.0 / math.sqrt(3.0))


@jit
def poly(coef, x):
    """Horner evaluation of sum_k coef[k] x^k."""
    acc = 0.0
    for k in range(coef.shape[0] - 1, -1, -1):
        acc = acc * x + coef[k]
    return acc


@jit
def fiber_ab(alpha0):
    """Seed Eq. 5: a = 3/tan^2(alpha0), b = 1/sin^2(alpha0)."""
    t = math.tan(alpha0)
    s = math.sin(alpha0)
    return 3.0 / (t * t), 1.0 / (s * s)


@jit
def ideal_free_strain(alpha0):
    """Strain at which the ideal force vanishes: a(1-eps)^2 = b."""
    return 1.0 - 1.0 / (math.sqrt(3.0) * math.cos(alpha0))


@jit
def ideal_force(p, eps, r0, alpha0):
    """Seed Eq. 4: F = pi r0^2 P [a(1-eps)^2 - b]; no tension at P<=0, never compression."""
    if p <= 0.0 or eps >= ideal_free_strain(alpha0):
        return 0.0
    a, b = fiber_ab(alpha0)
    f = math.pi * r0 * r0 * p * (a * (1.0 - eps) ** 2 - b)
    return f if f > 0.0 else 0.0


@jit
def tuned_force_ab(p, eps, a, b, eps_ideal, fmax_coef, emax_coef):
    """Seed Eqs. 6-7: F = kF pi r0^2 P [a(1 - k_eps eps)^2 - b].

    kF = Fmax(P)/(pi r0^2 P (a-b)) and k_eps = eps_ideal/eps_max(P), so F(eps=0) = Fmax(P)
    and F(eps_max(P)) = 0; the product simplifies to Fmax(P) [a(1-k eps)^2 - b]/(a-b).
    a, b and eps_ideal come from fiber_ab/ideal_free_strain (precomputed on hot paths).
    No tension at P <= 0 or beyond the free strain; never compression.
    """
    if p <= 0.0:
        return 0.0
    emax = poly(emax_coef, p)
    if emax <= 0.0 or eps >= emax:
        return 0.0
    k_eps = eps_ideal / emax
    f = poly(fmax_coef, p) * (a * (1.0 - k_eps * eps) ** 2 - b) / (a - b)
    return f if f > 0.0 else 0.0


@jit
def tuned_force(p, eps, r0, alpha0, fmax_coef, emax_coef):
    """Tuned force from the fiber's geometry (r0 enters only through the fits)."""
    a, b = fiber_ab(alpha0)
    return tuned_force_ab(p, eps, a, b, ideal_free_strain(alpha0), fmax_coef, emax_coef)


@jit
def volume(eps, r0, l0, alpha0):
    """Seed Eqs. 2-3, pantograph cylinder: braid length B and turns fixed.

    l = B cos(alpha), r = B sin(alpha)/(2 pi n): V = pi r0^2 l0 (1-eps)(1-(1-eps)^2 cos^2 a0)/sin^2 a0.
    """
    c = math.cos(alpha0)
    s = math.sin(alpha0)
    x = 1.0 - eps
    return math.pi * r0 * r0 * l0 * x * (1.0 - x * x * c * c) / (s * s)


@jit
def dvolume_deps(eps, r0, l0, alpha0):
    """dV/d(eps) = l0 pi r0^2 [a(1-eps)^2 - b]: the ideal force per unit pressure times l0."""
    a, b = fiber_ab(alpha0)
    return l0 * math.pi * r0 * r0 * (a * (1.0 - eps) ** 2 - b)


@jit
def pressure_for_force_ab(force, eps, a, b, eps_ideal, fmax_coef, emax_coef, p_max):
    """Smallest pressure in [0, p_max] whose tuned force meets `force`.

    Illinois regula falsi on a bracket: converges in a few iterations for the smooth,
    monotone force-pressure curves that pass fiber validation, and never leaves the
    bracket. Returns p_max when even p_max falls short (the caller sees the shortfall).
    """
    if force <= 0.0:
        return 0.0
    f_hi = tuned_force_ab(p_max, eps, a, b, eps_ideal, fmax_coef, emax_coef) - force
    if f_hi <= 0.0:
        return p_max
    lo, hi = 0.0, p_max
    f_lo = -force
    side = 0
    for _ in range(100):
        p = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        fp = tuned_force_ab(p, eps, a, b, eps_ideal, fmax_coef, emax_coef) - force
        if abs(fp) <= 1e-12 * force or hi - lo <= 1e-12 * p_max:
            return p
        if fp > 0.0:
            hi, f_hi = p, fp
            if side == 1:
                f_lo *= 0.5
            side = 1
        else:
            lo, f_lo = p, fp
            if side == -1:
                f_hi *= 0.5
            side = -1
    return hi


@jit
def pressure_for_force(force, eps, r0, alpha0, fmax_coef, emax_coef, p_max):
    a, b = fiber_ab(alpha0)
    return pressure_for_force_ab(force, eps, a, b, ideal_free_strain(alpha0), fmax_coef, emax_coef, p_max)


@jit
def recruit(demand, capacity_per_fiber, n_prev, n_max, band):
    """Variable recruitment with a hysteresis band.

    Recruit the fewest fibers whose force at supply pressure meets the demand. Drop a
    level only when the lower level would meet the demand with `band` (a fraction of
    its capacity) to spare, so the count does not chatter at a boundary.
    """
    if demand <= 0.0 or capacity_per_fiber <= 0.0:
        return 0
    need = int(math.ceil(demand / capacity_per_fiber - 1e-12))
    if need > n_max:
        need = n_max
    if need >= n_prev:
        return need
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


@jit
def valve_powers(p_supply, p_tank, p, q):
    """Hydraulic power split for a meter-in / meter-out throttling valve.

    Flow into the actuator (q > 0) comes from the supply through the valve; flow out
    goes through the valve to tank. Returns (supply, throttling, delivered, returned),
    in W; supply = throttling + delivered holds by construction of each branch.
    """
    if q >= 0.0:
        return p_supply * q, (p_supply - p) * q, p * q, 0.0
    qo = -q
    return p_tank * qo, (p - p_tank) * qo, p * q, p * qo


@jit
def cylinder_force(p_a, p_b, area_a, area_b):
    """Double-acting cylinder: F = p_a A_a - p_b A_b (positive extends)."""
    return p_a * area_a - p_b * area_b


@jit
def cylinder_meter_in(force, v, area):
    """Chamber pressures (gauge over tank) and supply flow of a symmetric double-acting
    cylinder on a 4-way valve fed from a constant-pressure supply.

    The chamber that grows with the motion is always filled from supply (else it would
    cavitate), so q_in = area |v| is drawn at supply pressure whatever the load. When the
    load is driven (F v >= 0) that chamber carries |F|/area; when the load drives the
    piston (F v < 0) the shrinking chamber carries it and the meter-out orifice
    throttles it to tank. Returns (p_in, p_out, q): mechanical power F v = (p_in - p_out) q.
    """
    p = abs(force) / area
    q = area * abs(v)
    if force * v >= 0.0:
        return p, 0.0, q
    return 0.0, p, q
