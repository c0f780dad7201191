"""Walking runs and the four-scheme comparison, as library calls the CLI formats.

One Runner (MjData, buffers, compiled callbacks) per model file per process:
compiling the callbacks costs about 2 s, a run of 15 s of walking about 0.2 s.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time

import numpy as np

import mckibben_biped.gaits as gaits
from mckibben_biped.actuators.units import Pa_to_psi
from mckibben_biped.robot import model as robot_model, results
from mckibben_biped.robot.run import SCHEMES, RunConfig, RunResult, Runner
from mckibben_biped.tools.io import interrupts

log = logging.getLogger(__name__)
_RUNNERS: dict = {}
TARGET_DISTANCE_M = 10.0


def runner(model_path: str | None = None, compiled: bool = True) -> Runner:
    key = (str(model_path or robot_model.default_model_path()), compiled)
    if key not in _RUNNERS:
        t0 = time.perf_counter()
        _RUNNERS[key] = Runner(robot_model.load(model_path), compiled=compiled)
        log.info("loaded %s and built its %s callbacks in %.1f s", key[0], "compiled" if compiled else "Python",
                 time.perf_counter() - t0)
    return _RUNNERS[key]


def default_duration(cycle: gaits.GaitCycle, speed_scale: float | None) -> float:
    """Long enough to cover 10 m at the gait's nominal speed, with a 25 % margin (a valid
    run makes at least 90 % of it)."""
    s = speed_scale or float(cycle.meta.get("default_speed_scale", 1.0))
    v = cycle.speed_m_s * s if math.isfinite(cycle.speed_m_s) and cycle.speed_m_s > 0 else 0.5
    return float(min(120.0, max(5.0, math.ceil(1.25 * TARGET_DISTANCE_M / v))))


def resolve(cfg: RunConfig) -> tuple[RunConfig, gaits.GaitCycle]:
    """cfg checked, with its duration filled in (default_duration) where it has none, and its gait loaded."""
    cfg.validate()
    cycle = gaits.load_gait(cfg.gait, **cfg.gait_options())
    if cfg.duration_s is None:
        cfg = dataclasses.replace(cfg, duration_s=default_duration(cycle, cfg.speed_scale))
    cfg.validate()
    return cfg, cycle


def walk(cfg: RunConfig, progress: bool = False, on_chunk=None, resolved=None) -> RunResult:
    """One run of cfg (defaults filled in); on_chunk: see robot.run.Runner.run. resolved: what
    resolve(cfg) returned, from a caller that needed the duration first (the gait is then not
    loaded twice)."""
    cfg, cycle = resolved if resolved is not None else resolve(cfg)
    log.debug("walk %s", cfg)
    r = runner(cfg.model, cfg.compiled)
    gaits.check_joint_ranges(cycle, r.robot.joint_range, r.robot.path)

    def chunk(log_so_far):
        # numba's compile (in runner()) can swallow a Ctrl-C: honour it at every chunk boundary
        interrupts.check()
        if on_chunk is not None:
            on_chunk(log_so_far)

    res = r.run(cycle, cfg, progress=progress, on_chunk=chunk)
    interrupts.check()
    log.info("%s %s: %.1f s simulated in %.2f s wall%s", cfg.gait, cfg.actuation, len(res.log) * res.dt, res.wall_s,
             f", fell at {res.fall_time_s:.2f} s" if res.fell else "")
    return res


def _saving(ours: float, theirs: float) -> float:
    return 100.0 * (1.0 - ours / theirs) if theirs > 0 else float("nan")


def compare(base: RunConfig, progress: bool = False) -> tuple[dict, dict]:
    """The four schemes on one gait: ({scheme: RunResult}, the comparison dict)."""
    runs = {s: walk(dataclasses.replace(base, actuation=s), progress) for s in SCHEMES}
    table = {s: results.summary(r) for s, r in runs.items()}
    from mckibben_biped.tools.io.run_dir import FORMAT_VERSION
    bun = table["bundle"]["supply_J"]
    best = min(("cylinder", "cylinder_independent"), key=lambda s: table[s]["supply_J"])
    # A saving counts only between two runs that both walked their gait: otherwise it is not
    # given (None) and invalid_runs says which runs failed and why.
    invalid = {s: r["invalid_reasons"] for s, r in table.items() if not r["valid"]}
    ok = not invalid

    def saving(other):
        both = table["bundle"]["valid"] and table[other]["valid"]
        return _saving(bun, table[other]["supply_J"]) if both else None

    out = {"format_version": FORMAT_VERSION, "gait": base.gait, "fibers": base.fibers, "supply_psi": Pa_to_psi(base.supply_Pa),
           "tank_Pa": base.tank_Pa, "boom_pitch": base.boom_pitch,
           "duration_s": runs["bundle"].config.duration_s,
           "nominal_speed_m_s": table["bundle"]["nominal_speed_m_s"],
           "schemes": table,
           "all_valid": ok, "invalid_runs": invalid,
           "bundle_saving_vs_cylinder_pct": saving("cylinder"),
           "bundle_saving_vs_best_cylinder_pct": saving(best),
           "best_cylinder": best,
           "bundle_saving_vs_single_pct": saving("single")}
    return runs, out


def fmt_cot(s: dict, width: int = 0) -> str:
    """COT for printing; a run that did not move forwards says so instead of a number."""
    if s["cot"] is None:
        txt = "n/a (moved backwards)" if s["distance_m"] < 0 else "n/a (no forward distance)"
        return txt if width == 0 else "back" if s["distance_m"] < 0 else "n/a"
    return f"{s['cot']:{width}.2f}" if width else f"{s['cot']:.3f}"


def validity_line(s: dict) -> str:
    """One line: valid or not, with the measured figures and the reasons."""
    slip = s["foot_slip_m_per_step"]
    head = "VALID" if s["valid"] else "INVALID (" + "; ".join(s["invalid_reasons"]) + ")"
    return (f"  {head}: distance {s['distance_m']:.2f} of {s['nominal_distance_m']:.2f} m nominal "
            f"(ratio {s['distance_ratio']:.2f}), foot slip mean {slip['mean']:.3f} max {slip['max']:.3f} m "
            f"per step, torso pitch rms {s['torso_pitch_rms_deg']:.1f} deg, boom moment rms "
            f"{s['boom_moment_rms_Nm']:.1f} N m ({s['boom_pitch']} pitch)")


def table_lines(out: dict) -> list[str]:
    lines = [f"gait {out['gait']} ({out['nominal_speed_m_s']:.2f} m/s), {out['duration_s']:.0f} s, supply "
             f"{out['supply_psi']:.0f} psi, return {out.get('tank_Pa', 0.0) / 1e5:.1f} bar, {out['fibers']} fibers "
             f"per bundle, {out['boom_pitch']} pitch",
             f"{'scheme':20s} {'dist m':>6s} {'ratio':>5s} {'slip m':>6s} {'fell':>5s} {'supply J':>8s} "
             f"{'mech+ J':>7s} {'m-in J':>7s} {'m-out J':>7s} {'fiber J':>7s} {'switch J':>8s} {'refill J':>8s} "
             f"{'return J':>8s} {'COT':>5s} {'sw/s':>5s} {'closure':>8s} {'mech cl':>8s} valid"]
    for s, r in out["schemes"].items():
        lines.append(f"{s:20s} {r['distance_m']:6.2f} {r['distance_ratio']:5.2f} "
                     f"{r['foot_slip_m_per_step']['mean']:6.3f} {str(r['fell']):>5s} {r['supply_J']:8.0f} "
                     f"{r['mechanical_positive_J']:7.0f} {r['meter_in_throttling_J']:7.0f} "
                     f"{r['meter_out_throttling_J']:7.0f} {r['fiber_loss_J']:7.0f} {r['switching_loss_J']:8.0f} "
                     f"{r['refill_J']:8.0f} {r['returned_J']:8.0f} {fmt_cot(r, 5)} "
                     f"{r['recruitment_switches_per_s']:5.1f} {r['ledger_closure_rel']:8.1e} "
                     f"{r['mechanical_closure_rel']:8.1e} {'yes' if r['valid'] else 'NO'}")
    said = [f"{out[key]:.1f} % {what}" for key, what in (
        ("bundle_saving_vs_cylinder_pct", "vs cylinder (4-way servo)"),
        ("bundle_saving_vs_best_cylinder_pct", f"vs the best cylinder ({out['best_cylinder']})"),
        ("bundle_saving_vs_single_pct", "vs single muscle")) if out[key] is not None]
    if said:
        lines.append("bundle saves " + ", ".join(said) + " of supply energy (valid runs only)")
    if out["invalid_runs"]:
        lines.append("no saving reported against invalid runs: " + "; ".join(
            f"{k} ({', '.join(v)})" for k, v in out["invalid_runs"].items()))
    return lines


def plots(runs: dict, out: dict, prefix) -> list:
    """Bar chart of supply/mechanical/throttling energy and per-joint power over the cycle."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    from mckibben_biped.tools.io.files import save_figure

    prefix = Path(prefix)
    paths = []
    schemes = list(out["schemes"])
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.arange(len(schemes))
    for i, (key, lab) in enumerate((("supply_J", "supply"), ("throttling_J", "throttling"),
                                    ("mechanical_positive_J", "positive mechanical"))):
        ax.bar(x + (i - 1) * 0.27, [out["schemes"][s][key] for s in schemes], 0.27, label=lab)
    ax.set_xticks(x, [f"{s}\nCOT {fmt_cot(out['schemes'][s], 1)}"
                      + ("" if out["schemes"][s]["valid"] else "\n(invalid run)") for s in schemes])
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
