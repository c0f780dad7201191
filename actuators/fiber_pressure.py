"""The fiber's inverse law: the pressure at which its tension meets a wanted force."""
from __future__ import annotations

from .fiber_laws import branch_tension, branch_tension_dp, fiber_ab, friction_sign, ideal_force_ab, ideal_free_strain
from .jit_modes import jit, jit_inline
from .root_finding import illinois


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


@jit
def pressure_for_force(force, eps, r0, alpha0, fmax_coef, emax_coef, p_max):
    """Pressure for the tuned (shortening) branch: pressure_for_tension while shortening in
    the Coulomb limit (v_slip = 0), where the tension is exactly the tuned force."""
    a, b = fiber_ab(alpha0)
    return pressure_for_tension(force, eps, 1.0, r0, alpha0, a, b, ideal_free_strain(alpha0),
                                fmax_coef, emax_coef, 0.0, p_max)
