"""A variable-recruitment bundle of N identical fibers in parallel, all at one strain.

Component form: `BundleParams` (declared with `param`), the state record `BS_*` and the
compiled `step_bundle`, which the robot's step (robot/step_logic.py), the dynamometer
(actuators/dyno.py) and the tests all run. Its parameters travel as one float row laid
out by `BP_*`, filled by `bundle_row` from the parameter records, so the rig and the
robot cannot disagree on a setting.

The parts live in modules named for what they hold, gathered here under one name:
bundle_params.py (parameters, rows), bundle_valves.py (recruitment, on/off valves and what
a switch costs), bundle_step.py (the step).

The circuit of one bundle (README "Bundle manifold", "Recruitment"):
- one proportional valve feeds a manifold from the supply or drains it to the return;
  its pressure follows the command with the valve's time constant;
- fiber 0 sits on the proportional valve itself, which vents it to the return when the
  muscle idles (a single equivalent muscle is just that fiber: no on/off valve). Each of
  the other fibers has an on/off valve that connects it to the manifold (recruited) or to
  the return line (idle). A valve takes `switch_time_s` to complete a switch after it is
  commanded, and the controller holds on/off commands for at least `min_dwell_s`
  (>= the switching time), so the recruitment level cannot chatter faster than the
  valves can move: with `prompt_recruitment` (the default) each valve keeps its own;
  with the standard rule one dwell holds the bundle's whole level (see
  bundle_valves.recruit_command). Switch counts and dwells are those of the on/off valves;
- an idle fiber sits at the return pressure p_t. With p_t = 0 (vented) it cannot draw
  oil: when the bundle shortens it goes slack and keeps its oil volume (state per fiber);
  when recruited again it first pays its fill, p_s times the missing volume (`refill`).
  With a charged return (p_t > 0) it stays taut, draws oil from the return and pulls
  with the p_t tension;
- a recruited fiber's oil must be compressed to the manifold pressure: the supply pays
  p_s V (p - p_t) / beta, of which V (p^2 - p_t^2) / (2 beta) is stored and the rest
  throttled in the on/off valve (`switching_loss`); a fiber leaving the manifold vents its
  stored compression energy (also `switching_loss`).
"""
from __future__ import annotations

from . import kernels as K
from .bundle_params import *  # noqa: F401,F403  (bundle_params.__all__: the parameters and the rows)
from .bundle_params import BundleParams, bundle_row, check_bundle
from .bundle_step import step_bundle, step_bundle_commanded, step_bundle_signed  # noqa: F401
from .fiber import Fiber
from .valve import LineParams, SupplyParams, ValveParams


class Bundle:
    """A validated bundle with its fiber (1/N of the equivalent area); numpy-side helpers."""

    def __init__(self, params: BundleParams, source: str | None = None):
        check_bundle(params, source)
        self.p = params
        self.n = int(params.n_fibers)
        self.fiber = Fiber(params.equivalent.scaled(1.0 / self.n), source)

    def row(self, supply: SupplyParams, valve: ValveParams = ValveParams(), line: LineParams = LineParams()):
        return bundle_row(self.fiber.p, self.p, supply, valve, line)

    def capacity_per_fiber(self, eps, p_supply):
        f = self.fiber
        return K.tuned_force(p_supply, eps, f.p.r0_m, f.alpha0, f.fcoef, f.ecoef)
