"""The fiber fit's model (actuators/fiber_fit.py fits it; docs/fiber_fit.md): the specimen sheet
(`Spec`), the parameter vector and what it predicts (`Model`: the polynomial coefficients of
Fmax(P) and eps_max(P) in scaled pressure, then the free geometric and friction parameters,
GEOM), its starting point and its bounds, and the fiber's force and flow over samples (the
kernels' formulas in a loop: `force_series`, `tension_series`, `flow_series`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import kernels as K
from .fiber_test_data import force_samples, steady_samples
from .kernels import jit_alloc

ALPHA0_BOUNDS_DEG = (5.0, 54.0)
V_SLIP_BOUNDS = (1e-4, 1.0)   # m/s; FiberParams allows 0 (Coulomb), which has no derivative to fit
# geometric and friction parameters: fitted where the data see them, else stated or flagged
GEOM = ("alpha0_deg", "r0_m", "friction_slip_m_s")


@jit_alloc
def force_series(P, eps, n, alpha0, fcoef, ecoef):
    """n * kernels.tuned_force over samples (a loop, not a second formula)."""
    a, b = K.fiber_ab(alpha0)
    e_id = K.ideal_free_strain(alpha0)
    out = np.empty(P.shape[0])
    for i in range(P.shape[0]):
        out[i] = n[i] * K.tuned_force_ab(P[i], eps[i], a, b, e_id, fcoef, ecoef)
    return out


@jit_alloc
def tension_series(P, eps, v_short, n, held, r0, alpha0, fcoef, ecoef, v_slip):
    """n * the fiber's tension over samples: kernels.hysteretic_tension at the measured speed
    (both branches of the loop), or the tuned (contraction) branch where the fiber is held."""
    a, b = K.fiber_ab(alpha0)
    e_id = K.ideal_free_strain(alpha0)
    out = np.empty(P.shape[0])
    for i in range(P.shape[0]):
        if held[i]:
            out[i] = n[i] * K.tuned_force_ab(P[i], eps[i], a, b, e_id, fcoef, ecoef)
        else:
            out[i] = n[i] * K.hysteretic_tension(P[i], eps[i], v_short[i], r0, alpha0, a, b, e_id, fcoef, ecoef,
                                                 v_slip)[0]
    return out


@jit_alloc
def flow_series(eps, eps_dot, n, r0, l0, alpha0):
    out = np.empty(eps.shape[0])
    for i in range(eps.shape[0]):
        out[i] = n[i] * K.dvolume_deps(eps[i], r0, l0, alpha0) * eps_dot[i]
    return out


@dataclass
class Spec:
    """What the specimen sheet states: l0 always; r0 and alpha0 if known."""

    l0_m: float
    r0_m: float | None = None
    alpha0_deg: float | None = None
    fit_min_Pa: float | None = None
    rating_Pa: float | None = None
    friction_slip_m_s: float | None = None
    degree: int = 1
    source: str | None = None


class Model:
    """Parameter vector <-> fits; residuals of the shortening branch."""

    def __init__(self, tests, spec: Spec, free_geom: dict, geom_value: dict):
        self.spec = spec
        self.deg = spec.degree
        sel = [force_samples(tt) for tt in tests]
        cat = lambda f: np.concatenate([f(tt)[s] for tt, s in zip(tests, sel)])
        self.P = cat(lambda tt: tt.pressure_Pa)
        self.eps = cat(lambda tt: tt.eps)
        self.n = cat(lambda tt: tt.active_fibers.astype(float))
        self.F = cat(lambda tt: tt.force_N)
        self.v = cat(lambda tt: tt.v_short)
        self.held = cat(lambda tt: np.full(tt.time_s.size, tt.kind == "isometric"))
        self.branch = cat(lambda tt: np.where(tt.kind == "isometric", 0.0, tt.direction))
        self.p_ref = float(max(np.max(tt.pressure_Pa) for tt in tests))
        fl = [tt for tt in tests if tt.flow_m3_s is not None and tt.kind != "isometric"]
        if fl:
            idx = [steady_samples(tt) for tt in fl]
            self.q_eps = np.concatenate([tt.eps[i] for tt, i in zip(fl, idx)])
            self.q_rate = np.concatenate([tt.eps_dot[i] for tt, i in zip(fl, idx)])
            self.q_n = np.concatenate([tt.active_fibers[i].astype(float) for tt, i in zip(fl, idx)])
            self.q = np.concatenate([tt.flow_m3_s[i] for tt, i in zip(fl, idx)])
        else:
            self.q = None
        self.names = ([f"blocked_force_fit.c{k}" for k in range(self.deg + 1)]
                      + [f"free_strain_fit.c{k}" for k in range(self.deg + 1)])
        self.free_geom = [g for g in GEOM if free_geom.get(g)]
        self.names += self.free_geom
        self.geom = dict(geom_value)
        # flow informs the fit only where r0 is free or stated (the volume scales with r0^2)
        self.use_flow = self.q is not None and ("r0_m" in self.free_geom or self.geom.get("r0_m") is not None)
        self.sig_f = max(float(np.max(np.abs(self.F))), 1e-9) * 0.01
        self.sig_q = None if self.q is None else max(float(np.max(np.abs(self.q))), 1e-300) * 0.01

    # coefficients are fitted in scaled pressure Ps = P/p_ref: c_k(Pa) = c_k(scaled) / p_ref^k
    def unpack(self, th):
        d = self.deg + 1
        scale = self.p_ref ** -np.arange(d)
        fc, ec = th[:d] * scale, th[d:2 * d] * scale
        g = dict(self.geom)
        for i, name in enumerate(self.free_geom):
            g[name] = th[2 * d + i]
        return fc, ec, g

    def predict_force(self, th):
        fc, ec, g = self.unpack(th)
        r0 = g["r0_m"] if g.get("r0_m") is not None else 0.01   # enters only moving samples, where it is free
        return tension_series(self.P, self.eps, self.v, self.n, self.held, r0, math.radians(g["alpha0_deg"]),
                              fc, ec, g["friction_slip_m_s"])

    def predict_flow(self, th):
        _, _, g = self.unpack(th)
        return flow_series(self.q_eps, self.q_rate, self.q_n, g["r0_m"], self.spec.l0_m,
                           math.radians(g["alpha0_deg"]))

    def residuals(self, th):
        r = (self.predict_force(th) - self.F) / self.sig_f
        if self.use_flow:
            r = np.concatenate([r, (self.predict_flow(th) - self.q) / self.sig_q])
        return r

    def n_force(self):
        return self.F.size

    def nrmse_groups(self, th):
        out = {"force_rms_N": float(np.sqrt(np.mean((self.predict_force(th) - self.F) ** 2)))}
        out["force_nrmse"] = out["force_rms_N"] / max(float(np.std(self.F)), 1e-300)
        if self.use_flow:
            rq = self.predict_flow(th) - self.q
            out["flow_rms_m3_s"] = float(np.sqrt(np.mean(rq ** 2)))
            out["flow_nrmse"] = out["flow_rms_m3_s"] / max(float(np.std(self.q)), 1e-300)
        return out


def initial(model: Model) -> np.ndarray:
    d = model.deg + 1
    alpha = model.geom.get("alpha0_deg", 25.0)
    e_id = K.ideal_free_strain(math.radians(alpha))
    # blocked force ~ the largest force per fiber against pressure through the origin
    per = model.F / np.maximum(model.n, 1.0)
    slope = float(np.max(per / np.maximum(model.P, 1e-9 * model.p_ref)))
    th = np.zeros(2 * d + len(model.free_geom))
    th[1 if d > 1 else 0] = slope * model.p_ref * (1.0 if d > 1 else 0.5)
    th[d] = 0.7 * e_id
    for i, name in enumerate(model.free_geom):
        th[2 * d + i] = model.geom[name]
    return th


def bounds(model: Model):
    d = model.deg + 1
    lo = np.full(2 * d + len(model.free_geom), -np.inf)
    hi = np.full_like(lo, np.inf)
    for i, name in enumerate(model.free_geom):
        if name == "alpha0_deg":
            lo[2 * d + i], hi[2 * d + i] = ALPHA0_BOUNDS_DEG
        elif name == "friction_slip_m_s":
            lo[2 * d + i], hi[2 * d + i] = V_SLIP_BOUNDS
        else:
            lo[2 * d + i], hi[2 * d + i] = 1e-5, 0.2
    return lo, hi
