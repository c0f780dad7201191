"""The bundle's pressure solve: Newton on the analytic slope, safeguarded (actuators/fiber_pressure.py)."""
import numba
import numpy as np
import pytest

from mckibben_biped.actuators import fiber_pressure as FP
from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.fiber import FiberParams
from mckibben_biped.actuators.units import psi_to_Pa

P_MAX = psi_to_Pa(300.0)
FIB = FiberParams()
A, B = K.fiber_ab(FIB.alpha0_rad)
EI = K.ideal_free_strain(FIB.alpha0_rad)
FC, EC = FIB.blocked_force_fit.as_array(), FIB.free_strain_fit.as_array()


def _t(p, eps, s):
    return K.branch_tension(p, eps, s, FIB.r0_m, A, B, EI, FC, EC)[0]


@pytest.mark.parametrize("s", [-1.0, -0.3, 0.0, 0.7, 1.0])
@pytest.mark.parametrize("eps", [0.0, 0.05, 0.12, 0.2])
def test_slope_is_the_derivative_of_the_tension(eps, s):
    """branch_tension_dp's slope against a central difference of branch_tension, and its value
    is branch_tension's bit for bit."""
    for p in np.linspace(0.05, 1.0, 12) * P_MAX:
        t, dt = K.branch_tension_dp(p, eps, s, FIB.r0_m, A, B, EI, FC, EC)
        assert t == _t(p, eps, s)
        h = 1e-4 * p
        fd = (_t(p + h, eps, s) - _t(p - h, eps, s)) / (2 * h)
        assert dt == pytest.approx(fd, rel=1e-5, abs=1e-12)


@pytest.mark.parametrize("s", [-1.0, 0.0, 1.0])
@pytest.mark.parametrize("eps", [0.0, 0.08, 0.16])
def test_solve_meets_the_force_from_any_guess(eps, s):
    """From no guess, a near guess and a far one, the pressure's tension meets the force within
    the stated 1e-10 of it (a few 1e-12 more where Newton stops on its step size)."""
    t_max = _t(P_MAX, eps, s)
    assert t_max > 0
    for frac in (0.01, 0.3, 0.9):
        force = frac * t_max
        for guess in (0.0, 0.5 * P_MAX, 0.999 * P_MAX, 1e-3 * P_MAX):
            p = K.pressure_for_tension_s(force, eps, s, FIB.r0_m, A, B, EI, FC, EC, P_MAX, guess)
            assert 0.0 < p < P_MAX
            assert abs(_t(p, eps, s) - force) <= 1e-9 * force
    # more than p_max can give: p_max; no pull wanted: 0
    assert K.pressure_for_tension_s(1.5 * t_max, eps, s, FIB.r0_m, A, B, EI, FC, EC, P_MAX, 0.5 * P_MAX) == P_MAX
    assert K.pressure_for_tension_s(-1.0, eps, s, FIB.r0_m, A, B, EI, FC, EC, P_MAX, 0.5 * P_MAX) == 0.0


def test_solve_takes_few_evaluations_from_the_last_answer():
    """Warm-started along a slowly moving demand, the solve needs about two slope evaluations
    (counted through the interpreted solver; the compiled one runs the same code)."""
    calls = {"n": 0}
    orig = FP.branch_tension_dp   # the name the solver's module looks up

    def counted(*a):
        calls["n"] += 1
        return orig(*a)
    FP.branch_tension_dp = counted
    try:
        p, eps = 0.0, 0.05
        forces = 40.0 + 20.0 * np.sin(np.linspace(0.0, 2 * np.pi, 500))   # N, 0.5 s of a 1 Hz demand
        for f in forces:
            p = K.pressure_for_tension_s.py_func(f, eps, 1.0, FIB.r0_m, A, B, EI, FC, EC, P_MAX, p)
            assert abs(_t(p, eps, 1.0) - f) <= 1e-9 * f
    finally:
        FP.branch_tension_dp = orig
    assert forces.size <= calls["n"] < 3.0 * forces.size   # at least one evaluation each, fewer than three


@numba.njit
def _cubic(x, args):
    (c,) = args
    return x * x * x - c


def test_illinois_brackets_the_root_and_stops_on_either_rule():
    """kernels.illinois, the bracketed solver of the pressure solve and the supply node: on
    x^3 - 2 in [0, 2] it stops on the residual tolerance or on the bracket's width, and when
    out of iterations says so and hands back the bracket's upper end, still above the root."""
    root = 2.0 ** (1.0 / 3.0)
    x, hi, ok = K.illinois(_cubic, (2.0,), 0.0, 2.0, -2.0, 6.0, 1e-12, 0.0, 0.0, 100)
    assert ok and abs(x ** 3 - 2.0) <= 1e-12 and hi >= root
    x, hi, ok = K.illinois(_cubic, (2.0,), 0.0, 2.0, -2.0, 6.0, 0.0, 0.0, 1e-6, 100)
    assert ok and abs(x - root) <= 1e-6 * 2.0
    x, hi, ok = K.illinois(_cubic, (2.0,), 0.0, 2.0, -2.0, 6.0, 0.0, 0.0, 0.0, 3)
    assert not ok and 0.0 < x < 2.0 and root <= hi <= 2.0
    # plain regula falsi would keep one end fixed at 2 for many steps; the Illinois rule does not
    _, hi, ok = K.illinois(_cubic, (2.0,), 0.0, 2.0, -2.0, 6.0, 0.0, 0.0, 0.0, 12)
    assert hi < 1.3


@pytest.mark.parametrize("p", [psi_to_Pa(15.0), 0.5 * P_MAX, P_MAX])
def test_fits_with_k_divided_once_are_the_same_arithmetic(p):
    """tuned_force_fit_k and branch_tension_fit_k (k = eps_ideal/eps_max divided once, as
    bundle_row stores it for the nominal supply and the return) give tuned_force_fit's and
    branch_tension_fit's values bit for bit, inside the free strain, beyond it and below zero."""
    fmax, emax = FIB.blocked_force_fit(p), FIB.free_strain_fit(p)
    k = EI / emax
    for eps in np.concatenate([np.linspace(-0.05, 1.2 * emax, 57), [emax, 0.0]]):
        assert K.tuned_force_fit_k(fmax, emax, k, eps, A, B) == K.tuned_force_fit(fmax, emax, eps, A, B, EI)
        for s in (-1.0, -0.4, 0.0, 0.9):
            assert K.branch_tension_fit_k(p, fmax, emax, k, eps, s, FIB.r0_m, A, B) == \
                K.branch_tension_fit(p, fmax, emax, eps, s, FIB.r0_m, A, B, EI)


def test_friction_sign_is_odd_bit_for_bit():
    """The robot's step gives an antagonist pair's second bundle minus the first one's friction
    sign (their tendons move at exactly opposite speeds): that needs tanh(-x) == -tanh(x) exactly,
    over the speeds a joint sees and across the saturation."""
    v = np.concatenate([np.geomspace(1e-9, 50.0, 4001), np.linspace(0.0, 0.2, 2001)])
    for vs in (0.02, 0.003):
        s_pos = np.array([K.friction_sign(x, vs) for x in v])
        s_neg = np.array([K.friction_sign(-x, vs) for x in v])
        assert np.array_equal(s_neg, -s_pos)
        assert np.array_equal(np.signbit(s_neg), np.signbit(-s_pos))


@pytest.mark.parametrize("p", [psi_to_Pa(15.0), 0.5 * P_MAX, P_MAX, 0.0])
def test_slope_form_gives_the_branch_value_bit_for_bit(p):
    """branch_tension_fit_dp (the pressure solve's Newton evaluation) takes its value from the
    same branch law as branch_tension_fit_k: the same tension and friction force bit for bit,
    inside the free strain, beyond it (the gap clipped) and below zero strain."""
    fmax, emax = FIB.blocked_force_fit(p), FIB.free_strain_fit(p)
    dfmax, demax = 0.37 * fmax / max(p, 1.0), -0.11 * emax / max(p, 1.0)   # any slopes: the value must not see them
    for eps in np.concatenate([np.linspace(-0.05, 1.2 * emax, 57), [emax, 0.0]]):
        for s in (-1.0, -0.4, 0.0, 0.9):
            t, gap, _ = K.branch_tension_fit_dp(p, fmax, dfmax, emax, demax, eps, s, FIB.r0_m, A, B, EI)
            assert (t, gap) == K.branch_tension_fit_k(p, fmax, emax, EI / emax, eps, s, FIB.r0_m, A, B)


def _horner_loop(coef, x):
    """poly_dx's loop, term by term in plain Python floats (the same IEEE operations)."""
    acc, der = 0.0, 0.0
    for c in reversed([float(v) for v in coef]):
        der = der * x + acc
        acc = acc * x + c
    return acc, der


def test_four_term_fits_give_the_loop_result_bit_for_bit():
    """poly and poly_dx write the four-slot case out (the compiled step's cubic fits), and a padded
    linear fit as one multiply-add: the same value and slope as the loop over the terms, bit for
    bit, for the fiber's own (linear) fits, random cubics and padded lines with zeros of either
    sign, at pressures over and beyond the range, tiny and huge, zero of either sign, inf and NaN;
    other lengths still go through the loop."""
    rng = np.random.default_rng(7)
    # the fiber's fits padded to the four slots, as bundle_params.bundle_row lays them out
    coefs = [np.pad(c, (0, 4 - len(c))) for c in (FC, EC)] + [rng.normal(size=4) * 10.0 ** rng.uniform(-12, 3, size=4) for _ in range(20)]
    # padded linear fits (their one multiply-add), with zeros of either sign, and the cases that
    # must not take it: c1 = 0 of either sign, a nonzero c2 or c3
    for c0, c1 in ((2.5, -3e-6), (-1e-3, 4.0), (0.0, 1.0), (-0.0, -2.0), (7.0, 0.0), (7.0, -0.0), (-0.0, -0.0)):
        for c2, c3 in ((0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (1e-300, 0.0), (0.0, -1e-300)):
            coefs.append(np.array([c0, c1, c2, c3]))
    xs = np.concatenate([np.linspace(-2.0, 2.0, 41) * P_MAX, rng.uniform(-1e9, 1e9, 200),
                         [0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, np.inf, -np.inf, np.nan]])
    for coef in coefs:
        coef = np.ascontiguousarray(coef, dtype=float)
        assert coef.shape == (4,)
        for x in xs:
            want = np.array(_horner_loop(coef, float(x)))
            got = np.array(K.poly_dx(coef, x))
            assert got.tobytes() == want.tobytes(), (coef, x)
            assert np.float64(K.poly(coef, x)).tobytes() == want[:1].tobytes()
    for n in (1, 2, 3, 5):
        coef = rng.normal(size=n)
        assert np.array(K.poly_dx(coef, 0.37)).tobytes() == np.array(_horner_loop(coef, 0.37)).tobytes()
