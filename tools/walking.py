"""Walking runs and the three-scheme comparison, as library calls the CLI formats.

One Runner (MjData, buffers, compiled callbacks) per model file per process:
compiling the callbacks costs about 2 s, a run of 15 s of walking about 0.2 s.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

import mckibben_biped.gaits as gaits
from mckibben_biped.robot import model as robot_model, results
from mckibben_biped.robot.run import SCHEMES, RunConfig, RunResult, Runner
from mckibben_biped.tools import interrupts

_RUNNERS: dict = {}
TARGET_DISTANCE_M = 10.0


def runner(model_path: str | None = None, compiled: bool = True) -> Runner:
    key = (str(model_path or robot_model.default_model_path()), compiled)
    if key not in _RUNNERS:
        _RUNNERS[key] = Runner(robot_model.load(model_path), compiled=compiled)
    return _RUNNERS[key]


def default_duration(cycle: gaits.GaitCycle, speed_scale: float | None) -> float:
    """Long enough to cover 10 m with a margin: the robot makes ~85 % of nominal speed."""
    s = speed_scale or float(cycle.meta.get("default_speed_scale", 1.0))
    v = cycle.speed_m_s * s if math.isfinite(cycle.speed_m_s) and cycle.speed_m_s > 0 else 0.5
    return float(min(120.0, max(5.0, math.ceil(1.25 * TARGET_DISTANCE_M / (0.85 * v)))))


def walk(cfg: RunConfig, progress: bool = False, on_chunk=None) -> RunResult:
    """One run of cfg (defaults filled in); on_chunk: see robot.run.Runner.run."""
    cycle = gaits.load_gait(cfg.gait, grf=cfg.grf)
    if cfg.duration_s is None:
        cfg = dataclasses.replace(cfg, duration_s=default_duration(cycle, cfg.speed_scale))
    cfg.validate()
    r = runner(cfg.model, cfg.compiled)
    gaits.check_joint_ranges(cycle, r.robot.joint_range, r.robot.path)

    def chunk(log_so_far):
        # numba's compile (in runner()) can swallow a Ctrl-C: honour it at every chunk boundary
        interrupts.check()
        if on_chunk is not None:
            on_chunk(log_so_far)

    res = r.run(cycle, cfg, progress=progress, on_chunk=chunk)
    interrupts.check()
    return res


def compare(base: RunConfig, progress: bool = False) -> tuple[dict, dict]:
    """The three schemes on one gait: ({scheme: RunResult}, the comparison dict)."""
    runs = {s: walk(dataclasses.replace(base, actuation=s), progress) for s in SCHEMES}
    table = {s: results.summary(r) for s, r in runs.items()}
    cyl, bun = table["cylinder"]["supply_J"], table["bundle"]["supply_J"]
    out = {"gait": base.gait, "fibers": base.fibers, "supply_psi": base.supply_psi,
           "duration_s": runs["bundle"].config.duration_s,
           "schemes": table,
           "bundle_saving_vs_cylinder_pct": 100.0 * (1.0 - bun / cyl) if cyl > 0 else float("nan"),
           "bundle_saving_vs_single_pct": 100.0 * (1.0 - bun / table["single"]["supply_J"])}
    return runs, out


def table_lines(out: dict) -> list[str]:
    lines = [f"gait {out['gait']}, {out['duration_s']:.0f} s, supply {out['supply_psi']:.0f} psi, "
             f"{out['fibers']} fibers per bundle",
             f"{'scheme':9s} {'dist m':>7s} {'fell':>5s} {'supply J':>9s} {'mech+ J':>8s} {'throttle':>8s} "
             f"{'COT':>6s} {'mechCOT':>7s} {'closure':>8s}"]
    for s, r in out["schemes"].items():
        lines.append(f"{s:9s} {r['distance_m']:7.2f} {str(r['fell']):>5s} {r['supply_J']:9.0f} "
                     f"{r['mechanical_positive_J']:8.0f} {100 * r['throttling_share']:7.1f}% {r['cot']:6.2f} "
                     f"{r['mechanical_cot']:7.3f} {r['ledger_closure_rel']:8.1e}")
    lines.append(f"bundle saves {out['bundle_saving_vs_cylinder_pct']:.1f} % of supply energy vs cylinder, "
                 f"{out['bundle_saving_vs_single_pct']:.1f} % vs single muscle")
    return lines


def plots(runs: dict, out: dict, prefix) -> list:
    """Bar chart of supply/mechanical/throttling energy and per-joint power over the cycle."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    from mckibben_biped.tools.fileio import save_figure

    prefix = Path(prefix)
    paths = []
    schemes = list(out["schemes"])
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.arange(len(schemes))
    for i, (key, lab) in enumerate((("supply_J", "supply"), ("throttling_J", "throttling"),
                                    ("mechanical_positive_J", "positive mechanical"))):
        ax.bar(x + (i - 1) * 0.27, [out["schemes"][s][key] for s in schemes], 0.27, label=lab)
    ax.set_xticks(x, [f"{s}\nCOT {out['schemes'][s]['cot']:.2f}" for s in schemes])
    ax.set_ylabel("energy (J)")
    ax.set_title(f"{out['gait']}: hydraulic energy by scheme ({out['duration_s']:.0f} s)")
    ax.legend()
    p = prefix.with_name(prefix.name + "_energy.png")
    save_figure(fig, p)
    paths.append(p)
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for s, r in runs.items():
        cols = results.timeseries(r)
        period = r.cycle.period_s / r.config.speed_scale
        ph = (cols["time_s"] / period) % 1.0
        bins = np.linspace(0, 1, 51)
        idx = np.clip(np.digitize(ph, bins) - 1, 0, 49)
        for j, jn in enumerate(gaits.JOINTS):
            pw = cols[f"{jn}.supply_power_W"]
            mean = np.bincount(idx, pw, 50) / np.maximum(np.bincount(idx, minlength=50), 1)
            axes.flat[j].plot(100 * 0.5 * (bins[1:] + bins[:-1]), mean, label=s)
            axes.flat[j].set_title(jn)
    for ax in axes[1]:
        ax.set_xlabel("gait cycle (%)")
    for ax in axes[:, 0]:
        ax.set_ylabel("supply power (W)")
    axes.flat[0].legend()
    fig.suptitle("Mean supply power per joint over the gait cycle")
    p = prefix.with_name(prefix.name + "_joint_power.png")
    save_figure(fig, p)
    paths.append(p)
    return paths
