"""Characterize one fiber from tensile-tester tests: the fiber law's parameters, with intervals.

A test is a record of one fiber (or n identical ones in parallel) on a tester: time,
contraction (l0 - l), total tension, pressure and optionally the flow into it. Isobaric
tests hold the pressure and sweep the contraction; isometric tests hold the contraction
and sweep the pressure. The model fitted is the one the whole project runs:

    tuned (contraction) curve  F_t = Fmax(P) [a(1 - k eps)^2 - b]/(a - b), k = eps_ideal/eps_max(P)
    moving fiber               kernels.hysteretic_tension: F_vw - (F_vw - F_t) tanh(v / v_slip),
                               F_vw = pi r0^2 P [a(1 - eps)^2 - b] (virtual work)
    flow                       n l0 pi r0^2 [a(1 - eps)^2 - b] deps/dt

Parameters: the polynomial coefficients of Fmax(P) and eps_max(P) (pressure scaled by the
largest tested pressure so the columns are commensurate), alpha0, r0 and the friction's
slip speed v_slip. The tuned curve alone does not depend on r0, and on alpha0 only through
its curvature c = a eps_ideal^2/(a - b) (F_t/Fmax = (1 - u)(1 - c u), u = eps/eps_max); the
loop (through F_vw) and the volume depend on both strongly. Moving samples are fitted with
the loop at their measured speed, both branches; held samples (isometric tests) as the
contraction branch (see `force_samples` for why).

Method: weighted least squares (scipy.optimize.least_squares, trust-region reflective),
each residual group (force; flow) weighted by its own noise level, re-estimated from the
group's residuals after a first pass. Covariance from the Jacobian J at the solution, in
the sandwich form (J^T J)^-1 J^T diag(r^2) J (J^T J)^-1 N/(N - rank), which is s^2 (J^T J)^-1
when all residuals share one variance; 95 % intervals are +-1.96 sd (asymptotic normal). A
parameter along a direction J does not resolve at all has no finite variance (see
fiber_fit_intervals.covariance).
Flow residuals are taken on every w-th sample, w the derivative window, so that they are
close to independent.

Identifiability, decided from the data and never from the test type: a parameter that the
residuals do not depend on, or that sits in a near-null direction of the column-normalised
Jacobian (singular-value ratio below RANK_TOL), or whose 95 % interval is wider than
REL_CI_MAX of its value (alpha0, r0, v_slip; for the fits: of the curve over the tested
pressures; both in fiber_fit_identify.py), is reported as unidentifiable with the reason,
never as a number. An unidentifiable alpha0 or r0 is then held at the specimen's stated
value (if it states one), v_slip at the specimen's or FiberParams' default, and the rest
refitted conditional on them; the report says so (`held_fixed`).

This module runs the fit. The model it fits (parameters, predictions, bounds) is in
fiber_fit_model.py, the covariance and bands in fiber_fit_intervals.py, the rules above in
fiber_fit_identify.py, the report in fiber_fit_report.py. Imports run one way: the model and
the intervals import none of the others, the rules import those two, the report those
three, and this module all four.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from . import kernels as K
from .errors import InputError
from .fiber import FiberParams
from .fiber_fit_identify import identifiability
from .fiber_fit_intervals import residual_dof
from .fiber_fit_model import GEOM, Model, Spec, bounds, flow_series, initial
from .fiber_fit_report import report
from .fiber_test_data import Test, force_samples, prepare


def _solve(model: Model, th0):
    lo, hi = bounds(model)
    fin = np.isfinite(lo)
    th0 = np.array(th0, dtype=float)
    th0[fin] = np.clip(th0[fin], lo[fin] * (1 + 1e-9), hi[fin] * (1 - 1e-9))
    r = least_squares(model.residuals, th0, bounds=(lo, hi), x_scale="jac", method="trf",
                      xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=400)
    # re-weight each group by its own residual RMS (dof-corrected) and solve again. dof cancels in
    # the groups' relative weight, and the weights' common scale cancels in the solution and in the
    # sandwich covariance, but it sets the reported s2: counted as covariance() counts it
    # (N - rank, not N - p) so that s2 is ~1 on a rank-deficient Jacobian too
    nf = model.n_force()
    res = r.fun
    dof = residual_dof(r.jac)
    model.sig_f *= math.sqrt(float(np.sum(res[:nf] ** 2)) / max(nf * dof / res.size, 1))
    if res.size > nf:
        nq = res.size - nf
        model.sig_q *= math.sqrt(float(np.sum(res[nf:] ** 2)) / max(nq * dof / res.size, 1))
    return least_squares(model.residuals, r.x, bounds=(lo, hi), x_scale="jac", method="trf",
                         xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=400)


def _initial_r0(tests, l0_m: float, alpha0_deg: float) -> float:
    """r0 from the flow by linear regression of q on n l0 pi [a(1-eps)^2 - b] deps/dt (r0^2 linear)."""
    xs, ys = [], []
    for t in tests:
        if t.flow_m3_s is None or t.kind == "isometric":
            continue
        xs.append(flow_series(t.eps, t.eps_dot, t.active_fibers.astype(float), 1.0, l0_m, math.radians(alpha0_deg)))
        ys.append(t.flow_m3_s)
    if not xs:
        return 0.01
    x, y = np.concatenate(xs), np.concatenate(ys)
    r2 = float(np.dot(x, y) / max(np.dot(x, x), 1e-300))
    return math.sqrt(r2) if r2 > 0 else 0.01


NOT_SEEN = {"alpha0_deg": "the residuals do not depend on it",
            "r0_m": "the residuals do not depend on it (no flow and no moving fiber in these tests: a held fiber "
                    "reads the tuned curve, which has no r0)",
            "friction_slip_m_s": "no moving fiber in these tests"}


def _r0_from_force(tests, alpha0_deg: float) -> float:
    """A starting r0 from the largest force per unit pressure, taking kF ~ 0.85 (a typical tuned fit)."""
    a, b = K.fiber_ab(math.radians(alpha0_deg))
    slope = max(float(np.max(t.force_N / np.maximum(t.active_fibers, 1) / np.maximum(t.pressure_Pa, 1.0)))
                for t in tests)
    return math.sqrt(max(slope, 1e-12) / (0.85 * math.pi * (a - b)))


def _pressure_grid(tests, p_ref):
    """Where the fits are judged: the tested pressure range (above 10 % of the largest)."""
    allp = np.concatenate([t.pressure_Pa for t in tests])
    lo = max(float(np.percentile(allp, 2)), 0.1 * p_ref)
    hi = float(np.percentile(allp, 99.5))
    return np.linspace(lo, max(hi, lo), 16)


def fit(tests: list[Test], spec: Spec) -> dict:
    """Fit the tuned model to the tests; returns the fiber block (or None) and the report."""
    if not tests:
        raise InputError("tests", 0, ">= 1 test CSV", spec.source)
    if spec.degree not in (1, 2, 3):
        raise InputError("--degree", spec.degree, "1, 2 or 3 (the fits are polynomials in P, at most cubic)")
    for t in tests:
        prepare(t, spec.l0_m)
    has_flow = any(t.flow_m3_s is not None and t.kind != "isometric" for t in tests)
    moving = any(t.kind != "isometric" and force_samples(t).any() for t in tests)
    alpha_start = spec.alpha0_deg if spec.alpha0_deg is not None else 25.0
    geom = {"alpha0_deg": alpha_start,
            "r0_m": spec.r0_m if spec.r0_m is not None else (_initial_r0(tests, spec.l0_m, alpha_start)
                                                             if has_flow else _r0_from_force(tests, alpha_start)),
            "friction_slip_m_s": (spec.friction_slip_m_s if spec.friction_slip_m_s is not None
                                  else FiberParams().friction_slip_m_s)}
    # a moving fiber's tension is the loop about virtual work, pi r0^2 P [a(1-eps)^2 - b]: r0 and the
    # friction's slip speed enter; a held one reads the tuned curve, which has neither
    free = {"alpha0_deg": True, "r0_m": has_flow or moving, "friction_slip_m_s": moving}
    model = Model(tests, spec, free, geom)
    grid = _pressure_grid(tests, model.p_ref)
    r = _solve(model, initial(model))
    cov, sd, sv, s2, flags = identifiability(model, r, grid)
    first_pass = {"names": list(model.names), "value": r.x.tolist(), "flags": dict(flags),
                  "singular_values": sv.tolist()}
    sources = {}
    geom_flags = {}
    refit = False
    for g in GEOM:
        stated = getattr(spec, g)
        if g in flags or not free[g]:
            geom_flags[g] = flags.get(g, NOT_SEEN[g])
            free[g] = False
            refit = refit or g in model.free_geom
            if stated is not None:
                geom[g] = stated
                sources[g] = "specimen"
            elif g == "friction_slip_m_s":
                geom[g] = FiberParams().friction_slip_m_s
                sources[g] = "default"
            else:
                sources[g] = "unidentifiable"
                if g == "r0_m" and not moving:
                    geom[g] = None
        else:
            sources[g] = "fitted"
    if refit:
        _, _, g_now = model.unpack(r.x)
        if sources["alpha0_deg"] == "unidentifiable":
            # a placeholder so the rest can be refitted; never reported, and the report marks
            # every fit as conditional on it (no block is written)
            geom["alpha0_deg"] = g_now["alpha0_deg"]
        model = Model(tests, spec, free, geom)
        th0 = np.concatenate([r.x[:2 * (spec.degree + 1)], [g_now[g] for g in model.free_geom]])
        r = _solve(model, th0)
        cov, sd, sv, s2, flags = identifiability(model, r, grid)
    return report(model, r, cov, sd, sv, s2, flags, geom_flags, sources, grid, tests, spec, first_pass)
