"""WHICH and HOW FAR: fit every candidate on the train trials, score it on the held-out ones.

Each candidate is fitted with the nominal parameters of its signal free as well
(calibration gains), so `calibration_only` (the gains alone) is a competitor. Fits are
bounded `scipy.optimize.least_squares` on a handful of parameters, started from the best
point of a small grid for the nonlinear ones.

Scores, per candidate, on its signal: train BIC, held-out NRMSE before (nominal) and after,
gap_closed = (before - after) / (before - floor) on held-out, and a held-out gain
0.5 N_ho ln(RSS_nominal / RSS_candidate) - 0.5 k ln N_train (a held-out log-likelihood gain
with a BIC penalty), by which the ranking is sorted.

Significance (thresholds in `SIG`):
- against nominal: the signal's gap is significant (where.LF_RATIO_MIN), train BIC better by
  SIG["dbic"], and the held-out excess variance over the floor shrinks by half or more;
- against calibration_only (effects only): train BIC better by SIG["dbic"] and the held-out
  excess left by calibration shrinks by half or more, by at least SIG["abs"] of the floor variance.
Calibration can absorb a missing effect into wrong gains on the train trials; the held-out
trials run at other pressures and frequencies, where wrong gains do not carry over.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from . import nominal_model as M
from .effects import CALIBRATION, CALIBRATION_ONLY, REGISTRY

W_RATIO_TRAIN = 1.2   # train gap closed is defined where the train NRMSE is this far above the floor
SIG = {"dbic": 10.0, "nominal_fraction": 0.5, "calibration_fraction": 0.5, "abs": 0.02,
       "tie": 0.05, "tie_abs": 10.0}


@dataclass
class FitResult:
    id: str
    signal: str
    params: dict
    k: int
    rss_train: float
    n_train: int
    rss_heldout: float
    n_heldout: int
    pred_train: np.ndarray
    pred_heldout: np.ndarray
    nfev: int = 0
    success: bool = True
    extra: dict = field(default_factory=dict)


def _plist(effect_id, signal):
    cal = CALIBRATION[signal]
    eff = () if effect_id == CALIBRATION_ONLY else REGISTRY[effect_id].params
    return cal, eff


def predict(inp: M.Inputs, signal: str, effect_id: str | None, values: dict) -> np.ndarray:
    cal = {p.name: values[p.name] for p in CALIBRATION[signal]}
    pred = M.nominal(inp, cal, (signal,))
    if effect_id and effect_id != CALIBRATION_ONLY:
        e = REGISTRY[effect_id]
        pred = e.apply(inp, pred, {p.name: values[p.name] for p in e.params})
    return pred[signal]


def _to_x(p, v):
    return math.log10(v) if p.log else v


def _from_x(p, x):
    return 10.0 ** x if p.log else x


def fit(effect_id: str, signal: str, inp_tr: M.Inputs, inp_ho: M.Inputs, sigma: float) -> FitResult:
    cal, eff = _plist(effect_id, signal)
    plist = cal + eff
    m_tr, m_ho = inp_tr.mask(signal), inp_ho.mask(signal)
    y_tr, y_ho = inp_tr.meas[signal][m_tr], inp_ho.meas[signal][m_ho]
    scale = sigma if sigma and np.isfinite(sigma) and sigma > 0 else float(np.std(y_tr)) or 1.0
    lo = np.array([_to_x(p, p.lo) if not (p.log and p.lo <= 0) else -12 for p in plist])
    hi = np.array([_to_x(p, p.hi) for p in plist])

    def vals(x):
        return {p.name: _from_x(p, xi) for p, xi in zip(plist, x)}

    def resid(x):
        return (predict(inp_tr, signal, effect_id, vals(x))[m_tr] - y_tr) / scale

    x0 = np.array([_to_x(p, p.start) for p in plist])
    for j, p in enumerate(plist):  # coarse grid on the nonlinear parameters, one at a time
        if p.grid:
            best = None
            for g in p.grid:
                xx = x0.copy()
                xx[j] = _to_x(p, g)
                c = float(np.sum(resid(xx) ** 2))
                if best is None or c < best[0]:
                    best = (c, xx[j])
            x0[j] = best[1]
    x0 = np.clip(x0, lo, hi)
    nfev, ok = 0, True
    if plist:
        sol = least_squares(resid, x0, bounds=(lo, hi), x_scale="jac", method="trf",
                            xtol=1e-8, ftol=1e-8, max_nfev=300)
        x, nfev, ok = sol.x, sol.nfev, bool(sol.success)
    else:
        x = x0
    v = vals(x)
    p_tr = predict(inp_tr, signal, effect_id, v)
    p_ho = predict(inp_ho, signal, effect_id, v)
    return FitResult(effect_id, signal, v, len(eff), float(np.sum((p_tr[m_tr] - y_tr) ** 2)), int(m_tr.sum()),
                     float(np.sum((p_ho[m_ho] - y_ho) ** 2)), int(m_ho.sum()), p_tr, p_ho, nfev, ok)


def nominal_rss(signal, inp: M.Inputs):
    m = inp.mask(signal)
    pred = M.nominal(inp, None, (signal,))[signal]
    return float(np.sum((pred[m] - inp.meas[signal][m]) ** 2)), int(m.sum()), pred


def bic(rss, n, k):
    return n * math.log(max(rss, 1e-300) / max(n, 1)) + k * math.log(max(n, 2))


def score(fits: dict, nominal: dict, floor: dict, norm: dict, gap: dict) -> list:
    """fits: signal -> id -> FitResult (CALIBRATION_ONLY included); nominal: signal -> (rss_tr, n_tr,
    rss_ho, n_ho); floor: signal -> sigma; norm: signal -> NRMSE normaliser; gap: signal -> bool."""
    rows = []
    for sig, by_id in fits.items():
        rtr0, ntr, rho0, nho = nominal[sig]
        nrm, f = norm[sig], floor[sig]
        b = math.sqrt(rho0 / nho) / nrm
        fl = f / nrm
        cal = by_id[CALIBRATION_ONLY]
        c = math.sqrt(cal.rss_heldout / nho) / nrm
        k_cal = len(CALIBRATION[sig])
        bic_nom = bic(rtr0, ntr, 0)
        bic_cal = bic(cal.rss_train, ntr, k_cal)
        for eid, fr in by_id.items():
            k = len(CALIBRATION[sig]) + fr.k
            a = math.sqrt(fr.rss_heldout / nho) / nrm
            bb = bic(fr.rss_train, ntr, k)
            gain = 0.5 * nho * math.log(max(rho0, 1e-300) / max(fr.rss_heldout, 1e-300)) - 0.5 * fr.k * math.log(ntr)
            excess_b = max(b * b - fl * fl, 0.0)
            vs_nom = bool(gap[sig] and bb - bic_nom < -SIG["dbic"]
                          and (b * b - a * a) > SIG["nominal_fraction"] * excess_b)
            if eid == CALIBRATION_ONLY:
                vs_cal = None
                significant = vs_nom
            else:
                excess_c = max(c * c - fl * fl, 0.0)
                vs_cal = bool(bb - bic_cal < -SIG["dbic"]
                              and (c * c - a * a) > max(SIG["calibration_fraction"] * excess_c, SIG["abs"] * fl * fl))
                significant = vs_nom and vs_cal
            gc = (b - a) / (b - fl) if gap[sig] and b - fl > 1e-12 else None  # undefined at the floor
            btr, atr = math.sqrt(rtr0 / ntr) / nrm, math.sqrt(fr.rss_train / ntr) / nrm
            gct = (btr - atr) / (btr - fl) if btr - fl > 1e-12 and btr > W_RATIO_TRAIN * fl else None
            rows.append({
                "effect": eid, "signal": sig,
                "params": {k_: float(v) for k_, v in fr.params.items()},
                "heldout_nrmse_before": b, "heldout_nrmse_after": a,
                "train_nrmse_before": math.sqrt(rtr0 / ntr) / nrm,
                "train_nrmse_after": math.sqrt(fr.rss_train / ntr) / nrm,
                "floor_nrmse": fl, "gap_closed": gc, "gap_closed_train": gct,
                "bic_train": bb, "delta_bic_vs_nominal": bb - bic_nom,
                "delta_bic_vs_calibration": None if eid == CALIBRATION_ONLY else bb - bic_cal,
                "heldout_gain": gain, "n_params": k,
                "significant_vs_nominal": vs_nom, "significant_vs_calibration": vs_cal,
                "significant": significant, "fit_converged": fr.success,
            })
    rows.sort(key=lambda r: -r["heldout_gain"])
    return rows


def verdict(ranking: list, gap: dict) -> str:
    """Best significant effect; held-out gains within SIG["tie"] of the best (relative to what
    calibration alone gains on that signal) are a tie, broken by the train BIC."""
    sig = [r for r in ranking if r["effect"] != CALIBRATION_ONLY and r["significant"]]
    if sig:
        best = sig[0]
        cal = next(r for r in ranking if r["effect"] == CALIBRATION_ONLY and r["signal"] == best["signal"])
        tol = max(SIG["tie_abs"], SIG["tie"] * (best["heldout_gain"] - cal["heldout_gain"]))
        tied = [r for r in sig if r["signal"] == best["signal"] and r["heldout_gain"] >= best["heldout_gain"] - tol]
        return min(tied, key=lambda r: r["bic_train"])["effect"]
    for r in ranking:
        if r["effect"] == CALIBRATION_ONLY and r["significant"]:
            return CALIBRATION_ONLY
    return "none"
