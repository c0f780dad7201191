"""Transduction efficiency of isobaric contraction cycles (the seed paper's Figs. 1 and 3).

The cycle, at one gauge pressure P (the paper's isobaric force-contraction test):
1. blocked at eps = 0, the muscle fills to P (a latex tube first inflates across
   its clearance to the braid, at the contact pressure);
2. at constant P it contracts against its own force, from eps = 0 to its free strain
   eps_f(P) where the tension reaches zero. The load follows the muscle's force-length
   curve quasi-statically, so the output is W = int_0^eps_f F(P, eps) l0 deps, the area
   under the isobaric force-stroke curve;
3. it is vented to atmosphere, and the load (or an antagonist) pulls it back to eps = 0
   at zero pressure and zero force.

Transduction efficiency = W / E_fluid, with E_fluid from `fluid.py`:
E_fluid = P dV_cavity + U_inflation + X(P, V_cavity(eps_f) + V_dead).

By virtual work F = (1 - mu_f) P' dV/dx - dU/dx (bladder.py), with P' = P less the
LDPE fold offset, so W is exact in closed form: W = (1 - mu_f) P' dV - (U(eps_f) - U(0)).
The energy ledger of one cycle closes exactly:
E_fluid = W + elastic (U at eps_f, all lost) + friction + fold + charge (X, lost at the vent).

The bladder (and its threshold) sets eps_f and the force; the fluid sets only the
cost of the fluid. Nothing here is fitted to the paper's efficiencies. Its three claims
at 75 psi are kept in PAPER_75PSI for comparison.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from . import kernels as K
from .bladder import BladderModel, LatexBladder, LdpeBladder
from .errors import InputError
from .fiber import FiberParams
from .fluid import HydraulicFluid, PneumaticFluid
from .units import psi_to_Pa

COMPARE_PA = psi_to_Pa(75.0)
DEFAULT_PRESSURES_PA = tuple(psi_to_Pa(float(x)) for x in range(15, 101, 5))

# The seed paper's text, at 75 psi (Figs. 1 and 3 and the abstract): latex McKibben
# "just over 60 %" hydraulic and "just under 30 %" pneumatic (read here as 0.61 and
# 0.29); LDPE hydraulic a "190 % improvement" over latex pneumatic (ratio 2.9, which
# implies LDPE hydraulic ~0.84).
PAPER_75PSI = {
    "hydraulic_latex": 0.61,
    "pneumatic_latex": 0.29,
    "ratio_ldpe_hydraulic_over_latex_pneumatic": 2.9,
}


@dataclass(frozen=True)
class CyclePoint:
    """One isobaric contraction cycle: SI inputs, outcomes and its energy ledger in J."""

    fluid: str
    bladder: str
    pressure_Pa: float
    free_strain: float
    stroke_m: float
    blocked_force_N: float
    pdv_J: float          # P dV_cavity over the stroke
    inflation_J: float    # latex: fluid work to inflate the tube onto the braid
    charge_J: float       # compression energy of the final charge, lost at the vent
    fluid_in_J: float     # pdv + inflation + charge
    mechanical_J: float   # int F dx over the contraction
    elastic_J: float      # wall strain energy at eps_f (lost)
    friction_J: float
    fold_J: float         # LDPE fold flattening
    efficiency: float     # mechanical / fluid_in

    def as_dict(self) -> dict:
        return asdict(self)

    def closure_rel(self) -> float:
        """|fluid_in - (mechanical + losses)| / fluid_in (0 when fluid_in is 0)."""
        out = self.mechanical_J + self.elastic_J + self.friction_J + self.fold_J + self.charge_J
        return abs(self.fluid_in_J - out) / self.fluid_in_J if self.fluid_in_J > 0 else 0.0


def check_pressure(p_Pa: float, fiber: FiberParams, field: str = "pressure_Pa", source=None) -> float:
    p = float(p_Pa)
    if math.isnan(p) or p <= 0.0 or p > fiber.rating_Pa:
        raise InputError(field, p_Pa, f"(0, {fiber.rating_Pa:g}] Pa gauge (the fiber's rating)", source)
    return p


def check_dead_volume(v: float, source=None) -> float:
    v = float(v)
    if math.isnan(v) or v < 0.0 or math.isinf(v):
        raise InputError("dead_volume_m3", v, "[0, inf) m^3", source)
    return v


def contraction_cycle(model: BladderModel, fluid, p_Pa: float, dead_volume_m3: float = 0.0) -> CyclePoint:
    """One isobaric contraction cycle of `model` (a bladder on a fiber) with `fluid` at p_Pa."""
    p = check_pressure(p_Pa, model.fiber)
    vd = check_dead_volume(dead_volume_m3)
    zero = dict(free_strain=0.0, stroke_m=0.0, blocked_force_N=0.0, pdv_J=0.0, friction_J=0.0,
                fold_J=0.0, mechanical_J=0.0, efficiency=0.0)
    tag = dict(fluid=fluid.name, bladder=model.name, pressure_Pa=p)
    if model.tube is not None and p <= model.contact_pressure():
        # The tube never reaches the braid: the fluid only inflates it.
        _, u, v = model.partial_inflation(p)
        x = fluid.charge_energy(p, v + vd)
        return CyclePoint(**tag, **zero, inflation_J=u, charge_J=x, fluid_in_J=u + x, elastic_J=u)
    p_eff = p - model.pressure_offset_Pa
    if p_eff <= 0.0:
        # Folds not flattened: the film bladder fills without contracting.
        x = fluid.charge_energy(p, model.cavity_volume(0.0) + vd)
        return CyclePoint(**tag, **zero, inflation_J=0.0, charge_J=x, fluid_in_J=x, elastic_J=0.0)
    eps_f = model.free_strain(p)
    v0 = model.cavity_volume(0.0)
    v1 = model.cavity_volume(eps_f)
    dv = v1 - v0
    u0 = model.inflation_energy()
    u1 = model.stored_energy(eps_f)
    mu = model.friction
    pdv = p * dv
    friction = mu * p_eff * dv
    fold = model.pressure_offset_Pa * dv
    mech = (1.0 - mu) * p_eff * dv - (u1 - u0)
    x = fluid.charge_energy(p, v1 + vd)
    e_in = pdv + u0 + x
    return CyclePoint(**tag, free_strain=eps_f, stroke_m=eps_f * model.l0,
                      blocked_force_N=model.blocked_force(p), pdv_J=pdv, inflation_J=u0, charge_J=x,
                      fluid_in_J=e_in, mechanical_J=mech, elastic_J=u1, friction_J=friction, fold_J=fold,
                      efficiency=mech / e_in if e_in > 0 else 0.0)


@dataclass(frozen=True)
class Setup:
    """Everything a sweep needs; every part carries its own documented defaults."""

    fiber: FiberParams = field(default_factory=FiberParams)
    latex: LatexBladder = field(default_factory=LatexBladder)
    ldpe: LdpeBladder = field(default_factory=LdpeBladder)
    hydraulic: HydraulicFluid = field(default_factory=HydraulicFluid)
    pneumatic: PneumaticFluid = field(default_factory=PneumaticFluid)
    dead_volume_m3: float = 0.0

    def models(self) -> dict:
        return {"latex": self.latex.on(self.fiber), "ldpe": self.ldpe.on(self.fiber)}

    def fluids(self) -> dict:
        return {"hydraulic": self.hydraulic, "pneumatic": self.pneumatic}


FLUIDS = ("hydraulic", "pneumatic")
BLADDERS = ("latex", "ldpe")


def sweep(pressures_Pa=DEFAULT_PRESSURES_PA, setup: Setup = Setup(), fluids=FLUIDS) -> list[CyclePoint]:
    """Cycles for every fluid x bladder x pressure (ordered that way)."""
    for name in fluids:
        if name not in FLUIDS:
            raise InputError("fluid", name, " or ".join(FLUIDS))
    ps = [check_pressure(p, setup.fiber) for p in pressures_Pa]
    if not ps:
        raise InputError("pressures_Pa", list(pressures_Pa), "at least one pressure")
    models, fl = setup.models(), setup.fluids()
    return [contraction_cycle(models[b], fl[f], p, setup.dead_volume_m3)
            for f in fluids for b in BLADDERS for p in ps]


def robot_fiber_cycle(fiber: FiberParams, fluid, p_Pa: float, samples: int = 4001) -> dict:
    """The same isobaric cycle on the fiber the robot and the rig use (hysteretic_tension).

    Contraction from eps = 0 to the tuned free strain eps_max(P) at constant P, in the
    rate-independent (Coulomb) limit of the braid friction, so the tension is the tuned
    shortening branch. Fluid in: P dV of the pantograph volume plus the compression energy
    of the final charge (lost at the vent). Work: int F l0 deps (trapezoid). The friction
    loss is integrated from the friction law itself, so pdv = work + friction is a check
    that could fail (quadrature only), not an identity.
    """
    p = check_pressure(p_Pa, fiber)
    al = fiber.alpha0_rad
    a, b = K.fiber_ab(al)
    e_id = K.ideal_free_strain(al)
    fc, ec = fiber.blocked_force_fit.as_array(), fiber.free_strain_fit.as_array()
    eps_f = float(fiber.free_strain_fit(p))
    eps = np.linspace(0.0, eps_f, samples)
    out = np.array([K.hysteretic_tension(p, e, 1.0, fiber.r0_m, al, a, b, e_id, fc, ec, 0.0) for e in eps])
    dx = np.diff(eps) * fiber.l0_m
    work = float(np.sum(0.5 * (out[1:, 0] + out[:-1, 0]) * dx))
    friction = float(np.sum(0.5 * (out[1:, 1] + out[:-1, 1]) * dx))   # power at v = 1 m/s = force
    v0 = K.volume(0.0, fiber.r0_m, fiber.l0_m, al)
    v1 = K.volume(eps_f, fiber.r0_m, fiber.l0_m, al)
    pdv = p * (v1 - v0)
    charge = fluid.charge_energy(p, v1)
    e_in = pdv + charge
    return {"pressure_Pa": p, "free_strain": eps_f, "pdv_J": pdv, "charge_J": charge, "fluid_in_J": e_in,
            "mechanical_J": work, "friction_J": friction, "efficiency": work / e_in if e_in > 0 else 0.0,
            "closure_rel": abs(pdv - work - friction) / pdv if pdv > 0 else 0.0}


def comparison(setup: Setup = Setup(), p_Pa: float = COMPARE_PA) -> dict:
    """The paper's 75 psi figures from the model: efficiencies, ratio, LDPE gains over latex."""
    models, fl = setup.models(), setup.fluids()
    eff = {f"{f}_{b}": contraction_cycle(models[b], fl[f], p_Pa, setup.dead_volume_m3).efficiency
           for f in FLUIDS for b in BLADDERS}
    ratio = eff["hydraulic_ldpe"] / eff["pneumatic_latex"] if eff["pneumatic_latex"] > 0 else math.inf
    lat, ldp = models["latex"], models["ldpe"]
    fs_lat, fs_ldp = lat.free_strain(p_Pa), ldp.free_strain(p_Pa)
    fb_lat, fb_ldp = lat.blocked_force(p_Pa), ldp.blocked_force(p_Pa)
    return {
        "pressure_Pa": p_Pa,
        "efficiency": eff,
        "ratio_ldpe_hydraulic_over_latex_pneumatic": ratio,
        "improvement_percent": 100.0 * (ratio - 1.0),
        "ratio_latex_hydraulic_over_latex_pneumatic": eff["hydraulic_latex"] / eff["pneumatic_latex"],
        "free_strain": {"latex": fs_lat, "ldpe": fs_ldp},
        "free_contraction_gain": fs_ldp / fs_lat if fs_lat > 0 else math.inf,
        "blocked_force_N": {"latex": fb_lat, "ldpe": fb_ldp},
        "blocked_force_gain": fb_ldp / fb_lat if fb_lat > 0 else math.inf,
        "paper": dict(PAPER_75PSI),
        # the paper's LDPE hydraulic figure from the fiber the robot and the rig run
        "robot_fiber_hydraulic": robot_fiber_cycle(setup.fiber, fl["hydraulic"], p_Pa),
    }


def thresholds(setup: Setup = Setup(), strain: float = 0.01) -> dict:
    """Activation pressures (unloaded muscle contracts by `strain`) and the latex contact pressure, Pa."""
    models = setup.models()
    return {
        "activation_strain": strain,
        "activation_Pa": {b: m.activation_pressure(strain) for b, m in models.items()},
        "latex_contact_Pa": models["latex"].contact_pressure(),
        "ldpe_fold_Pa": models["ldpe"].pressure_offset_Pa,
    }


__all__ = ["CyclePoint", "Setup", "contraction_cycle", "sweep", "comparison", "thresholds", "PAPER_75PSI",
           "COMPARE_PA", "DEFAULT_PRESSURES_PA", "FLUIDS", "BLADDERS", "check_pressure"]
