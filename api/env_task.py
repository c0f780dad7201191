"""The biped's walking task (api/env.py): `WalkTask`, a dm_control `Task` on BipedPhysics
(api/env_physics.py), with the actions and observations of api/env_specs.py.

Reward per control step: forward speed (m/s, the torso's mean over the step) minus
`power_weight` x the mean hydraulic supply power over the step (W), from the run's own ledger
accumulators. The default weight 1/(m g) makes the reward v (1 - COT) for a steady walk:
positive only while the cost of transport is below 1. An episode ends (discount 0) when the
robot falls (robot/run.py's rule), or at `time_limit` seconds (discount 1).

Per environment step the task's own Python is two compiled calls over the arrays bound at
the first reset (robot/env_step.py's `write_action`, which also does the physics' step-count
check, and `read_out`): the action into the step's inputs, then every observation,
the reward and the fall check into one fresh vector that the observation dict slices (so
an observation kept by the caller is never overwritten by a later step). The rest is
dm_control's `Environment.step` and MuJoCo. The steps write no log row (robot/env_step.log_off:
the log only observes the step). Every episode starts from the same buffers and MjData
state, so later resets restore what the first one built (fill_buffers and initial_state run
once): one copy of the buffers' block (robot/env_step.env_buffers: every array views one
block) and one mj_setState, then after_reset's forward pass; `BipedEnvironment.reset` has the
physics skip dm_control's mj_resetData and forward pass before them, which they overwrite
(MjData is then what dm_control's whole reset leaves, but for scratch arrays and statistics).
"""
from __future__ import annotations

import collections
import dataclasses
from typing import NamedTuple

import mujoco
import numpy as np
from dm_control.rl import control

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.gaits import load_gait
from mckibben_biped.robot import env_step as ES
from mckibben_biped.robot.results import G
from mckibben_biped.robot.run import CAPSULE_RADIUS_M, FALL_TORSO_Z_M, RunConfig, fill_buffers, initial_state, is_cylinder

from mckibben_biped.env_physics import BipedPhysics
from mckibben_biped.env_specs import action_bounds, action_spec, observation_dict, observation_layout

# What an episode's start restores into MjData: every input of its integration (mj_resetData's
# values but for the pose and velocities initial_state sets)
_START_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


class WalkTask(control.Task):
    """Walk forward on the gait's start; see api/env_specs.py for actions and observations, the
    module docstring for the reward."""

    sub_steps: int | None = None   # physics steps per environment step (load() sets it)
    flat = False                   # the environment flattens the observations (load() sets it)

    def __init__(self, config: RunConfig, action: str = "torque", power_weight: float | None = None,
                 random=None):
        if action == "muscle" and is_cylinder(config.actuation):
            raise InputError("action", action, "torque | residual for a cylinder scheme (it has no muscles)")
        self.config = config
        self.action = action
        self.cycle = load_gait(config.gait, **config.gait_options())
        self.speed_scale = (config.speed_scale if config.speed_scale is not None
                            else float(self.cycle.meta.get("default_speed_scale", 1.0)))
        self.power_weight = power_weight
        self._random = random if isinstance(random, np.random.RandomState) else np.random.RandomState(random)
        self._muscle = not is_cylinder(config.actuation)
        self._layout = observation_layout(self._muscle)
        self._obs_size = sum(n for _, n in self._layout)
        self._spec = None
        self._ff = None
        self._last = np.zeros(3)   # x (m), supply (J), time (s) at the last reading
        self._start = None   # _EpisodeStart: what later episodes restore
        self._out = None     # the latest reading: observation vector, reward, fallen

    @property
    def random(self):
        return self._random

    def _bounds(self, physics):
        """(minimum, maximum) of the action, as float arrays (env_specs.action_bounds)."""
        return action_bounds(self.action, physics, self.config)

    def restores(self, physics: BipedPhysics) -> bool:
        """Whether the next episode on `physics` restores the start the first one built."""
        return self._start is not None and self._start.physics is physics

    def initialize_episode(self, physics: BipedPhysics):
        start = self._start
        if self.restores(physics):
            # every episode starts from the same buffers and state (they depend only on the
            # config and the action mode): later episodes restore what the first one built
            # (one copy of the buffers' block, MjData's integration state, the reading's start)
            ES.restore_episode_start(physics.buffers, start.buffers)
            mujoco.mj_setState(physics._m, physics._d, start.state, _START_STATE)
            # as mj_resetData does (BipedEnvironment's reset skips it): a new episode counts
            # MuJoCo's warnings from zero
            physics._warning_counts[...] = 0
        else:
            start = self._start = self._first_episode(physics)
        np.copyto(self._last, start.reading)
        self._out = None
        physics.sync_steps()   # the refilled buffers' count starts the episode

    def _first_episode(self, physics: BipedPhysics) -> "_EpisodeStart":
        """Build the episode's start (the buffers filled for the config, the gait's first pose)
        and return it, for later episodes to restore."""
        # MuJoCo would run our control step in a forward pass while it sits installed (it stays
        # between episodes, whose restore runs none): none may charge the buffers built here
        physics.release()
        cfg = dataclasses.replace(self.config, speed_scale=self.speed_scale)
        hip = float(self.cycle.meta.get("hip_height_m", 0.86))
        buf = physics.buffers
        # fill_buffers tabulates the feedforward (Pinocchio RNEA over the cycle, ~10 ms). It sets
        # the boom's pitch spring on the physics' own model, which MuJoCo integrates, not on
        # robot.model, which every environment of the process shares (api/env.py caches it)
        fill_buffers(buf, physics.robot, self.cycle, cfg, hip, model=physics._m)
        initial_state(physics.robot, physics._d, self.cycle, cfg, hip)
        self._ff = ES.feedforward(buf)                     # the gait's feedforward table
        ES.set_muscle_commands(buf, on=False)
        ES.log_off(buf)   # an environment reads its state, not a log row (ES.log_off)
        if self.action != "residual":                      # the policy is the whole controller,
            ES.disable_controller(buf)                     # balance of the free torso included
            self._ff[:] = 0.0
        ES.set_feedforward(buf, self._ff)
        self._lo, self._hi = self._bounds(physics)
        if self.action == "muscle":                        # vented, no fiber recruited
            ES.set_muscle_commands(buf, on=True, pressure_Pa=self._lo[:12], fibers=0.0)
        mode = ES.MODE_MUSCLE if self.action == "muscle" else ES.MODE_TORQUE
        self._arrays(physics)
        self._write = ES.action_args(buf, mode, self._lo, self._hi, self._ff, int(self.sub_steps or 0),
                                     physics._gate)
        m, d = physics._m, physics._d
        state = np.empty(mujoco.mj_stateSize(m, _START_STATE))
        mujoco.mj_getState(m, d, state, _START_STATE)
        return _EpisodeStart(physics, ES.episode_start(buf), state,
                             np.array([d.qpos[0], physics.supply_energy(), d.time]))

    def _arrays(self, physics: BipedPhysics):
        """The arrays the compiled read-out takes (their addresses never change)."""
        if self.power_weight is None:
            self.power_weight = 1.0 / (physics.robot.mass_kg * G)
        d, buf = physics._d, physics.buffers
        self._read = (d.qpos, d.qvel, buf.PSTATE, d.sensordata, d.xpos, buf.SB, buf.ACC, ES.gait_rate(buf),
                      physics._qadr, physics._dadr, physics._act_muscle if self._muscle else physics._act_cyl,
                      physics._touch, physics._legs, physics._root)

    def action_spec(self, physics):
        if self._spec is None:
            self._spec = action_spec(self.action, *self._bounds(physics))
        return self._spec

    def before_step(self, action, physics: BipedPhysics):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self._lo.shape:   # the compiled write does not check its indices
            raise ValueError(f"action: shape {a.shape}, expected {self._lo.shape} ({self.action_spec(physics).name})")
        write = self._write
        stray = ES.write_action(a, *write)
        if stray:
            physics.refuse_stray(stray)
        physics._announced = write.sub_steps   # the sub-steps it began (0: the physics' step begins them)

    def _rows_ahead(self, physics: BipedPhysics) -> np.ndarray:
        """The table rows the coming sub-steps interpolate between (every row when the number
        of sub-steps is unknown)."""
        return ES.rows_ahead(physics.buffers, int(self.sub_steps or 0))

    def _reading(self, physics: BipedPhysics):
        out = np.empty(self._obs_size)
        reward, fallen = ES.read_out(out, self._muscle, *self._read, physics._d.time, self._last, self.power_weight,
                                     physics._torso_z0, FALL_TORSO_Z_M, CAPSULE_RADIUS_M)
        self._out = (out, reward, fallen)

    def after_step(self, physics: BipedPhysics):
        self._reading(physics)

    def get_observation(self, physics: BipedPhysics):
        if self._out is None:   # at reset (or for the spec before the first): no step read yet
            if not hasattr(self, "_read"):
                self._arrays(physics)
            self._reading(physics)
        if self.flat:   # the vector is already the flat observation (dm_control copies it once)
            return collections.OrderedDict(observations=self._out[0])
        return observation_dict(self._out[0], self._layout)

    def get_reward(self, physics):
        return self._out[1]

    def get_termination(self, physics: BipedPhysics):
        return 0.0 if self._out[2] else None


class _EpisodeStart(NamedTuple):
    """What every episode of one physics starts from (WalkTask._first_episode builds it)."""
    physics: BipedPhysics
    buffers: np.ndarray   # the step's buffers' block (ES.episode_start)
    state: np.ndarray     # MjData's integration state (_START_STATE)
    reading: np.ndarray   # x (m), supply energy (J), time (s): the first reward's reference
