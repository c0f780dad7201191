"""The simulated linear dynamometer: a prescribed force-stroke profile on a bundle.

Like the paper's rig it prescribes stroke and the load's force, and logs force,
position, pressure and flow. Quasi-static: the valve throttles the supply to the
pressure that makes the recruited fibers carry the demand (fluid incompressible,
so flow is the kinematic dV/dt of the active fibers; vented fibers exchange fluid
with the tank at 0 gauge and cost nothing).

Each interval between samples is one ledger step: states at the interval midpoint,
volume change exact from the pantograph volume, so the ledger is a Riemann sum of
the same power split for every term and closes to rounding.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels as K
from .bundle import Bundle
from .errors import InputError
from .fiber import check_inputs
from .ledger import closure_rel, integrate
from .valve import SupplyParams


@dataclass
class DynoResult:
    series: dict   # per interval: arrays of equal length
    totals: dict   # ledger terms in J
    switches: int  # changes of recruitment level after the first recruitment

    def efficiency(self):
        s = self.totals["supply"]
        return self.totals["mechanical_positive"] / s if s > 0 else 0.0


def check_profile(stroke_m, force_N, time_s, source=None):
    for name, arr in (("stroke_m", stroke_m), ("force_N", force_N), ("time_s", time_s)):
        a = np.asarray(arr, dtype=float)
        if a.ndim != 1 or a.size < 2:
            raise InputError(name, f"{a.size} samples", ">= 2 samples in a 1-D column", source)
        if np.isnan(a).any():
            raise InputError(name, "NaN", "finite values", source, f"row {int(np.argmax(np.isnan(a)))}")
    if np.any(np.diff(np.asarray(time_s, dtype=float)) <= 0):
        i = int(np.argmax(np.diff(time_s) <= 0))
        raise InputError("time_s", float(time_s[i + 1]), "strictly increasing times", source, f"row {i + 1}")
    if np.any(np.asarray(force_N) < 0):
        raise InputError("force_N", float(np.min(force_N)), ">= 0 N (a muscle only pulls)", source)


def run_profile(bundle: Bundle, stroke_m, force_N, time_s, supply: SupplyParams, source=None) -> DynoResult:
    """Drive `bundle` along the prescribed (stroke, force) samples; returns series and ledger."""
    x = np.asarray(stroke_m, dtype=float)
    F = np.asarray(force_N, dtype=float)
    t = np.asarray(time_s, dtype=float)
    check_profile(x, F, t, source)
    f = bundle.fiber
    l0 = f.p.l0_m
    eps = x / l0
    if eps.max() >= 1.0 or eps.min() <= -0.5:
        raise InputError("stroke_m", float(x.max()), f"within (-0.5, 1) * l0 = {l0:g} m", source)
    ps, pt = supply.supply_Pa, supply.tank_Pa
    check_inputs(ps, eps, f.p.rating_Pa, source)
    m = x.size - 1
    out = {k: np.zeros(m) for k in (
        "time_s", "stroke_m", "demand_N", "force_N", "pressure_Pa", "active_fibers", "flow_m3_s",
        "supply_W", "throttling_W", "delivered_W", "returned_W", "mechanical_W")}
    bundle.state.n_active = 0
    switches, first = 0, True
    vol = np.array([K.volume(e, f.p.r0_m, l0, f.alpha0) for e in eps])
    for i in range(m):
        dt = t[i + 1] - t[i]
        em = 0.5 * (eps[i] + eps[i + 1])
        dm = 0.5 * (F[i] + F[i + 1])
        n_prev = bundle.state.n_active
        n, p = bundle.step(dm, em, ps)
        if n != n_prev:
            if not first:
                switches += 1
            first = first and n == 0
        force = bundle.force(n, p, em)
        q = n * (vol[i + 1] - vol[i]) / dt
        s_w, th_w, d_w, r_w = K.valve_powers(ps, pt, p, q)
        v = (x[i + 1] - x[i]) / dt
        row = (0.5 * (t[i] + t[i + 1]), 0.5 * (x[i] + x[i + 1]), dm, force, p, n, q,
               s_w, th_w, d_w, r_w, force * v)
        for k, val in zip(out, row):
            out[k][i] = val
    out["dt_s"] = np.diff(t)
    totals = integrate(out["dt_s"], out["supply_W"], out["throttling_W"], out["delivered_W"],
                       out["returned_W"], out["mechanical_W"])
    return DynoResult(out, totals, switches)


def cumulative(series: dict, name: str) -> np.ndarray:
    return np.cumsum(series[name] * series["dt_s"])


def segment_efficiency(series: dict, x_from: float, x_to: float) -> float:
    """Mechanical work over supply energy between two strokes (m)."""
    sel = (series["stroke_m"] >= x_from) & (series["stroke_m"] <= x_to)
    dt = series["dt_s"][sel]
    e = float(np.sum(series["supply_W"][sel] * dt))
    w = float(np.sum(np.maximum(series["mechanical_W"][sel], 0) * dt))
    return w / e if e > 0 else 0.0


def instantaneous_efficiency(series: dict) -> np.ndarray:
    """Mechanical power over supply power per interval (the paper's Fig. 8 curve)."""
    s = series["supply_W"]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(s > 0, np.maximum(series["mechanical_W"], 0) / s, 0.0)


__all__ = ["DynoResult", "run_profile", "cumulative", "segment_efficiency", "instantaneous_efficiency",
           "closure_rel"]
