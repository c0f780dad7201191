"""The sweep's figures: COT against fibers per supply, and the Pareto front of cost against
speed (docs/sweep.md)."""
from __future__ import annotations

import math
from pathlib import Path

import pyarrow as pa

from mckibben_biped.robot.run import is_cylinder
from mckibben_biped.tools.io.files import save_figure


def pareto_front(xs, ys) -> list[int]:
    """Indices of the points not dominated when minimising both x and y, sorted by x."""
    order = sorted(range(len(xs)), key=lambda i: (xs[i], ys[i]))
    front, best = [], math.inf
    for i in order:
        if ys[i] < best:
            front.append(i)
            best = ys[i]
    return front


def plot_results(table: pa.Table, out_dir) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # only runs that walked their gait carry a cost of transport worth plotting
    rows = [r for r in table.to_pylist() if not r["error"] and r["cot"] is not None and math.isfinite(r["cot"])
            and r.get("valid", True)]
    out_dir = Path(out_dir)
    paths = []
    # COT against fibers, one line per (actuation, supply); mean over any other varied keys
    fig, ax = plt.subplots(figsize=(7, 4.5))
    groups: dict = {}
    flat: dict = {}   # the cylinder and the single muscle have no fiber count: one level each
    for r in rows:
        if r["actuation"] == "bundle":
            groups.setdefault((r["actuation"], r["supply_psi"]), {}).setdefault(r["fibers"], []).append(r["cot"])
        else:
            flat.setdefault((r["actuation"], r["supply_psi"]), []).append(r["cot"])
    for (act, psi), byf in sorted(groups.items()):
        f = sorted(byf)
        ax.plot(f, [sum(byf[x]) / len(byf[x]) for x in f], "o-", label=f"{act}, {psi:g} psi")
    xs = sorted({f for byf in groups.values() for f in byf}) or [1]
    for (act, psi), cots in sorted(flat.items()):
        ax.hlines(sum(cots) / len(cots), xs[0] - 0.3, xs[-1] + 0.3, linestyles="--",
                  colors="grey" if is_cylinder(act) else "k", label=f"{act} (no fibers), {psi:g} psi")
    ax.set_xticks(xs)
    ax.set_xlabel("fibers per bundle")
    ax.set_ylabel("cost of transport (supply)")
    ax.set_title("COT against fibers")
    if groups:
        ax.legend(fontsize=8)
    p = out_dir / "cot_vs_fibers.png"
    save_figure(fig, p)
    paths.append(p)
    # Pareto front: COT against mean tracking error, fallen runs marked and excluded from the front
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ok = [r for r in rows if not r["fell"] and r["tracking_rms_rad"] is not None]
    fell = [r for r in rows if r["fell"]]
    ax.scatter([r["tracking_rms_rad"] for r in ok], [r["cot"] for r in ok], s=18, label="runs")
    if fell:
        ax.scatter([r["tracking_rms_rad"] for r in fell], [r["cot"] for r in fell], marker="x", c="grey",
                   label="fell")
    if ok:
        xs, ys = [r["tracking_rms_rad"] for r in ok], [r["cot"] for r in ok]
        fr = pareto_front(xs, ys)
        ax.step([xs[i] for i in fr], [ys[i] for i in fr], "r-", where="post", label="Pareto front")
        ax.scatter([xs[i] for i in fr], [ys[i] for i in fr], c="r", s=30, zorder=3)
    ax.set_xlabel("tracking error, mean RMS over joints (rad)")
    ax.set_ylabel("cost of transport (supply)")
    ax.set_title("COT against tracking error")
    if rows:
        ax.legend(fontsize=8)
    p = out_dir / "pareto.png"
    save_figure(fig, p)
    paths.append(p)
    return paths
