"""Sim-to-real gap diagnosis on walking-robot run folders: where the gap is, which effect, how far.

    diagnose_run(run_dir, nominal_model=None) -> dict

Method (docs/diagnosis_robot.md):
1. Replay the run's documented config (run_folder.REPLAY_FIELDS) on the nominal MJCF for
   the first min(N, max_cycles) whole gait cycles of the log (of a run that fell, the cycles
   ending FALL_MARGIN_S before the fall; with fewer than MIN_CYCLES of them nothing is ranked,
   every candidate is untestable and the inverse dynamics gives the verdict). Then the
   per-joint inverse-dynamics residuals (inverse_dynamics), which need no re-simulation.
2. Features: every channel (joint angle, muscle pressures, flows, active fibers, per-joint
   supply power, foot normal forces) as means over 2 % bins of each cycle. A channel's
   residual is divided by its scale s = sqrt(sigma_bin^2 + (RESOLUTION_FLOOR * spread)^2): sigma_bin is
   the measurement noise of a bin mean (from the log's own high-frequency content), spread
   the channel's 1-99 % range, RESOLUTION_FLOOR = 0.5 % a resolution floor so that a noise-free log
   still gives finite weights and no signal kind swamps the others.
3. Train = the first 60 % of the cycles, held out = the rest.
4. Screen: each candidate simulated once per parameter at a reference magnitude, and at its
   mirror (-ref) where the bounds allow an error either way (mass, supply offset, ground
   friction); the train residual is projected on the changes it produces (bounded linear
   least squares, one linear piece per side) = a signature match with a linear estimate.
5. Fit: the best TOP_K of the screen are re-fitted on train with a bounded optimiser on
   re-simulations (a scan along the screen estimate, and for 2 parameters along each one's own
   estimate too, then minimize_scalar for 1 parameter, least_squares for 2). The screen's and the fits' replays stop after the train cycles;
   each fitted candidate gets one full replay for its held-out score. The others are
   reported as screened, with no held-out score. Screen replays and fits run in forked
   workers when there are (default_workers). No significant gap: nothing is screened.
6. Score on held-out cycles: BIC-equivalent n ln(RSS/n) + k ln(n) with n the number of
   held-out (cycle, bin) pairs (the channels of one bin are strongly correlated, so a bin
   counts as one observation). Significant: dBIC > 10 vs the nominal, combined gap closed
   >= 0.25 (above the noise floor and the replay's own drift a hair apart, HAIR_U) and the
   nominal held-out gap above 1.5x the noise floor. A named candidate must also fit the train
   cycles best, move the replay more than 1.5x a hair does (distinct_from_nominal), not be
   contradicted by the inverse dynamics (id_check), nor by the stance kinematics (no candidate
   changes a segment's length; a global one cannot move one foot's centre of pressure alone:
   stance_kinematics.contact_check, verdict.stance_verdict).

Modules: binned_gap (the features and floors), screen, refit (the fits and their intervals),
workers (forked replays), scores (BIC, gap closed, replay drift, distinctness), where (gap
shares, energy), verdict (`unexplained`, the inverse-dynamics and stance checks),
inverse_dynamics and stance_kinematics (no re-simulation); this module runs them in order.
"""
from __future__ import annotations

import time

import numpy as np

from . import run_folder as D
from . import inverse_dynamics as RID
from mckibben_biped.robot import results

from . import stance_kinematics as SK
from .effects import REGISTRY, Setup
# every name the diagnosis had here before it was split into modules stays importable from here
from .binned_gap import FIT_PHASE_BINS, KINDS, MAX_CYCLES, RESOLUTION_FLOOR, TRAIN_FRACTION, BinnedRunGap  # noqa: F401
from .refit import _fit_scipy, _id_start, fit  # noqa: F401
from .scores import (EXPLAIN_MIN, HAIR_STEPS, HAIR_U, SIG_ABOVE_FLOOR, SIG_DBIC, SIG_GAP_CLOSED, _bic, _closed, _hairs,  # noqa: F401
                     distinct_from_nominal, replay_drift)
from .screen import _sides, _ubounds, _vals, screen, screen_setups  # noqa: F401
from .verdict import NOT_IN_LIST, id_check, stance_verdict, unexplained_verdict  # noqa: F401
from .where import energy_block, gap_shares, stance_bins  # noqa: F401
from .workers import _pool, _prefetch, _w_features, _w_fit, default_workers  # noqa: F401

TOP_K = 3


def _stage(progress, t0, msg):
    if progress:
        progress(f"[{time.perf_counter() - t0:5.1f} s] {msg}")


def _rank(pb: BinnedRunGap, Ynom, pool, top_k, progress, t0, g):
    """Screen every candidate, fit the best top_k by re-simulation (in the workers when there
    are), score them on the held-out cycles; (ranking, features of the best)."""
    gap, rss_nom, bic_nom, n_ho, g_floor = g["gap"], g["rss_nom"], g["bic_nom"], g["n_ho"], g["g_floor"]
    a_before, a_floor, E_log, e_before, e_floor = g["a_before"], g["a_floor"], g["E_log"], g["e_before"], g["e_floor"]
    above, ho = g["above"], g["ho"]
    scr = screen(pb, Ynom, pool)
    _stage(progress, t0, f"screened {len(scr)} candidate placements ({pb.sim.n_sims} simulations so far)")
    top = scr[:top_k]
    for s_ in top:
        s_["u_axes"] = list(s_["u_axes"]) + _id_start(s_, g.get("idl") or {})
    if pool is not None:
        got = pool.map(_w_fit, [(s["effect"], s["target"], s["u"], s["u_axes"]) for s in top], chunksize=1)
        fits = [(u, info) for u, info, _, _ in got]
        pb.sim.n_sims += sum(x[2] for x in got)
        pb.sim.sim_s += sum(x[3] for x in got)
        _prefetch(pb, pool, [st for s, (u, _) in zip(top, fits)
                             for st in [REGISTRY[s["effect"]].apply(Setup(), s["target"], _vals(REGISTRY[s["effect"]], u))]
                             + _hairs(REGISTRY[s["effect"]], s["target"], u)], "all")
    else:
        fits = [fit(pb, REGISTRY[s["effect"]], s["target"], s["u"], s["u_axes"]) for s in top]
    ranking = []
    fitted_feat = {}
    for i, s in enumerate(scr):
        eff = REGISTRY[s["effect"]]
        k = len(eff.params)
        entry = {"effect": s["effect"], "joint": s["target"] if eff.per == "joint" else None,
                 "segment": s["target"] if eff.per == "segment" else None, "n_params": k,
                 "screen_rss_fraction": s["screen_rss_fraction"], "signature_match": s["signature_match"]}
        if i >= top_k:
            # screened on the train cycles only, never re-simulated over the held-out ones: no
            # held-out score is claimed for it (a linear extrapolation is not a test)
            entry.update({"params": _vals(eff, s["u"]), "fit": "screen only (train cycles, linear estimate)",
                          "train_rss": s["screen_rss_fraction"] * pb.rss(Ynom, "train"), "heldout_rss": None,
                          "heldout_gap_before": gap(rss_nom), "heldout_gap_after": None, "gap_closed": None,
                          "gap_closed_sensor_floor": None, "replay_drift": None,
                          "heldout_angle_gap_before_rad": a_before, "heldout_angle_gap_after_rad": None,
                          "gap_closed_angle": None, "heldout_energy_gap_before_J": e_before,
                          "heldout_energy_gap_after_J": None, "gap_closed_energy": None, "delta_bic": None,
                          "params_interval_95": None, "optimizer": None, "significant": False})
            ranking.append(entry)
            continue
        u, info = fits[i]
        Y = pb.features(eff.apply(Setup(), s["target"], _vals(eff, u)))[0]   # the held-out replay
        _stage(progress, t0, f"fitted {i + 1}/{top_k}: {s['effect']} {s['target'] or ''}".rstrip())
        rss = pb.rss(Y, "heldout")
        dbic = bic_nom - _bic(rss, n_ho, k)
        # what a replay of this parameter set can reproduce (HAIR_U): the score's floor includes it
        dr = replay_drift(pb, Y, [pb.features(h)[0] for h in _hairs(eff, s["target"], u)], ho)
        gc = _closed(gap(rss_nom), gap(rss), g_floor, dr["gap"])
        a_after = pb.angle_gap(Y, ho)
        e_after = abs(pb.energy(Y, ho) - E_log)
        entry.update({"params": _vals(eff, u), "fit": "optimised",
                      "train_rss": pb.rss(Y, "train"), "heldout_rss": rss,
                      "heldout_gap_before": gap(rss_nom), "heldout_gap_after": gap(rss),
                      "gap_closed": gc,
                      # the same against the sensor floor alone (the score before the replay drift)
                      "gap_closed_sensor_floor": _closed(gap(rss_nom), gap(rss), g_floor),
                      "replay_drift": dr,
                      "heldout_angle_gap_before_rad": a_before, "heldout_angle_gap_after_rad": a_after,
                      "gap_closed_angle": _closed(a_before, a_after, a_floor, dr["angle_rad"]),
                      "heldout_energy_gap_before_J": e_before, "heldout_energy_gap_after_J": e_after,
                      "gap_closed_energy": _closed(e_before, e_after, e_floor, dr["energy_J"]),
                      "delta_bic": dbic,
                      "params_interval_95": info.get("interval_95"),
                      "optimizer": info.get("optimizer")})
        entry["significant"] = bool(above and dbic > SIG_DBIC and gc is not None and gc >= SIG_GAP_CLOSED)
        ranking.append(entry)
        fitted_feat[len(ranking) - 1] = Y
    # the re-simulated fits by held-out BIC first, then the screened-only ones by their train fit
    order = sorted(range(len(ranking)), key=lambda i: (ranking[i]["delta_bic"] is None,
                                                       -(ranking[i]["delta_bic"] or 0.0),
                                                       ranking[i]["screen_rss_fraction"]))
    ranking = [ranking[i] for i in order]
    best_Y = fitted_feat[order[0]]
    return ranking, best_Y


def diagnose_run(run_dir, nominal_model=None, max_cycles: int = MAX_CYCLES, top_k: int = TOP_K,
                 log: D.RobotLog | None = None, progress=None, workers: int | None = None,
                 binned: BinnedRunGap | None = None) -> dict:
    """progress: a callable taking one line per stage (the CLI prints them on stderr).
    workers: processes for the screen's replays and the fits (default_workers(); 1 = in-process).
    binned: a BinnedRunGap of this log already built (its replays cached), used as it is (the blind
    benchmark scores the truth on the same one afterwards); it fixes the nominal model and the
    cycles, so nominal_model and max_cycles must not be given with it."""
    t0 = time.perf_counter()
    if binned is not None:
        if nominal_model is not None or max_cycles != MAX_CYCLES and max_cycles != binned.max_cycles:
            raise ValueError("diagnose_run: nominal_model and max_cycles are those of `binned`")
        if log is not None and log is not binned.log:
            raise ValueError("diagnose_run: `log` must be binned.log")
        max_cycles = binned.max_cycles
    log = log or (binned.log if binned is not None else D.load_log(run_dir))
    _stage(progress, t0, f"read {log.folder}")
    pb = binned if binned is not None else BinnedRunGap(log, nominal_model, max_cycles)
    Ynom, res_nom, cols_nom = pb.features(Setup())
    _stage(progress, t0, f"nominal replay of {pb.n_cycles} cycles")
    # a run that fell early has no held-out cycles (BinnedRunGap.short): its gap is judged on all of them
    ho = "train" if pb.short else "heldout"
    n_ho = (pb.n_cycles if pb.short else pb.n_cycles - pb.n_train) * D.N_BINS
    rss_nom = pb.rss(Ynom, ho)
    floor_ho = pb.floor_rss(ho)
    bic_nom = _bic(rss_nom, n_ho, 0)
    gap = lambda rss: pb.rms_gap(rss, n_ho)
    g_floor = gap(floor_ho)
    a_before, a_floor = pb.angle_gap(Ynom, ho), pb.angle_floor()
    E_log = pb.energy(pb.Y, ho)
    e_before, e_floor = abs(pb.energy(Ynom, ho) - E_log), pb.energy_floor(ho)
    above = gap(rss_nom) > SIG_ABOVE_FLOOR * g_floor
    n_tr_bins = pb.n_train * D.N_BINS
    g_floor_tr = pb.rms_gap(pb.floor_rss("train"), n_tr_bins)
    g_tr = pb.rms_gap(pb.rss(Ynom, "train"), n_tr_bins)
    above_train = g_tr > SIG_ABOVE_FLOOR * g_floor_tr
    # where the missing torque lives first: it needs no re-simulation (the logged motion and the
    # nominal replay's own through mj_inverse), and it holds when the gait has diverged
    scatter = None
    if pb.short:
        # fell after 1-2 cycles: the scatter of one cycle of a right model from a longer nominal replay
        _, cols_long = pb.sim.run(Setup(), RID.SCATTER_CYCLES * log.period_s)
        scatter = RID.replay_scatter(log, pb.sim.model_path, cols_long, RID.SCATTER_CYCLES)
    # the log's inverse dynamics, once: the swing localisation and the centre of pressure both read
    # it (the nominal replay's own, their reference, is kept in pb.id_ref_cache for them and for
    # the candidates' checks)
    id_log = RID.log_residuals(log, pb.sim.model_path, pb.n_cycles)
    idl = RID.localise(log, pb.sim.model_path, pb.n_cycles, cols_nom, scatter, ref_cache=pb.id_ref_cache,
                       residuals=id_log)
    _stage(progress, t0, "inverse-dynamics residuals per joint")
    # where the nominal model puts the soles at the logged pose: a leg length or one foot's contact
    contact = SK.contact_check(log, pb.sim.model_path, pb.n_cycles, cols_nom, float(res_nom.robot.mass_kg) * results.G,
                               pb.id_ref_cache, residuals=id_log)
    _stage(progress, t0, "stance kinematics of both feet")
    # the gap figures every result reports (_result), whatever the verdict's path
    g_all = dict(g_floor=g_floor, a_floor=a_floor, e_floor=e_floor, gap_nom=gap(rss_nom), E_log=E_log,
                 g_tr=g_tr, g_floor_tr=g_floor_tr, above=above, above_train=above_train, part=ho)
    untestable = []
    if pb.short:
        why = (f"{pb.n_cycles} whole gait cycle(s) before the fall: no held-out cycles to score a fit on "
               f"(>= {D.MIN_CYCLES} needed)")
        untestable = [{"effect": eid, "reason": why} for eid in REGISTRY]
        verdict = unexplained_verdict(pb, Ynom, [], idl, above, False, contact) if above else "none"
        if above:
            verdict["points_to"].insert(0, f"the run fell at {log.fall_time_s:.2f} s, the nominal replay walks"
                                        if not res_nom.fell else f"the run fell at {log.fall_time_s:.2f} s")
        return _result(pb, log, verdict, [], Ynom, None, res_nom, cols_nom, idl, contact, untestable, t0, max_cycles,
                       g_all)
    if not (above or above_train):
        # no significant gap, train or held-out: `none`, and nothing to rank (no replay spent on it)
        return _result(pb, log, "none", [], Ynom, None, res_nom, cols_nom, idl, contact, untestable, t0, max_cycles, g_all)
    workers = default_workers() if workers is None else max(1, int(workers))
    pool = _pool(pb, workers)
    try:
        ranking, best_Y = _rank(pb, Ynom, pool, top_k, progress, t0,
                                dict(gap=gap, rss_nom=rss_nom, bic_nom=bic_nom, n_ho=n_ho, g_floor=g_floor, idl=idl,
                                     a_before=a_before, a_floor=a_floor, E_log=E_log, e_before=e_before,
                                     e_floor=e_floor, above=above, ho=ho))
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    verdict = "none"
    b = ranking[0]
    explained = bool(b["significant"] and b["gap_closed"] is not None and b["gap_closed"] >= EXPLAIN_MIN)
    # the train and the held-out cycles must agree on the best account: a candidate that leads on the
    # held-out cycles while another fitted one matches the train cycles better is no specific match
    # (a gait shift that many perturbations share). A generated library effect's own candidate fitted
    # its train cycles 5-10x better than the next in the benchmark; a changed sole's best held-out
    # candidate had the highest train residual of the three.
    fitted = [r for r in ranking if r["fit"] == "optimised"]
    b["train_best"] = bool(b["train_rss"] is not None and b["train_rss"] <= min(r["train_rss"] for r in fitted))
    if explained and not b["train_best"]:
        explained = False
    if explained:
        # the named candidate's replay must differ from the nominal's by more than a hair does
        b["distinct_from_nominal"] = distinct_from_nominal(pb, b, best_Y, Ynom, ho)
        _stage(progress, t0, "the best candidate against the nominal's own replay drift")
        explained = b["distinct_from_nominal"]["distinct"]
    if explained:
        # the replay residual alone can be matched in part by a wrong effect (a longer sole by a knee's
        # friction): the named candidate must also need the swing torque the log needs
        b["inverse_dynamics_check"] = id_check(pb, log, b, idl, cols_nom)
        _stage(progress, t0, "inverse-dynamics check of the best candidate")
        explained = not b["inverse_dynamics_check"]["contradicted"]
    if explained:
        # the stance kinematics: no candidate changes a segment's length, and a global one (ground,
        # supply, lines, calibration) acts on both feet alike (stance_kinematics.contact_check)
        b["stance_kinematics_check"] = stance_verdict(contact, REGISTRY[b["effect"]].per, b["effect"])
        explained = not b["stance_kinematics_check"]["contradicted"]
    if explained:
        verdict = {"effect": b["effect"], "joint": b["joint"]}
        if b["segment"]:
            verdict["segment"] = b["segment"]
        verdict["params"] = b["params"]
        if b.get("params_interval_95"):
            verdict["params_interval_95"] = b["params_interval_95"]
    elif above or above_train:
        verdict = unexplained_verdict(pb, Ynom, ranking, idl, above, above_train, contact)
    return _result(pb, log, verdict, ranking, Ynom, best_Y, res_nom, cols_nom, idl, contact, untestable, t0, max_cycles,
                   g_all)


def _result(pb, log, verdict, ranking, Ynom, best_Y, res_nom, cols_nom, idl, contact, untestable, t0, max_cycles,
            g) -> dict:
    lab = f"{ranking[0]['effect']} {ranking[0]['joint'] or ranking[0]['segment'] or ''}".strip() if ranking else ""
    return {
        "run": str(log.folder), "time_series": str(log.ts_file),
        "nominal_model": str(pb.sim.model_path),
        "replay": {k: getattr(log.cfg, k) for k in D.REPLAY_FIELDS} | {"duration_s": pb.duration},
        "cycles": {"period_s": log.period_s, "analysed": pb.n_cycles, "train": list(range(pb.n_train)),
                   "heldout": list(range(pb.n_train, pb.n_cycles)),
                   "fall_time_s": log.fall_time_s, "fall_margin_s": D.FALL_MARGIN_S if log.fall_time_s else None},
        "verdict": verdict,
        "ranking": ranking,
        "untestable": untestable,
        "noise_floor": {
            "per_kind_sigma": {k: float(np.median(pb.sigma[pb.kind == k])) for k in KINDS if (pb.kind == k).any()},
            "heldout_gap_floor": g["g_floor"], "angle_floor_rad": g["a_floor"], "energy_floor_J": g["e_floor"],
            "nominal_heldout_gap": g["gap_nom"],
            "nominal_gap_over_floor": g["gap_nom"] / g["g_floor"] if g["g_floor"] > 0 else None,
            "cycles_judged": "all (no held-out cycles)" if pb.short else "held-out",
            "method": "MAD of the residual from a 21-sample local cubic (Savitzky-Golay), per channel; "
                      "per 2 % bin mean divided by sqrt(samples per bin)"},
        "where": {"before": gap_shares(pb, Ynom, "nominal"),
                  "after": gap_shares(pb, best_Y, lab) if best_Y is not None else None},
        "energy": energy_block(pb, res_nom, cols_nom) | {"heldout_log_J": g["E_log"],
                                                         "heldout_sim_J": pb.energy(Ynom, g["part"])},
        "candidates": {eid: {"per": e.per, "params": [vars(p) for p in e.params], "signature": e.signature}
                       for eid, e in REGISTRY.items()},
        "not_modelled": NOT_IN_LIST,
        "notices": log.notices,
        "simulations": pb.sim.n_sims, "simulated_s": pb.sim.sim_s, "wall_s": time.perf_counter() - t0,
        "inverse_dynamics": idl,
        # the stance kinematics (stance_kinematics.contact_check); results written before it had a
        # key of its own hold it under inverse_dynamics (stance_of reads either)
        "stance": contact,
        "train_gap": {"train_gap": g["g_tr"], "train_floor": g["g_floor_tr"], "significant": g["above_train"],
                      "heldout_significant": g["above"], "train_only": bool(g["above_train"] and not g["above"])},
        "thresholds": diagnosis_thresholds(max_cycles),
    }


def stance_of(result: dict) -> dict:
    """The stance kinematics block of a diagnosis result: its own key, or, in a result written
    before it had one, inverse_dynamics["stance"]; {} where neither holds it."""
    if result.get("stance") is not None:
        return result["stance"]
    return (result.get("inverse_dynamics") or {}).get("stance") or {}


def diagnosis_thresholds(max_cycles: int = MAX_CYCLES) -> dict:
    """Every threshold the verdict and the localisation use (docs/diagnosis_robot.md)."""
    return {"delta_bic": SIG_DBIC, "gap_closed": SIG_GAP_CLOSED, "above_floor": SIG_ABOVE_FLOOR,
            "explain_min_gap_closed": EXPLAIN_MIN, "distinct_from_nominal_factor": SIG_ABOVE_FLOOR, "id_chi2_min": RID.ID_CHI2_MIN,
            "id_check_mismatch_chi2_min": RID.ID_CHI2_MIN,
            "id_parent_share": RID.PARENT_SHARE, "id_parent_chi2_min": RID.PARENT_CHI2_MIN,
            "id_parent_corr_min": RID.PARENT_CORR_MIN, "id_sys_fraction": RID.SYS_FRACTION,
            "id_scatter_cycles_short_run": RID.SCATTER_CYCLES,
            "fall_margin_s": D.FALL_MARGIN_S, "min_cycles_for_ranking": D.MIN_CYCLES,
            "replay_hair_u": HAIR_U, "replay_hair_steps": list(HAIR_STEPS),
            "stance_leg_asym_min_m": SK.LEG_ASYM_MIN_M, "stance_chi2_min": SK.LEG_CHI2_MIN,
            "stance_length_mean_share": SK.LENGTH_MEAN_SHARE, "stance_load_fraction": SK.STANCE_LOAD_FRACTION,
            "cop_ratio_min": SK.COP_RATIO_MIN, "cop_min_m": SK.COP_MIN_M, "RES": RESOLUTION_FLOOR, "train_fraction": TRAIN_FRACTION, "max_cycles": max_cycles, "top_k_fitted": TOP_K}
