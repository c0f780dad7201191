"""The energy ledger: an observer that integrates hydraulic and mechanical power.

Names follow ../shared/CONVENTIONS.md. Every component step (bundle, cylinder) writes
its per-step powers into a small array laid out by the W_* slots; `book` integrates
them into accumulators laid out by the A_* slots, the same rectangle rule for every
term. The ledger never feeds anything back into the simulation.

One closure compares independent computations, one checks the force law, and one figure
measures the coupling:
- supply: the source's own p_s q against the sum of the terms, each from its own
  pressure drop times flow (meter-in, meter-out, returned), the fiber losses, the
  switching and refill costs, the energy stored in compressed oil and the applied
  mechanical work;
- virtual work (`mechanical_closure_rel`): the fluid side, delivered - fiber_loss (p dV
  from the volume law less the friction law's own loss), against `mechanical_applied`, the
  force the component's force law gave times the velocity it was computed at, as the
  driver handed it over. Both sides use the same velocity, so this checks that the force
  law is the volume law's virtual work (and that the driver handed over what the component
  computed); it is not a measurement outside the fluid model;
- `mechanical_integrated`: the work along the driver's integrator's path with that force,
  force_k times the velocity it moved the load by over the step. The robot's MuJoCo
  (implicitfast, whose position update is semi-implicit Euler's) moves a joint by
  qvel_{k+1} dt, so its term is tau_k qvel_{k+1} dt = tau_k delta q; integrated - applied
  is the coupling gap, first order in dt. The body's kinetic energy takes the midpoint of
  the two (M dv = f dt gives dKE = f (v_k + v_{k+1}) / 2 dt), so the energy the explicit
  coupling makes for the body beyond what the fluid was charged for is half the gap; the
  other half is the position update's own error (robot/results.coupling_gap).
What measures `mechanical_applied` and `mechanical_integrated` is the driver's business,
not the ledger's: the robot's is described in robot/step_logic.py (mujoco_work), the rig's
is its load cell x stroke rate (the rig imposes the stroke, so no integrator moves the load
with the force: its column stays 0 and the rig's totals leave it out).
"""
from __future__ import annotations

import numpy as np

from .kernels import jit, jit_inline

# Accumulator columns (J). The first six keep their historical places.
TERMS = ("supply", "throttling", "delivered", "mechanical_positive", "mechanical_negative", "returned",
         "meter_in_throttling", "meter_out_throttling", "fiber_loss", "switching_loss", "refill",
         "compression", "mechanical_applied", "lengthening_fluid_out", "lengthening_mechanical_in", "charge",
         "mechanical_integrated")
(A_SUPPLY, A_THROTTLING, A_DELIVERED, A_MECH_POS, A_MECH_NEG, A_RETURNED, A_METER_IN, A_METER_OUT,
 A_FIBER_LOSS, A_SWITCHING, A_REFILL, A_COMPRESSION, A_MECH_MJ, A_LEN_FLUID_OUT, A_LEN_MECH_IN,
 A_CHARGE, A_MECH_INT) = range(17)
ACC_COLS = len(TERMS)

# Per-step powers (W) a component step writes; impulses (a fill at recruitment) enter as
# energy / dt, so that integrating the logged power gives the total. W_SUPPLY is all the
# energy drawn: the main supply at p_s plus the charge pump that keeps the return line at
# p_t (W_CHARGE, also reported on its own). Every flow into the return line is booked as
# returned (lost across its back-pressure valve), every flow out of it as charge.
(W_SUPPLY, W_METER_IN, W_METER_OUT, W_DELIVERED, W_FIBER_LOSS, W_SWITCHING, W_REFILL, W_RETURNED,
 W_COMPRESSION, W_MECH, W_FLOW, W_CHARGE) = range(12)
W_SIZE = 12


@jit_inline
def clear_powers(pw):
    for i in range(pw.shape[0]):
        pw[i] = 0.0


@jit_inline
def book(acc, pw, dt):
    """Integrate one step's powers into the accumulators (rectangle rule for every term)."""
    acc[A_SUPPLY] += pw[W_SUPPLY] * dt
    acc[A_METER_IN] += pw[W_METER_IN] * dt
    acc[A_METER_OUT] += pw[W_METER_OUT] * dt
    acc[A_THROTTLING] += (pw[W_METER_IN] + pw[W_METER_OUT]) * dt
    acc[A_DELIVERED] += pw[W_DELIVERED] * dt
    acc[A_FIBER_LOSS] += pw[W_FIBER_LOSS] * dt
    acc[A_SWITCHING] += pw[W_SWITCHING] * dt
    acc[A_REFILL] += pw[W_REFILL] * dt
    acc[A_RETURNED] += pw[W_RETURNED] * dt
    acc[A_COMPRESSION] += pw[W_COMPRESSION] * dt
    acc[A_CHARGE] += pw[W_CHARGE] * dt
    mech = pw[W_MECH]
    if mech >= 0.0:
        acc[A_MECH_POS] += mech * dt
    else:
        acc[A_MECH_NEG] += mech * dt
        # lengthening: the fluid pushed out (-delivered) and the work put in (-mech)
        acc[A_LEN_FLUID_OUT] -= pw[W_DELIVERED] * dt
        acc[A_LEN_MECH_IN] -= mech * dt


def as_dict(acc_row) -> dict:
    return {name: float(acc_row[i]) for i, name in enumerate(TERMS)}


def sum_rows(acc, rows) -> dict:
    a = np.asarray(acc)[list(rows)]
    return {name: float(a[:, i].sum()) for i, name in enumerate(TERMS)}


def mechanical_closure_rel(t: dict, mech_key: str = "mechanical_applied") -> float:
    """|(delivered - fiber_loss) - mechanical_applied| over the positive mechanical work: the
    force law against the volume law's virtual work at the same velocity (module docstring)."""
    fluid = t["delivered"] - t["fiber_loss"]
    scale = max(abs(t["mechanical_positive"]), abs(t["mechanical_negative"]), 1e-300)
    return abs(fluid - t[mech_key]) / scale


def supply_terms(t: dict, mech_key: str = "mechanical_applied") -> float:
    """The supply rebuilt from its terms, each computed from its own drop x flow or law."""
    return (t["meter_in_throttling"] + t["meter_out_throttling"] + t["returned"] + t["fiber_loss"]
            + t["switching_loss"] + t["refill"] + t["compression"] + t[mech_key])


def closure_rel(t: dict, mech_key: str = "mechanical_applied") -> float:
    """|supply - sum of its terms| relative to the supply (the ledger's closure)."""
    s = t["supply"]
    scale = max(abs(s), abs(t["meter_in_throttling"]) + abs(t["meter_out_throttling"]), 1e-300)
    return abs(s - supply_terms(t, mech_key)) / scale
