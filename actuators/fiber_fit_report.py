"""The fiber fit's report and the `fiber` block of rig.json it writes (see fiber_fit.py).

Parameters are given in the units of FiberParams (fit coefficients per Pa^k), each with its
sd and 95 % interval; those the data cannot identify carry the reason instead of a number.
The block is written only when every parameter it needs is fitted or stated, and it is
validated by actuators.fiber.validate_fiber, the same check every fiber passes.
"""
from __future__ import annotations

import math

import numpy as np

from .fiber import FiberParams, validate_fiber
from .fiber_fit_identify import RANK_TOL, REL_CI_MAX
from .fiber_fit_model import GEOM, force_series
from .fiber_fit_intervals import Z95, curve_band
from .fiber_test_data import Test
from .params import PolyFit


def _param_entry(value, sd, scale=1.0, reason=None):
    v, s = value * scale, sd * scale
    if not math.isfinite(s):   # no finite variance (fiber_fit_intervals.covariance): a reason, not an interval
        return {"value": v, "sd": None, "ci95": None, "reason": reason}
    return {"value": v, "sd": s, "ci95": [v - Z95 * s, v + Z95 * s]}


def report(model, r, cov, sd, sv, s2, flags, geom_flags, sources, grid, tests, spec, first_pass) -> dict:
    """{fiber: the rig.json block or None, fit: parameters with intervals, what is not identified, residuals}."""
    fc, ec, gv = model.unpack(r.x)
    d = model.deg + 1
    scale = model.p_ref ** -np.arange(d)
    params = {}
    for i, name in enumerate(model.names[:2 * d]):
        params[name] = _param_entry(r.x[i], sd[i], scale[i % d], flags.get(name))
    unident = []
    for g in GEOM:
        stated = getattr(spec, g)
        if sources[g] == "fitted":
            i = 2 * d + model.free_geom.index(g)
            e = _param_entry(r.x[i], sd[i], reason=flags.get(g))
            e["source"] = "fitted"
            if stated is not None:
                e["stated"] = stated
                if e["ci95"] is not None:   # without an interval there is no within-interval verdict
                    e["stated_within_ci95"] = bool(e["ci95"][0] <= stated <= e["ci95"][1])
            params[g] = e
        else:
            used = gv[g] if sources[g] in ("specimen", "default") else None
            params[g] = {"value": used, "source": sources[g], "reason": geom_flags[g]}
            unident.append({"parameter": g, "reason": geom_flags[g],
                            "used": {"specimen": "the specimen's stated value",
                                     "default": f"the FiberParams default {used:g}" if used is not None else ""}
                            .get(sources[g], "nothing: not given")})
    for key in ("blocked_force_fit", "free_strain_fit"):
        if key in flags:
            unident.append({"parameter": key, "reason": flags[key], "used": "nothing"})
    curves = {}
    for which, key, unit in (("blocked", "blocked_force_N", "N"), ("strain", "free_strain", "1")):
        val, half = curve_band(model, r.x, cov, which, grid)
        curves[key] = {"pressure_Pa": grid.tolist(), "value": val.tolist(), "ci95_half": half.tolist()}
    fit_min = spec.fit_min_Pa if spec.fit_min_Pa is not None else float(grid[0])
    rating = spec.rating_Pa if spec.rating_Pa is not None else float(grid[-1])
    missing = [u["parameter"] for u in unident if u["used"].startswith("nothing")]
    block = None
    if not missing:
        fiber = FiberParams(r0_m=gv["r0_m"], l0_m=spec.l0_m, alpha0_deg=gv["alpha0_deg"],
                            blocked_force_fit=PolyFit(tuple(fc), "N"), free_strain_fit=PolyFit(tuple(ec), "1"),
                            fit_min_Pa=fit_min, rating_Pa=rating, friction_slip_m_s=gv["friction_slip_m_s"])
        validate_fiber(fiber, spec.source)
        block = fiber_block(fiber)
    # among the parameters with a finite variance; the others have no correlation to report
    seen = np.flatnonzero(np.isfinite(sd))
    corr = cov[np.ix_(seen, seen)] / np.outer(np.maximum(sd[seen], 1e-300), np.maximum(sd[seen], 1e-300))
    np.fill_diagonal(corr, 0.0)
    k = np.unravel_index(int(np.argmax(np.abs(corr))), corr.shape) if corr.size > 1 else None
    report = {
        "method": ("weighted least squares, scipy.optimize.least_squares (trf); force and flow residual groups "
                   "each weighted by their own residual RMS; covariance from the Jacobian at the solution, sandwich "
                   "form (equal to s^2 (J^T J)^-1 for equal variances); 95 % intervals +-1.96 sd"),
        "identifiability_rule": {"rank_tol": RANK_TOL, "rel_ci95_max": REL_CI_MAX},
        "parameters": params,
        "unidentifiable": unident,
        "incomplete": missing,
        # every interval above is conditional on these (held at the specimen's or the default value)
        "held_fixed": {g: gv[g] for g in GEOM if sources[g] in ("specimen", "default")},
        "conditional_on_placeholder": ([] if sources["alpha0_deg"] != "unidentifiable" else
                                       ["every fit above: alpha0 is neither identified nor stated"]),
        "curves": curves,
        "residuals": dict(model.nrmse_groups(r.x), **_branch_rms(model, r.x)),
        "s2": s2,
        "singular_values": sv.tolist(),
        "max_correlation": ({"value": float(corr[k]), "between": [model.names[seen[k[0]]], model.names[seen[k[1]]]]}
                            if k is not None else {"value": None, "between": []}),
        "tests": [_test_summary(t, model, r.x) for t in tests],
        "first_pass": first_pass,
        "pressure_scale_Pa": model.p_ref,
    }
    return {"fiber": block, "fit": report}


def _test_summary(t: Test, model, th) -> dict:
    fc, ec, g = model.unpack(th)
    pred = force_series(t.pressure_Pa, t.eps, t.active_fibers.astype(float), math.radians(g["alpha0_deg"]), fc, ec)
    res = t.force_N - pred
    out = {"name": t.name, "kind": t.kind, "samples": int(t.time_s.size),
           "pressure_median_Pa": float(np.median(t.pressure_Pa)),
           "contraction_range_m": [float(np.min(t.contraction_m)), float(np.max(t.contraction_m))],
           "force_rms_residual_N": float(np.sqrt(np.mean(res[t.direction >= 0] ** 2))) if np.any(t.direction >= 0)
           else None}
    length = t.direction < 0
    if np.any(length):
        fmax = np.mean(_polyval(fc, t.pressure_Pa[length]) * t.active_fibers[length])
        out["lengthening_mean_excess_N"] = float(np.mean(res[length]))
        out["lengthening_mean_excess_rel_Fmax"] = float(np.mean(res[length]) / max(fmax, 1e-300))
    return out


def _branch_rms(model, th) -> dict:
    """RMS force residual of the fitted loop on each branch (held samples read as contraction)."""
    res = model.predict_force(th) - model.F
    out = {}
    for name, sel in (("shortening", model.branch > 0), ("lengthening", model.branch < 0), ("held", model.held)):
        if sel.any():
            out[f"force_rms_{name}_N"] = float(np.sqrt(np.mean(res[sel] ** 2)))
    return out


def _polyval(coef, P):
    return np.polynomial.polynomial.polyval(P, coef)


def fiber_block(f: FiberParams) -> dict:
    """The `fiber` block of rig.json (tools/diagnosis/dyno/trial_set.py reads it)."""
    return {"r0_m": f.r0_m, "l0_m": f.l0_m, "alpha0_deg": f.alpha0_deg,
            "blocked_force_fit": {"kind": "poly", "coef": list(f.blocked_force_fit.coef)},
            "free_strain_fit": {"kind": "poly", "coef": list(f.free_strain_fit.coef)},
            "fit_min_Pa": f.fit_min_Pa, "rating_Pa": f.rating_Pa, "friction_slip_m_s": f.friction_slip_m_s}
