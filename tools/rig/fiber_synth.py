"""Synthetic tensile-tester tests of one fiber, made from the model with known parameters.

For checking the fit (`actuators.fiber_fit`) against a truth, and for trying the command
without a rig. Isobaric tests hold the pressure and sweep the contraction in a triangle
(shortening, then lengthening back, `cycles` times); isometric tests hold the contraction
and ramp the pressure. White sensor noise on every channel: a 0.2 %-of-full-scale load
cell, a 0.15 %-of-full-scale pressure transducer, a 5 um encoder and a flow meter at 0.5 %
of the test's peak flow. A moving fiber's tension is the project's fiber law at its own speed
(kernels.hysteretic_tension: the loop about virtual work, contraction branch below it, stretch
branch above); a held one reads the tuned (contraction) curve, as fiber_fit reads it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.fiber import FiberParams
from mckibben_biped.actuators.fiber_fit_model import flow_series, force_series, tension_series
from mckibben_biped.actuators.units import psi_to_Pa
from mckibben_biped.tools.diagnosis.dyno.trial_set import atomic_write_json, write_trial_csv

NOISE = {"force_fs": 0.002, "pressure_fs": 0.0015, "contraction_m": 5e-6, "flow_peak": 0.005}
PAPER_PSI = (15.0, 45.0, 75.0)   # the paper's isobaric tests (Figs. 4, 5)


def _noisy(cols: dict, fs_force: float, fs_p: float, rng, noise: dict) -> dict:
    out = dict(cols)
    n = cols["time_s"].size
    out["force_N"] = cols["force_N"] + rng.normal(0, noise["force_fs"] * fs_force, n)
    out["pressure_Pa"] = cols["pressure_Pa"] + rng.normal(0, noise["pressure_fs"] * fs_p, n)
    out["contraction_m"] = cols["contraction_m"] + rng.normal(0, noise["contraction_m"], n)
    if "flow_m3_s" in cols:
        peak = float(np.max(np.abs(cols["flow_m3_s"])))
        out["flow_m3_s"] = cols["flow_m3_s"] + rng.normal(0, noise["flow_peak"] * peak, n)
    return out


def isobaric(fiber: FiberParams, p_Pa: float, rng, *, n=1, speeds=(1.0, 3.0), cycle_s=10.0, fs=50.0,
             strain_frac=0.9, fs_force=None, fs_p=None, noise=NOISE) -> dict:
    """Triangle sweeps 0 -> strain_frac eps_max(P) -> 0, one cycle per entry of `speeds` (a cycle
    at speed k lasts cycle_s / k): two speeds let the fit tell the friction's slip speed from
    the loop's width."""
    emax = float(K.poly(fiber.free_strain_fit.as_array(), p_Pa))
    e_lo, e_hi = 0.005, strain_frac * emax
    parts, t0 = [], 0.0
    for k in speeds:
        d = cycle_s / k
        tt = np.arange(int(round(d * fs))) / fs
        u = tt / d
        parts.append((t0 + tt, np.where(u < 0.5, 2 * u, 2 - 2 * u)))
        t0 += d
    t = np.concatenate([p[0] for p in parts] + [[t0]])
    tri = np.concatenate([p[1] for p in parts] + [[0.0]])
    eps = e_lo + (e_hi - e_lo) * tri
    nn = np.full(t.size, float(n))
    P = np.full(t.size, p_Pa)
    eps_dot = np.gradient(eps, t)
    F = tension_series(P, eps, eps_dot * fiber.l0_m, nn, np.zeros(t.size, dtype=np.bool_), fiber.r0_m,
                       fiber.alpha0_rad, fiber.blocked_force_fit.as_array(), fiber.free_strain_fit.as_array(),
                       fiber.friction_slip_m_s)
    q = flow_series(eps, eps_dot, nn, fiber.r0_m, fiber.l0_m, fiber.alpha0_rad)
    cols = {"time_s": t, "contraction_m": eps * fiber.l0_m, "force_N": F, "pressure_Pa": P,
            "active_fibers": nn, "flow_m3_s": q}
    fs_force = fs_force or n * float(K.poly(fiber.blocked_force_fit.as_array(), p_Pa))
    return _noisy(cols, fs_force, fs_p or p_Pa, rng, noise)


def isometric(fiber: FiberParams, strain: float, p_max_Pa: float, rng, *, n=1, duration_s=10.0, fs=50.0,
              p_min_Pa=None, noise=NOISE) -> dict:
    t = np.arange(int(round(duration_s * fs)) + 1) / fs
    p_min = p_min_Pa if p_min_Pa is not None else 0.05 * p_max_Pa
    P = p_min + (p_max_Pa - p_min) * t / duration_s
    nn = np.full(t.size, float(n))
    eps = np.full(t.size, strain)
    F = force_series(P, eps, nn, fiber.alpha0_rad, fiber.blocked_force_fit.as_array(),
                     fiber.free_strain_fit.as_array())
    cols = {"time_s": t, "contraction_m": eps * fiber.l0_m, "force_N": F, "pressure_Pa": P, "active_fibers": nn}
    fs_force = n * float(K.poly(fiber.blocked_force_fit.as_array(), p_max_Pa))
    return _noisy(cols, fs_force, p_max_Pa, rng, noise)


def write_tests(folder, fiber: FiberParams, tests: dict, stated=("l0_m",)) -> Path:
    """tests: file name -> columns. specimen.json states the fields in `stated` (l0 always)."""
    folder = Path(folder)
    for name, cols in tests.items():
        write_trial_csv(folder / name, cols)
    spec = {k: getattr(fiber, k) for k in dict.fromkeys(("l0_m",) + tuple(stated))}
    atomic_write_json(folder / "specimen.json", spec)
    return folder


def paper_isobaric_set(folder, fiber: FiberParams, seed=0, psi=PAPER_PSI, stated=("l0_m",), **kw) -> Path:
    rng = np.random.default_rng(seed)
    fs_force = float(K.poly(fiber.blocked_force_fit.as_array(), psi_to_Pa(max(psi))))
    tests = {f"isobaric_{p:g}psi.csv": isobaric(fiber, psi_to_Pa(p), rng, fs_force=fs_force,
                                               fs_p=psi_to_Pa(max(psi)), **kw) for p in psi}
    return write_tests(folder, fiber, tests, stated)


def isometric_set(folder, fiber: FiberParams, strain_fracs=(0.0, 0.4), p_max_psi=100.0, seed=0,
                  stated=("l0_m", "r0_m", "alpha0_deg")) -> Path:
    """Held contractions at fractions of the free strain at p_max (0: the blocked-force test)."""
    rng = np.random.default_rng(seed)
    pm = psi_to_Pa(p_max_psi)
    emax = float(K.poly(fiber.free_strain_fit.as_array(), pm))
    tests = {f"isometric_{i:02d}.csv": isometric(fiber, f * emax, pm, rng) for i, f in enumerate(strain_fracs)}
    return write_tests(folder, fiber, tests, stated)


__all__ = ["isobaric", "isometric", "write_tests", "paper_isobaric_set", "isometric_set", "NOISE"]
