"""Model forms of the blind benchmark's "real" rig, deliberately different from the library's.

The diagnoser never sees these. Each form is a plausible physical law that the
library's simpler form can only approximate:

- braid friction: Dahl model (friction builds up over a strain scale after each reversal)
  instead of tanh in strain rate;
- damping: a power law |v|^n sign(v) with n = 0.7 (shear-thinning) or 1.6 (turbulent-like)
  instead of linear;
- bladder elasticity: a neo-Hookean wall (hoop stretch of the pantograph radius) instead of a
  polynomial in strain;
- fluid compressibility: a pressure-dependent bulk modulus instead of a constant;
- sensor delay: a fractional-sample delay by cubic-spline interpolation plus a first-order
  anti-alias filter instead of a pure linear-interpolated delay;
- valve dynamics: second order or rate-limited instead of first order.

`magnitude` is the same dimensionless knob as the library presets in `synthetic_trials.py`, so that
"small" and "large" mean comparable effect sizes in both forms.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import lsim

from mckibben_biped.actuators import kernels as K

from . import nominal_model as M


@K.jit_alloc
def dahl_state(eps, strain_scale):
    """Dahl friction state z in [-1, 1]: dz/deps = (1 - z sgn(deps)) / strain_scale."""
    z = np.empty(eps.shape[0])
    z[0] = 0.0
    for k in range(1, eps.shape[0]):
        d = eps[k] - eps[k - 1]
        s = 1.0 if d > 0 else (-1.0 if d < 0 else 0.0)
        if s == 0.0:
            z[k] = z[k - 1]
        else:
            z[k] = s - (s - z[k - 1]) * math.exp(-abs(d) / strain_scale)
    return z


def friction(inp: M.Inputs, f, magnitude, rng):
    e_c = rng.uniform(0.001, 0.004)
    out = np.array(f, float)
    for s in inp.segs:
        z = dahl_state(inp.eps[s], e_c)
        out[s] -= inp.n[s] * magnitude * np.maximum(inp.p[s], 0.0) * inp.rig.area_m2 * z
    return out, {"form": "Dahl", "mu": magnitude, "strain_scale": e_c}


def damping(inp: M.Inputs, f, magnitude, rng, fmax_supply):
    expo = 0.7 if rng.random() < 0.5 else 1.6
    # force per active fiber = magnitude * Fmax(P_supply) at a strain rate of 1/s
    r = inp.epsdot
    return (f - inp.n * magnitude * fmax_supply * np.sign(r) * np.abs(r) ** expo,
            {"form": f"power law |deps/dt|^{expo}", "force_at_1_per_s_N": magnitude * fmax_supply,
             "exponent": expo})


def hoop_force_shape(eps, alpha0):
    """Neo-Hookean wall, hoop stretch lam = sin(alpha)/sin(alpha0) with cos(alpha) = (1-eps) cos(alpha0),
    axial stretch 1, incompressible: F per fiber ∝ dW/deps = 2 (lam - lam^-3) dlam/deps."""
    c, s0 = math.cos(alpha0), math.sin(alpha0)
    x = 1.0 - np.asarray(eps)
    sa = np.sqrt(np.maximum(1.0 - (x * c) ** 2, 1e-12))
    lam = sa / s0
    dlam = x * c * c / (s0 * sa)
    return 2.0 * (lam - lam ** -3) * dlam


def elasticity(inp: M.Inputs, f, magnitude, rng, fmax_supply):
    # scaled so that the wall force at eps = 0.1 is magnitude * Fmax(P_supply)
    ref = float(hoop_force_shape(np.array([0.1]), inp.rig.alpha0)[0])
    g = magnitude * fmax_supply / ref
    return (f - inp.n * g * hoop_force_shape(inp.eps, inp.rig.alpha0),
            {"form": "neo-Hookean hoop wall", "wall_stiffness_N": g})


def compressibility(inp: M.Inputs, q, magnitude, rng, p_clean, t):
    """magnitude = P_supply / beta at mid pressure; beta rises with pressure."""
    r = inp.rig
    ps = r.supply_Pa
    beta_ref = ps / magnitude
    v0 = math.pi * r.r0_m ** 2 * r.l0_m
    v_line = rng.uniform(0.2, 1.0) * r.n_fibers * v0
    out = np.array(q, float)
    for s in inp.segs:
        p = p_clean[s]
        pdot = np.gradient(p, t[s])
        beta = beta_ref * (1.0 + 0.8 * (p / ps - 0.5))
        vol = inp.n[s] * M.volume_vec(inp.eps[s], r.r0_m, r.l0_m, r.alpha0) + v_line
        out[s] += vol / beta * pdot
    return out, {"form": "bulk modulus beta(P) = beta_ref (1 + 0.8 (P/Ps - 0.5))", "beta_ref_Pa": beta_ref,
                 "line_volume_m3": v_line}


def delay(inp: M.Inputs, f, magnitude, rng):
    d, tf = 0.7 * magnitude, 0.3 * magnitude
    out = np.array(f, float)
    for s in inp.segs:
        t = inp.t[s]
        y = CubicSpline(t, f[s])(np.maximum(t - d, t[0]))
        out[s] = M.lag1(y, inp.dt[s], tf) if tf > 0 else y
    return out, {"form": "cubic-spline fractional delay + first-order filter", "delay_s": d, "filter_tau_s": tf}


def valve(pcmd, t, magnitude, rng, supply_Pa):
    """Second-order (zeta in [0.6, 0.9], 2 zeta / wn = magnitude) or a rate-limited lag."""
    if rng.random() < 0.5:
        zeta = rng.uniform(0.6, 0.9)
        wn = 2.0 * zeta / magnitude
        y = _second_order(pcmd, t, zeta, wn)
        return y, {"form": "second order", "zeta": zeta, "wn_rad_s": wn}
    tau = 0.6 * magnitude
    rate = 3.5 * supply_Pa
    return _rate_limited(pcmd, t, tau, rate), {"form": "rate-limited first order", "tau_s": tau,
                                                "rate_limit_Pa_s": rate}


def _second_order(u, t, zeta, wn):
    A = np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]])
    B = np.array([[0.0], [wn * wn]])
    C = np.array([[1.0, 0.0]])
    D = np.array([[0.0]])
    _, y, _ = lsim((A, B, C, D), u, t - t[0], X0=[u[0], 0.0], interp=True)
    return np.asarray(y, float)


@K.jit_alloc
def _rate_limited(u, t, tau, rate):
    y = np.empty(u.shape[0])
    y[0] = u[0]
    sub = 10
    for k in range(1, u.shape[0]):
        h = (t[k] - t[k - 1]) / sub
        x = y[k - 1]
        for j in range(sub):
            uu = u[k - 1] + (u[k] - u[k - 1]) * (j + 0.5) / sub
            d = (uu - x) / tau
            if d > rate:
                d = rate
            elif d < -rate:
                d = -rate
            x += h * d
        y[k] = x
    return y


def fmax_at(rig: M.Rig, p_Pa: float) -> float:
    return float(K.poly(rig.fcoef, p_Pa))
