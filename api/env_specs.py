"""What the biped environment takes and gives (api/env.py): the action bounds and spec, the
observations' names, sizes and order.

Actions (`action=` of `env.load`):
- "torque" (default): per-joint torque demands (N m, JOINTS order, bounded by the actuators'
  design capacity, margin x sizing torque);
- "residual": the same demands, added to the gait's own controller;
- "muscle" (muscle schemes): 24 valve commands, first the 12 pressure commands (Pa, in
  [p_t, p_supply]) for the proportional valves, then the 12 recruitment levels (fibers, 0 to N)
  for the on/off valves. Muscle k is joint k // 2, flexor (even k) or extensor (odd k): MUSCLES.

Observations: joint angles (rad) and velocities (rad/s), actuator pressures (Pa: the 12 muscles'
manifold pressures, or the 6 cylinders' pressure differences), active fibers per muscle (muscle
schemes), foot normal forces (N, right, left), torso velocity (m/s, x and z), torso height (m)
and the gait phase (sin, cos), in the order of the flat vector robot/env_step.read_out fills.
"""
from __future__ import annotations

import collections

import numpy as np
from dm_env import specs

from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot import env_step as ES

ACTIONS = ("torque", "residual", "muscle")
MUSCLES = tuple(f"{j}.{side}" for j in JOINTS for side in ("flexor", "extensor"))   # k = 2 j + side

# The observations, in the order of the flat vector robot/env_step.read_out fills:
# (name, size) per scheme kind.
_OBS_MUSCLE = (("joint_angles", 6), ("joint_velocities", 6), ("pressures", 12), ("active_fibers", 12),
               ("foot_forces", 2), ("torso_velocity", 2), ("torso_height", 1), ("gait_phase", 2))
_OBS_CYLINDER = tuple(o if o[0] != "pressures" else ("pressures", 6) for o in _OBS_MUSCLE
                      if o[0] != "active_fibers")


def observation_layout(muscle: bool) -> tuple:
    """(name, size) of each observation, in the read-out vector's order, for a muscle scheme or
    for cylinders (no active fibers, 6 pressure differences)."""
    return _OBS_MUSCLE if muscle else _OBS_CYLINDER


def observation_dict(out: np.ndarray, layout) -> collections.OrderedDict:
    """The observations as views into the read-out vector `out`, in `layout`'s order (an
    OrderedDict, as dm_control's tasks give them: its flat option keeps that order)."""
    obs = collections.OrderedDict()
    c = 0
    for name, n in layout:
        obs[name] = out[c:c + n]
        c += n
    return obs


def torque_limits(robot) -> np.ndarray:
    """Torque bounds, N m: the actuators' design capacity, margin x sizing torque."""
    return robot.margin * robot.sizing_torque_Nm


def action_bounds(action: str, physics, config) -> tuple:
    """(minimum, maximum) of the action, as float arrays. A muscle action's pressures lie between
    the return and the supply pressure, its recruitment between 0 and the fibers per bundle: those
    the episode filled into the buffers, or before the first episode the config's."""
    if action != "muscle":
        lim = torque_limits(physics.robot)
        return -lim, lim
    filled = ES.muscle_limits(physics.buffers)
    if filled is None:   # before the first episode: the config's supply, return and fibers
        sup = config.supply()
        ps, pt, n = sup.supply_Pa, sup.tank_Pa, float(config.bundle().n_fibers)
    else:
        ps, pt, n = filled
    return (np.concatenate([np.full(12, pt), np.zeros(12)]),
            np.concatenate([np.full(12, ps), np.full(12, n)]))


def action_spec(action: str, lo: np.ndarray, hi: np.ndarray) -> specs.BoundedArray:
    """The dm_env spec of an action within [lo, hi], named by what its entries are."""
    if action == "muscle":
        name = "muscle pressure_Pa (12) then fibers (12): " + ",".join(MUSCLES)
    else:
        name = "joint_torque_Nm: " + ",".join(JOINTS)
    return specs.BoundedArray(lo.shape, np.float64, lo, hi, name=name)
