"""The blind benchmark: trial sets with each effect on (two magnitudes, several seeds), with
the rig's fits wrong alone (calibration_only), with nothing, and with four effects outside
the library (right verdict: `unexplained`); the diagnoser reads each set from disk and is
told nothing else.

generator="independent" (the default): `independent_rig.py`, a rig simulator that shares no code
with the diagnoser's model or candidates. generator="synth": the older generator built on
the diagnoser's own kernels with the forms of `real_rig_forms.py` (kept for comparison; partly
circular, so not the benchmark of record).

Every case draws its own rig (alpha0, r0, l0, supply, fiber count, both fits). Effect cases
also carry a small calibration error of the fits (CAL_ERROR_IN_EFFECT_CASES, random sign) so
that calibration alone is a real competitor; "none" cases have exact fits.
"""
from __future__ import annotations

import statistics
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from .effects import CALIBRATION_ONLY, REGISTRY

CLASSES = ("none", CALIBRATION_ONLY) + tuple(REGISTRY)
MAGS = ("small", "large")
CAL_ERROR_IN_EFFECT_CASES = 0.03


def cases(seeds: int = 3, small: bool = False) -> list:
    """(class, magnitude, seed) triples; `small`: one seed. 'none' gets 2 x seeds cases like the others."""
    n = 1 if small else max(int(seeds), 1)
    out = []
    for ci, cls in enumerate(CLASSES):
        for mi, mag in enumerate(MAGS):
            for s in range(n):
                out.append((cls, mag if cls != "none" else "-", 7919 * (ci + 1) + 101 * mi + s))
    return out


def cases_independent(seeds: int = 3, small: bool = False, seed_offset: int = 0) -> list:
    from .independent_rig import CLASSES as RC
    n = 1 if small else max(int(seeds), 1)
    return [(cls, mag, 7919 * (ci + 1) + 101 * mi + s + seed_offset, "independent")
            for ci, cls in enumerate(RC) for mi, mag in enumerate(MAGS) for s in range(n)]


def run_case_independent(case, root: str | None = None, cal_error: float = CAL_ERROR_IN_EFFECT_CASES,
                         scale: float = 1.0) -> dict:
    from . import independent_rig
    from .diagnose import diagnose
    cls, mag, seed, _ = case
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        d = Path(tmp) / "set"
        mi = MAGS.index(mag)
        knob = mi if scale == 1.0 or cls == "none" else independent_rig.MAGS[cls][mi] * scale
        truth = independent_rig.make_set(d, cls, knob, seed=seed, cal_error=cal_error, write_truth=False)
        t0 = time.perf_counter()
        res = diagnose(d)
        elapsed = time.perf_counter() - t0
    expected = "unexplained" if cls in independent_rig.OUTSIDE_CLASSES else cls
    row = next((r for r in res["ranking"] if r["effect"] == res["verdict"] and r.get("explains")), None)
    u = res["unexplained"]
    return {"class": cls, "magnitude": mag, "seed": seed, "verdict": res["verdict"], "expected": expected,
            "correct": res["verdict"] == expected,
            "gap_closed": row["gap_closed"] if row else None,
            "heldout_nrmse_before": row["heldout_nrmse_before"] if row else None,
            "heldout_nrmse_after": row["heldout_nrmse_after"] if row else None,
            "params": row["params"] if row else None,
            "unexplained_signals": [x["signal"] for x in u],
            "best_gap_closed_unexplained": max([c["gap_closed"] or 0.0 for x in u for c in x["best_candidates"]],
                                               default=None),
            "points_to": [h for x in u for h in x["points_to"]],
            "before_over_floor": max((w["nrmse"]["heldout"] / w["floor_nrmse"] for w in res["where"]), default=None),
            "truth": {k: truth[k] for k in ("params", "calibration_gains", "magnitude")},
            "diagnose_s": elapsed}


def run_case(case, root: str | None = None, cal_error: float = CAL_ERROR_IN_EFFECT_CASES, scale: float = 1.0) -> dict:
    if len(case) == 4:
        return run_case_independent(case, root, cal_error, scale)
    from . import synthetic_trials as synth
    from .diagnose import diagnose
    cls, mag, seed = case
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        d = Path(tmp) / "set"
        effect = {"none": None, CALIBRATION_ONLY: "calibration"}.get(cls, cls)
        knob = "small"
        if cls != "none":
            knob = synth.MAGNITUDES["calibration" if cls == CALIBRATION_ONLY else cls][mag] * scale
        truth = synth.make_trial_set(d, effect, knob, form="real", seed=seed,
                                     calibration_error=cal_error if cls not in ("none", CALIBRATION_ONLY) else 0.0,
                                     write_truth=False)
        t0 = time.perf_counter()
        res = diagnose(d)
        elapsed = time.perf_counter() - t0
    row = next((r for r in res["ranking"] if r["effect"] == res["verdict"]), None)
    tsig = "force" if cls in ("none", CALIBRATION_ONLY) else REGISTRY[cls].signal
    w = next(x for x in res["where"] if x["signal"] == tsig)
    return {"class": cls, "magnitude": mag, "seed": seed, "verdict": res["verdict"], "expected": cls,
            "before_over_floor": w["nrmse"]["heldout"] / w["floor_nrmse"],
            "correct": res["verdict"] == cls,
            "gap_closed": row["gap_closed"] if row else None,
            "heldout_nrmse_before": row["heldout_nrmse_before"] if row else None,
            "heldout_nrmse_after": row["heldout_nrmse_after"] if row else None,
            "params": row["params"] if row else None,
            "truth": {k: v for k, v in truth.items() if k in ("effects", "calibration_gains")},
            "diagnose_s": elapsed}


def blind_benchmark(seeds: int = 3, small: bool = False, workers: int = 1, root: str | None = None,
                    progress=None, scale: float = 1.0, generator: str = "independent", seed_offset: int = 0) -> dict:
    """Run the benchmark; returns cases, confusion matrix, accuracy (overall and per class), median
    held-out gap_closed per in-library class. `scale` multiplies every magnitude (a sensitivity
    study; the benchmark proper uses 1)."""
    if generator == "independent":
        from .independent_rig import CLASSES as classes, OUTSIDE_CLASSES as outside
        todo = cases_independent(seeds, small, seed_offset)
    else:
        classes, outside = CLASSES, ()
        todo = cases(seeds, small)
    t0 = time.perf_counter()
    results = []
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            n = len(todo)
            for r in ex.map(run_case, todo, [root] * n, [CAL_ERROR_IN_EFFECT_CASES] * n, [scale] * n):
                results.append(r)
                if progress:
                    progress(r)
    else:
        for c in todo:
            r = run_case(c, root, scale=scale)
            results.append(r)
            if progress:
                progress(r)
    lib = [c for c in classes if c not in outside]
    labels = lib + ["unexplained"] + sorted({r["verdict"] for r in results} - set(lib) - {"unexplained"})
    confusion = {c: {v: 0 for v in labels} for c in classes}
    for r in results:
        confusion[r["class"]][r["verdict"]] += 1
    correct = [r for r in results if r["correct"]]
    med = {}
    for c in lib:
        if c == "none":
            continue
        g = [r["gap_closed"] for r in results if r["class"] == c and r["correct"] and r["gap_closed"] is not None]
        med[c] = statistics.median(g) if g else None
    per_class = {c: _acc([r for r in results if r["class"] == c]) for c in classes}
    times = [r["diagnose_s"] for r in results]
    lib_rows = [r for r in results if r["class"] not in outside]
    out_rows = [r for r in results if r["class"] in outside]
    gcs = [r["gap_closed"] for r in lib_rows if r["correct"] and r["gap_closed"] is not None]
    return {"generator": generator, "cases": results, "labels": labels, "classes": list(classes),
            "outside_library_classes": list(outside), "confusion": confusion,
            "accuracy": len(correct) / len(results) if results else 0.0,
            "accuracy_per_class": per_class,
            "accuracy_library_classes": _acc(lib_rows), "accuracy_outside_classes": _acc(out_rows),
            "n_cases": len(results),
            "median_gap_closed": med,
            "median_gap_closed_library": statistics.median(gcs) if gcs else None,
            "diagnose_seconds": {"median": statistics.median(times), "max": max(times)},
            "wall_s": time.perf_counter() - t0,
            "median_before_over_floor": _snr_table(results),
            "settings": {"seeds": 1 if small else seeds, "small": small, "scale": scale, "generator": generator,
                         "seed_offset": seed_offset,
                         "calibration_error_in_effect_cases": CAL_ERROR_IN_EFFECT_CASES}}


def _acc(rows):
    return sum(r["correct"] for r in rows) / len(rows) if rows else None


def _snr_table(results) -> dict:
    """Median held-out NRMSE before / floor on the truth's signal, per class and magnitude."""
    out = {}
    for r in results:
        out.setdefault(r["class"], {}).setdefault(r["magnitude"], []).append(r["before_over_floor"])
    return {c: {m: (statistics.median([x for x in v if x is not None]) if any(x is not None for x in v) else None)
                for m, v in d.items()} for c, d in out.items()}


_SHORT = {"none": "none", CALIBRATION_ONLY: "calib", "braid_friction": "fric", "viscous_damping": "damp",
          "bladder_elasticity": "elast", "fluid_compressibility": "compr", "sensor_delay": "delay",
          "valve_dynamics": "valve", "unexplained": "unexpl"}


def format_benchmark(res: dict) -> str:
    labels = res["labels"]
    classes = res.get("classes", CLASSES)
    short = [_SHORT.get(v, v[:6]) for v in labels]
    w = max(len(c) for c in classes) + 1
    lines = [f"Confusion matrix (rows: truth, columns: verdict; generator {res.get('generator', 'synth')})",
             " " * w + " ".join(f"{s:>6s}" for s in short) + "   accuracy"]
    for c in classes:
        acc = res.get("accuracy_per_class", {}).get(c)
        lines.append(f"{c:<{w}s}" + " ".join(f"{res['confusion'][c][v]:6d}" for v in labels)
                     + (f"   {acc:.2f}" if acc is not None else ""))
    lines.append(f"accuracy: {res['accuracy']:.3f} over {res['n_cases']} cases")
    if res.get("outside_library_classes"):
        lines.append(f"  in-library classes {res['accuracy_library_classes']:.3f}, outside the library "
                     f"(right answer: unexplained) {res['accuracy_outside_classes']:.3f}")
    lines.append("median held-out NRMSE before / noise floor (largest signal; small, large):")
    for c, d in res["median_before_over_floor"].items():
        lines.append(f"  {c:<{w}s} " + ", ".join(f"{m} {v:.2f}" for m, v in d.items() if v is not None))
    lines.append("median held-out gap_closed where the verdict is right:")
    for c, g in res["median_gap_closed"].items():
        lines.append(f"  {c:<{w}s} {'-' if g is None else f'{g:.3f}'}")
    if res.get("median_gap_closed_library") is not None:
        lines.append(f"  all in-library effects: {res['median_gap_closed_library']:.3f}")
    t = res["diagnose_seconds"]
    lines.append(f"diagnosis time per 9-trial set: median {t['median']:.2f} s, max {t['max']:.2f} s "
                 f"(benchmark wall {res['wall_s']:.1f} s)")
    return "\n".join(lines)
