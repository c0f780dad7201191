"""The paper's spring example: every number of it, in one documented place.

Figures given by the paper: a single equivalent muscle with 450 lbf blocked force
and 4.3 in free stroke at 100 psi; a 4-fiber bundle of the same total area; a linear
spring pulled from point A to point C at a 100 psi supply.

Figures chosen here (the paper does not give them):
- alpha0 = 25 deg: a common braid angle for hydraulic McKibbens; ideal free strain 0.363.
- l0 = 0.39 m (15.4 in), so that the 4.3 in free stroke is a free strain of 0.28, 77 % of
  ideal, typical of measured inelastic-bladder fibers.
- Blocked force fit linear through the origin (an LDPE bladder has almost no threshold
  pressure): Fmax(P) = 2001.7 N * P / 100 psi. With r0 = 11.5 mm this is kF = 0.85.
- Free strain fit rising gently with pressure, eps_max = 0.26 + 2.9e-8 /Pa * (P - 0)
  adjusted so that eps_max(100 psi) * l0 = 4.3 in, and staying below ideal up to 400 psi.
- The spring: F = F_A + k x from A (x = 0, preloaded to F_A = 70 lbf) to C = 2.5 in; k is
  set so that the spring reaches 95 % of the single muscle's capacity at C. B is where the bundle recruits its
  last fiber: from there on both actuators are the same muscle, so A->B is the range
  where recruitment can make a difference.
- The stroke is pulled at constant speed over 2 s in 4000 samples: quasi-static.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels as K
from .bundle import BundleParams
from .fiber import FiberParams
from .units import in_to_m, lbf_to_N, psi_to_Pa
from .valve import SupplyParams

SUPPLY = SupplyParams(supply_Pa=psi_to_Pa(100.0))
SINGLE = FiberParams()  # the defaults are the paper's equivalent muscle
N_FIBERS = 4


@dataclass(frozen=True)
class SpringExample:
    x_c_m: float = in_to_m(2.5)
    preload_N: float = lbf_to_N(70.0)
    fraction_of_capacity_at_c: float = 0.95
    duration_s: float = 2.0
    samples: int = 4000

    def stiffness_N_m(self, fiber: FiberParams = SINGLE, supply: SupplyParams = SUPPLY) -> float:
        eps_c = self.x_c_m / fiber.l0_m
        cap = K.tuned_force(supply.supply_Pa, eps_c, fiber.r0_m, fiber.alpha0_rad,
                            fiber.blocked_force_fit.as_array(), fiber.free_strain_fit.as_array())
        return (self.fraction_of_capacity_at_c * cap - self.preload_N) / self.x_c_m

    def profile(self):
        t = np.linspace(0.0, self.duration_s, self.samples + 1)
        x = self.x_c_m * t / self.duration_s
        return t, x, self.preload_N + self.stiffness_N_m() * x


def bundle_params(n_fibers: int = N_FIBERS, band: float | None = None) -> BundleParams:
    kw = {} if band is None else {"hysteresis_band": band}
    return BundleParams(equivalent=SINGLE, n_fibers=n_fibers, **kw)
