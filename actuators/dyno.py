"""The simulated linear dynamometer: a prescribed force-stroke profile on a bundle.

Like the paper's rig it prescribes stroke and the load's force demand, and logs force,
position, pressure and flow. It runs the same component step as the walking robot,
`bundle.step_bundle`, with the same parameter row (`bundle.bundle_row`: fibers,
recruitment band, on/off valve switching time and dwell, return pressure, oil
stiffness, valve time constant), integrated the same way: each sample interval is one
step, states at its start, the stroke rate over it, and the manifold pressure advanced
by an explicit Euler step as MuJoCo advances the robot's act. So a muscle's stroke and
demand replayed here give the robot's ledger for that muscle.

The rig's supply is the ideal constant-pressure source, or with `pump=` the pump,
accumulator and relief valve of actuators/supply.py: the supply pressure is then a state
that droops with the bundle's draw, the bundle is charged at it, and the pump keeps its own
ledger (shaft, relief, stored, what reached the bundle), which closes against the bundle's.

`mechanical_applied` is the rig's own measurement: load cell (the tension) times the
stroke rate. It shares the tension with the fluid side, so on the rig the mechanical
closure checks only that p dV (the volume kernel) and the friction law agree.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import ledger as LG
from .bundle import BS_SWITCHES, BS_N_ACT, Bundle, new_state, step_bundle
from .errors import InputError
from .fiber import check_inputs
from .kernels import jit
from .ledger import closure_rel
from .supply import SA_SIZE, SS_P, PumpSupplyParams, demand_flow, new_state as new_supply_state, step_supply, \
    supply_row, totals as supply_totals
from .valve import LineParams, SupplyParams, ValveParams

SERIES = ("time_s", "stroke_m", "demand_N", "force_N", "pressure_Pa", "active_fibers", "flow_m3_s",
          "supply_W", "throttling_W", "meter_in_W", "meter_out_W", "delivered_W", "fiber_loss_W",
          "switching_W", "refill_W", "returned_W", "mechanical_W")


@dataclass
class DynoResult:
    series: dict   # per interval: arrays of equal length
    totals: dict   # ledger terms in J (actuators/ledger.TERMS)
    switches: int  # on/off fiber-valve switches (the recruitment changes after the first fiber)
    supply: dict | None = None   # with a pump: its own ledger (actuators/supply.SUPPLY_TERMS), J

    def efficiency(self):
        s = self.totals["supply"]
        return self.totals["mechanical_positive"] / s if s > 0 else 0.0


def check_profile(stroke_m, force_N, time_s, source=None, allow_negative=False):
    for name, arr in (("stroke_m", stroke_m), ("force_N", force_N), ("time_s", time_s)):
        a = np.asarray(arr, dtype=float)
        if a.ndim != 1 or a.size < 2:
            raise InputError(name, f"{a.size} samples", ">= 2 samples in a 1-D column", source)
        if np.isnan(a).any():
            raise InputError(name, "NaN", "finite values", source, f"row {int(np.argmax(np.isnan(a)))}")
    if np.any(np.diff(np.asarray(time_s, dtype=float)) <= 0):
        i = int(np.argmax(np.diff(time_s) <= 0))
        raise InputError("time_s", float(time_s[i + 1]), "strictly increasing times", source, f"row {i + 1}")
    if not allow_negative and np.any(np.asarray(force_N) < 0):
        raise InputError("force_N", float(np.min(force_N)), ">= 0 N (a muscle only pulls)", source)


@jit
def _replay(prm, st, pw, acc, t, x, F, vel, l0, ps, pt, c_line, out, sprm, sst, sacc, p_sup):
    """sprm of size 0: the ideal source at ps; else the pump node (actuators/supply.py), whose
    pressure the bundle is charged at and whose state the bundle's draw advances."""
    p = pt
    pumped = sprm.shape[0] > 0
    for i in range(t.shape[0] - 1):
        dt = t[i + 1] - t[i]
        v = (x[i + 1] - x[i]) / dt if vel.shape[0] == 0 else vel[i]
        ps_i = sst[SS_P] if pumped else ps
        tension, pdot = step_bundle(prm, st, pw, F[i], x[i] / l0, v, p, t[i], dt, ps_i, c_line)
        LG.book(acc, pw, dt)
        acc[LG.A_MECH_MJ] += tension * v * dt   # the rig's load cell x stroke rate
        p_sup[i] = ps_i
        if pumped:
            step_supply(sprm, sst, sacc, demand_flow(pw, ps_i), dt)
        row = (t[i], x[i], F[i], tension, p, st[BS_N_ACT], pw[LG.W_FLOW], pw[LG.W_SUPPLY],
               pw[LG.W_METER_IN] + pw[LG.W_METER_OUT], pw[LG.W_METER_IN], pw[LG.W_METER_OUT],
               pw[LG.W_DELIVERED], pw[LG.W_FIBER_LOSS], pw[LG.W_SWITCHING], pw[LG.W_REFILL],
               pw[LG.W_RETURNED], pw[LG.W_MECH])
        for k in range(len(row)):
            out[k, i] = row[k]
        p += dt * pdot


def run_profile(bundle: Bundle, stroke_m, force_N, time_s, supply: SupplyParams, source=None,
                valve: ValveParams = ValveParams(), line: LineParams = LineParams(),
                velocity_m_s=None, allow_negative_demand=False,
                pump: PumpSupplyParams | None = None) -> DynoResult:
    """Drive `bundle` along the prescribed (stroke, force) samples; returns series and ledger.

    stroke_m is the contraction (positive shortening) from the fiber's rest length. The
    stroke rate of each interval is its finite difference, or velocity_m_s (one per
    sample) where given: a robot log holds the velocity MuJoCo stepped with
    (`<muscle>.shortening_velocity_m_s`), which a replay should use. A robot's antagonist
    is given a negative demand (the torque wants the other muscle); allow_negative_demand
    lets a replay pass it on.

    pump: feed the bundle from a pump, accumulator and relief valve (actuators/supply.py)
    instead of the ideal source at supply.supply_Pa: the supply pressure is then a state,
    charged to its dead-head pressure at the start, and `supply_Pa` in the series is that
    pressure over each interval; `supply` in the result is the pump's own ledger.
    supply.supply_Pa still sets the bundle's nominal capacity (recruitment's reference).
    """
    x = np.asarray(stroke_m, dtype=float)
    F = np.asarray(force_N, dtype=float)
    t = np.asarray(time_s, dtype=float)
    check_profile(x, F, t, source, allow_negative_demand)
    f = bundle.fiber
    l0 = f.p.l0_m
    eps = x / l0
    if eps.max() >= 1.0 or eps.min() <= -0.5:
        raise InputError("stroke_m", float(x.max()), f"within (-0.5, 1) * l0 = {l0:g} m", source)
    check_inputs(supply.supply_Pa, eps, f.p.rating_Pa, source)
    prm = bundle.row(supply, valve, line)
    st = new_state()
    pw = np.zeros(LG.W_SIZE)
    acc = np.zeros(LG.ACC_COLS)
    out = np.zeros((len(SERIES), x.size - 1))
    vel = np.zeros(0) if velocity_m_s is None else np.asarray(velocity_m_s, dtype=float)
    if vel.size not in (0, x.size):
        raise InputError("velocity_m_s", f"{vel.size} samples", f"{x.size} (one per stroke sample)", source)
    sprm = np.zeros(0) if pump is None else supply_row(pump, line)
    sst = np.zeros(2) if pump is None else new_supply_state(sprm)
    sacc = np.zeros(SA_SIZE)
    p_sup = np.zeros(x.size - 1)
    _replay(prm, st, pw, acc, t, x, F, vel, l0, supply.supply_Pa, supply.tank_Pa, line.compliance_m3_Pa, out,
            sprm, sst, sacc, p_sup)
    series = {k: out[i] for i, k in enumerate(SERIES)}
    series["dt_s"] = np.diff(t)
    series["supply_Pa"] = p_sup
    # on/off valve switches: fiber 0 rides on the proportional valve, so the first
    # recruitment is not one
    return DynoResult(series, LG.as_dict(acc), int(st[BS_SWITCHES]),
                      None if pump is None else supply_totals(sacc))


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
