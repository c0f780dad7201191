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
pressures), is reported as unidentifiable with the reason, never as a number. An
unidentifiable alpha0 or r0 is then held at the specimen's stated value (if it states one),
v_slip at the specimen's or FiberParams' default, and the rest refitted conditional on
them; the report says so (`held_fixed`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from . import kernels as K
from .errors import InputError
from .fiber import FiberParams
from .fiber_fit_intervals import Z95, covariance, curve_band, residual_dof
from .fiber_test_data import Test, force_samples, prepare, steady_samples
from .kernels import jit_alloc

RANK_TOL = 1e-6     # singular-value ratio of the column-normalised Jacobian below which a direction is null
REL_CI_MAX = 0.10   # a 95 % interval wider than +-10 % of the value: not identified
ALPHA0_BOUNDS_DEG = (5.0, 54.0)
V_SLIP_BOUNDS = (1e-4, 1.0)   # m/s; FiberParams allows 0 (Coulomb), which has no derivative to fit
# geometric and friction parameters: fitted where the data see them, else stated or flagged
GEOM = ("alpha0_deg", "r0_m", "friction_slip_m_s")


@jit_alloc
def force_series(P, eps, n, alpha0, fcoef, ecoef):
    """n * kernels.tuned_force over samples (a loop, not a second formula)."""
    a, b = K.fiber_ab(alpha0)
    e_id = K.ideal_free_strain(alpha0)
    out = np.empty(P.shape[0])
    for i in range(P.shape[0]):
        out[i] = n[i] * K.tuned_force_ab(P[i], eps[i], a, b, e_id, fcoef, ecoef)
    return out


@jit_alloc
def tension_series(P, eps, v_short, n, held, r0, alpha0, fcoef, ecoef, v_slip):
    """n * the fiber's tension over samples: kernels.hysteretic_tension at the measured speed
    (both branches of the loop), or the tuned (contraction) branch where the fiber is held."""
    a, b = K.fiber_ab(alpha0)
    e_id = K.ideal_free_strain(alpha0)
    out = np.empty(P.shape[0])
    for i in range(P.shape[0]):
        if held[i]:
            out[i] = n[i] * K.tuned_force_ab(P[i], eps[i], a, b, e_id, fcoef, ecoef)
        else:
            out[i] = n[i] * K.hysteretic_tension(P[i], eps[i], v_short[i], r0, alpha0, a, b, e_id, fcoef, ecoef,
                                                 v_slip)[0]
    return out


@jit_alloc
def flow_series(eps, eps_dot, n, r0, l0, alpha0):
    out = np.empty(eps.shape[0])
    for i in range(eps.shape[0]):
        out[i] = n[i] * K.dvolume_deps(eps[i], r0, l0, alpha0) * eps_dot[i]
    return out


@dataclass
class Spec:
    """What the specimen sheet states: l0 always; r0 and alpha0 if known."""

    l0_m: float
    r0_m: float | None = None
    alpha0_deg: float | None = None
    fit_min_Pa: float | None = None
    rating_Pa: float | None = None
    friction_slip_m_s: float | None = None
    degree: int = 1
    source: str | None = None


class _Model:
    """Parameter vector <-> fits; residuals of the shortening branch."""

    def __init__(self, tests, spec: Spec, free_geom: dict, geom_value: dict):
        self.spec = spec
        self.deg = spec.degree
        sel = [force_samples(tt) for tt in tests]
        cat = lambda f: np.concatenate([f(tt)[s] for tt, s in zip(tests, sel)])
        self.P = cat(lambda tt: tt.pressure_Pa)
        self.eps = cat(lambda tt: tt.eps)
        self.n = cat(lambda tt: tt.active_fibers.astype(float))
        self.F = cat(lambda tt: tt.force_N)
        self.v = cat(lambda tt: tt.v_short)
        self.held = cat(lambda tt: np.full(tt.time_s.size, tt.kind == "isometric"))
        self.branch = cat(lambda tt: np.where(tt.kind == "isometric", 0.0, tt.direction))
        self.p_ref = float(max(np.max(tt.pressure_Pa) for tt in tests))
        fl = [tt for tt in tests if tt.flow_m3_s is not None and tt.kind != "isometric"]
        if fl:
            idx = [steady_samples(tt) for tt in fl]
            self.q_eps = np.concatenate([tt.eps[i] for tt, i in zip(fl, idx)])
            self.q_rate = np.concatenate([tt.eps_dot[i] for tt, i in zip(fl, idx)])
            self.q_n = np.concatenate([tt.active_fibers[i].astype(float) for tt, i in zip(fl, idx)])
            self.q = np.concatenate([tt.flow_m3_s[i] for tt, i in zip(fl, idx)])
        else:
            self.q = None
        self.names = ([f"blocked_force_fit.c{k}" for k in range(self.deg + 1)]
                      + [f"free_strain_fit.c{k}" for k in range(self.deg + 1)])
        self.free_geom = [g for g in GEOM if free_geom.get(g)]
        self.names += self.free_geom
        self.geom = dict(geom_value)
        # flow informs the fit only where r0 is free or stated (the volume scales with r0^2)
        self.use_flow = self.q is not None and ("r0_m" in self.free_geom or self.geom.get("r0_m") is not None)
        self.sig_f = max(float(np.max(np.abs(self.F))), 1e-9) * 0.01
        self.sig_q = None if self.q is None else max(float(np.max(np.abs(self.q))), 1e-300) * 0.01

    # coefficients are fitted in scaled pressure Ps = P/p_ref: c_k(Pa) = c_k(scaled) / p_ref^k
    def unpack(self, th):
        d = self.deg + 1
        scale = self.p_ref ** -np.arange(d)
        fc, ec = th[:d] * scale, th[d:2 * d] * scale
        g = dict(self.geom)
        for i, name in enumerate(self.free_geom):
            g[name] = th[2 * d + i]
        return fc, ec, g

    def predict_force(self, th):
        fc, ec, g = self.unpack(th)
        r0 = g["r0_m"] if g.get("r0_m") is not None else 0.01   # enters only moving samples, where it is free
        return tension_series(self.P, self.eps, self.v, self.n, self.held, r0, math.radians(g["alpha0_deg"]),
                              fc, ec, g["friction_slip_m_s"])

    def predict_flow(self, th):
        _, _, g = self.unpack(th)
        return flow_series(self.q_eps, self.q_rate, self.q_n, g["r0_m"], self.spec.l0_m,
                           math.radians(g["alpha0_deg"]))

    def residuals(self, th):
        r = (self.predict_force(th) - self.F) / self.sig_f
        if self.use_flow:
            r = np.concatenate([r, (self.predict_flow(th) - self.q) / self.sig_q])
        return r

    def n_force(self):
        return self.F.size

    def nrmse_groups(self, th):
        out = {"force_rms_N": float(np.sqrt(np.mean((self.predict_force(th) - self.F) ** 2)))}
        out["force_nrmse"] = out["force_rms_N"] / max(float(np.std(self.F)), 1e-300)
        if self.use_flow:
            rq = self.predict_flow(th) - self.q
            out["flow_rms_m3_s"] = float(np.sqrt(np.mean(rq ** 2)))
            out["flow_nrmse"] = out["flow_rms_m3_s"] / max(float(np.std(self.q)), 1e-300)
        return out


def _initial(model: _Model) -> np.ndarray:
    d = model.deg + 1
    alpha = model.geom.get("alpha0_deg", 25.0)
    e_id = K.ideal_free_strain(math.radians(alpha))
    # blocked force ~ the largest force per fiber against pressure through the origin
    per = model.F / np.maximum(model.n, 1.0)
    slope = float(np.max(per / np.maximum(model.P, 1e-9 * model.p_ref)))
    th = np.zeros(2 * d + len(model.free_geom))
    th[1 if d > 1 else 0] = slope * model.p_ref * (1.0 if d > 1 else 0.5)
    th[d] = 0.7 * e_id
    for i, name in enumerate(model.free_geom):
        th[2 * d + i] = model.geom[name]
    return th


def _bounds(model: _Model):
    d = model.deg + 1
    lo = np.full(2 * d + len(model.free_geom), -np.inf)
    hi = np.full_like(lo, np.inf)
    for i, name in enumerate(model.free_geom):
        if name == "alpha0_deg":
            lo[2 * d + i], hi[2 * d + i] = ALPHA0_BOUNDS_DEG
        elif name == "friction_slip_m_s":
            lo[2 * d + i], hi[2 * d + i] = V_SLIP_BOUNDS
        else:
            lo[2 * d + i], hi[2 * d + i] = 1e-5, 0.2
    return lo, hi


def _solve(model: _Model, th0):
    lo, hi = _bounds(model)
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


def identifiability(model: _Model, r, P_grid):
    cov, sv, vt, norms, s2 = covariance(r)
    flags = {}
    for i, name in enumerate(model.names):
        if norms[i] == 0:
            flags[name] = "the residuals do not depend on it" + (
                " (no flow through a moving fiber in these tests; the tuned force has no r0)"
                if name == "r0_m" else "")
    null = np.flatnonzero(sv < RANK_TOL * sv[0])
    for k in null:
        v = vt[k]
        members = [model.names[i] for i in np.flatnonzero(np.abs(v) > 0.2) if norms[i] > 0]
        for name in members:
            others = [m for m in members if m != name]
            flags.setdefault(name, "confounded with " + ", ".join(others) if others else "rank-deficient")
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    for i in np.flatnonzero(np.isinf(sd)):
        flags.setdefault(model.names[i], "the data do not determine it (a null direction of the Jacobian)")
    d = model.deg + 1
    for i, name in enumerate(model.free_geom):
        j = 2 * d + i
        val = r.x[j]
        if name not in flags and Z95 * sd[j] > REL_CI_MAX * abs(val):
            lo, hi = _bounds(model)
            at_bound = val <= lo[j] * (1 + 1e-6) or val >= hi[j] * (1 - 1e-6)
            flags[name] = (f"95 % interval +-{Z95 * sd[j]:.3g} around {val:.4g} is wider than {REL_CI_MAX:.0%}"
                           + (" (the estimate ran to its bound)" if at_bound else ""))
    for which, key in (("blocked", "blocked_force_fit"), ("strain", "free_strain_fit")):
        names = [n for n in model.names if n.startswith(key)]
        if any(n in flags for n in names):
            flags[key] = "; ".join(sorted({flags[n] for n in names if n in flags}))
            continue
        val, half = curve_band(model, r.x, cov, which, P_grid)
        rel = float(np.max(half / np.maximum(np.abs(val), 1e-300)))
        if rel > REL_CI_MAX:
            flags[key] = f"95 % band reaches +-{rel:.0%} of the curve over the tested pressures"
    return cov, sd, sv, s2, flags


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
    model = _Model(tests, spec, free, geom)
    grid = _pressure_grid(tests, model.p_ref)
    r = _solve(model, _initial(model))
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
        model = _Model(tests, spec, free, geom)
        th0 = np.concatenate([r.x[:2 * (spec.degree + 1)], [g_now[g] for g in model.free_geom]])
        r = _solve(model, th0)
        cov, sd, sv, s2, flags = identifiability(model, r, grid)
    from .fiber_fit_report import report   # the report reads this module's model
    return report(model, r, cov, sd, sv, s2, flags, geom_flags, sources, grid, tests, spec, first_pass)
