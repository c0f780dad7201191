"""The nominal dynamometer model for diagnosis, and the arrays it runs on.

Nothing here re-derives a physics formula: the loops below only call the core's
scalar kernels (`actuators.kernels.tuned_force`, `volume`, `dvolume_deps`) over
arrays. The nominal model of a trial is

- force    = active_fibers * tuned_force(P_measured, eps)   (rig fits per fiber)
- flow     = active_fibers * dV/deps(eps) * deps/dt          (ideal pantograph volume)
- pressure = pressure_command                                (where a command is logged)

With `fluid: "pneumatic"` the force model is the same (the braid does not care what fills
it) and the flow model carries the air's compressibility: the flow channel is then read as
free-air flow (m^3/s at atmospheric pressure, what pneumatic flow meters report), so
  flow = n [ (P + P_atm) dV/deps deps/dt + V dP/dt / kappa ] / P_atm
(ideal gas, polytropic index kappa from rig.json, 1 = isothermal by default).

Calibration gains are the nominal parameters left free when a candidate is fitted:
`g_blocked_force` and `g_free_strain` scale the rig's two fits, `g_volume` the
kinematic flow and `g_pressure` the pressure sensor.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_coeffs, savgol_filter

from mckibben_biped.actuators import kernels as K

SIGNALS = ("force", "flow", "pressure")
P_ATM = 101325.0   # Pa absolute: pneumatic flow is reported as free air at this pressure
FLUIDS = ("hydraulic", "pneumatic")
UNITS = {"force": "N", "flow": "m^3/s", "pressure": "Pa"}


@K.jit_alloc
def force_vec(p, eps, n, r0, alpha0, fcoef, ecoef):
    out = np.empty(p.shape[0])
    for i in range(p.shape[0]):
        out[i] = n[i] * K.tuned_force(p[i], eps[i], r0, alpha0, fcoef, ecoef)
    return out


@K.jit_alloc
def volume_vec(eps, r0, l0, alpha0):
    out = np.empty(eps.shape[0])
    for i in range(eps.shape[0]):
        out[i] = K.volume(eps[i], r0, l0, alpha0)
    return out


@K.jit_alloc
def dvde_vec(eps, r0, l0, alpha0):
    out = np.empty(eps.shape[0])
    for i in range(eps.shape[0]):
        out[i] = K.dvolume_deps(eps[i], r0, l0, alpha0)
    return out


@K.jit_alloc
def lag1(u, dt, tau):
    """First-order lag tau y' = u - y, exact for u linear over each step; y(0) = u(0)."""
    y = np.empty(u.shape[0])
    y[0] = u[0]
    for k in range(1, u.shape[0]):
        a = math.exp(-dt[k] / tau)
        # exact response to a ramp from u[k-1] to u[k] over dt
        g = (1.0 - a) * tau / dt[k]
        y[k] = a * y[k - 1] + (1.0 - a) * u[k - 1] + (1.0 - g) * (u[k] - u[k - 1])
    return y


@dataclass(frozen=True)
class Rig:
    """The rig as the diagnoser sees it (from rig.json): per-fiber constants in SI."""

    r0_m: float
    l0_m: float
    alpha0_deg: float
    fcoef: np.ndarray
    ecoef: np.ndarray
    n_fibers: int
    supply_Pa: float
    source: str = ""
    fluid: str = "hydraulic"          # "hydraulic" (incompressible oil) or "pneumatic" (air)
    polytropic_index: float = 1.0     # air only: 1 isothermal (slow strokes) .. 1.4 adiabatic

    @property
    def alpha0(self) -> float:
        return math.radians(self.alpha0_deg)

    @property
    def area_m2(self) -> float:
        return math.pi * self.r0_m ** 2


def _window(dt_med: float, seconds: float, n: int) -> int:
    w = int(round(seconds / dt_med)) | 1
    w = max(w, 7)
    if w > n:
        w = n if n % 2 else n - 1
    return w


def derivative(x, t, seconds: float) -> np.ndarray:
    """Savitzky-Golay (cubic) derivative over a window of about `seconds`."""
    dt = float(np.median(np.diff(t)))
    w = _window(dt, seconds, x.size)
    if w < 5:
        return np.gradient(x, t)
    return savgol_filter(x, w, 3, deriv=1, delta=dt, mode="interp")


def smooth(x, t, seconds: float) -> np.ndarray:
    """Savitzky-Golay (cubic) smoothing over about `seconds`; identity when too short."""
    dt = float(np.median(np.diff(t)))
    w = _window(dt, seconds, x.size)
    return savgol_filter(x, w, 3, mode="interp") if w >= 7 and w <= x.size else np.asarray(x, float)


def filter_coeffs(dt_med: float, n: int, kind: str) -> np.ndarray:
    """FIR coefficients of the input filters above ("smooth" or "rate"), for noise propagation."""
    if kind == "smooth":
        w = _window(dt_med, INPUT_SMOOTH_S, n)
        return savgol_coeffs(w, 3) if 7 <= w <= n else np.ones(1)
    w = _window(dt_med, STRAIN_RATE_WINDOW_S, n)
    return savgol_coeffs(w, 3, deriv=1, delta=dt_med)


# The model's inputs (measured strain and pressure) are lightly smoothed (cubic over ~16 ms: a
# 40 ms pressure step keeps its shape to < 1 %) so that their sensor noise is not carried into the
# prediction; the measured channels the model is compared with are left as logged.
INPUT_SMOOTH_S = 0.016
STRAIN_RATE_WINDOW_S = 0.04    # 20 samples at 500 Hz: cubic fits a 3 Hz stroke to < 0.5 %
PRESSURE_RATE_WINDOW_S = 0.06  # wider: pressure noise is larger relative to its swings


@dataclass
class Inputs:
    """Concatenated arrays of a set of trials (one split) plus their measurements."""

    rig: Rig
    t: np.ndarray
    dt: np.ndarray
    eps: np.ndarray
    epsdot: np.ndarray
    p: np.ndarray
    pdot: np.ndarray
    pcmd: np.ndarray          # NaN where no command is logged
    n: np.ndarray             # active fibers (float)
    trial: np.ndarray         # index into `names`
    names: list
    segs: list                # slices, one per trial
    meas: dict = field(default_factory=dict)   # signal -> array, NaN where not measured
    eps_raw: np.ndarray | None = None            # strain as logged (before smoothing)

    @property
    def size(self) -> int:
        return self.t.size

    def mask(self, signal: str) -> np.ndarray:
        m = np.isfinite(self.meas[signal])
        if signal == "pressure":
            m &= np.isfinite(self.pcmd)
        return m

    def fs(self) -> float:
        return 1.0 / float(np.median(self.dt[1:])) if self.size > 1 else 1.0


def build_inputs(rig: Rig, trials: list) -> Inputs:
    """trials: dicts with name, time_s, contraction_m, force_N, pressure_Pa, active_fibers and
    optional flow_m3_s, pressure_command_Pa (arrays)."""
    parts = {k: [] for k in ("t", "dt", "eps", "eps_raw", "epsdot", "p", "pdot", "pcmd", "n", "trial",
                             "force", "flow", "pressure")}
    segs, names, start = [], [], 0
    for i, tr in enumerate(trials):
        t = np.asarray(tr["time_s"], float)
        eps_raw = np.asarray(tr["contraction_m"], float) / rig.l0_m
        p_raw = np.asarray(tr["pressure_Pa"], float)
        eps, p = smooth(eps_raw, t, INPUT_SMOOTH_S), smooth(p_raw, t, INPUT_SMOOTH_S)
        m = t.size
        dt = np.empty(m)
        dt[1:] = np.diff(t)
        dt[0] = dt[1] if m > 1 else 1.0
        parts["t"].append(t)
        parts["dt"].append(dt)
        parts["eps"].append(eps)
        parts["eps_raw"].append(eps_raw)
        parts["epsdot"].append(derivative(eps_raw, t, STRAIN_RATE_WINDOW_S))
        parts["p"].append(p)
        parts["pdot"].append(derivative(p_raw, t, PRESSURE_RATE_WINDOW_S))
        nan = np.full(m, np.nan)
        parts["pcmd"].append(np.asarray(tr.get("pressure_command_Pa", nan), float))
        parts["n"].append(np.asarray(tr["active_fibers"], float))
        parts["trial"].append(np.full(m, i))
        parts["force"].append(np.asarray(tr["force_N"], float))
        parts["flow"].append(np.asarray(tr.get("flow_m3_s", nan), float))
        parts["pressure"].append(p_raw)
        segs.append(slice(start, start + m))
        names.append(tr.get("name", f"trial{i}"))
        start += m
    cat = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in parts.items()}
    return Inputs(rig=rig, t=cat["t"], dt=cat["dt"], eps=cat["eps"], epsdot=cat["epsdot"],
                  p=cat["p"], pdot=cat["pdot"], pcmd=cat["pcmd"], n=cat["n"],
                  trial=cat["trial"].astype(int), names=names, segs=segs,
                  meas={"force": cat["force"], "flow": cat["flow"], "pressure": cat["pressure"]},
                  eps_raw=cat["eps_raw"])


CAL_DEFAULT = {"g_blocked_force": 1.0, "g_free_strain": 1.0, "g_volume": 1.0, "g_pressure": 1.0}


def nominal(inp: Inputs, cal: dict | None = None, signals=SIGNALS) -> dict:
    """Nominal predictions (with calibration gains, default 1) for the requested signals."""
    c = dict(CAL_DEFAULT)
    if cal:
        c.update(cal)
    r = inp.rig
    out = {}
    if "force" in signals:
        out["force"] = force_vec(inp.p, inp.eps, inp.n, r.r0_m, r.alpha0,
                                 r.fcoef * c["g_blocked_force"], r.ecoef * c["g_free_strain"])
    if "flow" in signals:
        q = inp.n * dvde_vec(inp.eps, r.r0_m, r.l0_m, r.alpha0) * inp.epsdot
        if r.fluid == "pneumatic":
            # free-air flow: d/dt of the mass in the fibers, over the density at P_atm
            v = inp.n * volume_vec(inp.eps, r.r0_m, r.l0_m, r.alpha0)
            q = ((inp.p + P_ATM) * q + v * inp.pdot / r.polytropic_index) / P_ATM
        out["flow"] = c["g_volume"] * q
    if "pressure" in signals:
        out["pressure"] = c["g_pressure"] * inp.pcmd
    return out
