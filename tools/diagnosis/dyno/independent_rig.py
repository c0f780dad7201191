"""An independent "real rig" for the blind benchmark: it shares no code with the diagnoser.

Nothing here imports `nominal_model.py`, `effects.py`, `real_rig_forms.py`, `synthetic_trials.py` or `actuators.kernels`:
the rig has its own force law, volume, fits, integration, effect forms and noise. Only the
trial-set writer (`dataset.write_dataset`, file format, no physics) and the numba cache placement
(`actuators.jit_cache`, no physics) are shared.

The rig
- fiber: the pantograph braid (alpha0, r0, l0) with *non-polynomial* true curves: blocked
  force k (P - P_th) (1 - c_s exp(-P / P_s)) (a soft start) and free strain
  e_inf (1 - exp(-(P + P_e) / P_f)) (saturating); tension Fb(P) (a (1 - k eps)^2 - b)/(a - b)
  with k = e_ideal / e_max(P), its own implementation of the tuned-force law;
- rig.json declares cubic least-squares fits of the curves over the rated range, as a lab
  would (their error is reported in truth and is far below the force noise);
- states integrated by classical RK4 on a 5 kHz grid, sampled at 500 Hz: friction and
  temperature each in its own small numba loop, the valve and the rig mode in one
  second-order loop (rate-limited for the valve);
- noise: white plus an AR(1) component (corner ~40 Hz, 0.2 of the white level) on every
  channel, and 50 Hz hum on the load cell; i.e. coloured, not only white.

Classes (`CLASSES`): in-library ones with their own forms (Stribeck-LuGre braid friction,
power-law drag, neo-Hookean bladder, entrained air in the oil, an amplifier filter plus
transport delay on the load cell, a rate-limited second-order valve) and four classes
outside the library whose right verdict is `unexplained`: a clipping load cell, drag of the
idle fibers, a lightly damped rig mode between fiber and load cell, and thermal drift.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from mckibben_biped.actuators.jit_cache import keyed

from .trial_set import atomic_write_json, write_dataset

# cached under the package-keyed directory (actuators/jit_cache.py: numba's own cache checks one file)
njit = keyed(numba.njit(cache=True))

PATM = 101325.0
FS = 500.0
SUB = 10                      # integration steps per sample (5 kHz)
DURATION = 4.0
BETA_OIL = 1.5e9              # Pa, mineral oil without air
LIBRARY_CLASSES = ("none", "calibration_only", "braid_friction", "viscous_damping", "bladder_elasticity",
                   "fluid_compressibility", "sensor_delay", "valve_dynamics")
OUTSIDE_CLASSES = ("sensor_saturation", "idle_fiber_drag", "structural_mode", "thermal_drift")
CLASSES = LIBRARY_CLASSES + OUTSIDE_CLASSES
MAGS = {"calibration_only": (0.05, 0.12), "braid_friction": (0.04, 0.12), "viscous_damping": (0.004, 0.012),
        "bladder_elasticity": (0.006, 0.02), "fluid_compressibility": (0.04, 0.12),
        "sensor_delay": (0.002, 0.006), "valve_dynamics": (0.004, 0.015),
        "sensor_saturation": (0.85, 0.75),      # clip level / peak tension
        "idle_fiber_drag": (0.01, 0.03),        # drag per idle fiber at eps_dot 1/s / Fmax(Ps)
        "structural_mode": (0.05, 0.15),        # rig compliance: mode amplitude per unit force rate
        "thermal_drift": (0.01, 0.03)}          # sensor gain drift over a trial
DESIGN = (("train", 0.25, 0.5), ("train", 0.25, 2.0), ("train", 0.55, 1.0), ("train", 0.55, 2.5),
          ("train", 0.85, 0.6), ("train", 0.85, 1.8),
          ("heldout", 0.40, 1.3), ("heldout", 0.70, 2.2), ("heldout", 0.55, 0.7))


class Fiber:
    """The true fiber: geometry and non-polynomial curves (gains g_* for a calibration error)."""

    def __init__(self, rng):
        self.alpha0 = math.radians(rng.uniform(20.0, 30.0))
        self.r0 = rng.uniform(0.006, 0.012)
        self.l0 = rng.uniform(0.25, 0.5)
        self.n = int(rng.integers(3, 7))
        self.ps = rng.uniform(0.6e6, 1.4e6)
        t, s = math.tan(self.alpha0), math.sin(self.alpha0)
        self.a, self.b = 3.0 / t ** 2, 1.0 / s ** 2
        self.e_ideal = 1.0 - 1.0 / (math.sqrt(3.0) * math.cos(self.alpha0))
        self.area = math.pi * self.r0 ** 2
        self.kf = rng.uniform(0.75, 0.88) * self.area * (self.a - self.b)
        self.p_th = rng.uniform(0.0, 12e3)
        self.c_s, self.p_s = rng.uniform(0.02, 0.06), rng.uniform(0.05, 0.15) * self.ps
        self.e_inf = rng.uniform(0.70, 0.85) * self.e_ideal
        self.p_f = rng.uniform(0.15, 0.35) * self.ps
        self.p_e = 3.0 * self.p_f
        self.g_block = self.g_free = 1.0

    def fb(self, p):
        return self.g_block * self.kf * (p - self.p_th) * (1.0 - self.c_s * np.exp(-p / self.p_s))

    def emax(self, p):
        return self.g_free * self.e_inf * (1.0 - np.exp(-(p + self.p_e) / self.p_f))

    def tension(self, p, eps):
        """Per fiber, N: tuned pantograph law, no tension at P <= 0 or past the free strain."""
        p = np.asarray(p, float)
        em = np.maximum(self.emax(np.maximum(p, 0.0)), 1e-9)
        k = self.e_ideal / em
        f = self.fb(p) * (self.a * (1.0 - k * eps) ** 2 - self.b) / (self.a - self.b)
        return np.where((p > 0) & (eps < em), np.maximum(f, 0.0), 0.0)

    def volume(self, eps):
        x = 1.0 - eps
        return self.area * self.l0 * x * (1.0 - x * x * math.cos(self.alpha0) ** 2) / math.sin(self.alpha0) ** 2

    def dvolume(self, eps):
        return self.l0 * self.area * (self.a * (1.0 - eps) ** 2 - self.b)

    def declared(self):
        """rig.json: cubic least-squares fits of the uncalibrated curves over the rated range."""
        g = (self.g_block, self.g_free)
        self.g_block = self.g_free = 1.0
        lo, hi = min(34473.8, 0.05 * self.ps), 1.25 * self.ps
        pp = np.linspace(lo, hi, 200)
        cf = np.polynomial.polynomial.polyfit(pp / self.ps, self.fb(pp), 3) / self.ps ** np.arange(4)
        ce = np.polynomial.polynomial.polyfit(pp / self.ps, self.emax(pp), 3) / self.ps ** np.arange(4)
        # worst fit error over the range, relative to the value at supply
        err = {"blocked_force_rel": float(np.max(np.abs(np.polynomial.polynomial.polyval(pp, cf) - self.fb(pp)))
                                          / self.fb(self.ps)),
               "free_strain_rel": float(np.max(np.abs(np.polynomial.polynomial.polyval(pp, ce) - self.emax(pp)))
                                        / self.emax(self.ps))}
        self.g_block, self.g_free = g
        return {"fiber": {"r0_m": self.r0, "l0_m": self.l0, "alpha0_deg": math.degrees(self.alpha0),
                          "blocked_force_fit": {"kind": "poly", "coef": [float(c) for c in cf]},
                          "free_strain_fit": {"kind": "poly", "coef": [float(c) for c in ce]},
                          "fit_min_Pa": lo, "rating_Pa": hi},
                "n_fibers": self.n, "fluid": "hydraulic", "supply_pressure_Pa": self.ps}, err


# ------------------------------------------------------------------ integrators (RK4, numba)

@njit
def _rk4_second_order(u, dt, wn, zeta, rate_max):
    """x'' = wn^2 (u - x) - 2 zeta wn x', |x'| <= rate_max (math.inf: unlimited); x(0) = u(0), x'(0) = 0.

    Two of the rig's states: the valve + pressure loop (rate-limited) and the load-cell side
    of a rig mode (unlimited)."""
    n = u.shape[0]
    y = np.empty(n)
    x, v = u[0], 0.0
    for k in range(n):
        y[k] = x
        uk = u[k]

        def f(x_, v_):
            a = wn * wn * (uk - x_) - 2.0 * zeta * wn * v_
            return v_, a
        k1x, k1v = f(x, v)
        k2x, k2v = f(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v)
        k3x, k3v = f(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v)
        k4x, k4v = f(x + dt * k3x, v + dt * k3v)
        x += dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v += dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if v > rate_max:
            v = rate_max
        elif v < -rate_max:
            v = -rate_max
    return y


@njit
def _rk4_lugre(vel, fc, dt, delta, stribeck, v_s, sigma1):
    """Stribeck-LuGre braid friction with a dimensionless bristle state s:
    ds/dt = v/delta (1 - s sgn(v) / g(v)), g = 1 + (stribeck - 1) exp(-(v/v_s)^2);
    F = fc (s + sigma1 ds/dt). Stick-slip: static friction stribeck x Coulomb."""
    n = vel.shape[0]
    out = np.empty(n)
    s = 0.0
    for k in range(n):
        v = vel[k]
        g = 1.0 + (stribeck - 1.0) * math.exp(-(v / v_s) ** 2)
        sg = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)

        def f(s_):
            return v / delta * (1.0 - s_ * sg / g)
        k1 = f(s)
        k2 = f(s + 0.5 * dt * k1)
        k3 = f(s + 0.5 * dt * k2)
        k4 = f(s + dt * k3)
        ds = (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
        out[k] = fc[k] * (s + sigma1 * ds)
        s += dt * ds
    return out


@njit
def _rk4_heat(power, dt, c_th, tau):
    """Temperature rise: C dT/dt = power - C T / tau."""
    n = power.shape[0]
    y = np.empty(n)
    temp = 0.0
    for k in range(n):
        y[k] = temp
        pk = power[k]
        k1 = pk / c_th - temp / tau
        k2 = pk / c_th - (temp + 0.5 * dt * k1) / tau
        k3 = pk / c_th - (temp + 0.5 * dt * k2) / tau
        k4 = pk / c_th - (temp + dt * k3) / tau
        temp += dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def _first_order(u, dt, tau):
    y = np.empty_like(u)
    y[0] = u[0]
    a = math.exp(-dt / tau)
    for k in range(1, u.size):      # exact zero-order-hold step (a plain loop: short arrays)
        y[k] = a * y[k - 1] + (1 - a) * u[k]
    return y


# ------------------------------------------------------------------ noise

def coloured(rng, n, sigma, corner_hz=40.0, colour=0.2, fs=FS):
    """White noise of sigma plus an AR(1) part of colour x sigma (corner corner_hz)."""
    a = math.exp(-2 * math.pi * corner_hz / fs)
    e = rng.normal(0, colour * sigma * math.sqrt(1 - a * a), n)
    ar = np.empty(n)
    ar[0] = rng.normal(0, colour * sigma)
    for k in range(1, n):
        ar[k] = a * ar[k - 1] + e[k]
    return rng.normal(0, sigma, n) + ar


# ------------------------------------------------------------------ trials

def _strokes(fib, rng, design=DESIGN):
    t = np.arange(int(round(DURATION * FS * SUB)) + 1) / (FS * SUB)
    e_hi = 0.8 * float(fib.emax(0.1 * fib.ps))
    ns = rng.permutation(np.resize(np.arange(1, fib.n + 1), len(design)))
    out = []
    for i, (split, level, f) in enumerate(design):
        f *= rng.uniform(0.95, 1.05)
        ph = rng.uniform(0, 2 * np.pi, 2)
        s = 0.85 * np.sin(2 * np.pi * f * t + ph[0]) + 0.15 * np.sin(2 * np.pi * 2.7 * f * t + ph[1])
        eps = 0.01 + (e_hi - 0.01) * (0.5 + 0.5 * s)
        period, edge = rng.uniform(0.9, 1.6), 0.08
        u = ((t + rng.uniform(0, 1)) % period) / period
        step = 0.5 - 0.5 * np.cos(np.pi * np.clip((u % 0.5) * period / edge, 0, 1))
        sq = np.where(u < 0.5, 2 * step - 1, 1 - 2 * step)
        pr = level + 0.08 * np.sin(2 * np.pi * rng.uniform(0.5, 2.0) * t + rng.uniform(0, 6.3)) + 0.07 * sq
        out.append((split, int(ns[i]), t, eps, fib.ps * np.clip(pr, 0.1, 0.97)))
    return out


def _effect_params(cls, m, fib, rng):
    fmax_s = float(fib.fb(fib.ps))
    return {
        "braid_friction": lambda: {"mu": m, "presliding_strain": rng.uniform(0.001, 0.003),
                                   "stribeck_ratio": rng.uniform(1.1, 1.4), "stribeck_strain_rate": 0.05},
        "viscous_damping": lambda: {"force_at_1_per_s_N": m * fmax_s, "exponent": float(rng.choice([0.7, 1.6]))},
        "bladder_elasticity": lambda: {"wall_force_at_0.1_N": m * fmax_s},
        "fluid_compressibility": lambda: {"air_fraction_at_atm": m * (0.5 * fib.ps + PATM) ** 2 / (fib.ps * PATM) * 0.5,
                                          "hose_bulk_modulus_Pa": 2 * fib.ps / m,
                                          "line_volume_m3": 0.5 * fib.n * fib.volume(0.0)},
        "sensor_delay": lambda: {"transport_s": 0.6 * m, "amplifier_tau_s": 0.4 * m},
        "valve_dynamics": lambda: {"wn_rad_s": 1.0 / m, "zeta": rng.uniform(0.6, 0.9),
                                   "rate_max_Pa_s": rng.uniform(3.0, 6.0) * fib.ps},
        "sensor_saturation": lambda: {"clip_fraction_of_peak": m},
        "idle_fiber_drag": lambda: {"drag_per_idle_fiber_N": m * fmax_s, "stiffness_per_idle_fiber_N": 0.5 * m * fmax_s / 0.1},
        "structural_mode": lambda: {"freq_hz": rng.uniform(9.0, 14.0), "zeta": rng.uniform(0.02, 0.05),
                                    "coupling": m},
        "thermal_drift": lambda: {"gain_drift": m, "pressure_offset_drift_Pa": 0.5 * m * fib.ps * 0.05,
                                  "tau_s": rng.uniform(3.0, 8.0)},
    }[cls]()


def simulate_trial(fib, cls, prm, n_act, t, eps, pcmd, clip_N=None):
    """One trial on the 5 kHz grid, sampled at 500 Hz: true states, then what the sensors read."""
    dt = t[1] - t[0]
    p = pcmd
    if cls == "valve_dynamics":
        p = _rk4_second_order(pcmd, dt, prm["wn_rad_s"], prm["zeta"], prm["rate_max_Pa_s"])
    edot = np.gradient(eps, dt)
    pdot = np.gradient(p, dt)
    f1 = fib.tension(p, eps)                      # per fiber
    n_idle = fib.n - n_act
    if cls == "braid_friction":
        fc = prm["mu"] * np.maximum(p, 0) * fib.area
        f1 = f1 - _rk4_lugre(edot, fc, dt, prm["presliding_strain"], prm["stribeck_ratio"],
                             prm["stribeck_strain_rate"], 0.002)
    elif cls == "viscous_damping":
        f1 = f1 - prm["force_at_1_per_s_N"] * np.sign(edot) * np.abs(edot) ** prm["exponent"]
    elif cls == "bladder_elasticity":
        # neo-Hookean wall stretched in hoop by the pantograph radius r/r0 = sin(a)/sin(a0)
        c = (1 - eps) * math.cos(fib.alpha0)
        lam = np.sqrt(1 - c * c) / math.sin(fib.alpha0)
        c1 = math.sqrt(1 - (0.9 * math.cos(fib.alpha0)) ** 2) / math.sin(fib.alpha0)
        shape = lambda x: x - x ** -3     # noqa: E731
        f1 = f1 - prm["wall_force_at_0.1_N"] * shape(lam) / shape(c1)
    f = n_act * np.maximum(f1, 0.0)
    if cls == "idle_fiber_drag":   # vented fibers stretched along: a spring and drag per idle fiber
        f = f - n_idle * (prm["stiffness_per_idle_fiber_N"] * eps + prm["drag_per_idle_fiber_N"] * np.tanh(edot / 0.05))
    vol = n_act * fib.volume(eps)
    q = n_act * fib.dvolume(eps) * edot + vol / BETA_OIL * pdot
    if cls == "fluid_compressibility":
        x = prm["air_fraction_at_atm"] * PATM / (np.maximum(p, 0) + PATM)      # free air shrinks with pressure
        comp = (1 - x) / BETA_OIL + x / (np.maximum(p, 0) + PATM)
        q = q + (vol * comp + (vol + prm["line_volume_m3"]) / prm["hose_bulk_modulus_Pa"]) * pdot
    f_meas, p_meas = f, p
    if cls == "structural_mode":
        wn = 2 * math.pi * prm["freq_hz"]
        ring = _rk4_second_order(f, dt, wn, prm["zeta"], math.inf)
        # the cell reads the mode; the fiber end moves with it, so the flow carries it too
        f_meas = f + prm["coupling"] * 10.0 * (ring - f)
        x_end = prm["coupling"] * 10.0 * (ring - f) / max(float(np.max(f)), 1.0) * 0.002 * fib.l0
        q = q + n_act * fib.dvolume(eps) * np.gradient(x_end, dt) / fib.l0
    if cls == "sensor_delay":
        k = int(round(prm["transport_s"] / dt))
        f_meas = _first_order(np.concatenate([np.full(k, f[0]), f[: f.size - k]]), dt, prm["amplifier_tau_s"])
    if cls == "thermal_drift":
        power = np.abs(f * edot * fib.l0) + 0.02 * n_act * fib.ps * np.abs(q) / max(n_act, 1)
        temp = _rk4_heat(power, dt, 1.0, prm["tau_s"])
        temp = temp / max(float(temp.max()), 1e-12)
        # load-cell zero and gain drift as the rig warms: an offset gains cannot absorb
        f_meas = f * (1.0 - 0.5 * prm["gain_drift"] * temp) + prm["gain_drift"] * fib.n * float(fib.fb(fib.ps)) * temp
        p_meas = p + prm["pressure_offset_drift_Pa"] * temp
    if clip_N is not None:
        f_meas = np.minimum(f_meas, clip_N)
    k = slice(None, None, SUB)
    return {"t": t[k], "eps": eps[k], "p": p_meas[k], "pcmd": pcmd[k], "f": f_meas[k], "q": q[k], "n": n_act}


def make_set(outdir, cls="none", magnitude=0, seed=0, cal_error=0.03, write_truth=True, clip_N=None):
    """Write a nine-trial set of class `cls` (magnitude index 0 small, 1 large, or a float knob).
    clip_N (sensor_saturation): a clip level in N, or "train_only" (just above the held-out peak)."""
    if cls not in CLASSES:
        raise ValueError(f"class {cls!r} not in {CLASSES}")
    rng = np.random.default_rng(seed)
    fib = Fiber(rng)
    rig_json, fit_err = fib.declared()
    m = MAGS.get(cls, (0, 0))[magnitude] if isinstance(magnitude, int) else float(magnitude)
    cal = m if cls == "calibration_only" else (cal_error if cls != "none" else 0.0)
    if cal:
        s1, s2 = rng.choice([-1.0, 1.0], 2)
        fib.g_block = 1 + s1 * cal * rng.uniform(0.8, 1.2)
        fib.g_free = 1 + s2 * 0.7 * cal * rng.uniform(0.8, 1.2)
    prm = _effect_params(cls, m, fib, rng) if cls not in ("none", "calibration_only") else {}
    trials = _strokes(fib, rng)
    if cls == "sensor_saturation" and clip_N in (None, "train_only"):
        peaks = {sp: max(float(np.max(tr[1] * fib.tension(tr[4], tr[3]))) for tr in trials if tr[0] == sp)
                 for sp in ("train", "heldout")}
        if clip_N == "train_only":   # just above every held-out force: only the train trials see the clip
            clip_N = 1.03 * peaks["heldout"]
            if clip_N > 0.95 * peaks["train"]:
                raise ValueError("this seed's held-out forces reach the train peak: no train-only clip")
        else:
            clip_N = prm["clip_fraction_of_peak"] * max(peaks.values())
    rows = []
    fmax_s = float(fib.fb(fib.ps))
    dv0 = fib.dvolume(0.0)
    for i, (split, n_act, t, eps, pcmd) in enumerate(trials):
        r = simulate_trial(fib, cls, prm, n_act, t, eps, pcmd, clip_N)
        ns = r["t"].size
        sf = 0.001 * fib.n * fmax_s
        hum = 0.3 * sf * np.sin(2 * np.pi * 50.0 * r["t"] + rng.uniform(0, 6.3))
        rows.append({"file": f"t{i + 1:02d}.csv", "split": split, "time_s": r["t"],
                     "contraction_m": r["eps"] * fib.l0 + coloured(rng, ns, 5e-6),
                     "force_N": r["f"] + coloured(rng, ns, sf) + hum,
                     "pressure_Pa": r["p"] + coloured(rng, ns, 0.0015 * fib.ps),
                     "active_fibers": np.full(ns, n_act),
                     "flow_m3_s": r["q"] + coloured(rng, ns, 0.005 * fib.n * dv0),
                     "pressure_command_Pa": r["pcmd"]})
    write_dataset(outdir, rig_json, rows)
    truth = {"class": cls, "magnitude": m, "seed": seed, "params": prm, "calibration_gains":
             {"g_blocked_force": fib.g_block, "g_free_strain": fib.g_free}, "declared_fit_error": fit_err,
             "clip_N": clip_N, "generator": "rig_sim (independent of the diagnoser)"}
    if write_truth:
        from pathlib import Path
        atomic_write_json(Path(outdir) / "truth.json", truth)
    return truth
