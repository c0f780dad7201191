"""Tables, JSON view and Fig. 9-style plots of `dyno profile --from-run` (no physics here)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

HEAD = (f"{'supply J':>9s} {'work J':>7s} {'eff':>5s} {'sw':>4s} {'m-in J':>7s} {'m-out J':>7s} "
        f"{'fiber J':>7s} {'sw+fill J':>9s} {'ret J':>7s}")


def _row(t: dict) -> str:
    # a run logs no per-muscle switching or refill power: the robot's row shows "-" there
    sw = f"{t['switching_loss_J'] + t['refill_J']:9.1f}" if "refill_J" in t else f"{'-':>9s}"
    return (f"{t['supply_J']:9.1f} {t['mechanical_positive_J']:7.1f} {t['efficiency']:5.3f} {t['switches']:4d} "
            f"{t['meter_in_throttling_J']:7.1f} {t['meter_out_throttling_J']:7.1f} {t['fiber_loss_J']:7.1f} "
            f"{sw} {t['returned_J']:7.1f}")


def without_series(out: dict) -> dict:
    """The JSON view: totals only (the per-sample series are for the plots)."""
    if isinstance(out, dict):
        return {k: without_series(v) for k, v in out.items() if k != "series"}
    return out


def summary_lines(out: dict) -> list[str]:
    lines = [f"{out['joint']} from {out['run']} ({out['actuation']} run)", f"{'side':9s} {'on':10s} " + HEAD]
    for side, e in out["sides"].items():
        rows = [("single", e["single"]), (f"bundle {e['bundle_n_fibers']}", e["bundle"])]
        if "robot" in e:
            rows += [("robot", e["robot"]),
                     ("rig=robot", e["rig_same_steps"]["ledger"])]
        lines += [f"{side:9s} {name:10s} " + _row(t) for name, t in rows]
    for side, e in out["sides"].items():
        if "rig_same_steps" in e:
            worst = max(e["rig_same_steps"]["rel_diff_vs_robot"].values())
            lines.append(f"{side}: the rig commanded as the robot commanded it reproduces the robot's ledger "
                         f"to {worst:.1e} relative (supply, meter-in, meter-out, delivered, fiber loss, returned, work)")
    return lines


def table_lines(out: dict) -> list[str]:
    """One row per muscle: the requirement on a single muscle and on the bundle, and rig = robot."""
    first = next(iter(out["joints"].values()))
    nb = next(iter(first["sides"].values()))["bundle_n_fibers"]
    lines = [f"requirements from {out['run']} ({first['actuation']} run); bundle of {nb}",
             f"{'joint':8s} {'side':9s} {'peak N':>7s} {'work J':>7s} | {'single J':>8s} {'eff':>5s} {'sw':>4s} | "
             f"{'bundle J':>8s} {'eff':>5s} {'sw':>4s} {'saving':>7s} | {'rig=robot':>9s}"]
    for j, o in out["joints"].items():
        for side, e in o["sides"].items():
            s, b = e["single"], e["bundle"]
            same = e.get("rig_same_steps")
            rr = f"{max(same['rel_diff_vs_robot'].values()):9.1e}" if same else f"{'-':>9s}"
            saving = 100 * (1 - b["supply_J"] / s["supply_J"]) if s["supply_J"] > 0 else float("nan")
            lines.append(f"{j:8s} {side:9s} {e['force_max_N']:7.0f} {b['mechanical_positive_J']:7.1f} | "
                         f"{s['supply_J']:8.1f} {s['efficiency']:5.3f} {s['switches']:4d} | {b['supply_J']:8.1f} "
                         f"{b['efficiency']:5.3f} {b['switches']:4d} {saving:6.1f}% | {rr}")
    return lines


def plot(out: dict, prefix) -> list[Path]:
    """Fig. 9-style: force profile and stroke trajectory of each side, and cumulative supply."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mckibben_biped.actuators.units import N_to_lbf, m_to_in
    from mckibben_biped.tools.io.files import save_figure
    prefix = Path(prefix)
    sides = list(out["sides"])
    fig, axes = plt.subplots(3, len(sides), figsize=(5.5 * len(sides), 8.5), squeeze=False, sharex=True)
    for c, side in enumerate(sides):
        e = out["sides"][side]
        s = e["series"]
        t = np.asarray(s["time_s"])
        axes[0, c].plot(t, N_to_lbf(np.asarray(s["force_N"])))
        axes[0, c].set_ylabel("force (lbf)")
        axes[0, c].set_title(f"{out['joint']} {side}: {e['source']}")
        axes[1, c].plot(t, m_to_in(np.asarray(s["stroke_m"])))
        axes[1, c].set_ylabel("stroke (in)")
        axes[2, c].plot(t, s["single_supply_cum_J"], label="single")
        axes[2, c].plot(t, s["bundle_supply_cum_J"], "--", label=f"bundle ({e['bundle_n_fibers']})")
        axes[2, c].set_ylabel("supply energy (J)")
        axes[2, c].set_xlabel("time (s)")
        axes[2, c].legend()
    fig.suptitle(f"{out['joint']} requirement from the walking run, replayed on the rig (cf. paper Fig. 9)")
    p = prefix.with_name(prefix.name + "_fig9.png")
    save_figure(fig, p)
    return [p]
