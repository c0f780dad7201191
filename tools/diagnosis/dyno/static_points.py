"""Static force maps: equilibria at fixed lengths and pressures, with no time axis.

A published force map (force at each held length and pressure, read once the muscle has
settled) is a set of static points, not a time series. rig.json declares it with

  "static_points": {"force_floor_N": <float>, "floor_basis": "<where the floor comes from>"}

and each trial CSV is one held length: columns contraction_m, pressure_Pa, force_N,
active_fibers, one row per pressure, no time_s. The order of the rows carries no time:
nothing here differentiates, filters or Fourier-transforms along it.

What such data can test, and what it cannot:
- every candidate that acts through a rate (braid friction, damping: strain rate; delay:
  force changes in time; compressibility and valve dynamics: dP/dt and the command) goes
  in `untestable` with the reason "static points: no time axis / no motion" and is
  neither fitted nor ranked. No time axis is invented for them to fit;
- the static candidates (the calibration gains and bladder elasticity) are fitted on the
  train lengths and scored on the held-out ones, through the same fit, score and verdict
  rules as a time-series set (fit.py, verdict.py);
- the noise floor cannot come from a spectrum: it is the declared `force_floor_N` (the
  measurement's stated accuracy or repeatability), and the gap test is the same energy
  ratio as for time series: mean squared residual over floor^2 above LF_RATIO_MIN;
- `where` is binned only by what the points hold: trial (held length) and pressure band;
  an empty bin is left out;
- whether the map is wrong in form rather than in gains: static_map_form (two tests).
"""
from __future__ import annotations

import math
import time

import numpy as np

from mckibben_biped.actuators.errors import InputError

from . import fit as F
from . import gap_location as W
from . import nominal_model as M
from . import verdict as V
from .effects import CALIBRATION_ONLY, REGISTRY
from .excitation import NEEDS

STATIC_REQUIRED = ("contraction_m", "pressure_Pa", "force_N", "active_fibers")
MIN_STATIC_ROWS = 3
STATIC_ONLY_NEEDS = ("strain_range",)   # what a static candidate may need; anything else is a rate
PRESSURE_BANDS = ((0.0, 1 / 3), (1 / 3, 2 / 3), (2 / 3, math.inf))
BAND_NAMES = ("P < 0.33 Ps", "0.33-0.67 Ps", "P > 0.67 Ps")
STATIC_REASON = "static points: no time axis / no motion ({what})"
_WHAT = {"strain_motion": "a strain-rate effect cannot act at a held length",
         "force_change": "a delay needs a time axis",
         "pressure_motion": "compressibility flow needs dP/dt and a flow channel",
         "command_motion": "valve dynamics need a time axis and a pressure command"}


def static_block(raw: dict, src: str) -> dict | None:
    """The rig.json "static_points" declaration, checked; None for a time-series set."""
    if "static_points" not in raw:
        return None
    sp = raw["static_points"]
    if not isinstance(sp, dict):
        raise InputError("static_points", sp, '{"force_floor_N": > 0, "floor_basis": "..."}', src)
    fl = sp.get("force_floor_N")
    if isinstance(fl, bool) or not isinstance(fl, (int, float)) or not math.isfinite(fl) or fl <= 0:
        raise InputError("static_points.force_floor_N", fl, "a finite number > 0 N (the force measurement's "
                         "stated accuracy or repeatability)", src)
    basis = sp.get("floor_basis")
    if not isinstance(basis, str) or not basis.strip():
        raise InputError("static_points.floor_basis", basis, "a sentence saying where the floor comes from", src)
    return {"force_floor_N": float(fl), "floor_basis": basis}


def read_static_csv(path, rig: M.Rig, notices: list) -> dict:
    """One held length: contraction_m (constant), pressure_Pa, force_N, active_fibers; no time_s."""
    from .trial_set import check_contraction, check_fibers, parse_column, read_table
    src, header, data = read_table(path)
    if "time_s" in header:
        raise InputError("time_s", "present", f"no time column in a static-points set (columns: "
                         f"{', '.join(STATIC_REQUIRED)})", src, "static points are equilibria, not samples in time")
    for col in STATIC_REQUIRED:
        if col not in header:
            raise InputError(col, "missing", f"columns {', '.join(STATIC_REQUIRED)}", src,
                             f"header is {','.join(header)}")
    extra = [h for h in header if h not in STATIC_REQUIRED]
    if extra:
        notices.append(f"{src}: ignored columns {', '.join(extra)}")
    if len(data) < MIN_STATIC_ROWS:
        raise InputError("rows", len(data), f">= {MIN_STATIC_ROWS} data rows", src)
    cols = {col: parse_column(header, data, col, src) for col in STATIC_REQUIRED}
    x = cols["contraction_m"]
    check_contraction(x, rig, src)
    if float(np.ptp(x)) > 1e-9 * rig.l0_m + 1e-12:
        raise InputError("contraction_m", f"{np.min(x):g}..{np.max(x):g} m", "one held length per file", src,
                         "a static-points trial is one fixed length")
    check_fibers(cols["active_fibers"], rig, src)
    pmax = float(np.max(cols["pressure_Pa"]))
    if rig.supply_Pa > 1e5 and pmax < min(5000.0, 0.02 * rig.supply_Pa):
        raise InputError("pressure_Pa", pmax, f"gauge pressure in Pa, up to supply_pressure_Pa = {rig.supply_Pa:g}",
                         src, "units look wrong: values this small are psi or bar, not Pa")
    if pmax > 5.0 * rig.supply_Pa:
        raise InputError("pressure_Pa", pmax, f"gauge pressure in Pa, up to about {rig.supply_Pa:g}", src,
                         "units look wrong: far above the supply")
    # the time-series path's checks too: a negated channel or a force map in the wrong units is
    # refused, not diagnosed as a model gap
    from .trial_set import check_signs
    check_signs(cols, rig, src, notices)
    return cols


def build_static_inputs(rig: M.Rig, trials: list) -> M.Inputs:
    """Inputs for static points. t, dt and the rates are NaN: a static point has no time axis,
    and any code path that reached for a rate would turn the result into NaN, not into a
    fit to round-off."""
    segs, names, start = [], [], 0
    eps, p, n, force, trial = [], [], [], [], []
    for i, tr in enumerate(trials):
        m = tr["force_N"].size
        eps.append(np.asarray(tr["contraction_m"], float) / rig.l0_m)
        p.append(np.asarray(tr["pressure_Pa"], float))
        n.append(np.asarray(tr["active_fibers"], float))
        force.append(np.asarray(tr["force_N"], float))
        trial.append(np.full(m, i))
        segs.append(slice(start, start + m))
        names.append(tr.get("name", f"trial{i}"))
        start += m
    cat = lambda v: np.concatenate(v) if v else np.zeros(0)  # noqa: E731
    size = start
    nan = np.full(size, np.nan)
    e = cat(eps)
    return M.Inputs(rig=rig, t=nan.copy(), dt=nan.copy(), eps=e, epsdot=nan.copy(), p=cat(p), pdot=nan.copy(),
                    pcmd=nan.copy(), n=cat(n), trial=cat(trial).astype(int), names=names, segs=segs,
                    meas={"force": cat(force), "flow": nan.copy(), "pressure": cat(p)}, eps_raw=e.copy())


def untestable(spans: bool, strain_range: float) -> list:
    """Every candidate that needs a rate or a time axis; elasticity only if the lengths do not span."""
    out = []
    for eid, e in REGISTRY.items():
        needs = NEEDS.get(eid, ())
        rate = [k for k in needs if k not in STATIC_ONLY_NEEDS]
        if rate:
            out.append({"effect": eid, "reason": STATIC_REASON.format(what=_WHAT[rate[0]])})
        elif e.signal != "force":
            out.append({"effect": eid, "reason": f"its signal ({e.signal}) is not measured in a static force map"})
        elif "strain_range" in needs and not spans:
            out.append({"effect": eid, "reason": f"the held lengths span only {strain_range:.3g} in strain"})
    return out


def _excess(r, sigma):
    return float(np.mean(r ** 2)) / sigma ** 2 if r.size else float("nan")


def where_bins(inp: M.Inputs, r_nom, r_cal, splits) -> list:
    """Residual per (held length, pressure band); only bins holding points."""
    ps = inp.rig.supply_Pa
    out = []
    for i, s in enumerate(inp.segs):
        pr = inp.p[s] / ps
        for (lo, hi), name in zip(PRESSURE_BANDS, BAND_NAMES):
            k = (pr >= lo) & (pr < hi)
            if not k.any():
                continue
            out.append({"trial": inp.names[i], "split": splits[i], "contraction": float(inp.eps[s][0]),
                        "pressure_band": name, "points": int(k.sum()),
                        "nominal_mean_residual_N": float(np.mean(r_nom[s][k])),
                        "nominal_rms_N": float(np.sqrt(np.mean(r_nom[s][k] ** 2))),
                        "calibrated_mean_residual_N": float(np.mean(r_cal[s][k])),
                        "calibrated_rms_N": float(np.sqrt(np.mean(r_cal[s][k] ** 2)))})
    return out


def _surface(inp_fit, inp_eval, res_fit, res_eval, sigma, emax):
    """Share of res_eval's excess over sigma^2 that a correction surface fitted to res_fit removes:
    n * sum c_ij (P/Ps)^i (eps/emax)^j, i <= 3, j <= (distinct fitted lengths - 1, at most 3)."""
    nj = max(1, min(4, len(np.unique(np.round(inp_fit.eps, 9)))))

    def basis(inp):
        pn, en = inp.p / inp.rig.supply_Pa, inp.eps / emax
        return np.stack([inp.n * pn ** i * en ** j for i in range(4) for j in range(nj)], axis=1)

    A, Ae = basis(inp_fit), basis(inp_eval)
    sc = np.linalg.norm(A, axis=0)
    sc[sc == 0] = 1.0
    c, *_ = np.linalg.lstsq(A / sc, res_fit, rcond=1e-10)
    after = res_eval - (Ae / sc) @ c
    ex_b = max(float(np.mean(res_eval ** 2)) - sigma ** 2, 0.0)
    ex_a = max(float(np.mean(after ** 2)) - sigma ** 2, 0.0)
    return ((ex_b - ex_a) / ex_b if ex_b > 0 else 0.0), float(np.sqrt(np.mean(after ** 2))), nj - 1


def static_map_form(inp_tr, inp_ho, res_tr, res_ho, sigma, inp_all=None, res_all_gains=None) -> dict:
    """Is the map wrong in form rather than in gains? Two tests; either one says so.
    - held out: a smooth correction surface (cubic in P/Ps, in strain of the degree the train
      lengths determine) fitted to the calibration-only residual of the train lengths removes at
      least half of the held-out excess over the floor. With few train lengths the surface is
      too stiff in strain to carry over a steep map, so this test can miss;
    - all points: the best gains fitted to every point still leave more than
      REMAINING_MAX_OVER_FLOOR x the floor, and the surface fitted to what they leave removes at
      least half of its excess (so it is a smooth function of P and eps, a map, not scatter).
    Gains scale the two fits; the surface bends the map in strain and in pressure."""
    emax = max(float(np.max(np.abs(inp_tr.eps))), 1e-9)
    share, rms_after, deg = _surface(inp_tr, inp_ho, res_tr, res_ho, sigma, emax)
    out = {"heldout_excess_removed": float(share), "heldout_rms_after_surface_N": rms_after,
           "method": f"held out: a correction surface cubic in P/Ps and of degree {deg} in strain (what the "
                     "train lengths determine), per active fiber, fitted to the calibration-only residual on "
                     "train, scored on held-out; all points: gains fitted to every point, then the same "
                     "surface (degree from all lengths) fitted to what they leave"}
    wrong = share >= 0.5
    if inp_all is not None and res_all_gains is not None:
        over = float(np.sqrt(np.mean(res_all_gains ** 2))) / sigma
        s_all, rms_all, deg_all = _surface(inp_all, inp_all, res_all_gains, res_all_gains, sigma,
                                           max(float(np.max(np.abs(inp_all.eps))), 1e-9))
        out.update({"gains_on_all_points_over_floor": over, "all_points_excess_removed_by_surface": float(s_all),
                    "all_points_rms_after_surface_N": rms_all, "all_points_surface_strain_degree": deg_all})
        wrong = wrong or (over > V.REMAINING_MAX_OVER_FLOOR and s_all >= 0.5)
    out["wrong_form"] = bool(wrong)
    return out


def analyse_static(ds):
    """diagnose()'s result for a static-points set (same keys as a time-series result where they apply)."""
    t0 = time.perf_counter()
    rig, st = ds.rig, ds.static
    tr, ho = ds.split("train"), ds.split("heldout")
    inp_tr, inp_ho = build_static_inputs(rig, tr), build_static_inputs(rig, ho)
    inp_all = build_static_inputs(rig, tr + ho)
    splits = [t["split"] for t in tr + ho]
    s = "force"
    sigma = st["force_floor_N"]
    nom_all = M.nominal(inp_all, None, (s,))
    strain_range = float(np.ptp(inp_all.eps))
    spans = bool(len(np.unique(np.round(inp_all.eps, 9))) >= 3 and strain_range > 0)
    untest = untestable(spans, strain_range)
    skip = {u["effect"] for u in untest}

    norm = float(np.std(inp_all.meas[s])) or 1.0
    rtr, ntr, ptr = F.nominal_rss(s, inp_tr)
    rho, nho, pho = F.nominal_rss(s, inp_ho)
    ratio = {"train": _excess(inp_tr.meas[s] - ptr, sigma), "heldout": _excess(inp_ho.meas[s] - pho, sigma)}
    gaps = {s: {"train": bool(ratio["train"] > W.LF_RATIO_MIN), "heldout": bool(ratio["heldout"] > W.LF_RATIO_MIN),
                "lf_ratio_train": ratio["train"], "lf_ratio_heldout": ratio["heldout"]}}
    gap = {s: gaps[s]["train"] or gaps[s]["heldout"]}

    fits = {s: {CALIBRATION_ONLY: F.fit(CALIBRATION_ONLY, s, inp_tr, inp_ho, sigma)}}
    for eid, e in REGISTRY.items():
        if e.signal == s and eid not in skip:
            fits[s][eid] = F.fit(eid, s, inp_tr, inp_ho, sigma)
    ranking = F.score(fits, {s: (rtr, ntr, rho, nho)}, {s: sigma}, {s: norm}, gap)
    dec = V.decide(ranking, gaps, F.verdict)
    for row in ranking:
        row["explains"] = bool(dec["verdict_by_signal"].get(row["signal"]) == row["effect"])

    cp = fits[s][CALIBRATION_ONLY].params
    r_nom = inp_all.meas[s] - nom_all[s]
    r_cal = inp_all.meas[s] - F.predict(inp_all, s, None, cp)
    bins = where_bins(inp_all, r_nom, r_cal, splits)
    nrmse = {"train": math.sqrt(rtr / ntr) / norm, "heldout": math.sqrt(rho / nho) / norm}
    fl = sigma / norm
    gains_all = F.fit(CALIBRATION_ONLY, s, inp_all, inp_all, sigma).params
    form = static_map_form(inp_tr, inp_ho, inp_tr.meas[s] - F.predict(inp_tr, s, None, cp),
                           inp_ho.meas[s] - F.predict(inp_ho, s, None, cp), sigma,
                           inp_all, inp_all.meas[s] - F.predict(inp_all, s, None, gains_all))
    form["where"] = sorted(bins, key=lambda b: -b["calibrated_rms_N"])[:3]
    unexplained = []
    if s in dec["unexplained_signals"]:
        unexplained.append({
            "signal": s,
            "gap": {"train_nrmse": nrmse["train"], "heldout_nrmse": nrmse["heldout"], "floor_nrmse": fl,
                    "significant_train": gaps[s]["train"], "significant_heldout": gaps[s]["heldout"],
                    "train_over_floor": V.nrmse_over_floor(nrmse["train"], fl),
                    "heldout_over_floor": V.nrmse_over_floor(nrmse["heldout"], fl)},
            "where": {"bins": sorted(bins, key=lambda b: -b["calibrated_rms_N"])},
            "best_candidates": V.best_candidates(ranking, s),
            "character": {"static_map": form},
            "points_to": _hints(form, bins)})
    best = next((r for r in ranking if r["effect"] == dec["verdict"] and r["explains"]), None)
    result = {
        "version": 2, "dataset": str(ds.path), "fluid": rig.fluid, "static_points": True,
        "verdict": dec["verdict"], "verdict_signal": dec["verdict_signal"],
        "verdict_by_signal": dec["verdict_by_signal"], "validated_on_heldout": dec["validated_on_heldout"],
        "unexplained": unexplained, "explained_signals": dec["explained_signals"],
        "train_only_gap": dec["train_only_gap"], "untestable": untest,
        "excitation": {"static_points": True, "strain": {"range": strain_range, "spans": spans,
                                                         "held_lengths": len(tr + ho)},
                       "pressure": {"range": float(np.ptp(inp_all.p))}},
        "thresholds": {**V.THRESHOLDS, "significance": dict(F.SIG)},
        "gap": gap, "gap_by_split": gaps, "ranking": ranking,
        "where": [{"signal": s, "unit": "N", "nrmse": nrmse, "floor_nrmse": fl, "normaliser": norm,
                   "significant_gap": gap[s], "significant_gap_train": gaps[s]["train"],
                   "significant_gap_heldout": gaps[s]["heldout"], "lf_excess_ratio": max(ratio.values()),
                   "bins": bins, "static_map": form}],
        "noise_floor": {s: {"sigma": sigma, "unit": "N", "nrmse": fl, "method": "declared (static_points."
                            "force_floor_N): " + st["floor_basis"]}},
        "signals_not_tested": {"flow": "a static force map has no flow channel",
                               "pressure": "a static force map has no pressure command"},
        "trials": [{"file": t["name"], "split": t["split"], "points": int(t["force_N"].size),
                    "contraction": float(t["contraction_m"][0] / rig.l0_m),
                    "active_fibers": sorted({int(x) for x in t["active_fibers"]})} for t in tr + ho],
        "notices": list(ds.notices), "elapsed_s": time.perf_counter() - t0,
    }
    if best is not None:
        result["verdict_detail"] = {k: best[k] for k in ("params", "heldout_nrmse_before", "heldout_nrmse_after",
                                                          "gap_closed", "gap_closed_train", "floor_nrmse")}
    return result, {"inp_tr": inp_tr, "inp_ho": inp_ho, "inp_all": inp_all, "nom_all": nom_all, "fits": fits}


def _hints(form: dict, bins: list) -> list:
    out = []
    top = sorted(bins, key=lambda b: -b["calibrated_rms_N"])[:2]
    at = "; ".join(f"{b['trial']} (contraction {b['contraction']:.3f}), {b['pressure_band']}: mean "
                   f"{b['calibrated_mean_residual_N']:+.1f} N" for b in top)
    if form["wrong_form"]:
        extra = ""
        if "gains_on_all_points_over_floor" in form:
            extra = (f"; gains fitted to every point still leave {form['gains_on_all_points_over_floor']:.0f}x the "
                     f"floor, {form['all_points_excess_removed_by_surface']:.0%} of whose excess a smooth surface "
                     "in pressure and strain removes")
        out.append(f"the static force map is wrong in form, not in gains: a surface fitted on the train lengths "
                   f"removes {form['heldout_excess_removed']:.0%} of the held-out excess the gains leave{extra}; "
                   f"largest at {at}")
    else:
        out.append(f"the calibrated map leaves a residual a smooth pressure-strain surface removes only "
                   f"{form['heldout_excess_removed']:.0%} of; largest at {at}")
    return out
