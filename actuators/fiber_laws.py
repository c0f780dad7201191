"""The fiber's force and volume laws (Seed Eqs. 2-7) and its braid friction (Tondu & Lopez).

Scalar kernels over plain floats in SI (and the coefficient arrays of the measured fits), so
the same code runs in numpy paths, the plain-Python reference and the compiled steps.
Sign conventions (../shared/CONVENTIONS.md): strain eps = (l0 - l)/l0 > 0 when the muscle
contracts; tension > 0.
"""
from __future__ import annotations

import math

from .jit_modes import jit, jit_inline

# Angle at which a McKibben muscle produces no force at rest: cos^2 = 1/3.
MAGIC_ANGLE_RAD = math.acos(1.0 / math.sqrt(3.0))

# The fits are cubics in four slots (bundle_params.FIT_SLOTS), but the compiled steps see the slots
# as a slice of runtime length: the loops below ran as loops, a counter and a branch per term of
# each fit in every Newton step. The four-term case is written out in the loop's own operations
# and order (the first term still 0 x + c3), so it gives the loop's result bit for bit.
#
# A linear fit padded with zeros (the default fiber's two fits) takes one multiply-add instead of
# four, with the loop's result bit for bit: at a finite x the two zero terms leave a signed zero,
# and a signed zero plus c1 != 0 is exactly c1, so the loop's value is c1 x + c0 and its slope
# exactly c1. (At an infinite or NaN x, 0 x is NaN, and c1 = 0 leaves a zero whose sign the terms
# decide: those go through the written-out form.) Each Newton step of the pressure solve
# evaluates both fits, one after the other on its chain of dependent operations.
@jit_inline
def _padded_linear(coef, x):
    return coef[3] == 0.0 and coef[2] == 0.0 and coef[1] != 0.0 and abs(x) < math.inf


@jit_inline
def poly(coef, x):
    """Horner evaluation of sum_k coef[k] x^k."""
    if coef.shape[0] == 4:
        if _padded_linear(coef, x):
            return coef[1] * x + coef[0]
        return (((0.0 * x + coef[3]) * x + coef[2]) * x + coef[1]) * x + coef[0]
    acc = 0.0
    for k in range(coef.shape[0] - 1, -1, -1):
        acc = acc * x + coef[k]
    return acc


@jit_inline
def poly_dx(coef, x):
    """(sum_k coef[k] x^k, its derivative in x) by Horner together; the value is poly's, bit for bit."""
    if coef.shape[0] == 4:
        if _padded_linear(coef, x):
            return coef[1] * x + coef[0], coef[1]
        a3 = 0.0 * x + coef[3]
        d3 = 0.0 * x + 0.0
        a2 = a3 * x + coef[2]
        d2 = d3 * x + a3
        a1 = a2 * x + coef[1]
        d1 = d2 * x + a2
        return a1 * x + coef[0], d1 * x + a1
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
def branch_law(f_vw, ft, s):
    """(tension, friction force) at friction sign s from the two forces at one pressure and strain:
    the virtual work p dV/dL and the tuned fit. F_fr = p dV/dL - F_tuned (never negative), tension
    p dV/dL - F_fr s. The branch is written here only: branch_tension_fit_k and
    branch_tension_fit_dp take their value from it."""
    gap = f_vw - ft
    if gap < 0.0:
        gap = 0.0
    return f_vw - gap * s, gap


@jit_inline
def branch_tension_fit_k(p, fmax, emax, k_eps, eps, s, r0, a, b):
    """branch_tension_fit with k = eps_ideal/eps_max at p already divided (tuned_force_fit_k)."""
    if p <= 0.0:
        return 0.0, 0.0
    return branch_law(ideal_force_ab(p, eps, r0, a, b), tuned_force_fit_k(fmax, emax, k_eps, eps, a, b), s)


@jit_inline
def branch_tension_fit_dp(p, fmax, dfmax, emax, demax, eps, s, r0, a, b, eps_ideal):
    """branch_tension_fit and d(tension)/dP, given the fits' slopes at p (0 where clipped).

    The value is branch_law's, from the same two forces branch_tension_fit_k gives it; the
    tuned force and its slope come together from tuned_force_fit_dp (whose value is
    tuned_force_fit_k's), so that neither force is evaluated twice: calling
    branch_tension_fit_k for the value and tuned_force_fit_dp for the slope would evaluate the
    tuned force (two divisions) twice in each Newton step, unless LLVM merged them."""
    if p <= 0.0:
        return 0.0, 0.0, 0.0
    f_vw = ideal_force_ab(p, eps, r0, a, b)
    ft, dft = tuned_force_fit_dp(fmax, dfmax, emax, demax, eps, a, b, eps_ideal)
    t, gap = branch_law(f_vw, ft, s)
    # the slope: p dV/dL is linear in P; the gap's slope is zero where branch_law clips the gap
    dgap = 0.0 if f_vw - ft < 0.0 else f_vw / p - dft
    return t, gap, f_vw / p - dgap * s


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
