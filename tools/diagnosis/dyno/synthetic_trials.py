"""Synthetic dynamometer trial sets from simulated dyno runs, with chosen effects switched on.

Each trial is an ideal quasi-static rig run (`dyno_run`) on one fiber (the rig's
fiber with its *true* fits) along a prescribed stroke, with the load force set so that
the valve throttles to a designed pressure-command waveform; the recorded
force and flow are then scaled by the trial's active-fiber count. On top of that come
the effects ("library" form: the registry's own `apply`; "real" form: `real_rig_forms.py`) and
white sensor noise on every channel.

The nine-trial design: strokes are two-tone sinusoids (0.5-2.5 Hz train, 0.7-2.2 Hz
held-out), pressure commands a level (0.25, 0.55, 0.85 x supply for train; 0.40, 0.55,
0.70 for held-out) plus a sinusoid and smoothed steps, active fibers varied.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.fiber import FiberParams, validate_fiber
from mckibben_biped.actuators.params import PolyFit

from . import nominal_model as M
from . import real_rig_forms
from .trial_set import atomic_write_json, write_dataset
from .effects import REGISTRY

FS_HZ = 500.0
DURATION_S = 4.0
STEP_EDGE_S = 0.08  # raised-cosine edges of the pressure-command steps
# (split, pressure level / supply, stroke frequency Hz)
DESIGN = (("train", 0.25, 0.5), ("train", 0.25, 2.0), ("train", 0.55, 1.0), ("train", 0.55, 2.5),
          ("train", 0.85, 0.6), ("train", 0.85, 1.8),
          ("heldout", 0.40, 1.3), ("heldout", 0.70, 2.2), ("heldout", 0.55, 0.7))

# Sensor noise (1 sigma, white): a 0.1 %-of-full-scale load cell, a 0.15 %-of-supply pressure
# transducer, a 5 um linear encoder and a flow meter at 0.5 % of the bundle's flow at 1 /s strain rate.
NOISE = {"force_fs": 0.001, "pressure_supply": 0.0015, "contraction_m": 5e-6, "flow_fs": 0.005}

# Magnitude knobs, dimensionless, the same meaning for library and real forms:
#  braid_friction: mu (friction force / (P pi r0^2)); viscous_damping: force per fiber at 1/s strain
#  rate / Fmax(P_supply); bladder_elasticity: wall force at eps = 0.1 / Fmax(P_supply);
#  fluid_compressibility: P_supply / bulk modulus; sensor_delay: s; valve_dynamics: s;
#  calibration: fractional error of the blocked-force fit (free strain: 0.7 of it).
MAGNITUDES = {
    "braid_friction": {"small": 0.04, "large": 0.12},
    "viscous_damping": {"small": 0.004, "large": 0.012},
    "bladder_elasticity": {"small": 0.006, "large": 0.02},
    "fluid_compressibility": {"small": 0.04, "large": 0.12},
    "sensor_delay": {"small": 0.002, "large": 0.006},
    "valve_dynamics": {"small": 0.004, "large": 0.015},
    "calibration": {"small": 0.05, "large": 0.12},
}
FORMS = ("library", "real")


@dataclass(frozen=True)
class TrueRig:
    """The rig as declared in rig.json, and the truth the data come from (fits times gains)."""

    fiber: FiberParams
    n_fibers: int
    supply_Pa: float
    g_blocked_force: float = 1.0
    g_free_strain: float = 1.0

    def declared(self) -> M.Rig:
        f = self.fiber
        return M.Rig(f.r0_m, f.l0_m, f.alpha0_deg, f.blocked_force_fit.as_array(),
                     f.free_strain_fit.as_array(), self.n_fibers, self.supply_Pa)

    def true_fiber(self) -> FiberParams:
        f = self.fiber
        return replace(f, blocked_force_fit=PolyFit(tuple(c * self.g_blocked_force for c in f.blocked_force_fit.coef), "N"),
                       free_strain_fit=PolyFit(tuple(c * self.g_free_strain for c in f.free_strain_fit.coef), "1"))

    def true_rig(self) -> M.Rig:
        f = self.true_fiber()
        return M.Rig(f.r0_m, f.l0_m, f.alpha0_deg, f.blocked_force_fit.as_array(),
                     f.free_strain_fit.as_array(), self.n_fibers, self.supply_Pa)

    def rig_json(self) -> dict:
        f = self.fiber
        return {"fiber": {"r0_m": f.r0_m, "l0_m": f.l0_m, "alpha0_deg": f.alpha0_deg,
                          "blocked_force_fit": {"kind": "poly", "coef": list(f.blocked_force_fit.coef)},
                          "free_strain_fit": {"kind": "poly", "coef": list(f.free_strain_fit.coef)},
                          "fit_min_Pa": f.fit_min_Pa, "rating_Pa": f.rating_Pa},
                "n_fibers": self.n_fibers, "fluid": "hydraulic", "supply_pressure_Pa": self.supply_Pa}


def random_rig(rng, vary: bool = True) -> TrueRig:
    """A plausible rig: alpha0, r0, l0, supply, fiber count and both fits drawn at random."""
    if vary:
        alpha0 = rng.uniform(20.0, 30.0)
        r0 = rng.uniform(0.006, 0.012)
        l0 = rng.uniform(0.25, 0.5)
        n = int(rng.integers(3, 7))
        ps = rng.uniform(0.6e6, 1.4e6)
        kf, p_th = rng.uniform(0.75, 0.9), rng.uniform(0.0, 15e3)
        f0, f1 = rng.uniform(0.62, 0.75), rng.uniform(0.03, 0.10)
    else:
        alpha0, r0, l0, n, ps, kf, p_th, f0, f1 = 25.0, 0.0095, 0.39, 4, 0.9e6, 0.85, 5e3, 0.7, 0.06
    a, b = K.fiber_ab(math.radians(alpha0))
    slope = kf * math.pi * r0 ** 2 * (a - b)
    e_id = K.ideal_free_strain(math.radians(alpha0))
    fiber = FiberParams(r0_m=r0, l0_m=l0, alpha0_deg=alpha0,
                        blocked_force_fit=PolyFit((-slope * p_th, slope), "N"),
                        free_strain_fit=PolyFit((e_id * f0, e_id * f1 / ps), "1"),
                        fit_min_Pa=min(34473.8, 0.05 * ps), rating_Pa=1.25 * ps)
    return TrueRig(validate_fiber(fiber), n, ps)


def _smooth_square(t, period, edge, phase):
    """+-1 square wave with raised-cosine edges of `edge` seconds."""
    u = ((t + phase) % period) / period * 2.0  # 0..2
    tt = (u % 1.0) * period / 2.0
    ramp = np.where(tt < edge, 0.5 - 0.5 * np.cos(np.pi * tt / edge), 1.0)
    sign = np.where(u < 1.0, 1.0, -1.0)
    return -sign + 2 * sign * ramp  # from -sign to +sign over the edge


@dataclass
class TrialDesign:
    split: str
    n_active: int
    t: np.ndarray
    eps: np.ndarray
    pcmd: np.ndarray
    label: str = ""


def design_trials(rig: TrueRig, rng, design=DESIGN, fs=FS_HZ, duration=DURATION_S) -> list:
    r = rig.declared()
    ps = rig.supply_Pa
    emax_lo = float(K.poly(r.ecoef, 0.1 * ps)) * min(1.0, rig.g_free_strain)
    e_lo, e_hi = 0.01, 0.8 * emax_lo
    t = np.arange(int(round(duration * fs)) + 1) / fs
    ns = rng.permutation(np.resize(np.arange(1, rig.n_fibers + 1), len(design)))
    out = []
    for i, (split, level, f) in enumerate(design):
        f = f * rng.uniform(0.95, 1.05)
        ph1, ph2 = rng.uniform(0, 2 * np.pi, 2)
        s = 0.85 * np.sin(2 * np.pi * f * t + ph1) + 0.15 * np.sin(2 * np.pi * 2.7 * f * t + ph2)
        eps = e_lo + (e_hi - e_lo) * (0.5 + 0.5 * s / 1.0)
        fp = rng.uniform(0.5, 2.0)
        sq = _smooth_square(t, rng.uniform(0.9, 1.6), STEP_EDGE_S, rng.uniform(0, 1))
        pr = level + 0.08 * np.sin(2 * np.pi * fp * t + rng.uniform(0, 2 * np.pi)) + 0.07 * sq
        pcmd = ps * np.clip(pr, 0.1, 0.97)
        out.append(TrialDesign(split, int(ns[i]), t, np.clip(eps, e_lo, e_hi), pcmd,
                               f"P~{level:.2f}Ps f={f:.2f}Hz n={int(ns[i])}"))
    return out


def dyno_run(rig: TrueRig, d: TrialDesign):
    """The ideal quasi-static rig the trial set is made on: per sample interval, the valve holds
    the pressure that makes the true fiber carry the load chosen for d.pcmd (tuned branch), and
    the flow is the fiber's exact volume change. (actuators.dyno now runs the robot's circuit,
    with its valve lag, oil compressibility and braid friction; the diagnosis effects are
    applied on top of this ideal rig instead.)"""
    tr = rig.true_rig()
    demand = M.force_vec(d.pcmd, d.eps, np.ones_like(d.eps), tr.r0_m, tr.alpha0, tr.fcoef, tr.ecoef)
    t_mid = 0.5 * (d.t[1:] + d.t[:-1])
    e_mid = 0.5 * (d.eps[1:] + d.eps[:-1])
    f_mid = 0.5 * (demand[1:] + demand[:-1])
    p = np.array([K.pressure_for_force(f, e, tr.r0_m, tr.alpha0, tr.fcoef, tr.ecoef, rig.supply_Pa)
                  for f, e in zip(f_mid, e_mid)])
    vol = M.volume_vec(d.eps, tr.r0_m, tr.l0_m, tr.alpha0)
    q = np.diff(vol) / np.diff(d.t)
    return t_mid, e_mid, p, q * d.n_active


def _lib_params(effect: str, m: float, rig: M.Rig, fmax_supply: float) -> dict:
    if effect == "braid_friction":
        return {"mu": m, "strain_rate_scale_per_s": 0.02}
    if effect == "viscous_damping":
        return {"c_N_s_per_m": m * fmax_supply / rig.l0_m}
    if effect == "bladder_elasticity":
        return {"k1_N": m * fmax_supply / 0.1, "k2_N": 0.0}
    if effect == "fluid_compressibility":
        return {"bulk_modulus_Pa": rig.supply_Pa / m,
                "line_volume_m3": 0.5 * rig.n_fibers * math.pi * rig.r0_m ** 2 * rig.l0_m}
    if effect == "sensor_delay":
        return {"delay_s": m}
    if effect == "valve_dynamics":
        return {"tau_s": m, "dead_time_s": 0.0}
    raise KeyError(effect)


# The largest knob a synthetic set may be made with (0 is the effect off). Beyond these the
# "effect" is no longer a perturbation of a working rig: a braid friction force above half
# the pressure force on the end area, damping, wall stiffness or delay ten times the "large"
# case, fluid softer than a half-air mixture, a calibration off by half.
MAGNITUDE_MAX = {"braid_friction": 0.5, "viscous_damping": 0.12, "bladder_elasticity": 0.2,
                 "fluid_compressibility": 0.5, "sensor_delay": 0.06, "valve_dynamics": 0.15, "calibration": 0.5}


def magnitude_value(effect: str, magnitude) -> float:
    if isinstance(magnitude, str):
        try:
            return MAGNITUDES[effect][magnitude]
        except KeyError:
            raise InputError("--magnitude", magnitude, "small, large or a number (the effect's knob)") from None
    m = float(magnitude)
    hi = MAGNITUDE_MAX.get(effect)
    if not math.isfinite(m) or m < 0 or (hi is not None and m > hi):
        raise InputError("--magnitude", magnitude, f"small, large or a number in [0, {hi:g}] for {effect}"
                         if hi is not None else "a finite number >= 0")
    return m


def simulate(rig: TrueRig, designs: list, effects: dict, form: str = "library", rng=None,
             noise: dict | None = None, params: dict | None = None):
    """Trials (CSV columns) and the truth applied. effects: id -> magnitude knob (float);
    params: id -> exact library parameters (library form only, overrides the knob)."""
    rng = np.random.default_rng(0) if rng is None else rng
    noise = NOISE if noise is None else noise
    params = params or {}
    if form not in FORMS:
        raise InputError("form", form, " or ".join(FORMS))
    for e in effects:
        if e not in REGISTRY:
            raise InputError("--effect", e, ", ".join(sorted(REGISTRY)) + ", none or calibration")
    tr = rig.true_rig()
    ps = rig.supply_Pa
    fmax_s = real_rig_forms.fmax_at(tr, ps)
    dvde0 = float(K.dvolume_deps(0.0, tr.r0_m, tr.l0_m, tr.alpha0))
    sig = {"force": noise["force_fs"] * rig.n_fibers * fmax_s, "pressure": noise["pressure_supply"] * ps,
           "contraction": noise["contraction_m"], "flow": noise["flow_fs"] * rig.n_fibers * dvde0}
    applied, trials = {}, []
    for k, d in enumerate(designs):
        t, eps, pcmd, q = dyno_run(rig, d)
        n = np.full(t.size, float(d.n_active))
        p = pcmd
        if "valve_dynamics" in effects:
            m = effects["valve_dynamics"]
            if form == "library":
                prm = params.get("valve_dynamics") or _lib_params("valve_dynamics", m, tr, fmax_s)
                inp = _inputs(tr, t, eps, pcmd, pcmd, n)
                p = REGISTRY["valve_dynamics"].apply(inp, {"pressure": pcmd}, prm)["pressure"]
            else:
                p, prm = real_rig_forms.valve(pcmd, t, m, rng, ps)
            applied["valve_dynamics"] = prm
        inp = _inputs(tr, t, eps, p, pcmd, n)
        f = M.nominal(inp, signals=("force",))["force"]
        for e in ("braid_friction", "viscous_damping", "bladder_elasticity", "sensor_delay"):
            if e not in effects:
                continue
            m = effects[e]
            if form == "library":
                prm = params.get(e) or _lib_params(e, m, tr, fmax_s)
                f = REGISTRY[e].apply(inp, {"force": f}, prm)["force"]
            elif e == "braid_friction":
                f, prm = real_rig_forms.friction(inp, f, m, rng)
            elif e == "viscous_damping":
                f, prm = real_rig_forms.damping(inp, f, m, rng, fmax_s)
            elif e == "bladder_elasticity":
                f, prm = real_rig_forms.elasticity(inp, f, m, rng, fmax_s)
            else:
                f, prm = real_rig_forms.delay(inp, f, m, rng)
            applied[e] = prm
        f = np.maximum(f, 0.0)
        if "fluid_compressibility" in effects:
            m = effects["fluid_compressibility"]
            if form == "library":
                prm = params.get("fluid_compressibility") or _lib_params("fluid_compressibility", m, tr, fmax_s)
                q = REGISTRY["fluid_compressibility"].apply(inp, {"flow": q}, prm)["flow"]
            else:
                q, prm = real_rig_forms.compressibility(inp, q, m, rng, p, t)
            applied["fluid_compressibility"] = prm
        trials.append({
            "file": f"t{k + 1:02d}.csv", "split": d.split,
            "time_s": t,
            "contraction_m": eps * tr.l0_m + rng.normal(0, sig["contraction"], t.size),
            "force_N": f + rng.normal(0, sig["force"], t.size),
            "pressure_Pa": p + rng.normal(0, sig["pressure"], t.size),
            "active_fibers": n.astype(int),
            "flow_m3_s": q + rng.normal(0, sig["flow"], t.size),
            "pressure_command_Pa": pcmd,
        })
    return trials, {"effects": applied, "noise_sigma": {"force_N": sig["force"], "pressure_Pa": sig["pressure"],
                                                       "contraction_m": sig["contraction"],
                                                       "flow_m3_s": sig["flow"]}}


def _inputs(rig, t, eps, p, pcmd, n):
    z = np.zeros(t.size)
    return M.build_inputs(rig, [dict(time_s=t, contraction_m=eps * rig.l0_m, pressure_Pa=p,
                                     pressure_command_Pa=pcmd, active_fibers=n, force_N=z)])


def make_trial_set(outdir, effect: str | None = None, magnitude="small", form: str = "library",
                   seed: int = 0, vary_rig: bool = True, calibration_error: float = 0.0,
                   params: dict | None = None, write_truth: bool = True):
    """Write a nine-trial set to `outdir`; returns the truth (what was switched on, with values).

    effect: a registry id, "none"/None, or "calibration" (the rig's fits wrong, no effect).
    calibration_error: extra fractional error of the fits (with a random sign), for any effect.
    """
    outdir = Path(outdir)
    cmax = MAGNITUDE_MAX["calibration"]
    if not (math.isfinite(calibration_error) and 0.0 <= calibration_error <= cmax):
        raise InputError("--calibration-error", calibration_error, f"a fraction in [0, {cmax:g}]")
    for eid, kv in (params or {}).items():
        for k, v in kv.items():
            if not math.isfinite(float(v)):
                raise InputError("--param", f"{k}={v}", "a finite number")
    rng = np.random.default_rng(seed)
    rig = random_rig(rng, vary_rig)
    effects = {}
    cal = calibration_error
    if effect in (None, "none", ""):
        pass
    elif effect in ("calibration", "calibration_only"):
        cal = magnitude_value("calibration", magnitude)
    else:
        if effect not in REGISTRY:
            raise InputError("--effect", effect, ", ".join(sorted(REGISTRY)) + ", none or calibration")
        effects[effect] = magnitude_value(effect, magnitude)
    if cal:
        s1, s2 = rng.choice([-1.0, 1.0], 2)
        rig = replace(rig, g_blocked_force=1.0 + s1 * cal * rng.uniform(0.8, 1.2),
                      g_free_strain=1.0 + s2 * 0.7 * cal * rng.uniform(0.8, 1.2))
    designs = design_trials(rig, rng)
    trials, info = simulate(rig, designs, effects, form, rng, params=params)
    write_dataset(outdir, rig.rig_json(), trials)
    truth_obj = {"effect": effect or "none", "magnitude": magnitude, "form": form, "seed": seed,
                 "calibration_gains": {"g_blocked_force": rig.g_blocked_force, "g_free_strain": rig.g_free_strain},
                 **info}
    if write_truth:
        atomic_write_json(outdir / "truth.json", truth_obj)
    return truth_obj
