"""The baseline: a double-acting hydraulic cylinder on a 4-way throttling valve.

Sized so that supply pressure times piston area meets the peak force demand with a
margin (default 1.25: 25 % for valve pressure drop and for acceleration peaks the
sizing demand does not see). With a constant-pressure meter-in supply its supply
energy is p_s A integral |v| dt whatever the load, which the tests check.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import kernels as K
from .params import check, param

DEFAULT_MARGIN = 1.25


@dataclass(frozen=True)
class CylinderParams:
    area_m2: float = param(1e-4, "m^2", 0.0, 1.0, "piston annulus area (both sides, double rod)", lo_open=True)


def size_area(peak_force_N: float, supply_Pa: float, margin: float = DEFAULT_MARGIN) -> float:
    """Piston area so that supply_Pa * area = margin * peak force."""
    return margin * abs(peak_force_N) / supply_Pa


class Cylinder:
    def __init__(self, params: CylinderParams, source: str | None = None):
        self.p = check(params, source)

    def step(self, force_N, v_m_s):
        """(p_in, p_out, q_in) for the force the load needs at velocity v."""
        return K.cylinder_meter_in(force_N, v_m_s, self.p.area_m2)

    def force(self, p_a, p_b):
        return K.cylinder_force(p_a, p_b, self.p.area_m2, self.p.area_m2)
