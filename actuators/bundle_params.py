"""A bundle's parameters (`BundleParams`, declared with `param`) and the float rows the
compiled step reads: the parameter row `BP_*`, filled once by `bundle_row` from the parameter
records so the rig and the robot cannot disagree on a setting, and the state row `BS_*`."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import kernels as K
from .errors import InputError
from .fiber import FiberParams
from .params import check, param
from .valve import LineParams, SupplyParams, ValveParams

DEFAULT_BAND = 0.10   # drop a level only with 10 % of its capacity to spare (see README)
MAX_FIBERS = 16       # the one declaration of the fiber count's range (state rows hold this many)
FIT_SLOTS = 4         # cubic fits at most


@dataclass(frozen=True)
class BundleParams:
    """A bundle: the equivalent single muscle split into `n_fibers` of equal area.

    switch_time_s: 10 ms, a fast direct-acting 2/2 solenoid cartridge valve (response
    5-15 ms in catalogues); min_dwell_s: 30 ms, three switching times, so that a valve
    always finishes a switch and settles before the next command.
    """

    equivalent: FiberParams = field(default_factory=FiberParams)
    n_fibers: int = param(4, "fibers", 1, MAX_FIBERS, "fibers in parallel")
    hysteresis_band: float = param(DEFAULT_BAND, "1", 0.0, 0.9,
                                   "fraction of a level's capacity kept spare before de-recruiting", hi_open=True)
    switch_time_s: float = param(0.010, "s", 0.0, 0.2, "on/off fiber valve switching time")
    min_dwell_s: float = param(0.030, "s", 0.0, 1.0, "least time a recruitment command is held")
    demand_filter_s: float = param(0.030, "s", 0.0, 1.0,
                                   "time constant of the low-pass demand that recruitment decides on")
    prompt_recruitment: int = param(1, "1", 0, 1,
                                    "1: recruit on the demand's envelope (up at once, down with demand_filter_s) "
                                    "and hold each on/off valve's own command >= min_dwell_s")


def check_bundle(b: BundleParams, source: str | None = None) -> BundleParams:
    check(b, source)
    if not isinstance(b.n_fibers, (int, np.integer)):
        raise InputError("n_fibers", b.n_fibers, f"an integer in [1, {MAX_FIBERS}]", source)
    if b.min_dwell_s < b.switch_time_s:
        raise InputError("min_dwell_s", b.min_dwell_s, f">= switch_time_s = {b.switch_time_s:g} s", source,
                         "a valve must finish one switch before the next")
    return b


# Parameter row of one bundle (floats), shared by rig and robot.
(BP_A, BP_B, BP_EIDEAL, BP_R0, BP_L0, BP_ALPHA0, BP_N, BP_BAND, BP_T_SW, BP_DWELL, BP_KOIL, BP_P_TANK,
 BP_TAU, BP_V_SLIP, BP_T_FILT, BP_PS, BP_FMAX_PS, BP_EMAX_PS, BP_FMAX_PT, BP_EMAX_PT, BP_PROMPT) = range(21)
BP_FCOEF = 21   # the fits at the nominal supply and at the return are evaluated once, in bundle_row
BP_ECOEF = BP_FCOEF + FIT_SLOTS
# and so is k = eps_ideal / eps_max at both (kernels.tuned_force_fit_k): a division per bundle and step each
BP_KEPS_PS = BP_ECOEF + FIT_SLOTS
BP_KEPS_PT = BP_KEPS_PS + 1
BP_SIZE = BP_KEPS_PT + 1

# State row of one bundle. BS_T_CMD: the latest on/off command; BS_MIN_DWELL: the shortest
# time a level was held (prompt recruitment: any one on/off valve held a position);
# BS_DEMAND_F: the demand recruitment decides on.
BS_INIT, BS_N_CMD, BS_N_ACT, BS_T_CMD, BS_T_LAST, BS_MIN_DWELL, BS_SWITCHES, BS_DEMAND_F, BS_P_CMD = range(9)
BS_EPS0 = 9                          # MAX_FIBERS slots: each fiber's own strain (its oil volume V(eps_k))
BS_T_VALVE0 = BS_EPS0 + MAX_FIBERS   # MAX_FIBERS slots: when fiber k's on/off valve was last commanded
BS_SIZE = BS_T_VALVE0 + MAX_FIBERS
NEVER = -1e300                       # the command time of a valve never commanded


def bundle_row(fiber: FiberParams, b: BundleParams, supply: SupplyParams, valve: ValveParams,
               line: LineParams, out=None) -> np.ndarray:
    """The parameter row of a bundle of `b.n_fibers` fibers, each `fiber` (already 1/N of the area)."""
    row = np.zeros(BP_SIZE) if out is None else out
    row[:] = 0.0
    al = fiber.alpha0_rad
    a, bb = K.fiber_ab(al)
    row[[BP_A, BP_B, BP_EIDEAL, BP_R0, BP_L0, BP_ALPHA0]] = (a, bb, K.ideal_free_strain(al), fiber.r0_m,
                                                            fiber.l0_m, al)
    row[BP_N] = b.n_fibers
    row[BP_BAND] = b.hysteresis_band
    row[BP_T_SW] = b.switch_time_s
    row[BP_DWELL] = b.min_dwell_s
    row[BP_KOIL] = 0.0 if math.isinf(line.bulk_modulus_Pa) else 1.0 / line.bulk_modulus_Pa
    row[BP_P_TANK] = supply.tank_Pa
    row[BP_TAU] = valve.tau_s
    row[BP_V_SLIP] = fiber.friction_slip_m_s
    row[BP_T_FILT] = b.demand_filter_s
    row[BP_PROMPT] = b.prompt_recruitment
    fc, ec = fiber.blocked_force_fit.as_array(), fiber.free_strain_fit.as_array()
    if fc.size > FIT_SLOTS or ec.size > FIT_SLOTS:
        raise InputError("fit coefficients", max(fc.size, ec.size), f"<= {FIT_SLOTS} (cubic)")
    row[BP_FCOEF:BP_FCOEF + fc.size] = fc
    row[BP_ECOEF:BP_ECOEF + ec.size] = ec
    row[BP_PS] = supply.supply_Pa
    row[BP_FMAX_PS], row[BP_EMAX_PS] = fiber.blocked_force_fit(supply.supply_Pa), fiber.free_strain_fit(supply.supply_Pa)
    row[BP_FMAX_PT], row[BP_EMAX_PT] = fiber.blocked_force_fit(supply.tank_Pa), fiber.free_strain_fit(supply.tank_Pa)
    # the division the step would do, done once (IEEE in numpy too, so bit for bit; unused where eps_max <= 0)
    with np.errstate(all="ignore"):
        row[[BP_KEPS_PS, BP_KEPS_PT]] = row[BP_EIDEAL] / row[[BP_EMAX_PS, BP_EMAX_PT]]
    return row


def new_state(out=None) -> np.ndarray:
    st = np.zeros(BS_SIZE) if out is None else out
    st[:] = 0.0
    return st


# what actuators/bundle.py re-exports under the names its callers use
__all__ = ["DEFAULT_BAND", "MAX_FIBERS", "FIT_SLOTS", "BundleParams", "check_bundle", "bundle_row",
           "new_state", "NEVER", "BP_A", "BP_B", "BP_EIDEAL", "BP_R0", "BP_L0", "BP_ALPHA0", "BP_N", "BP_BAND",
           "BP_T_SW", "BP_DWELL", "BP_KOIL", "BP_P_TANK", "BP_TAU", "BP_V_SLIP", "BP_T_FILT", "BP_PS", "BP_FMAX_PS",
           "BP_EMAX_PS", "BP_FMAX_PT", "BP_EMAX_PT", "BP_PROMPT", "BP_FCOEF", "BP_ECOEF", "BP_KEPS_PS", "BP_KEPS_PT",
           "BP_SIZE", "BS_T_CMD", "BS_MIN_DWELL", "BS_DEMAND_F", "BS_INIT", "BS_N_CMD", "BS_N_ACT", "BS_T_LAST",
           "BS_SWITCHES", "BS_P_CMD", "BS_EPS0", "BS_T_VALVE0", "BS_SIZE"]
