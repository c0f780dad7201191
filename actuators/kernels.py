"""Every physics formula of the project, written once as a scalar numba kernel.

The numpy paths in `actuators/`, the plain-Python reference callbacks and the
compiled MuJoCo callbacks in `robot/` all call these functions; nothing else
re-derives them. Arguments are plain floats in SI (and coefficient arrays for
the measured fits), so the same code compiles into a `numba.cfunc`.

The formulas live in modules named for what they hold; this module gathers them under
one name (`kernels as K`), which every caller uses:
- jit_modes.py: the compilation modes (jit, jit_inline, jit_alloc);
- fiber_laws.py: the fiber's force, volume and friction laws;
- fiber_pressure.py: the inverse law, the pressure for a wanted tension;
- root_finding.py: the bracketed root finder (Illinois);
- valve_laws.py: the orifice, the throttling valve's power split, the recruitment rule;
- cylinder_laws.py: the cylinder's force and its valve circuits.

Sign conventions (../shared/CONVENTIONS.md): strain eps = (l0 - l)/l0 > 0 when
the muscle contracts; tension > 0; flow > 0 into the actuator.
"""
from __future__ import annotations

from .cylinder_laws import cylinder_force, cylinder_independent, cylinder_servo4
from .fiber_laws import (MAGIC_ANGLE_RAD, branch_law, branch_tension, branch_tension_dp, branch_tension_fit,
                         branch_tension_fit_dp, branch_tension_fit_k, dvolume_deps, dvolume_deps_ab, fiber_ab,
                         friction_sign, hysteretic_tension, ideal_force, ideal_force_ab, ideal_free_strain, poly,
                         poly_dx, tuned_force, tuned_force_ab, tuned_force_fit, tuned_force_fit_dp, tuned_force_fit_k,
                         volume, volume_ab)
from .fiber_pressure import pressure_for_force, pressure_for_tension, pressure_for_tension_s
from .jit_modes import jit, jit_alloc, jit_inline
from .root_finding import illinois
from .valve_laws import orifice_area, orifice_flow, recruit, valve_split

__all__ = ["MAGIC_ANGLE_RAD", "branch_law", "branch_tension", "branch_tension_dp", "branch_tension_fit",
           "branch_tension_fit_dp", "branch_tension_fit_k", "cylinder_force", "cylinder_independent",
           "cylinder_servo4", "dvolume_deps", "dvolume_deps_ab", "fiber_ab", "friction_sign",
           "hysteretic_tension", "ideal_force", "ideal_force_ab", "ideal_free_strain", "illinois", "jit",
           "jit_alloc", "jit_inline", "orifice_area", "orifice_flow", "poly", "poly_dx", "pressure_for_force",
           "pressure_for_tension", "pressure_for_tension_s", "recruit", "tuned_force", "tuned_force_ab",
           "tuned_force_fit", "tuned_force_fit_dp", "tuned_force_fit_k", "valve_split", "volume", "volume_ab"]
