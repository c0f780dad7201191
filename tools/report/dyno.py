"""The spring example and CSV profiles on the simulated dynamometer: results and plots.

Reads actuator runs (actuators.dyno) and turns them into the paper's Figs. 7 and 8
comparisons, the JSON summary and printed tables. No physics here.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mckibben_biped.actuators import dyno, presets
from mckibben_biped.actuators.bundle import Bundle
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.ledger import closure_rel, mechanical_closure_rel
from mckibben_biped.actuators.units import N_to_lbf, m_to_in


def _result_dict(r: dyno.DynoResult) -> dict:
    s = r.series
    return {
        "series": {
            "stroke_m": s["stroke_m"], "force_N": s["force_N"], "demand_N": s["demand_N"],
            "pressure_Pa": s["pressure_Pa"], "active_fibers": s["active_fibers"].astype(int),
            "supply_energy_cum_J": dyno.cumulative(s, "supply_W"),
            "mechanical_work_cum_J": np.cumsum(np.maximum(s["mechanical_W"], 0) * s["dt_s"]),
            "efficiency": dyno.instantaneous_efficiency(s),
        },
        "totals": {**{f"{k}_J": v for k, v in r.totals.items()}, "efficiency": r.efficiency(),
                   "ledger_closure_rel": closure_rel(r.totals),
                   "mechanical_closure_rel": mechanical_closure_rel(r.totals), "switches": r.switches},
    }


def run_pair(t, x, F, n_fibers=presets.N_FIBERS, band=None, source=None, supply=None) -> dict:
    """Single equivalent muscle and an N-fiber bundle on one profile (supply: presets.SUPPLY)."""
    supply = supply or presets.SUPPLY
    single = dyno.run_profile(Bundle(presets.bundle_params(1, band)), x, F, t, supply, source)
    bundle = dyno.run_profile(Bundle(presets.bundle_params(n_fibers, band)), x, F, t, supply, source)
    n = bundle.series["active_fibers"]
    full = np.flatnonzero(n == n_fibers)
    x_b = float(bundle.series["stroke_m"][full[0]]) if full.size else float(x[-1])
    ab = dyno.segment_efficiency(bundle.series, x[0], x_b) / max(dyno.segment_efficiency(single.series, x[0], x_b), 1e-300)
    effs = np.concatenate([dyno.instantaneous_efficiency(single.series), dyno.instantaneous_efficiency(bundle.series)])
    return {
        "single": _result_dict(single),
        "bundle": _result_dict(bundle),
        "points_m": {"A": float(x[0]), "B": x_b, "C": float(x[-1])},
        "ab_efficiency_ratio": float(ab),
        "ledger_closure_rel": max(closure_rel(single.totals), closure_rel(bundle.totals)),
        "mechanical_closure_rel": max(mechanical_closure_rel(single.totals), mechanical_closure_rel(bundle.totals)),
        "max_efficiency": float(effs.max()),
        "bundle_switches": int(bundle.switches),
        "supply_Pa": supply.supply_Pa,
        "tank_Pa": supply.tank_Pa,
    }


def spring() -> dict:
    t, x, F = presets.SpringExample().profile()
    out = run_pair(t, x, F)
    out["spring"] = {"preload_N": presets.SpringExample().preload_N,
                     "stiffness_N_m": presets.SpringExample().stiffness_N_m()}
    return out


def read_profile_csv(path) -> tuple:
    """Columns stroke_m, force_N and optionally time_s (else 1 ms per sample).

    Table hygiene as for every input (tools/fileio: BOM stripped, a column named twice
    refused, NaN and Inf refused with the line). Then physics: the profile must be one
    the muscle can do at the rig's supply (`check_capability`).
    """
    from mckibben_biped.tools.io.files import csv_table, finite_column, read_text
    p = Path(path)
    src = str(p)
    header, rows = csv_table(read_text(p, "profile file", "an existing, readable UTF-8 CSV file"), src)
    if len(rows) < 2:
        raise InputError("rows", len(rows), ">= 2 data rows under a header", src)
    for c in ("stroke_m", "force_N"):
        if c not in header:
            raise InputError("column", c, f"present (found: {', '.join(header)})", src, "required column missing")

    def col(name):
        j = header.index(name)
        return finite_column([r[j] if j < len(r) else "" for r in rows], name, src, row0=2)
    x, F = col("stroke_m"), col("force_N")
    t = col("time_s") if "time_s" in header else np.arange(x.size) * 1e-3
    check_capability(x, F, src)
    return t, x, F


def check_capability(x, F, src, fiber=presets.SINGLE, supply_Pa: float = presets.SUPPLY.supply_Pa):
    """Refuse what the muscle cannot do at the supply: a push, a contraction past its free
    stroke, a pull above its tension at that stroke. (The N-fiber bundle has the single
    equivalent muscle's total area, so both have the same capability.)"""
    from mckibben_biped.actuators import kernels as K
    from mckibben_biped.actuators.units import Pa_to_psi
    l0 = fiber.l0_m
    free = float(fiber.free_strain_fit(supply_Pa)) * l0
    psi = f"{Pa_to_psi(supply_Pa):g} psi"
    if np.any(F < 0):
        i = int(np.argmax(F < 0))
        raise InputError("force_N", float(F[i]), ">= 0 N (a muscle only pulls)", src, f"line {i + 2}")
    if np.any(x > free):
        i = int(np.argmax(x > free))
        raise InputError("stroke_m", float(x[i]), f"<= the free stroke {free:.4g} m ({m_to_in(free):.2f} in) "
                         f"at {psi}", src, f"line {i + 2}: the muscle cannot contract further")
    fc, ec = fiber.blocked_force_fit.as_array(), fiber.free_strain_fit.as_array()
    cap = np.array([K.tuned_force(supply_Pa, xi / l0, fiber.r0_m, fiber.alpha0_rad, fc, ec) for xi in x])
    over = F > cap * (1 + 1e-9) + 1e-9
    if np.any(over):
        i = int(np.argmax(over))
        raise InputError("force_N", float(F[i]), f"<= the muscle's tension at stroke {x[i]:.4g} m at {psi}, "
                         f"{cap[i]:.4g} N ({N_to_lbf(cap[i]):.0f} lbf)", src, f"line {i + 2}: beyond its capability")


def summary_lines(out: dict) -> list[str]:
    lines = [f"{'actuator':8s} {'supply J':>10s} {'work J':>9s} {'eff':>6s} {'m-in J':>8s} {'m-out J':>8s} "
             f"{'fiber J':>8s} {'switch J':>8s} {'refill J':>8s} {'switches':>8s} {'closure':>9s}"]
    for k in ("single", "bundle"):
        tt = out[k]["totals"]
        lines.append(f"{k:8s} {tt['supply_J']:10.3f} {tt['mechanical_positive_J']:9.3f} {tt['efficiency']:6.3f} "
                     f"{tt['meter_in_throttling_J']:8.3f} {tt['meter_out_throttling_J']:8.3f} "
                     f"{tt['fiber_loss_J']:8.3f} {tt['switching_loss_J']:8.3f} {tt['refill_J']:8.3f} "
                     f"{tt['switches']:8d} {tt['ledger_closure_rel']:9.1e}")
    pts = out["points_m"]
    lines.append(f"A = {m_to_in(pts['A']):.2f} in, B = {m_to_in(pts['B']):.2f} in (last fiber recruited), "
                 f"C = {m_to_in(pts['C']):.2f} in")
    lines.append(f"A->B efficiency ratio bundle/single = {out['ab_efficiency_ratio']:.3f}; "
                 f"max efficiency = {out['max_efficiency']:.3f}")
    return lines


def plot(out: dict, prefix) -> list[Path]:
    """Fig. 7 (tension and cumulative fluid energy vs stroke) and Fig. 8 (efficiency vs stroke)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mckibben_biped.tools.io.files import save_figure

    prefix = Path(prefix)
    pts = out["points_m"]
    paths = []
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for k, style in (("single", "-"), ("bundle", "--")):
        s = out[k]["series"]
        xs = m_to_in(np.asarray(s["stroke_m"]))
        ax1.plot(xs, N_to_lbf(np.asarray(s["force_N"])), style, label=f"{k} tension")
        ax2.plot(xs, np.asarray(s["supply_energy_cum_J"]), style, label=f"{k} supply energy")
    s = out["single"]["series"]
    ax2.plot(m_to_in(np.asarray(s["stroke_m"])), s["mechanical_work_cum_J"], ":", label="mechanical work")
    for ax in (ax1, ax2):
        _mark_points(ax, pts)
        ax.set_xlabel("stroke (in)")
        ax.legend()
    ax1.set_ylabel("tension (lbf)")
    ax2.set_ylabel("cumulative energy (J)")
    fig.suptitle("Spring pulled A->C at 100 psi: tension and fluid energy (cf. paper Fig. 7)")
    p = prefix.with_name(prefix.name + "_fig7.png")
    save_figure(fig, p)
    paths.append(p)
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for k, style in (("single", "-"), ("bundle", "--")):
        s = out[k]["series"]
        ax.plot(m_to_in(np.asarray(s["stroke_m"])), s["efficiency"], style, label=k)
    _mark_points(ax, pts)
    ax.set_xlabel("stroke (in)")
    ax.set_ylabel("efficiency, mechanical / supply power (-)")
    ax.set_ylim(0, 1)
    ax.legend()
    ax.set_title("Efficiency vs stroke (cf. paper Fig. 8)")
    p = prefix.with_name(prefix.name + "_fig8.png")
    save_figure(fig, p)
    paths.append(p)
    return paths


def _mark_points(ax, pts: dict):
    """The stroke's named points (A, B, C; m) as labelled vertical lines, in inches."""
    for name, xv in pts.items():
        ax.axvline(m_to_in(xv), color="grey", lw=0.6)
        ax.annotate(name, (m_to_in(xv), 1.0), xycoords=("data", "axes fraction"), ha="center", va="bottom")
