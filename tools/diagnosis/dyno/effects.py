"""The candidate-effect library: plug-ins with an id, bounded parameters and `apply`.

`apply(inputs, nominal_prediction, params)` returns a new prediction dict with the
effect added to the one signal it acts on. The same effects generate synthetic
data (`synthetic_trials.py`, form="library"); the blind benchmark's generator uses model
forms of its own (`real_rig_forms.py`). Every force effect is per active fiber (a vented
fiber carries no pressure, so no braid load, no pressurised fluid and no bladder
stretch) and uses the core's kernels through `nominal_model.py`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mckibben_biped.tools.diagnosis.plugins import Param, Registry

from . import nominal_model as M


@dataclass(frozen=True)
class Effect:
    id: str
    signal: str             # the one signal it changes: force, flow or pressure
    params: tuple
    signature: str          # what it looks like in the residual (for the report)
    physics: str

    def defaults(self) -> dict:
        return {p.name: p.start for p in self.params}

    def apply(self, inputs: M.Inputs, nominal_prediction: dict, params: dict) -> dict:
        out = dict(nominal_prediction)
        out[self.signal] = _APPLY[self.id](inputs, nominal_prediction[self.signal], params)
        return out


def _friction(inp, f, prm):
    # Coulomb-like braid friction: mu * P * pi r0^2 per fiber, smoothed by tanh in strain rate.
    w = prm["strain_rate_scale_per_s"]
    return f - inp.n * prm["mu"] * np.maximum(inp.p, 0.0) * inp.rig.area_m2 * np.tanh(inp.epsdot / w)


def _damping(inp, f, prm):
    v = inp.epsdot * inp.rig.l0_m
    return f - inp.n * prm["c_N_s_per_m"] * v


def _elasticity(inp, f, prm):
    e = inp.eps
    return f - inp.n * (prm["k1_N"] * e + prm["k2_N"] * e * e)


def _compressibility(inp, q, prm):
    r = inp.rig
    vol = inp.n * M.volume_vec(inp.eps, r.r0_m, r.l0_m, r.alpha0) + prm["line_volume_m3"]
    return q + vol / prm["bulk_modulus_Pa"] * inp.pdot


def _delay(inp, f, prm):
    tau = prm["delay_s"]
    out = np.empty_like(f)
    for s in inp.segs:
        t = inp.t[s]
        out[s] = np.interp(t - tau, t, f[s])
    return out


def _valve(inp, p, prm):
    out = np.array(p, dtype=float)
    d = prm["dead_time_s"]
    for s in inp.segs:
        seg = p[s]
        if np.all(np.isfinite(seg)):
            t = inp.t[s]
            u = np.interp(t - d, t, seg) if d > 0 else seg
            out[s] = M.lag1(u, inp.dt[s], prm["tau_s"])
    return out


_APPLY = {"braid_friction": _friction, "viscous_damping": _damping, "bladder_elasticity": _elasticity,
          "fluid_compressibility": _compressibility, "sensor_delay": _delay, "valve_dynamics": _valve}

REGISTRY = Registry()
register = REGISTRY.register


register(Effect(
    "braid_friction", "force",
    (Param(name="mu", unit="1", lo=0.0, hi=0.5, start=0.02, doc="friction force per unit pressure x pi r0^2"),
     Param(name="strain_rate_scale_per_s", unit="1/s", lo=1e-3, hi=0.3, start=0.02,
           doc="tanh transition strain rate (Coulomb-like: "
           "saturated well inside the stroke rates, so at most 0.3 /s)", log=True, grid=(0.005, 0.02, 0.08))),
    "a hysteresis loop (force lower when shortening than when lengthening) whose width grows "
    "in proportion to pressure, with a step at each stroke reversal",
    "Coulomb-like friction in the braid: F -= n mu P pi r0^2 tanh(deps/dt / w)"))
register(Effect(
    "viscous_damping", "force",
    (Param(name="c_N_s_per_m", unit="N s/m", lo=0.0, hi=1e5, start=50.0, doc="damping per active fiber"),),
    "a residual proportional to stroke velocity, against the motion, the same at every pressure; "
    "loops whose width grows with speed, not pressure",
    "linear viscous damping: F -= n c l0 deps/dt"))
register(Effect(
    "bladder_elasticity", "force",
    (Param(name="k1_N", unit="N", lo=0.0, hi=1e5, start=10.0, doc="linear elastic term per active fiber"),
     Param(name="k2_N", unit="N", lo=-1e5, hi=1e5, start=0.0, doc="quadratic elastic term per active fiber")),
    "a force deficit that grows with strain and is the same at every pressure (so it is a "
    "larger fraction of force at low pressure); no loop, no velocity dependence",
    "elastic bladder storing energy: F -= n (k1 eps + k2 eps^2), pressure-independent"))
register(Effect(
    "fluid_compressibility", "flow",
    (Param(name="bulk_modulus_Pa", unit="Pa", lo=1e5, hi=1e11, start=1e8,
           doc="effective bulk modulus (fluid + hose)", log=True, grid=(1e7, 1e8, 1e9)),
     Param(name="line_volume_m3", unit="m^3", lo=0.0, hi=0.05, start=1e-5,
           doc="line volume between flow meter and fibers")),
    "flow leads dV/dt: a flow residual coherent with dP/dt, largest at pressure steps",
    "q += (n V(eps) + V_line) / beta * dP/dt"))
register(Effect(
    "sensor_delay", "force",
    (Param(name="delay_s", unit="s", lo=0.0, hi=0.1, start=0.005,
           doc="delay of the force channel", grid=(0.001, 0.004, 0.012, 0.03)),),
    "a force residual proportional to -dF/dt (coherent with the rate of change of the nominal "
    "force, its sign set by whether force rises or falls, not by the stroke direction)",
    "F_measured(t) = F(t - tau), linear interpolation"))
register(Effect(
    "valve_dynamics", "pressure",
    (Param(name="tau_s", unit="s", lo=1e-4, hi=1.0, start=0.01,
           doc="first-order time constant of pressure after command", log=True, grid=(0.002, 0.006, 0.02, 0.06)),
     Param(name="dead_time_s", unit="s", lo=0.0, hi=0.2, start=0.0, doc="transport delay before the lag")),
    "measured pressure lags its command: the pressure residual follows -(tau + dead time) dP_cmd/dt "
    "and peaks at command steps",
    "tau dP/dt = P_cmd(t - dead time) - P (first order plus dead time)"))

CALIBRATION = {
    "force": (Param(name="g_blocked_force", unit="1", lo=0.6, hi=1.4, start=1.0, doc="gain on the blocked-force fit"),
              Param(name="g_free_strain", unit="1", lo=0.6, hi=1.4, start=1.0, doc="gain on the free-strain fit")),
    "flow": (Param(name="g_volume", unit="1", lo=0.6, hi=1.4, start=1.0,
                   doc="gain on the kinematic flow (volume geometry)"),),
    "pressure": (Param(name="g_pressure", unit="1", lo=0.8, hi=1.25, start=1.0, doc="pressure sensor gain"),),
}
CALIBRATION_ONLY = "calibration_only"
