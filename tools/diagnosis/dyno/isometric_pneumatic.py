"""An isometric test of a 10 mm braided pneumatic muscle, as a lab runs one (a test fixture).

Stepped pressure loops (up in ten steps to 620 kPa, then down) at four fixed contractions,
logging time, contraction, force and pressure only (no flow meter, no logged command). The
muscle is the independent rig of `independent_rig.py` (its fiber law and noise), on air, with what
such data hold and the library has no candidate for:
- a force map of another form: at high pressure and small non-zero strain the force falls
  off with strain more steeply than any gain of the tuned curve can bend it;
- braid friction with memory of the pressure history: a Dahl state driven by the pressure
  (a loop of LOOP_N at full pressure between the pressurising and depressurising branches);
- ringing after each step (a fixture mode) and creep at constant pressure.
Two loops per contraction: the first of each is a train trial, the second held out.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .trial_set import atomic_write_json, write_dataset
from .independent_rig import FS, SUB, Fiber, _rk4_second_order, coloured

P_MAX = 620e3
STEPS = 10
STEP_S = 1.0
EDGE_S = 0.05
LOOP_N = (12.0, 25.0)       # loop width at low / full pressure
CONTRACTIONS = (0.02, 0.06, 0.10, 0.14)


def _pressure(t):
    """Up in STEPS steps to P_MAX, then down, each held STEP_S, raised-cosine edges of EDGE_S."""
    levels = np.concatenate([np.arange(1, STEPS + 1), np.arange(STEPS - 1, -1, -1)]) * P_MAX / STEPS
    p = np.zeros_like(t)
    prev = 0.0
    for i, lev in enumerate(levels):
        t0 = i * STEP_S
        u = np.clip((t - t0) / EDGE_S, 0.0, 1.0)
        p = np.where(t >= t0, prev + (lev - prev) * (0.5 - 0.5 * np.cos(np.pi * u)), p)
        prev = lev
    return p


def _dahl_pressure(p, scale):
    """Friction state driven by pressure: ds = (1 - s sgn(dp)) dp / scale (memory of the history)."""
    s = np.zeros_like(p)
    for k in range(1, p.size):
        dp = p[k] - p[k - 1]
        sg = 1.0 if dp > 0 else (-1.0 if dp < 0 else 0.0)
        s[k] = s[k - 1] + (1.0 - s[k - 1] * sg) * dp / scale
    return s


def make_isometric_pneumatic(outdir, seed: int = 0, form_error: float = 1.0, loop: float = 1.0,
                             ring: float = 1.0, creep: float = 1.0):
    rng = np.random.default_rng(seed)
    fib = Fiber(rng)
    fib.alpha0 = math.radians(24.0)
    t_, s_ = math.tan(fib.alpha0), math.sin(fib.alpha0)
    fib.a, fib.b = 3.0 / t_ ** 2, 1.0 / s_ ** 2
    fib.e_ideal = 1.0 - 1.0 / (math.sqrt(3.0) * math.cos(fib.alpha0))
    fib.r0, fib.l0, fib.n, fib.ps = 0.005, 0.25, 1, 700e3
    fib.area = math.pi * fib.r0 ** 2
    fib.kf = 0.8 * fib.area * (fib.a - fib.b)
    fib.p_s, fib.p_f = 0.1 * fib.ps, 0.3 * fib.ps
    fib.p_e = 3.0 * fib.p_f
    rig_json, fit_err = fib.declared()
    rig_json["fluid"] = "pneumatic"
    duration = 2 * STEPS * STEP_S + 1.0
    t = np.arange(int(round(duration * FS * SUB))) / (FS * SUB)
    dt = t[1] - t[0]
    p = _pressure(t)
    rows = []
    for loop_i in range(2):
        for ci, c in enumerate(CONTRACTIONS):
            eps = np.full(t.size, c / 1.0)
            f = fib.tension(p, eps)
            # the map of another form: a dip at small strain that deepens with pressure
            e0 = 0.03
            f = f - form_error * 4.0 * p * fib.area * (eps / e0) * np.exp(1.0 - eps / e0) * (p / P_MAX)
            width = LOOP_N[0] + (LOOP_N[1] - LOOP_N[0]) * p / P_MAX
            f = f - loop * 0.5 * width * _dahl_pressure(p, 0.05 * P_MAX)
            # creep: after each step the force relaxes by 1.5 % with a 0.6 s time constant
            since = (t % STEP_S)
            dpk = np.abs(np.gradient(p, dt)) > 0
            f = f - creep * 0.015 * f * (1.0 - np.exp(-np.where(dpk, 0.0, since) / 0.6))
            f = np.maximum(f, 0.0)
            if ring:
                fr = _rk4_second_order(f, dt, 2 * math.pi * 8.0, 0.08, math.inf)
                f = f + ring * (fr - f)
            k = slice(None, None, SUB)
            ns = t[k].size
            rows.append({"file": f"iso_e{ci}_loop{loop_i + 1}.csv", "split": "train" if loop_i == 0 else "heldout",
                         "time_s": t[k], "contraction_m": eps[k] * fib.l0 + coloured(rng, ns, 5e-6),
                         "force_N": f[k] + coloured(rng, ns, 0.4),
                         "pressure_Pa": p[k] + coloured(rng, ns, 0.001 * fib.ps),
                         "active_fibers": np.ones(ns, dtype=int)})
    write_dataset(outdir, rig_json, rows)
    truth = {"kind": "isometric pneumatic", "seed": seed, "form_error": form_error, "loop": loop, "ring": ring,
             "creep": creep, "declared_fit_error": fit_err}
    atomic_write_json(Path(outdir) / "truth.json", truth)
    return truth
