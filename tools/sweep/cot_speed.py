"""`mckibben cot-speed`: cost of transport against speed for every scheme (generated gaits).

Each speed is a generated walk (gaits.generator.for_speed: human-like step, crouch from the
step), each scheme walks it for its default duration (10 m nominal + 25 %), and every run's
validity travels with its COT: an invalid run is listed and drawn hollow, never as a result.
"""
from __future__ import annotations

import dataclasses

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.robot.run import SCHEMES, RunConfig

DEFAULT_SPEEDS = (0.5, 0.8, 1.0, 1.25, 1.5)


def parse_speeds(text: str) -> tuple:
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise InputError("--speeds", text, "comma-separated speeds in m/s, e.g. 0.5,1.0,1.5") from None
    if not v or not all(0.1 <= s <= 3.0 for s in v):
        raise InputError("--speeds", text, "speeds in [0.1, 3] m/s")
    return v


def cot_against_speed(base: RunConfig, speeds, progress: bool = False) -> list[dict]:
    """One row per (speed, scheme): the summary's energy, COT and validity figures."""
    from mckibben_biped.robot import results
    from mckibben_biped.tools import walking
    rows = []
    for v in speeds:
        for scheme in SCHEMES:
            cfg = dataclasses.replace(base, actuation=scheme, speed_m_s=float(v))
            s = results.summary(walking.walk(cfg, progress))
            rows.append({"speed_m_s": float(v), "scheme": scheme, "cot": s["cot"],
                         "mechanical_cot": s["mechanical_cot"], "supply_J": s["supply_J"],
                         "distance_m": s["distance_m"], "distance_ratio": s["distance_ratio"],
                         "foot_slip_mean_m": s["foot_slip_m_per_step"]["mean"],
                         "torso_pitch_rms_deg": s["torso_pitch_rms_deg"], "fell": s["fell"],
                         "valid": s["valid"], "invalid_reasons": s["invalid_reasons"],
                         "step_length_m": walking.gaits.load_gait(cfg.gait, **cfg.gait_options()).step_length_m})
    return rows


def table_lines(rows: list[dict]) -> list[str]:
    lines = [f"{'speed':>5s} {'step':>5s} {'scheme':20s} {'COT':>6s} {'mechCOT':>7s} {'ratio':>5s} {'slip m':>6s} "
             f"{'pitch':>5s} valid"]
    for r in rows:
        cot = f"{r['cot']:6.2f}" if r["cot"] is not None else f"{'n/a':>6s}"
        mcot = f"{r['mechanical_cot']:7.3f}" if r["mechanical_cot"] is not None else f"{'n/a':>7s}"
        lines.append(f"{r['speed_m_s']:5.2f} {r['step_length_m']:5.2f} {r['scheme']:20s} {cot} {mcot} "
                     f"{r['distance_ratio']:5.2f} {r['foot_slip_mean_m']:6.3f} {r['torso_pitch_rms_deg']:5.1f} "
                     + ("yes" if r["valid"] else "NO (" + "; ".join(r["invalid_reasons"]) + ")"))
    return lines


def plot(rows: list[dict], path) -> str:
    """COT against speed, one line per scheme through its valid runs; invalid runs hollow."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mckibben_biped.tools.io.files import save_figure

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for scheme in SCHEMES:
        mine = [r for r in rows if r["scheme"] == scheme and r["cot"] is not None]
        ok = [r for r in mine if r["valid"]]
        line, = ax.plot([r["speed_m_s"] for r in ok], [r["cot"] for r in ok], "o-", label=scheme)
        bad = [r for r in mine if not r["valid"]]
        if bad:
            ax.plot([r["speed_m_s"] for r in bad], [r["cot"] for r in bad], "o", mfc="none",
                    color=line.get_color(), label=f"{scheme} (invalid run)")
    ax.set_xlabel("speed (m/s)")
    ax.set_ylabel("cost of transport (supply / m g d)")
    ax.set_title("Cost of transport against speed (pitch free, 300 psi)")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    save_figure(fig, path)
    return str(path)
