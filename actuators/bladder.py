"""Bladder models: the inelastic LDPE film bladder and the elastic latex tube.

Both sit inside the braid of `fiber.py` and follow its pantograph geometry (the
braid of fixed length and turns of `kernels.volume`): at strain eps the braid has
length l0 (1 - eps) and radius `braid_radius(eps)`, with pi r^2 l = kernels.volume.

The bladder changes three things, and nothing else:

- the fluid cavity, which is the braid's volume less the bladder wall's own
  (incompressible) material volume. Because that wall volume is constant,
  dV_cavity/deps = dV_braid/deps: by virtual work the ideal force law
  (`kernels.ideal_force`) is unchanged, whatever the wall thickness;
- a restoring force, independent of pressure and set by strain, equal to the
  strain-energy rate dU/dx of the wall. The stored energy U is not recovered by the
  cycle: when the muscle is vented the tube shrinks off the braid and pushes its
  fluid out through the vent, where the energy is throttled;
- a threshold pressure below which the muscle does not act.

LDPE (`LdpeBladder`): a 2 mil (50.8 um) low-density polyethylene film tube cut to
the braid's largest circumference. Film of that size stretches by nothing in use: it
unfolds, and stores no elastic energy. Its one threshold is the pressure that flattens
its folds, an order-of-magnitude plate-bending estimate p ~ D / rho^3 with
D = E t^3 / 12 (a fold of radius rho needs a moment D / rho per unit length, which
a pressure p supplies over a strip ~rho wide at lever arm ~rho). It acts as a pressure
offset: the fiber works as an ideal one at P - p_fold.

Latex (`LatexBladder`): a natural-rubber tube, incompressible neo-Hookean,
W = mu/2 (l_t^2 + l_z^2 + 1/(l_t l_z)^2 - 3) with mu = E/3, integrated exactly over
its thick wall (Gauss-Legendre in the reference radius). Its outer surface follows
the braid (no slip: the pressure presses it on), its length follows the muscle's, and
it is stress-free at its natural size: outer radius r0 - clearance, length l0.
Before it touches the braid it must be inflated across the clearance; the pressure
at contact is the threshold (membrane estimate ~ (4/3) E t/r * hoop strain). As the
muscle contracts the braid widens (hoop stretch r/r0 up to 1.93 at free strain for
alpha0 = 25 deg) while it shortens: the tube's strain energy grows and resists.

Defaults (literature values, not fitted to the paper):
- latex: E = 1.5 MPa (natural latex rubber, small-strain Young's modulus 1-2 MPa),
  wall 1/16 in = 1.5875 mm, the usual McKibben tubing; the standard size that fits a
  braid of 23.0 mm resting inner diameter is 3/4 in ID x 7/8 in OD, so the radial
  clearance is 11.5 - 11.1125 = 0.3875 mm.
- LDPE: E = 0.2 GPa (LDPE film, 0.1-0.3 GPa), t = 2 mil = 50.8 um, folds of ~1 mm
  radius.
- Friction (both): 0, i.e. off. It is a fraction mu_f of the ideal force lost to
  braid/bladder sliding friction while the muscle contracts (Coulomb friction rising
  with the contact pressure, so with P); a what-if.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import kernels as K
from .errors import InputError
from .fiber import FiberParams
from .params import check, param
from .units import in_to_m

# Gauss-Legendre nodes on [-1, 1] for the integral through the latex wall. The integrand
# is smooth (polynomial-like in R), so 16 nodes are exact to ~1e-12 relative
# (tests compare with 200 nodes).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)


def _bisect(below, lo: float, hi: float) -> tuple[float, float]:
    """The bracket (lo, hi) around the point where `below(x)` turns from True to False, after
    80 halvings (2^-80 of the interval: exact to rounding). The bladder's curves are clipped
    (zero force below a threshold), so there is no sign change for a root finder to use."""
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if below(mid):
            lo = mid
        else:
            hi = mid
    return lo, hi


@K.jit
def braid_radius(eps, r0, alpha0):
    """Pantograph braid radius r = r0 sin(alpha)/sin(alpha0), cos(alpha) = (1-eps) cos(alpha0)."""
    c = (1.0 - eps) * math.cos(alpha0)
    return r0 * math.sqrt(1.0 - c * c) / math.sin(alpha0)


@K.jit
def braid_radius_deps(eps, r0, alpha0):
    """d r / d eps of `braid_radius`."""
    c0 = math.cos(alpha0)
    x = 1.0 - eps
    return r0 * x * c0 * c0 / (math.sin(alpha0) * math.sqrt(1.0 - x * x * c0 * c0))


@K.jit
def neo_hookean_tube(r_out, lam_z, r_t, t, mu, l0, gx, gw):
    """Strain energy of an incompressible neo-Hookean thick tube and its two partials.

    Reference (stress-free) tube: outer radius r_t, wall t, length l0. Deformed: outer
    radius r_out, length lam_z l0. Incompressibility maps reference radius R to
    rho^2 = r_out^2 - (r_t^2 - R^2)/lam_z; hoop stretch rho/R, axial lam_z, radial
    1/(hoop * lam_z). U = l0 * int 2 pi R W dR. Returns (U, dU/dr_out, dU/dlam_z) in J,
    J/m and J.
    """
    r_in = r_t - t
    half = 0.5 * t
    mid = r_in + half
    u = 0.0
    du_dr = 0.0
    du_dl = 0.0
    lz2 = lam_z * lam_z
    for k in range(gx.shape[0]):
        R = mid + half * gx[k]
        w = gw[k] * half * 2.0 * math.pi * R * l0
        rho2 = r_out * r_out - (r_t * r_t - R * R) / lam_z
        rho = math.sqrt(rho2)
        lt = rho / R
        lt2 = lt * lt
        inv = 1.0 / (lt2 * lz2)
        u += w * 0.5 * mu * (lt2 + lz2 + inv - 3.0)
        dW_dlt = mu * (lt - inv / lt)
        dW_dlz = mu * (lam_z - inv / lam_z)
        du_dr += w * dW_dlt * r_out / (rho * R)
        du_dl += w * (dW_dlz + dW_dlt * (r_t * r_t - R * R) / (2.0 * lz2 * rho * R))
    return u, du_dr, du_dl


@K.jit
def fold_pressure(modulus, t, rho):
    """Pressure that flattens a fold of radius rho in a film: D / rho^3, D = E t^3 / 12."""
    return modulus * t * t * t / (12.0 * rho * rho * rho)


def _friction_param():
    return param(0.0, "1", 0.0, 1.0, "fraction of the ideal force lost to braid/bladder friction "
                 "while contracting (0 = off)", hi_open=True)


@dataclass(frozen=True)
class LdpeBladder:
    """Inelastic LDPE film bladder (folds; stores no elastic energy)."""

    thickness_m: float = param(50.8e-6, "m", 0.0, 1e-3, "film thickness (2 mil)", lo_open=True)
    modulus_Pa: float = param(0.2e9, "Pa", 0.0, 5e9,
                              "film Young's modulus, for the fold-flattening threshold only (0: no threshold)")
    fold_radius_m: float = param(1e-3, "m", 0.0, 0.1, "radius of the film's folds", lo_open=True)
    friction: float = _friction_param()
    name = "ldpe"

    def __post_init__(self):
        check(self)

    @classmethod
    def ideal(cls) -> "LdpeBladder":
        """No fold threshold, no friction: with an incompressible fluid, efficiency 1."""
        return cls(modulus_Pa=0.0, friction=0.0)

    def on(self, fiber: FiberParams, source: str | None = None) -> "BladderModel":
        check(self, source)
        check(fiber, source)
        r_max = braid_radius(K.ideal_free_strain(fiber.alpha0_rad), fiber.r0_m, fiber.alpha0_rad)
        if self.thickness_m >= fiber.r0_m:
            raise InputError("thickness_m", self.thickness_m, f"< r0_m = {fiber.r0_m:g} m", source)
        wall = 2.0 * math.pi * r_max * self.thickness_m * fiber.l0_m
        p_fold = fold_pressure(self.modulus_Pa, self.thickness_m, self.fold_radius_m)
        return BladderModel(self, fiber, wall_volume_m3=wall, pressure_offset_Pa=p_fold)


@dataclass(frozen=True)
class LatexBladder:
    """Elastic natural-latex tube (neo-Hookean, thick wall)."""

    modulus_Pa: float = param(1.5e6, "Pa", 0.0, 1e9, "small-strain Young's modulus (E = 3 mu)", lo_open=True)
    thickness_m: float = param(in_to_m(1.0 / 16.0), "m", 0.0, 0.05, "wall thickness", lo_open=True)
    clearance_m: float = param(0.0115 - in_to_m(7.0 / 16.0), "m", 0.0, 0.05,
                               "radial gap between the tube's outer surface and the braid at rest")
    friction: float = _friction_param()
    name = "latex"

    def __post_init__(self):
        check(self)

    def on(self, fiber: FiberParams, source: str | None = None) -> "BladderModel":
        check(self, source)
        check(fiber, source)
        r_t = fiber.r0_m - self.clearance_m
        if r_t <= 0.0:
            raise InputError("clearance_m", self.clearance_m, f"< r0_m = {fiber.r0_m:g} m", source)
        if self.thickness_m >= r_t:
            raise InputError("thickness_m", self.thickness_m,
                             f"< the tube's outer radius r0_m - clearance_m = {r_t:g} m", source)
        wall = math.pi * (r_t * r_t - (r_t - self.thickness_m) ** 2) * fiber.l0_m
        return BladderModel(self, fiber, wall_volume_m3=wall, pressure_offset_Pa=0.0,
                            tube=(r_t, self.thickness_m, self.modulus_Pa / 3.0))


class BladderModel:
    """A bladder on a fiber: cavity volume, stored energy, restoring force, thresholds.

    Strain eps follows CONVENTIONS (> 0 contracting); forces in N, energies in J.
    """

    def __init__(self, bladder, fiber: FiberParams, wall_volume_m3: float, pressure_offset_Pa: float,
                 tube=None):
        self.bladder = bladder
        self.name = bladder.name
        self.fiber = fiber
        self.r0 = fiber.r0_m
        self.l0 = fiber.l0_m
        self.alpha0 = fiber.alpha0_rad
        self.eps_ideal = K.ideal_free_strain(self.alpha0)
        self.wall_volume_m3 = wall_volume_m3
        self.pressure_offset_Pa = pressure_offset_Pa
        self.friction = bladder.friction
        self.tube = tube  # (r_t, t, mu) for an elastic tube, else None
        if tube is not None and self.cavity_volume(0.0) <= 0.0:
            raise InputError("thickness_m", bladder.thickness_m, "a wall thinner than the braid's radius")

    # -- geometry -------------------------------------------------------------
    def cavity_volume(self, eps: float) -> float:
        """Fluid volume inside the bladder at strain eps (braid in contact), m^3."""
        return K.volume(eps, self.r0, self.l0, self.alpha0) - self.wall_volume_m3

    # -- elastic wall ---------------------------------------------------------
    def _tube(self, r_out, lam_z):
        r_t, t, mu = self.tube
        return neo_hookean_tube(r_out, lam_z, r_t, t, mu, self.l0, _GL_X, _GL_W)

    def stored_energy(self, eps: float) -> float:
        """Wall strain energy with the tube on the braid at strain eps, J (0 for LDPE)."""
        if self.tube is None:
            return 0.0
        return self._tube(braid_radius(eps, self.r0, self.alpha0), 1.0 - eps)[0]

    def restoring_force(self, eps: float) -> float:
        """dU/dx = (dU/deps)/l0, the tension the wall takes from the muscle at eps, N."""
        if self.tube is None:
            return 0.0
        _, du_dr, du_dl = self._tube(braid_radius(eps, self.r0, self.alpha0), 1.0 - eps)
        return (du_dr * braid_radius_deps(eps, self.r0, self.alpha0) - du_dl) / self.l0

    def inflation_pressure(self, r_out: float) -> float:
        """Pressure holding the free tube (ends fixed at l0) at outer radius r_out, Pa.

        dU/dV_cavity with dV_cavity = 2 pi r_out l0 dr_out (incompressible wall).
        """
        return self._tube(r_out, 1.0)[1] / (2.0 * math.pi * r_out * self.l0)

    def contact_pressure(self) -> float:
        """Threshold: the pressure at which the tube reaches the braid (0 for LDPE)."""
        if self.tube is None:
            return 0.0
        return self.inflation_pressure(self.r0)

    def inflation_energy(self) -> float:
        """Fluid work, quasi-static, to inflate the tube onto the braid, J (= U at eps = 0)."""
        return self.stored_energy(0.0)

    def partial_inflation(self, p: float):
        """Below contact: (outer radius, stored energy, cavity volume) of the tube held at p."""
        r_t, t, _ = self.tube
        lo, hi = _bisect(lambda r: self.inflation_pressure(r) < p, r_t, self.r0)
        r = 0.5 * (lo + hi)
        u = self._tube(r, 1.0)[0]
        v = math.pi * self.l0 * (r * r - r_t * r_t + (r_t - t) ** 2)
        return r, u, v

    # -- the muscle with this bladder ------------------------------------------
    def net_force(self, p: float, eps: float) -> float:
        """Tension at pressure p (gauge) and strain eps, N, while contracting (>= 0).

        (1 - friction) * ideal force at (p - fold offset), less the wall's restoring force;
        zero below the threshold.
        """
        pe = p - self.pressure_offset_Pa
        if pe <= 0.0 or (self.tube is not None and p <= self.contact_pressure()):
            return 0.0
        f = (1.0 - self.friction) * K.ideal_force(pe, eps, self.r0, self.alpha0) - self.restoring_force(eps)
        return f if f > 0.0 else 0.0

    def blocked_force(self, p: float) -> float:
        return self.net_force(p, 0.0)

    def free_strain(self, p: float) -> float:
        """Strain at which the unloaded muscle stops contracting at pressure p (bisection)."""
        if self.net_force(p, 0.0) <= 0.0:
            return 0.0
        if self.tube is None:
            return self.eps_ideal
        lo, hi = _bisect(lambda e: self.net_force(p, e) > 0.0, 0.0, self.eps_ideal)
        return 0.5 * (lo + hi)

    def activation_pressure(self, strain: float = 0.01, p_max: float = 2e6) -> float:
        """Lowest pressure at which the unloaded muscle contracts by `strain`, Pa."""
        if self.free_strain(p_max) < strain:
            return math.inf
        return _bisect(lambda q: self.free_strain(q) < strain, 0.0, p_max)[1]


__all__ = ["LdpeBladder", "LatexBladder", "BladderModel", "braid_radius", "braid_radius_deps",
           "neo_hookean_tube", "fold_pressure"]
