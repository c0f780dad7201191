"""Blind benchmark for the robot diagnosis: "real" runs with a withheld effect, diagnosed blind.

The cases and their generator are in blind_cases (every name it exports is importable from
here too); this module diagnoses each generated run (diagnose_case), scores what the held-out
gap closed could reach on it (truth_ceiling), and summarises the benchmark (summarise,
format_benchmark).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

# the generator's names stay importable from here (tests, docs and scripts name them so)
from .blind_cases import NOISE, _mjcf, add_noise, cases, make_real_run, truth_as_candidate  # noqa: F401


def truth_ceiling(run_dir, truth: dict, kw: dict, off: float = 0.01, binned=None) -> dict | None:
    """What the held-out gap closed can reach on this log: the generated effect's own parameters
    replayed as the candidate (the generator and the diagnosis share the simulator, so this closes
    all but the noise), and the same with every parameter `off` (1 %) further from its nominal:
    how steeply the score falls with a parameter error (valve switching and recruitment).
    gap: the BinnedRunGap the diagnosis used (its nominal replay cached); else built from run_dir."""
    from . import run_folder as D
    from .diagnose import BinnedRunGap, _closed, _hairs, replay_drift
    from .effects import REGISTRY, Setup
    tc = truth_as_candidate(truth, kw)
    if tc is None:
        return None
    eid, tgt, vals = tc
    eff = REGISTRY[eid]
    pb = binned if binned is not None else BinnedRunGap(D.load_log(run_dir), None, 8)
    if pb.short:
        return None
    n_ho = (pb.n_cycles - pb.n_train) * D.N_BINS
    gap = lambda rss: pb.rms_gap(rss, n_ho)
    g0, gf = gap(pb.rss(pb.features(Setup())[0], "heldout")), gap(pb.floor_rss("heldout"))
    out = {}
    for key, k in (("gap_closed_truth", 0.0), ("gap_closed_truth_1pct_off", off)):
        v = {p.name: float(np.clip(vals[p.name] + k * (vals[p.name] - p.nominal), p.lo, p.hi)) for p in eff.params}
        Y = pb.features(eff.apply(Setup(), tgt, v))[0]
        out[key] = _closed(g0, gap(pb.rss(Y, "heldout")), gf)
        if k == 0.0:
            # what a replay of the truth a hair apart leaves (diagnose.HAIR_U): the score's replay floor
            u = np.array([(vals[p.name] - p.nominal) / (p.ref - p.nominal) for p in eff.params])
            drift = replay_drift(pb, Y, [pb.features(h)[0] for h in _hairs(eff, tgt, u)], "heldout")["gap"]
            out["replay_drift_truth"] = drift
        out[key + "_replay_floor"] = _closed(g0, gap(pb.rss(Y, "heldout")), gf, drift)
    return out


def _match(truth, verdict) -> tuple:
    got = verdict if isinstance(verdict, dict) else {"effect": "none", "joint": None}
    eff_ok = got["effect"] == truth["effect"]
    loc_ok = None
    if truth.get("joint"):
        loc_ok = eff_ok and got.get("joint") == truth["joint"]
    elif truth.get("segment"):
        loc_ok = eff_ok and got.get("segment") == truth["segment"]
    return eff_ok, loc_ok


def unexplained_accuracy(rows) -> dict:
    """Share of the outside-list cases that came out unexplained, and localised right."""
    u = [r for r in rows if r["truth"]["effect"] == "unexplained"]
    return {"n": len(u), "unexplained": float(np.mean([r["effect_ok"] for r in u])) if u else None,
            "localised": float(np.mean([bool(r["location_ok"]) for r in u])) if u else None}


def diagnose_case(d, truth: dict, kw: dict) -> dict:
    """One blind case's row: the diagnosis of the generated run folder d against its truth."""
    from mckibben_biped.actuators.errors import InputError
    from . import run_folder as D
    from .diagnose import BinnedRunGap, diagnose_run
    try:
        pb = BinnedRunGap(D.load_log(d), None, 8)
        r = diagnose_run(d, binned=pb)
    except InputError as e:   # e.g. the "real" robot fell within 3 cycles: not a blind case
        return {"truth": truth, "generator": kw, "skipped": str(e)}
    eff_ok, loc_ok = _match(truth, r["verdict"])
    v = r["verdict"]
    top = r["ranking"][0] if v != "none" and r["ranking"] else None
    row = {"truth": truth, "generator": kw, "verdict": v, "effect_ok": eff_ok, "location_ok": loc_ok,
           "gap_closed_angle": top["gap_closed_angle"] if top else None,
           "gap_closed_energy": top["gap_closed_energy"] if top else None,
           "gap_closed": top["gap_closed"] if top else None,
           "gap_closed_sensor_floor": top.get("gap_closed_sensor_floor") if top else None,
           "nominal_gap_over_floor": r["noise_floor"]["nominal_gap_over_floor"],
           "fell_at_s": r["cycles"].get("fall_time_s"), "cycles": r["cycles"]["analysed"],
           "localised_by": v.get("localised_by") if isinstance(v, dict) else None,
           "wall_s": r["wall_s"], "simulations": r["simulations"]}
    if truth["effect"] not in ("none", "unexplained"):
        row.update(truth_ceiling(d, truth, kw, binned=pb) or {})
        tc = truth_as_candidate(truth, kw)
        if eff_ok and tc and isinstance(v, dict) and v.get("params"):
            # relative error of each fitted parameter against the generated one
            row["param_error"] = {k: (v["params"][k] - x) / x if x else None for k, x in tc[2].items()
                                  if k in v["params"]}
    return row


def blind_benchmark_robot(small: bool = True, seeds: int = 1, duration_s: float | None = None,
                          root=None, progress=None, outside_seeds: int | None = None, in_library: bool = True) -> dict:
    """Diagnose every blind case; confusion matrix, effect and joint accuracy, gap closed."""
    cs = cases(small, seeds, outside_seeds=outside_seeds, in_library=in_library)
    dur = duration_s or (6 * 1.125 if small else 9.0)
    rows = []
    with tempfile.TemporaryDirectory(prefix="robot_blind_", dir=root) as tmp:
        for i, (truth, kw) in enumerate(cs):
            d = make_real_run(Path(tmp) / f"case{i:02d}", kw, dur, noise_seed=1000 + i)
            row = diagnose_case(d, truth, kw)
            rows.append(row)
            if progress and "skipped" not in row:
                progress(row)
    return summarise(rows, dur)


def summarise(rows: list, dur: float) -> dict:
    """The benchmark's figures from its rows (diagnose_case), skipped cases apart."""
    skipped = [r for r in rows if "skipped" in r]
    rows = [r for r in rows if "skipped" not in r]
    labels = sorted({r["truth"]["effect"] for r in rows} | {
        (r["verdict"]["effect"] if isinstance(r["verdict"], dict) else "none") for r in rows})
    conf = {t: {p: 0 for p in labels} for t in labels}
    for r in rows:
        conf[r["truth"]["effect"]][r["verdict"]["effect"] if isinstance(r["verdict"], dict) else "none"] += 1
    loc = [r["location_ok"] for r in rows if r["location_ok"] is not None]
    joint = [r["location_ok"] for r in rows if r["truth"].get("joint")]
    gca = [r["gap_closed_angle"] for r in rows if r["effect_ok"] and r["gap_closed_angle"] is not None]
    gce = [r["gap_closed_energy"] for r in rows if r["effect_ok"] and r["gap_closed_energy"] is not None]
    # the held-out gap closed by the named effect, in-library cases named right (an unexplained
    # verdict closes, by definition, less than the explanation threshold)
    gc = [r["gap_closed"] for r in rows if r["effect_ok"] and r["truth"]["effect"] not in ("none", "unexplained")
          and r["gap_closed"] is not None]
    cls = lambda r: r["truth"].get("class") or r["truth"]["effect"]
    ceil = [r["gap_closed_truth"] for r in rows if r.get("gap_closed_truth") is not None]
    ceil1 = [r["gap_closed_truth_1pct_off"] for r in rows if r.get("gap_closed_truth_1pct_off") is not None]
    ceil1r = [r["gap_closed_truth_1pct_off_replay_floor"] for r in rows
              if r.get("gap_closed_truth_1pct_off_replay_floor") is not None]
    gcs = [r["gap_closed_sensor_floor"] for r in rows if r["effect_ok"] and r.get("gap_closed_sensor_floor") is not None
           and r["truth"]["effect"] not in ("none", "unexplained")]
    perr = [abs(x) for r in rows for x in (r.get("param_error") or {}).values() if x is not None]
    from .diagnose import diagnosis_thresholds
    return {"cases": rows, "labels": labels, "confusion": conf,
            "effect_accuracy": float(np.mean([r["effect_ok"] for r in rows])),
            "joint_accuracy": float(np.mean(joint)) if joint else None,
            "location_accuracy": float(np.mean(loc)) if loc else None,
            "median_gap_closed_angle": float(np.median(gca)) if gca else None,
            "median_gap_closed_energy": float(np.median(gce)) if gce else None,
            "median_gap_closed": float(np.median(gc)) if gc else None,
            # what the score can give (truth_ceiling): the generated parameters themselves, and 1 % off
            "median_gap_closed_truth": float(np.median(ceil)) if ceil else None,
            "median_gap_closed_truth_1pct_off": float(np.median(ceil1)) if ceil1 else None,
            "median_gap_closed_truth_1pct_off_replay_floor": float(np.median(ceil1r)) if ceil1r else None,
            # the right verdicts' gap closed against the sensor floor alone (the score before version 4)
            "median_gap_closed_sensor_floor": float(np.median(gcs)) if gcs else None,
            "median_abs_param_error": float(np.median(perr)) if perr else None,
            "median_wall_s": float(np.median([r["wall_s"] for r in rows])) if rows else None,
            "wall_s": [r["wall_s"] for r in rows],
            "outside_list": unexplained_accuracy(rows),
            "accuracy_per_class": {t: float(np.mean([r["effect_ok"] for r in rows if cls(r) == t]))
                                   for t in sorted({cls(r) for r in rows})},
            "localised_per_class": {t: float(np.mean([bool(r["location_ok"]) for r in rows if cls(r) == t]))
                                    for t in sorted({cls(r) for r in rows if r["location_ok"] is not None})},
            "n_per_class": {t: sum(cls(r) == t for r in rows) for t in sorted({cls(r) for r in rows})},
            "thresholds": diagnosis_thresholds(),
            "goals": {"effect_accuracy": 0.9, "joint_accuracy": 0.9},
            "duration_s": dur, "n_cases": len(rows), "skipped": skipped}


def format_benchmark(b: dict) -> str:
    short = {"none": "none", "joint_friction": "fric", "mass_error": "mass", "ground_compliance": "ground",
             "unexplained": "unexpl",
             "supply_pressure_droop": "droop", "line_compliance": "line", "calibration_only": "calib"}
    labs = b["labels"]
    lines = ["confusion (rows: truth, columns: verdict)",
             f"{'':8s}" + "".join(f"{short.get(l, l)[:7]:>8s}" for l in labs)]
    for t in labs:
        lines.append(f"{short.get(t, t)[:7]:8s}" + "".join(f"{b['confusion'][t][p]:8d}" for p in labs))
    f = lambda x: "n/a" if x is None else f"{x:.2f}"
    lines.append(f"effect accuracy {f(b['effect_accuracy'])} (goal 0.90), joint accuracy {f(b['joint_accuracy'])} "
                 f"(goal 0.90), joint or segment {f(b['location_accuracy'])}; cases {b['n_cases']}"
                 + (f", skipped {len(b['skipped'])} (generator run fell)" if b.get("skipped") else ""))
    ol = b.get("outside_list") or {}
    if ol.get("n"):
        lines.append(f"outside the candidate list: {ol['n']} cases, unexplained {f(ol['unexplained'])}, "
                     f"localised right {f(ol['localised'])}")
    lines.append(f"median gap closed on held-out cycles (correct verdicts): all signals {f(b.get('median_gap_closed'))} "
                 f"(sensor floor alone {f(b.get('median_gap_closed_sensor_floor'))}), "
                 f"angle {f(b['median_gap_closed_angle'])}, supply energy {f(b['median_gap_closed_energy'])}")
    if b.get("median_gap_closed_truth") is not None:
        lines.append(f"the same score for the generated parameters themselves {f(b['median_gap_closed_truth'])}, "
                     f"for them 1 % off {f(b.get('median_gap_closed_truth_1pct_off'))} (against the replay floor "
                 f"{f(b.get('median_gap_closed_truth_1pct_off_replay_floor'))}); median |relative error| of "
                     f"the fitted parameters {f(b.get('median_abs_param_error'))}")
    lines.append("per class (effect right / located right / cases): " + ", ".join(
        f"{t} {f(a)}/{f(b.get('localised_per_class', {}).get(t))}/{b['n_per_class'][t]}"
        for t, a in b["accuracy_per_class"].items()))
    if b.get("median_wall_s") is not None:
        lines.append(f"diagnosis wall time per run: median {b['median_wall_s']:.1f} s, max {max(b['wall_s']):.1f} s")
    return "\n".join(lines)
