"""The bench's figures from its samples: median and spread, the walk schedule, the walk figures
(tools/bench/speed.py measures; this module only counts, so that its rules are tested on
given samples without timing anything)."""
from __future__ import annotations

import math

import numpy as np


def spread(samples) -> dict:
    """median, IQR (q75 - q25) and IQR over the median of the samples."""
    q25, q50, q75 = np.percentile(np.asarray(samples, dtype=float), [25, 50, 75])
    return {"median": float(q50), "iqr": float(q75 - q25), "iqr_rel": float((q75 - q25) / q50) if q50 else math.nan}


def _put(out: dict, name: str, samples) -> None:
    """The figure `name`: its median, IQR and IQR over the median, from `samples`, which are
    stored beside them (out["samples"][name])."""
    samples = [float(x) for x in samples]
    sp = spread(samples)
    out[name] = sp["median"]
    out[f"{name}_iqr"] = sp["iqr"]
    out[f"{name}_iqr_rel"] = sp["iqr_rel"]
    out.setdefault("samples", {})[name] = samples


def _put_median(out: dict, name: str, samples) -> None:
    """A figure reported as its median alone (few samples, or a per-step cost), with its samples stored."""
    samples = [float(x) for x in samples]
    out[name] = float(np.median(samples))
    out.setdefault("samples", {})[name] = samples


def walk_schedule(samples: int, per: int, recorded: bool = True) -> list:
    """The timed walks in order, as (sample, "plain" | "recorded"): `per` passes, each one walk
    for every sample in turn (walk i of a pass to sample i), so that the walks of a sample
    lie spread over the whole measurement. With `recorded`, each plain walk is paired with a
    recorded one, plain first on even passes and recorded first on odd ones: a load or clock
    drift that grows or fades over the measurement then weighs on both sides of every
    sample's ratio alike to first order, where plain-first throughout charges each pair's
    drift to the recorded walk."""
    order = []
    for p in range(per):
        for s in range(samples):
            if not recorded:
                order.append((s, "plain"))
            elif p % 2 == 0:
                order += [(s, "plain"), (s, "recorded")]
            else:
                order += [(s, "recorded"), (s, "plain")]
    return order


def walk_figures(walks: dict, samples: int, duration_s: float) -> dict:
    """The walk figures from the timed walks (walk_speed's `walks`): per sample, simulated
    seconds over the sums of its walks' seconds; the rerun ratio the sum of its recorded walks
    over that of its plain walks' whole calls. With every figure's samples under `samples`."""
    out = {}
    idx = np.asarray(walks["sample"], dtype=int)

    def sums(key):
        return np.bincount(idx, np.asarray(walks[key], dtype=float), minlength=samples)
    count = np.bincount(idx, minlength=samples)
    sim = count * duration_s
    for name, key in (("realtime_factor_walk", "loop_wall_s"), ("realtime_factor_walk_cpu", "loop_cpu_s"),
                      ("realtime_factor_walk_call", "plain_s"), ("realtime_factor_walk_call_cpu", "call_cpu_s")):
        # the run loop's figures and (`_call`) the whole walk() call's; `_cpu`: on the thread's
        # CPU clock, what the walk costs without the waits for the core that other processes
        # cause (equal to the wall figure on an idle machine)
        _put(out, name, sim / sums(key))
    # what a walk() call costs beyond its run loop (setup, result), ms per walk
    _put_median(out, "walk_outside_loop_ms",
                [1e3 * (c - w) for c, w in zip(walks["plain_s"], walks["loop_wall_s"])])
    if walks["recorded_s"]:
        rec = np.bincount(np.asarray(walks["recorded_sample"], dtype=int),
                          np.asarray(walks["recorded_s"], dtype=float), minlength=samples)
        _put(out, "rerun_overhead_ratio", rec / sums("plain_s"))
    else:
        out["rerun_overhead_ratio"] = None
    return out
