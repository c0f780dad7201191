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

from .jit_cache import keyed

# Compiled without numba's reference counting (_nrt=False): the step's functions allocate nothing
# and only take views of the arrays they are given, and with it every array argument and slice
# cost an incref/decref call (about a quarter of the compiled step's time). IEEE division
# (error_model="numpy"): no zero-division branch per division, the same result wherever the
# division is defined. jit_alloc: for the few loops that allocate their outputs.
# keyed: cached under a directory keyed by the whole package's source (jit_cache.py says why)
jit = keyed(numba.njit(cache=True, fastmath=False, nogil=True, _nrt=False, error_model="numpy"))
# the small scalar kernels of the hot path, inlined into their callers by numba itself
jit_inline = keyed(numba.njit(cache=True, fastmath=False, nogil=True, inline="always", _nrt=False, error_model="numpy"))
jit_alloc = keyed(numba.njit(cache=True, fastmath=False, nogil=True))

# Angle at which a McKibben muscle produces no force at rest: cos^2 = 1/3.
MAGIC_ANGLE_RAD = math.acos(1.0 / math.sqrt(3.0))


@jit_inline
def poly(coef, x):
    """Horner evaluation of sum_k coef[k] x^k."""
    acc = 0.0
    for k in range(coef.shape[0] - 1, -1, -1):
        acc = acc * x + coef[k]
    return acc


@jit_inline
def poly_dx(coef, x):
    """(sum_k coef[k] x^k, its derivative in x) by Horner together; the value is poly's, bit for bit."""
    acc = 0.0
    der = 0.0
    for k in range(coef.shape[0] - 1, -1, -1):
        der = der * x + acc
        acc = acc * x + coef[k]
    return acc, der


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


@jit_inline
def ideal_force_ab(p, eps, r0, a, b):
    """Seed Eq. 4: F = pi r0^2 P [a(1-eps)^2 - b] = p dV/dL, the virtual-work (frictionless)
    force of the pantograph volume; no tension at P<=0, never compression."""
    if p <= 0.0:
        return 0.0
    f = math.pi * r0 * r0 * p * (a * (1.0 - eps) ** 2 - b)
    return f if f > 0.0 else 0.0


@jit
def ideal_force(p, eps, r0, alpha0):
    """ideal_force_ab from the braid angle (zero beyond the ideal free strain)."""
    a, b = fiber_ab(alpha0)
    return ideal_force_ab(p, eps, r0, a, b)


@jit_inline
def tuned_force_fit(fmax, emax, eps, a, b, eps_ideal):
    """Seed Eqs. 6-7 with the fits already evaluated at this pressure: Fmax(P), eps_max(P).

    F = Fmax [a(1 - k eps)^2 - b]/(a - b), k = eps_ideal/eps_max, so F(0) = Fmax and
    F(eps_max) = 0; never compression. (Hot paths evaluate the fits once per pressure.)
    """
    if emax <= 0.0 or eps >= emax:
        return 0.0
    return tuned_force_fit_k(fmax, emax, eps_ideal / emax, eps, a, b)


@jit_inline
def tuned_force_fit_k(fmax, emax, k_eps, eps, a, b):
    """tuned_force_fit given k = eps_ideal/eps_max at this pressure (divided once for a fixed
    pressure, the nominal supply's or the return's: bundle_row). The law itself is written
    here only: tuned_force_fit and tuned_force_fit_dp take their value from it."""
    if emax <= 0.0 or eps >= emax:
        return 0.0
    u = 1.0 - k_eps * eps
    f = fmax * (a * u ** 2 - b) / (a - b)
    return 0.0 if f <= 0.0 else f


@jit_inline
def tuned_force_fit_dp(fmax, dfmax, emax, demax, eps, a, b, eps_ideal):
    """(tuned_force_fit, its derivative in pressure) given the fits' slopes dFmax/dP and
    deps_max/dP: k = eps_ideal/eps_max moves with P, so u = 1 - k eps does too."""
    if emax <= 0.0 or eps >= emax:
        return 0.0, 0.0
    k_eps = eps_ideal / emax
    f = tuned_force_fit_k(fmax, emax, k_eps, eps, a, b)
    if f <= 0.0:
        return 0.0, 0.0
    u = 1.0 - k_eps * eps    # the slope's terms, as tuned_force_fit_k forms them
    g = a * u ** 2 - b
    du = eps * eps_ideal * demax / (emax * emax)   # d(1 - k eps)/dP, dk/dP = -eps_ideal demax / emax^2
    return f, (dfmax * g + fmax * 2.0 * a * u * du) / (a - b)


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
    return tuned_force_fit(poly(fmax_coef, p), poly(emax_coef, p), eps, a, b, eps_ideal)


@jit
def tuned_force(p, eps, r0, alpha0, fmax_coef, emax_coef):
    """Tuned force from the fiber's geometry (r0 enters only through the fits)."""
    a, b = fiber_ab(alpha0)
    return tuned_force_ab(p, eps, a, b, ideal_free_strain(alpha0), fmax_coef, emax_coef)


@jit_inline
def volume_ab(eps, r0, l0, a, b):
    """Seed Eqs. 2-3, pantograph cylinder: braid length B and turns fixed.

    l = B cos(alpha), r = B sin(alpha)/(2 pi n): V = pi r0^2 l0 (1-eps)(1-(1-eps)^2 cos^2 a0)/sin^2 a0,
    written with a = 3 cos^2/sin^2 and b = 1/sin^2 (fiber_ab) as pi r0^2 l0 x (b - x^2 a/3), x = 1-eps.
    """
    x = 1.0 - eps
    return math.pi * r0 * r0 * l0 * x * (b - x * x * a / 3.0)


@jit
def volume(eps, r0, l0, alpha0):
    a, b = fiber_ab(alpha0)
    return volume_ab(eps, r0, l0, a, b)


@jit_inline
def dvolume_deps_ab(eps, r0, l0, a, b):
    """dV/d(eps) = l0 pi r0^2 [a(1-eps)^2 - b]: the ideal force per unit pressure times l0."""
    return l0 * math.pi * r0 * r0 * (a * (1.0 - eps) ** 2 - b)


@jit
def dvolume_deps(eps, r0, l0, alpha0):
    a, b = fiber_ab(alpha0)
    return dvolume_deps_ab(eps, r0, l0, a, b)


@jit
def pressure_for_tension(force, eps, v_short, r0, alpha0, a, b, eps_ideal, fmax_coef, emax_coef, v_slip, p_max,
                         p_guess=0.0):
    """Smallest pressure in [0, p_max] whose tension at this strain and speed meets `force`.

    The branch follows the motion (hysteretic_tension): a fiber being stretched pulls
    harder at the same pressure, so it needs less. See pressure_for_tension_s."""
    return pressure_for_tension_s(force, eps, friction_sign(v_short, v_slip), r0, a, b, eps_ideal, fmax_coef,
                                  emax_coef, p_max, p_guess)


@jit_inline   # inlined: a bundle step calls it once for its recruited fibers (~8 times a robot step)
def pressure_for_tension_s(force, eps, s, r0, a, b, eps_ideal, fmax_coef, emax_coef, p_max, p_guess=0.0):
    """pressure_for_tension on the branch of friction sign s (friction_sign of the speed).

    Tolerance: the tension meets the force within 1e-10 of it. That is far below what the
    command needs (the valve's lag filters it, and 1e-10 of the supply is a fraction of a
    Pa), but it keeps runs reproducible to rounding whatever the guess.

    Newton on the analytic slope d(tension)/dP (branch_tension_dp), from the guess (the
    last step's answer; the command moves little in one step) or else from the
    virtual-work estimate, safeguarded by the bracket [lo, hi] it keeps: a step that
    leaves it, or a non-increasing slope, falls back to Illinois regula falsi on the
    bracket (`illinois`), which never leaves it. Newton stops when a step is below 1e-5 of
    the pressure: its residual is then of order (1e-5)^2 of the force (quadratic convergence),
    within the tolerance, without evaluating the tension again. From the last step's
    answer that is one or two slope evaluations. Returns p_max when even p_max falls short.
    """
    if force <= 0.0:
        return 0.0
    tol = 1e-10 * force
    lo, hi = 0.0, p_max
    f_lo = -force
    f_hi = 0.0
    hi_known = False
    x = p_guess
    if not (0.0 < x < p_max):
        c = ideal_force_ab(p_max, eps, r0, a, b)   # >= the tension at p_max on every branch but stretch
        x = p_max * force / c if c > force else 0.5 * p_max
    for _ in range(8):
        t, dt = branch_tension_dp(x, eps, s, r0, a, b, eps_ideal, fmax_coef, emax_coef)
        f = t - force
        if abs(f) <= tol:
            return x
        if f > 0.0:
            hi, f_hi, hi_known = x, f, True
        else:
            lo, f_lo = x, f
        if dt <= 0.0:
            break
        x_new = x - f / dt
        if not (lo < x_new < hi):
            break
        if abs(x_new - x) <= 1e-5 * x_new:
            return x_new
        x = x_new
    if not hi_known:
        f_hi = branch_tension(p_max, eps, s, r0, a, b, eps_ideal, fmax_coef, emax_coef)[0] - force
        if f_hi <= 0.0:
            return p_max
    p, hi, done = illinois(_tension_residual, (force, eps, s, r0, a, b, eps_ideal, fmax_coef, emax_coef),
                           lo, hi, f_lo, f_hi, tol, 1e-12 * p_max, 0.0, 100)
    return p if done else hi


@jit_inline
def _tension_residual(p, args):
    """The branch tension at p less the force wanted; args = (force, eps, s, r0, a, b, eps_ideal,
    fmax_coef, emax_coef)."""
    force, eps, s, r0, a, b, eps_ideal, fmax_coef, emax_coef = args
    return branch_tension(p, eps, s, r0, a, b, eps_ideal, fmax_coef, emax_coef)[0] - force


@jit_inline
def illinois(residual, args, lo, hi, f_lo, f_hi, f_tol, x_tol, x_tol_rel, max_iter):
    """Illinois regula falsi for the root of residual(x, args), increasing in x, in [lo, hi] with
    f_lo = residual(lo) < 0 < f_hi = residual(hi): the one bracketed solver of every component
    (the fiber's pressure for a tension, the supply node's backward-Euler pressure).

    Each iterate is the secant of the bracket's ends, which never leaves it; when the same end
    moves twice running, the other end's residual is halved (the Illinois rule), which keeps the
    convergence superlinear where plain regula falsi would creep from one side. Stops at an
    iterate with |residual| <= f_tol, or once the bracket it was taken from is no wider than
    x_tol + x_tol_rel * hi. Returns (the last iterate, the bracket's upper end, converged)."""
    side = 0
    x = hi
    for _ in range(max_iter):
        x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        fx = residual(x, args)
        if abs(fx) <= f_tol or hi - lo <= x_tol + x_tol_rel * hi:
            return x, hi, True
        if fx > 0.0:
            hi, f_hi = x, fx
            if side == 1:
                f_lo *= 0.5
            side = 1
        else:
            lo, f_lo = x, fx
            if side == -1:
                f_hi *= 0.5
            side = -1
    return x, hi, False


@jit
def pressure_for_force(force, eps, r0, alpha0, fmax_coef, emax_coef, p_max):
    """Pressure for the tuned (shortening) branch: pressure_for_tension while shortening in
    the Coulomb limit (v_slip = 0), where the tension is exactly the tuned force."""
    a, b = fiber_ab(alpha0)
    return pressure_for_tension(force, eps, 1.0, r0, alpha0, a, b, ideal_free_strain(alpha0),
                                fmax_coef, emax_coef, 0.0, p_max)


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


@jit_inline
def friction_sign(v_short, v_slip):
    """The Coulomb sign of the braid friction, smoothed as tanh(v / v_slip) (0: the Coulomb limit)."""
    if v_slip > 0.0:
        return math.tanh(v_short / v_slip)
    return 1.0 if v_short > 0.0 else (-1.0 if v_short < 0.0 else 0.0)


@jit_inline
def branch_tension_fit(p, fmax, emax, eps, s, r0, a, b, eps_ideal):
    """(tension, friction force) at friction sign s: p dV/dL - F_fr s, F_fr = p dV/dL - F_tuned,
    with the fits already evaluated at p (Fmax(p), eps_max(p))."""
    t, gap, _ = branch_tension_fit_dp(p, fmax, 0.0, emax, 0.0, eps, s, r0, a, b, eps_ideal)
    return t, gap


@jit_inline
def branch_tension_fit_k(p, fmax, emax, k_eps, eps, s, r0, a, b):
    """branch_tension_fit with k = eps_ideal/eps_max at p already divided (tuned_force_fit_k)."""
    if p <= 0.0:
        return 0.0, 0.0
    f_vw = ideal_force_ab(p, eps, r0, a, b)
    gap = f_vw - tuned_force_fit_k(fmax, emax, k_eps, eps, a, b)
    if gap < 0.0:
        gap = 0.0
    return f_vw - gap * s, gap


@jit_inline
def branch_tension_fit_dp(p, fmax, dfmax, emax, demax, eps, s, r0, a, b, eps_ideal):
    """branch_tension_fit and d(tension)/dP, given the fits' slopes at p (0 where clipped)."""
    if p <= 0.0:
        return 0.0, 0.0, 0.0
    f_vw = ideal_force_ab(p, eps, r0, a, b)
    ft, dft = tuned_force_fit_dp(fmax, dfmax, emax, demax, eps, a, b, eps_ideal)
    gap = f_vw - ft
    dgap = f_vw / p - dft   # the virtual-work force is linear in P
    if gap < 0.0:
        gap = 0.0
        dgap = 0.0
    return f_vw - gap * s, gap, f_vw / p - dgap * s


@jit_inline
def branch_tension(p, eps, s, r0, a, b, eps_ideal, fmax_coef, emax_coef):
    return branch_tension_fit(p, poly(fmax_coef, p), poly(emax_coef, p), eps, s, r0, a, b, eps_ideal)


@jit_inline
def branch_tension_dp(p, eps, s, r0, a, b, eps_ideal, fmax_coef, emax_coef):
    """(tension, d tension / dP) on the branch of sign s: the fits and their slopes in one pass."""
    fmax, dfmax = poly_dx(fmax_coef, p)
    emax, demax = poly_dx(emax_coef, p)
    t, _, dt = branch_tension_fit_dp(p, fmax, dfmax, emax, demax, eps, s, r0, a, b, eps_ideal)
    return t, dt


@jit
def hysteretic_tension(p, eps, v_short, r0, alpha0, a, b, eps_ideal, fmax_coef, emax_coef, v_slip):
    """Tension of a pressurised fiber with dry braid friction; returns (tension, friction power).

    Tondu & Lopez (2000), "Modeling and control of McKibben artificial muscle robot
    actuators", IEEE Control Systems Magazine 20(2):15-38: braid-on-bladder and
    thread-on-thread contact adds a Coulomb friction force that opposes the motion, so
    the contraction curve lies below and the stretch curve above the frictionless
    (virtual-work) curve p dV/dL. Here the frictionless curve is the pantograph virtual
    work, the contraction branch is the tuned fit (Seed Eqs. 6-7), and the friction
    magnitude is their gap, F_fr = p dV/dL - F_tuned >= 0 (fiber validation keeps the
    fit below virtual work). The stretch branch is then p dV/dL + F_fr (symmetric dry
    friction, as in Tondu & Lopez's model). The sign function is regularised as
    tanh(v / v_slip) so the force is continuous through v = 0 for the explicit step.
    Friction power F_fr tanh(v/v_slip) v >= 0 at every speed: no cycle can return more
    fluid energy than the work put in.
    """
    s = friction_sign(v_short, v_slip)
    tension, gap = branch_tension(p, eps, s, r0, a, b, eps_ideal, fmax_coef, emax_coef)
    return tension, gap * s * v_short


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
