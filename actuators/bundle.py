"""A variable-recruitment bundle of N identical fibers in parallel, all at one strain.

The controller recruits the fewest fibers whose force at supply pressure meets the
demand (`kernels.recruit`, with a hysteresis band) and throttles only those; the
rest are vented to tank. A single equivalent muscle is the N = 1 bundle of the
same total area, which must throttle over its whole range.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kernels as K
from .errors import InputError
from .fiber import Fiber, FiberParams
from .params import check, param

DEFAULT_BAND = 0.10  # drop a level only with 10 % of its capacity to spare (see README)


@dataclass(frozen=True)
class BundleParams:
    """A bundle: the equivalent single muscle split into `n_fibers` of equal area."""

    equivalent: FiberParams = field(default_factory=FiberParams)
    n_fibers: int = param(4, "fibers", 1, 64, "fibers in parallel")
    hysteresis_band: float = param(DEFAULT_BAND, "1", 0.0, 0.9, "fraction of a level's capacity kept spare before de-recruiting")


@dataclass
class BundleState:
    n_active: int = 0
    pressure_Pa: float = 0.0


class Bundle:
    """Recruitment and throttling of a bundle; each fiber has 1/N of the equivalent area."""

    def __init__(self, params: BundleParams, source: str | None = None):
        check(params, source)
        if not isinstance(params.n_fibers, (int, np.integer)):
            raise InputError("n_fibers", params.n_fibers, "an integer in [1, 64]", source)
        self.p = params
        self.n = int(params.n_fibers)
        self.fiber = Fiber(params.equivalent.scaled(1.0 / self.n), source)
        self.state = BundleState()

    def capacity_per_fiber(self, eps, p_supply):
        f = self.fiber
        return K.tuned_force(p_supply, eps, f.p.r0_m, f.alpha0, f.fcoef, f.ecoef)

    def step(self, demand_N, eps, p_supply):
        """Recruit for this demand and strain; return (n_active, pressure command in Pa)."""
        f = self.fiber
        cap = self.capacity_per_fiber(eps, p_supply)
        n = K.recruit(demand_N, cap, self.state.n_active, self.n, self.p.hysteresis_band)
        p = 0.0
        if n > 0:
            p = K.pressure_for_force(demand_N / n, eps, f.p.r0_m, f.alpha0, f.fcoef, f.ecoef, p_supply)
        self.state = BundleState(n, p)
        return n, p

    def force(self, n_active, p, eps):
        f = self.fiber
        return n_active * K.tuned_force(p, eps, f.p.r0_m, f.alpha0, f.fcoef, f.ecoef)

