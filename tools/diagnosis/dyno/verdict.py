"""Three verdicts that differ: `none`, an effect (or `calibration_only`), `unexplained`.

- `none`: no signal has a significant gap, on the train trials or on the held-out ones.
- an effect / `calibration_only`: it passes fit.SIG's significance tests AND closes at least
  EXPLAIN_MIN of the held-out gap. Where only the train trials hold a gap (the held-out ones
  sit at the floor), it must close TRAIN_EXPLAIN_MIN of the train gap without making the
  held-out residual worse by more than HELDOUT_WORSE_MAX; the verdict then says it was not
  validated on held-out data.
- `unexplained`: a significant gap that no candidate closes enough of. The result then says
  where the residual lies, the best candidates and how little each closes, the residual's
  character (spectrum, dependence on each input, sign with motion and pressure direction)
  and what kind of effect that points to, in words.

REMAINING_MAX_OVER_FLOOR = 3: what an explanation leaves on the held-out trials must come
within 3x the noise floor. On the independent benchmark (seeds 3, 72 cases) the right
in-library answers leave 0.9-2.3x; the outside-library cases that calibration "explained"
(closing 0.66-0.83) left 2.2-4.3x, and the isometric pneumatic set 18x. The threshold was
set from that run and checked on a second set of seeds (docs/diagnosis_dyno.md).

EXPLAIN_MIN = 0.6: the in-library cases of the benchmark close 0.74-1.0 (one valve case with
strong rate limiting, 0.58, is the worst right answer measured before this rule), while a
wrong form that leaves most of the gap in place closes < 0.55 (e.g. calibration on a
force map of the wrong form: 0.53, leaving 12x the floor). A candidate that closes half of
a gap does not explain it.
"""
from __future__ import annotations

import math

import numpy as np

from . import nominal_model as M
from . import gap_location as W
from .effects import CALIBRATION_ONLY

EXPLAIN_MIN = 0.6
TRAIN_EXPLAIN_MIN = 0.6
HELDOUT_WORSE_MAX = 0.05
REMAINING_MAX_OVER_FLOOR = 3.0
THRESHOLDS = {"explain_min_heldout_gap_closed": EXPLAIN_MIN, "explain_min_train_gap_closed": TRAIN_EXPLAIN_MIN,
              "heldout_worse_max": HELDOUT_WORSE_MAX, "remaining_max_over_floor": REMAINING_MAX_OVER_FLOOR,
              "lf_ratio_min": W.LF_RATIO_MIN}


def explains(row: dict, gap_tr: bool, gap_ho: bool) -> bool:
    fl = row["floor_nrmse"]
    if gap_ho:
        return bool(row["significant"] and row["gap_closed"] is not None and row["gap_closed"] >= EXPLAIN_MIN
                    and row["heldout_nrmse_after"] <= REMAINING_MAX_OVER_FLOOR * fl)
    if gap_tr:   # train-only gap: judged on train, never allowed to hurt the held-out trials
        gct = row.get("gap_closed_train")
        return bool(gct is not None and gct >= TRAIN_EXPLAIN_MIN and row["delta_bic_vs_nominal"] < -10.0
                    and row["train_nrmse_after"] <= REMAINING_MAX_OVER_FLOOR * fl
                    and row["heldout_nrmse_after"] <= (1 + HELDOUT_WORSE_MAX) * row["heldout_nrmse_before"]
                    and (row["effect"] == CALIBRATION_ONLY or (row["delta_bic_vs_calibration"] or 0) < -10.0))
    return False


def decide(ranking: list, gaps: dict, pick) -> dict:
    """gaps: signal -> {"train", "heldout"} booleans; pick(rows, gap) -> id (fit.verdict's rule).
    Returns verdict, per-signal verdicts, the unexplained and train-only signals."""
    per_signal, unexplained, train_only = {}, [], []
    for s, g in gaps.items():
        if not (g["train"] or g["heldout"]):
            per_signal[s] = "none"
            continue
        if g["train"] and not g["heldout"]:
            train_only.append(s)
        ok = []
        for r in ranking:
            if r["signal"] == s and explains(r, g["train"], g["heldout"]):
                ok.append(dict(r, significant=True))
        if ok and not any(r["effect"] == CALIBRATION_ONLY for r in ok):
            # the tie rule measures effects against what calibration gains: keep it as a reference
            ok += [dict(r, significant=False) for r in ranking if r["signal"] == s and r["effect"] == CALIBRATION_ONLY]
        v = pick(ok, {s: True}) if ok else "none"
        if v == "none":
            unexplained.append(s)
            v = "unexplained"
        per_signal[s] = v
    named = [r for r in ranking if per_signal.get(r["signal"]) == r["effect"]]
    eff = [r for r in named if r["effect"] != CALIBRATION_ONLY]
    if eff:
        best = eff[0]
    elif named:
        best = named[0]
    else:
        best = None
    explained = {r["signal"]: r["effect"] for r in named}
    if unexplained:
        # a gap nothing explains is the answer, even where another signal's gap is explained
        # (those stay in verdict_by_signal / explained_signals)
        best = None
    verdict = best["effect"] if best else ("unexplained" if unexplained else "none")
    return {"verdict": verdict, "verdict_signal": best["signal"] if best else (unexplained[0] if unexplained else None),
            "explained_signals": explained,
            "verdict_by_signal": per_signal, "unexplained_signals": unexplained, "train_only_gap": train_only,
            "validated_on_heldout": None if best is None else bool(gaps[best["signal"]]["heldout"])}


# ---------------------------------------------------------------- the residual's character

def _input_table(inp: M.Inputs, exc: dict, nominal: dict) -> dict:
    """The inputs a residual may depend on, only those the data move above their noise."""
    t_in = np.empty(inp.size)
    for s in inp.segs:
        t_in[s] = inp.t[s] - inp.t[s][0]
    x = {"pressure": inp.p, "nominal_force": nominal["force"], "idle_fibers": inp.rig.n_fibers - inp.n,
         "active_fibers": inp.n, "time_in_trial": t_in}
    if exc["strain"]["spans"]:
        x["strain"] = inp.eps
    if exc["strain"]["moves"]:
        x["strain_rate"] = inp.epsdot
    if exc["pressure"]["moves"]:
        x["pressure_rate"] = inp.pdot
    return x


def dependence(r, m, xs: dict) -> dict:
    """Per input: correlation with the residual, the residual's mean in 5 quantile bins, and the
    share of the residual's variance those bin means carry (0: no dependence, 1: all of it)."""
    out = {}
    rr = r[m]
    var = float(np.var(rr)) or 1e-300
    for name, x in xs.items():
        xx = x[m]
        if np.ptp(xx) <= 0:
            continue
        q = np.unique(np.quantile(xx, np.linspace(0, 1, 6)))
        if q.size < 2:
            continue
        idx = np.clip(np.searchsorted(q, xx, side="right") - 1, 0, q.size - 2)
        means, centres, between = [], [], 0.0
        for b in range(q.size - 1):
            k = idx == b
            if k.sum() == 0:
                continue
            mu = float(rr[k].mean())
            means.append(mu)
            centres.append(float(np.median(xx[k])))
            between += k.sum() * (mu - float(rr.mean())) ** 2
        c = float(np.corrcoef(xx, rr)[0, 1]) if np.std(rr) > 0 else 0.0
        out[name] = {"corr": c, "bin_centres": centres, "bin_mean_residual": means,
                     "share_of_variance": float(between / (rr.size * var))}
    return out


def spectrum_peak(inp: M.Inputs, r, signal: str, sigma: float) -> dict:
    """Frequency where the residual's excess over the floor peaks (above 2 Hz, pooled over
    trials on a common 0.25 Hz grid), its share of the excess, and the trials' stroke frequencies."""
    grid = np.arange(0.0, 100.0, 0.25)
    acc = np.zeros(grid.size)
    strokes = []
    for s, rr, fs in W._segments(inp, r, signal):
        f, p, w = W._psd(rr - rr.mean(), fs)
        acc += np.interp(grid, f, np.maximum(w * p - 2 * sigma ** 2, 0.0)) * (f[1] - f[0]) / 0.25
        e = inp.eps[s] - inp.eps[s].mean()
        if np.ptp(e) > 0:
            fe = np.fft.rfftfreq(e.size, 1.0 / fs)
            strokes.append(float(fe[1 + np.argmax(np.abs(np.fft.rfft(e))[1:])]))
    tot = float(acc.sum())
    hi = grid >= 2.0
    if tot <= 0 or not hi.any():
        return {"peak_hz": None}
    k = int(np.argmax(np.convolve(acc * hi, np.ones(5) / 5, mode="same")))
    near = np.abs(grid - grid[k]) <= 1.0
    return {"peak_hz": float(grid[k]), "share_within_1Hz": float(acc[near].sum() / tot),
            "share_above_5Hz": float(acc[grid > 5.0].sum() / tot),
            "stroke_hz": sorted(set(round(x, 2) for x in strokes))}


def per_trial(inp: M.Inputs, r, m, sigma, splits: list) -> list:
    e = []
    for i, s in enumerate(inp.segs):
        mm = m[s]
        rr = r[s][mm]
        ex = max(float(np.sum(rr ** 2)) - sigma ** 2 * rr.size, 0.0)
        e.append((inp.names[i], splits[i], float(np.sqrt(np.mean(rr ** 2))) if rr.size else None, ex))
    tot = sum(x[3] for x in e) or 1.0
    return [{"trial": n, "split": sp, "rms": rms, "excess_share": ex / tot} for n, sp, rms, ex in e]


def _nuisance(inp, exc):
    """Hysteretic regressors that are not part of a static map: loops in strain and in pressure."""
    cols = []
    pa = inp.n * np.maximum(inp.p, 0.0) * inp.rig.area_m2
    if exc["strain"]["moves"]:
        cols.append(pa * np.tanh(inp.epsdot / max(exc["strain"]["rate_threshold"], 1e-12)))
    if exc["pressure"]["moves"]:
        cols.append(pa * np.tanh(inp.pdot / max(exc["pressure"]["rate_threshold"], 1e-12)))
    return np.stack(cols, axis=1) if cols else None


def static_map_check(inp_tr, inp_ho, res_tr, res_ho, sigma, exc=None) -> dict:
    """Is the static force map wrong in form? Fit a smooth correction surface
    n * sum c_ij (P/Ps)^i (eps/eps_scale)^j, i, j <= 3, to the calibration-only residual of the
    train trials and score it on the held-out ones: the share of the held-out excess it removes.
    Gains cannot bend the map; this surface can (in P, in eps and in their products). `where`:
    the (pressure band, strain band) cell where the held-out residual is largest."""
    emax = max(float(np.max(np.abs(inp_tr.eps))), 1e-9)

    def basis(inp):
        pn = inp.p / inp.rig.supply_Pa
        en = inp.eps / emax
        return np.stack([inp.n * pn ** i * en ** j for i in range(4) for j in range(4)], axis=1)

    mt, mh = inp_tr.mask("force"), inp_ho.mask("force")
    res_tr, res_ho = res_tr[mt], res_ho[mh]
    if exc is not None:   # loops first (they are not a map), then the map on what they leave
        N, Nh = _nuisance(inp_tr, exc), _nuisance(inp_ho, exc)
        if N is not None:
            cn, *_ = np.linalg.lstsq(N[mt], res_tr, rcond=None)
            res_tr, res_ho = res_tr - N[mt] @ cn, res_ho - Nh[mh] @ cn
    A, Ah = basis(inp_tr)[mt], basis(inp_ho)[mh]
    sc = np.linalg.norm(A, axis=0)
    sc[sc == 0] = 1.0
    c, *_ = np.linalg.lstsq(A / sc, res_tr, rcond=1e-10)
    rh = res_ho
    after = rh - (Ah / sc) @ c
    ex_b = max(float(np.mean(rh ** 2)) - sigma ** 2, 0.0)
    ex_a = max(float(np.mean(after ** 2)) - sigma ** 2, 0.0)
    share = (ex_b - ex_a) / ex_b if ex_b > 0 else 0.0
    pr, ee = inp_ho.p[mh] / inp_ho.rig.supply_Pa, inp_ho.eps[mh]
    qe = np.quantile(ee, [0, 1 / 3, 2 / 3, 1])
    cells = []
    for i, (lo, hi) in enumerate(((-np.inf, 1 / 3), (1 / 3, 2 / 3), (2 / 3, np.inf))):
        for j in range(3):
            k = (pr >= lo) & (pr < hi) & (ee >= qe[j]) & ((ee < qe[j + 1]) if j < 2 else (ee <= qe[3]))
            if k.sum() >= 20:
                cells.append({"pressure_band": ["P < 0.33 Ps", "0.33-0.67 Ps", "P > 0.67 Ps"][i],
                              "strain": f"{qe[j]:.3f}-{qe[j + 1]:.3f}", "mean_residual_N": float(rh[k].mean()),
                              "rms_N": float(np.sqrt(np.mean(rh[k] ** 2)))})
    cells.sort(key=lambda x: -x["rms_N"])
    return {"heldout_excess_removed": float(share), "wrong_form": bool(share >= 0.5), "where": cells[:3],
            "method": "after removing loop regressors (n P A tanh of the strain and pressure rates), a "
                      "cubic-by-cubic correction surface in (P/Ps, eps), per active fiber, fitted on train, "
                      "scored on held-out: the share of the remaining held-out excess it removes"}


def hints(sig: str, ch: dict, exc: dict) -> list:
    """What kind of effect the character points to, in words, each with its evidence."""
    out = []
    sp = ch["spectrum"]
    dep = ch["dependence"]
    if sp.get("peak_hz") and sp["peak_hz"] > 5.0 and sp["share_within_1Hz"] >= 0.25:
        harm = [f for f in sp.get("stroke_hz", []) if f > 0 and abs(sp["peak_hz"] / f - round(sp["peak_hz"] / f)) < 0.1
                and round(sp["peak_hz"] / f) <= 4]
        if not harm:
            out.append(f"a narrow resonance at {sp['peak_hz']:.1f} Hz ({sp['share_within_1Hz']:.0%} of the excess "
                       "within 1 Hz), not at a stroke harmonic: a structural mode (rig frame, load cell, line) "
                       "between the fiber and the sensor")
    tail = ch.get("force_tail")
    if sig == "force" and tail and tail["top_minus_middle"] < -max(1.0 * ch["rms"], 5 * tail["sem"]):
        out.append(f"the measured force falls below the model at the very top of the force range (mean residual "
                   f"{tail['top_minus_middle']:.3g} lower above the 97th percentile of force than in the middle): a "
                   "clipping or saturating load cell, or a map that flattens at high load")
    it = ch.get("idle_fibers_vs_trial_rms")
    if it is not None and it >= 0.7:
        out.append(f"its size per trial grows with the number of idle fibers (correlation {it:+.2f} over "
                   "the trials): a load from the vented fibers (drag, rubbing, their own stiffness)")
    dr = ch.get("direction_sign")
    if sig == "force" and dr and abs(dr["lengthening_minus_shortening"]) > max(3 * dr["sem"], 0.5 * ch["rms"]):
        out.append(f"its sign follows the stroke direction (lengthening minus shortening "
                   f"{dr['lengthening_minus_shortening']:.3g}): dissipation of a form the library lacks")
    pdr = ch.get("pressure_direction_sign")
    if sig == "force" and pdr and abs(pdr["depressurising_minus_pressurising"]) > max(3 * pdr["sem"], 0.5 * ch["rms"]):
        fixed = "" if exc["strain"]["moves"] else " at fixed length"
        out.append(f"a loop between the pressurising and depressurising branches{fixed} "
                   f"(depressurising minus pressurising {pdr['depressurising_minus_pressurising']:.3g}): friction "
                   "that remembers the pressure history (braid hysteresis), which the library's strain-rate "
                   "friction cannot represent")
    sm = ch.get("static_map")
    if sm and sm["wrong_form"]:
        w = sm["where"][0] if sm["where"] else None
        at = f", largest at {w['pressure_band']}, eps {w['strain']} (mean {w['mean_residual_N']:.3g} N)" if w else ""
        out.append(f"a smooth static map of (P, eps) removes {sm['heldout_excess_removed']:.0%} of the held-out "
                   f"excess that gains leave: the static force map is wrong in form, not in gains{at}")
    if not out:
        out.append("no single character stands out; see the dependence table and the spectrum")
    return out


def _sign_split(r, a, b):
    if a.sum() < 20 or b.sum() < 20:
        return None
    d = float(r[a].mean() - r[b].mean())
    sem = float(np.sqrt(r[a].var() / a.sum() + r[b].var() / b.sum()))
    return d, sem


def character(signal, inp, r, sigma, exc, nominal, splits) -> dict:
    """The residual's character (r: the calibration-only residual on all trials)."""
    m = inp.mask(signal)
    rr = np.where(m, r, 0.0)
    ch = {"spectrum": spectrum_peak(inp, rr, signal, sigma),
          "frequency_bands": W.frequency(inp, rr, signal, sigma, exc)["bands"],
          "dependence": dependence(r, m, _input_table(inp, exc, nominal)),
          "per_trial": per_trial(inp, r, m, sigma, splits), "rms": float(np.sqrt(np.mean(r[m] ** 2)))}
    if signal == "force":
        fn = nominal["force"][m]
        q40, q90, q97 = np.quantile(fn, [0.4, 0.9, 0.97])
        top, mid = r[m][fn >= q97], r[m][(fn >= q40) & (fn < q90)]
        if top.size >= 20 and mid.size >= 20:
            ch["force_tail"] = {"top_minus_middle": float(top.mean() - mid.mean()),
                                "sem": float(np.sqrt(top.var() / top.size + mid.var() / mid.size)),
                                "top_from_N": float(q97)}
    idle = np.array([inp.rig.n_fibers - inp.n[s][0] for s in inp.segs])
    rms_t = np.array([x["rms"] or 0.0 for x in ch["per_trial"]])
    if np.ptp(idle) > 0 and np.std(rms_t) > 0:
        ch["idle_fibers_vs_trial_rms"] = float(np.corrcoef(idle, rms_t)[0, 1])
    if exc["strain"]["moves"]:
        thr = max(0.05 * float(np.max(np.abs(inp.epsdot))), exc["strain"]["rate_threshold"])
        s = _sign_split(r, m & (inp.epsdot < -thr), m & (inp.epsdot > thr))
        if s:
            ch["direction_sign"] = {"lengthening_minus_shortening": s[0], "sem": s[1]}
    if exc["pressure"]["moves"]:
        thr = max(0.05 * float(np.max(np.abs(inp.pdot))), exc["pressure"]["rate_threshold"])
        s = _sign_split(r, m & (inp.pdot < -thr), m & (inp.pdot > thr))
        if s:
            ch["pressure_direction_sign"] = {"depressurising_minus_pressurising": s[0], "sem": s[1]}
    return ch


def best_candidates(ranking, signal, n=3) -> list:
    rows = [r for r in ranking if r["signal"] == signal]
    key = lambda r: -(r["gap_closed"] if r["gap_closed"] is not None else (r.get("gap_closed_train") or -9))  # noqa: E731
    return [{"effect": r["effect"], "gap_closed": r["gap_closed"], "gap_closed_train": r.get("gap_closed_train"),
             "heldout_nrmse_after": r["heldout_nrmse_after"], "significant": r["significant"]}
            for r in sorted(rows, key=key)[:n]]


def nrmse_over_floor(x, fl):
    return x / fl if fl and fl > 0 and math.isfinite(fl) else None
