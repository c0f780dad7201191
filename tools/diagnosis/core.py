"""diagnose(dataset_dir): WHERE the nominal model misses, WHICH effect explains it, HOW FAR it closes."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from mckibben_biped.actuators.errors import InputError

from . import fit as F
from . import model as M
from . import where as W
from .dataset import atomic_write_json, load_dataset
from .effects import CALIBRATION_ONLY, REGISTRY

VERSION = 1


def _unit_checks(inp: M.Inputs, pred: dict, files: list):
    """Channels whose scale is off from the nominal model by orders of magnitude have wrong units."""
    for i, s in enumerate(inp.segs):
        fm, fp = inp.meas["force"][s], pred["force"][s]
        if np.median(np.abs(fp)) > 0 and np.median(np.abs(fm)) > 0:
            ratio = float(np.median(np.abs(fm)) / np.median(np.abs(fp)))
            if not 0.02 < ratio < 50:
                raise InputError("force_N", float(np.median(fm)), f"newtons, about the nominal {np.median(fp):.4g} N",
                                 files[i], "units look wrong (kN or lbf?)")
        q = inp.meas["flow"][s]
        if np.all(np.isfinite(q)):
            qr = float(np.sqrt(np.mean(q ** 2)))
            qn = float(np.sqrt(np.mean(pred["flow"][s] ** 2)))
            if qn > 0 and not 1e-2 < qr / qn < 1e2:
                raise InputError("flow_m3_s", qr, f"m^3/s, about the kinematic {qn:.3g} m^3/s (rms)", files[i],
                                 "units look wrong (L/min or mL/s?)")


def _has(inp: M.Inputs, signal: str) -> bool:
    return bool(inp.mask(signal).sum() >= 32)


def analyse(ds):
    """Everything diagnose() reports, plus the arrays the report plots (key '_arrays')."""
    t0 = time.perf_counter()
    rig = ds.rig
    tr, ho = ds.split("train"), ds.split("heldout")
    inp_tr, inp_ho = M.build_inputs(rig, tr), M.build_inputs(rig, ho)
    inp_all = M.build_inputs(rig, tr + ho)
    files = [t["file"] for t in tr + ho]
    nom_all = M.nominal(inp_all)
    _unit_checks(inp_all, nom_all, files)
    signals = [s for s in M.SIGNALS if _has(inp_tr, s) and _has(inp_ho, s)]
    skipped = [s for s in M.SIGNALS if s not in signals]

    resid_all, floor, norm, gap, nominal_stats = {}, {}, {}, {}, {}
    noise = {}
    for s in signals:
        m = inp_all.mask(s)
        r = np.where(m, inp_all.meas[s] - nom_all[s], np.nan)
        resid_all[s] = r
        nf = W.noise_floor(inp_all, np.nan_to_num(r), s, W.noise_sources(inp_all, s))
        floor[s] = nf["sigma"]
        norm[s] = float(np.std(inp_all.meas[s][m])) or 1.0
        gap[s] = bool(nf["lf_ratio"] > W.LF_RATIO_MIN)
        rtr, ntr, _ = F.nominal_rss(s, inp_tr)
        rho, nho, _ = F.nominal_rss(s, inp_ho)
        nominal_stats[s] = (rtr, ntr, rho, nho)
        noise[s] = {"sigma": nf["sigma"], "unit": M.UNITS[s], "nrmse": nf["sigma"] / norm[s],
                    "sigma_sensor": nf["sigma_sensor"],
                    "sigma_differencing": nf["sigma_differencing"], "lf_excess_ratio": nf["lf_ratio"],
                    "channel_sigma": W.channel_noise(inp_all, inp_all.meas[s], s),
                    "method": nf["method"]}

    fits = {}
    for s in signals:
        fits[s] = {CALIBRATION_ONLY: F.fit(CALIBRATION_ONLY, s, inp_tr, inp_ho, floor[s])}
        for eid, e in REGISTRY.items():
            if e.signal == s:
                fits[s][eid] = F.fit(eid, s, inp_tr, inp_ho, floor[s])
    ranking = F.score(fits, nominal_stats, floor, norm, gap)
    verdict = F.verdict(ranking, gap)
    per_signal = {s: F.verdict([r for r in ranking if r["signal"] == s], gap) for s in signals}

    # signatures on the calibration-only residual (all trials), the report's tie of effect to evidence
    cal_resid = {}
    for s in signals:
        v = fits[s][CALIBRATION_ONLY].params
        pred = F.predict(inp_all, s, None, v)
        cal_resid[s] = np.where(inp_all.mask(s), inp_all.meas[s] - pred, 0.0)
    for row in ranking:
        if row["effect"] != CALIBRATION_ONLY:
            row["signature"] = W.signature(row["effect"], row["signal"], inp_all, cal_resid[row["signal"]], nom_all)
            row["signature"]["expected"] = REGISTRY[row["effect"]].signature

    where = []
    for s in signals:
        rr = np.nan_to_num(resid_all[s])
        rtr, ntr, rho, nho = nominal_stats[s]
        entry = {"signal": s, "unit": M.UNITS[s],
                 "nrmse": {"train": math.sqrt(rtr / ntr) / norm[s], "heldout": math.sqrt(rho / nho) / norm[s]},
                 "floor_nrmse": floor[s] / norm[s], "normaliser": norm[s],
                 "significant_gap": gap[s], "lf_excess_ratio": noise[s]["lf_excess_ratio"],
                 "regimes": W.regimes(inp_all, rr, s, floor[s]),
                 "frequency": W.frequency(inp_all, rr, s, floor[s])}
        if s == "force":
            entry["hysteresis"] = W.hysteresis(inp_all, rr)
        where.append(entry)

    best = next((r for r in ranking if r["effect"] == verdict), None)
    result = {
        "version": VERSION,
        "dataset": str(ds.path),
        "verdict": verdict,
        "verdict_signal": best["signal"] if best else None,
        "verdict_by_signal": per_signal,
        "gap": {s: gap[s] for s in signals},
        "ranking": ranking,
        "where": where,
        "noise_floor": noise,
        "signals_not_tested": {s: ("no pressure_command_Pa column" if s == "pressure" else "no flow_m3_s column")
                               for s in skipped},
        "trials": [{"file": t["name"], "split": t["split"], "samples": int(t["time_s"].size),
                    "active_fibers": sorted({int(x) for x in t["active_fibers"]})} for t in tr + ho],
        "notices": list(ds.notices),
        "elapsed_s": time.perf_counter() - t0,
    }
    if best is not None:
        result["verdict_detail"] = {k: best[k] for k in ("params", "heldout_nrmse_before", "heldout_nrmse_after",
                                                          "gap_closed", "floor_nrmse")}
    arrays = {"inp_tr": inp_tr, "inp_ho": inp_ho, "inp_all": inp_all, "nom_all": nom_all, "fits": fits,
              "resid_all": resid_all, "cal_resid": cal_resid}
    return result, arrays


def diagnose(dataset_dir, json_out=None, report_dir=None) -> dict:
    """Diagnose a dynamometer trial set; optionally write the JSON and a Markdown+PNG report."""
    ds = load_dataset(Path(dataset_dir))
    result, arrays = analyse(ds)
    if report_dir:
        from .report import write_report
        result["report"] = str(write_report(Path(report_dir), result, arrays, ds))
    if json_out:
        atomic_write_json(Path(json_out), result)
    return result
