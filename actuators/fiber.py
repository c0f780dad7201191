"""One inelastic-bladder hydraulic McKibben fiber: parameters, force and volume.

The formulas live once in `fiber_laws.py` (gathered in `kernels.py`); this module declares
the parameters, validates them against the physics (a fit may not beat the ideal model, nor give
negative force or free strain inside its declared pressure range) and offers the
numpy-vectorised views used by the dynamometer, the tests and the plots.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import kernels as K
from .errors import InputError
from .params import PolyFit, check, param
from .units import in_to_m, lbf_to_N, psi_to_Pa

_vec = np.vectorize  # scalar kernels -> arrays; hot paths use the kernels directly


@dataclass(frozen=True)
class FiberParams:
    """Geometry, measured fits and rating of one fiber (SI; P in Pa gauge)."""

    r0_m: float = param(0.0115, "m", 0.0, 0.2, "resting inner radius", lo_open=True)
    l0_m: float = param(0.39, "m", 0.0, 5.0, "resting active length", lo_open=True)
    alpha0_deg: float = param(25.0, "deg", 0.0, math.degrees(K.MAGIC_ANGLE_RAD),
                              "resting braid angle; at >= 54.74 deg the muscle cannot contract",
                              lo_open=True, hi_open=True)
    # Blocked force Fmax(P) [N] and free strain eps_max(P) [-] fits, P in Pa.
    # Defaults: the paper's single equivalent muscle, 450 lbf blocked and 4.3 in free
    # stroke at 100 psi (see actuators/presets.py for how the numbers are chosen).
    blocked_force_fit: PolyFit = field(default=PolyFit((0.0, lbf_to_N(450.0) / psi_to_Pa(100.0)), "N"))
    free_strain_fit: PolyFit = field(default=PolyFit(
        (in_to_m(4.3) / 0.39 - 2.9e-8 * psi_to_Pa(100.0), 2.9e-8), "1"))
    fit_min_Pa: float = param(psi_to_Pa(5.0), "Pa", 0.0, None, "lowest pressure the fits are declared for")
    rating_Pa: float = param(psi_to_Pa(400.0), "Pa", 0.0, None,
                             "working pressure rating (paper: 550 psi unloaded, 400 psi at 800 lbf)",
                             lo_open=True)
    # Braid friction (kernels.hysteretic_tension): the Coulomb sign is smoothed as
    # tanh(v / v_slip). 20 mm/s is below a tenth of the joints' working tendon speeds
    # (0.04 m arm x 2-6 rad/s), and keeps the friction's slope, a damping of
    # F_fr / v_slip, stable in MuJoCo's explicit 1 ms step; 0 is the Coulomb limit.
    friction_slip_m_s: float = param(0.02, "m/s", 0.0, 1.0, "speed over which braid friction builds up")

    @property
    def alpha0_rad(self) -> float:
        return math.radians(self.alpha0_deg)

    def scaled(self, area_factor: float) -> "FiberParams":
        """Same fiber with area (and hence blocked force) times `area_factor`.

        Used to split one equivalent muscle into N fibers of the same total area:
        force scales with r0^2 at equal strain and pressure, free strain does not.
        """
        f = FiberParams(
            r0_m=self.r0_m * math.sqrt(area_factor), l0_m=self.l0_m, alpha0_deg=self.alpha0_deg,
            blocked_force_fit=PolyFit(tuple(c * area_factor for c in self.blocked_force_fit.coef), "N"),
            free_strain_fit=self.free_strain_fit, fit_min_Pa=self.fit_min_Pa, rating_Pa=self.rating_Pa,
            friction_slip_m_s=self.friction_slip_m_s)
        return f


def validate_fiber(p: FiberParams, source: str | None = None) -> FiberParams:
    """Range checks, then physics checks of the fits over [fit_min_Pa, rating_Pa]."""
    check(p, source)
    if p.fit_min_Pa >= p.rating_Pa:
        raise InputError("fit_min_Pa", p.fit_min_Pa, f"< rating_Pa = {p.rating_Pa:g} Pa", source)
    ps = np.linspace(p.fit_min_Pa, p.rating_Pa, 64)
    a, b = K.fiber_ab(p.alpha0_rad)
    fmax = p.blocked_force_fit(ps)
    emax = p.free_strain_fit(ps)
    ideal_block = math.pi * p.r0_m ** 2 * ps * (a - b)
    e_ideal = K.ideal_free_strain(p.alpha0_rad)
    rng = f"[{p.fit_min_Pa:g}, {p.rating_Pa:g}] Pa"
    if np.any(fmax <= 0):
        i = int(np.argmax(fmax <= 0))
        raise InputError("blocked_force_fit", f"{fmax[i]:.4g} N at {ps[i]:.4g} Pa",
                         f"> 0 N over the declared pressure range {rng}", source)
    if np.any(emax <= 0):
        i = int(np.argmax(emax <= 0))
        raise InputError("free_strain_fit", f"{emax[i]:.4g} at {ps[i]:.4g} Pa",
                         f"> 0 over the declared pressure range {rng}", source)
    # A tuned fit stronger than virtual work would let efficiency exceed 1.
    if np.any(fmax > ideal_block * (1 + 1e-9)):
        i = int(np.argmax(fmax > ideal_block * (1 + 1e-9)))
        raise InputError("blocked_force_fit", f"{fmax[i]:.4g} N at {ps[i]:.4g} Pa",
                         f"<= ideal blocked force pi r0^2 P (a-b) = {ideal_block[i]:.4g} N", source,
                         "a measured fiber cannot beat virtual work")
    if np.any(emax > e_ideal * (1 + 1e-9)):
        i = int(np.argmax(emax > e_ideal * (1 + 1e-9)))
        raise InputError("free_strain_fit", f"{emax[i]:.4g} at {ps[i]:.4g} Pa",
                         f"<= ideal free strain {e_ideal:.4g} for alpha0 = {p.alpha0_deg:g} deg", source)
    return p


def check_inputs(pressure_Pa, strain, rating_Pa: float, source: str | None = None):
    """NaN and rating checks on operating inputs (not per step inside compiled code)."""
    pr = np.asarray(pressure_Pa, dtype=float)
    st = np.asarray(strain, dtype=float)
    if np.isnan(pr).any():
        raise InputError("pressure_Pa", "NaN", "finite pressures", source)
    if np.isnan(st).any():
        raise InputError("strain", "NaN", "finite strains", source)
    if pr.size and float(pr.max()) > rating_Pa:
        raise InputError("pressure_Pa", float(pr.max()), f"<= rating_Pa = {rating_Pa:g} Pa", source,
                         "above the fiber's pressure rating")


class Fiber:
    """A validated fiber with numpy-vectorised force and volume."""

    def __init__(self, params: FiberParams, source: str | None = None):
        self.p = validate_fiber(params, source)
        self.alpha0 = params.alpha0_rad
        self.fcoef = params.blocked_force_fit.as_array()
        self.ecoef = params.free_strain_fit.as_array()
        self.a, self.b = K.fiber_ab(self.alpha0)
        self.eps_ideal = K.ideal_free_strain(self.alpha0)

    def ideal_force(self, p_Pa, eps):
        check_inputs(p_Pa, eps, self.p.rating_Pa)
        return _vec(K.ideal_force)(p_Pa, eps, self.p.r0_m, self.alpha0)

    def tension(self, p_Pa, eps, v_short_m_s):
        """Hysteretic tension (kernels.hysteretic_tension) and its friction power, (N, W)."""
        check_inputs(p_Pa, eps, self.p.rating_Pa)
        f = np.vectorize(lambda pp, ee, vv: K.hysteretic_tension(
            pp, ee, vv, self.p.r0_m, self.alpha0, self.a, self.b, self.eps_ideal, self.fcoef, self.ecoef,
            self.p.friction_slip_m_s))
        return f(p_Pa, eps, v_short_m_s)

    def force(self, p_Pa, eps):
        """Tuned force (Eqs. 6-7): the shortening branch, N."""
        check_inputs(p_Pa, eps, self.p.rating_Pa)
        f = np.vectorize(lambda pp, ee: K.tuned_force(pp, ee, self.p.r0_m, self.alpha0, self.fcoef, self.ecoef))
        return f(p_Pa, eps)

    def volume(self, eps):
        return _vec(K.volume)(eps, self.p.r0_m, self.p.l0_m, self.alpha0)

    def dvolume_deps(self, eps):
        return _vec(K.dvolume_deps)(eps, self.p.r0_m, self.p.l0_m, self.alpha0)

    def flow(self, eps, eps_dot):
        """q = dV/dt = dV/deps * deps/dt (m^3/s), positive into the fiber when contracting."""
        return self.dvolume_deps(eps) * np.asarray(eps_dot)

    def blocked_force(self, p_Pa):
        return self.p.blocked_force_fit(p_Pa)

    def free_strain(self, p_Pa):
        return self.p.free_strain_fit(p_Pa)

    def pressure_for_force(self, force_N, eps, p_max_Pa):
        f = np.vectorize(lambda ff, ee: K.pressure_for_force(ff, ee, self.p.r0_m, self.alpha0,
                                                             self.fcoef, self.ecoef, p_max_Pa))
        return f(force_N, eps)
