"""A dm_control environment of the biped: `mckibben_biped.env.load(task="walk", actuation="bundle")`.

The standard interface for control and learning research (dm_env): `load()` returns a
`dm_control.rl.control.Environment` built from `BipedPhysics` (a dm_control `Physics`
with named accessors for what this robot has) and `WalkTask`.

* Physics: the package's own MJCF stepped with MuJoCo's `mj_step` under the package's
  compiled callbacks (robot/binding.py), the same step, hydraulics and ledger as
  `mckibben walk`. The callbacks are process-global, so the physics holds its binding only
  while it steps (each `Physics.step` enters and leaves it): between steps nothing of it
  is installed, `reset()`'s forward pass runs no control step, and other bindings (a
  `walk()` in the same process) can run in between.
* Actions (`action=`):
  - "torque" (default): per-joint torque demands (N m, JOINTS order, bounded by the
    actuators' design capacity, margin x sizing torque). The demand goes through the same
    allocation as in a walk: torque / moment arm onto the agonist, recruitment, pressure
    command, valve, ledger (or, for cylinders, the pressure difference command);
  - "residual": the same demands added to the gait's own controller (PD + feedforward on
    the reference), so a zero action walks the gait.
* Observations: joint angles (rad) and velocities (rad/s), actuator pressures (Pa: the 12
  muscles' manifold pressures, or the 6 cylinders' pressure differences), active fibers
  per muscle (muscle schemes), foot normal forces (N, right, left), torso velocity (m/s, x
  and z), torso height (m) and the gait phase (sin, cos).
* Reward per control step: forward speed (m/s, the torso's mean over the step) minus
  `power_weight` x the mean hydraulic supply power over the step (W), from the run's own
  ledger accumulators. The default weight 1/(m g) makes the reward v (1 - COT) for a
  steady walk: positive only while the cost of transport is below 1.
* An episode ends (discount 0) when the robot falls (robot/run.py's rule), or at
  `time_limit` seconds (discount 1).
"""
from __future__ import annotations

import collections
import contextlib
import math

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_env import specs

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.units import psi_to_Pa
from mckibben_biped.gaits import JOINTS, load_gait
from mckibben_biped.robot import layout as L
from mckibben_biped.robot import model as robot_model
from mckibben_biped.robot.binding import Binding
from mckibben_biped.actuators import ledger as LG
from mckibben_biped.actuators.bundle import BS_N_ACT
from mckibben_biped.robot.run import (CAPSULE_RADIUS_M, FALL_TORSO_Z_M, SCHEMES, RunConfig, fill_buffers,
                                      initial_state, is_cylinder, pending_mujoco_work)

TASKS = ("walk",)
ACTIONS = ("torque", "residual")
G = 9.81
TORSO_Z0_M = 0.90   # the torso body's height at qpos 0 (rootz = 0): mjcf/biped.xml


class BipedPhysics(dm_mujoco.Physics):
    """dm_control Physics of the biped on the package's compiled callbacks.

    Build it with `BipedPhysics.from_robot(robot, compiled=True)`. Named accessors work as in
    any dm_control physics (`physics.named.data.qpos["knee_r"]`); the methods below read
    what this robot adds: pressures, active fibers, foot forces, the ledger.
    """

    robot: robot_model.RobotModel = None
    _held = False   # inside bound(): the callbacks stay installed between steps

    @classmethod
    def from_robot(cls, robot: robot_model.RobotModel, compiled: bool = True) -> "BipedPhysics":
        # Compiled from the same file as robot.model, so every id and address agrees with it;
        # no callback is installed while it compiles (robot/binding.py).
        physics = cls.from_xml_path(str(robot.path))
        physics.robot = robot
        # the raw MuJoCo structs: the readings below index them directly (dm_control's
        # wrapper attributes cost microseconds each, and an env step reads a dozen)
        physics._m, physics._d = m, d = physics.model.ptr, physics.data.ptr
        physics.buffers = L.Buffers(m.nu, m.nbody, log_cap=1)
        physics.binding = Binding(m, d, physics.buffers, compiled=compiled)
        # index arrays, computed once: each reading is then one numpy take
        physics._qadr, physics._dadr = robot.joint_qadr.copy(), robot.joint_dofadr.copy()
        physics._act_muscle = robot.muscle_act.ravel().copy()   # rows of buffers.PSTATE
        physics._act_cyl = robot.cylinder_act.copy()
        physics._touch = np.array(robot.touch_adr)
        physics._legs = robot.leg_bodies[[0, 1, 3, 4]].copy()
        physics._root = robot.root_qadr.copy()
        return physics

    def step(self, nstep: int = 1) -> None:
        """nstep physics steps under the package's callbacks (installed for these steps only,
        unless inside `bound()`)."""
        buf = self.buffers
        buf.S[L.S_LOG_BASE] = buf.S[L.S_STEP] + nstep - 1   # the log row holds the last sub-step
        with self.check_invalid_state():
            if self._held:
                mujoco.mj_step(self._m, self._d, nstep)
            else:
                with self.binding:
                    mujoco.mj_step(self._m, self._d, nstep)

    @contextlib.contextmanager
    def bound(self):
        """Hold the callbacks installed over many steps (a rollout), instead of per step.

        Saves the install and restore (tens of microseconds) per environment step. Inside it,
        no other model can be bound in this process, and a reset (whose forward pass would run
        a control step) is refused.
        """
        with self.binding:
            self._held = True
            try:
                yield self
            finally:
                self._held = False

    def after_reset(self):
        if self._held:
            raise RuntimeError("BipedPhysics: reset inside bound(); leave it first (its forward pass "
                               "would run a control step and charge the ledger)")
        super().after_reset()

    # -- named readings (SI) ---------------------------------------------------------------
    def joint_angles(self) -> np.ndarray:
        """Joint angles, rad, JOINTS order (hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l)."""
        return self._d.qpos[self._qadr]

    def joint_velocities(self) -> np.ndarray:
        """Joint angular velocities, rad/s, JOINTS order."""
        return self._d.qvel[self._dadr]

    def pressures(self, actuation: str) -> np.ndarray:
        """Muscle manifold pressures (12, Pa, joint then flexor/extensor), or cylinder pressure
        differences (6, Pa): the pressure states the control step integrates."""
        return self.buffers.PSTATE[self._act_cyl if is_cylinder(actuation) else self._act_muscle]

    def active_fibers(self) -> np.ndarray:
        """Fibers recruited per muscle (12), joint then flexor/extensor."""
        return self.buffers.SB[:, BS_N_ACT].copy()

    def foot_forces(self) -> np.ndarray:
        """Normal ground force on the right and left foot, N (the touch sensors)."""
        return self._d.sensordata[self._touch]

    def torso_velocity(self) -> np.ndarray:
        """Torso velocity, m/s: forward (x) and up (z)."""
        return self._d.qvel[self._root]

    def torso_height(self) -> float:
        """Height of the torso origin (hip level) above the floor, m."""
        return float(self._d.qpos[self._root[1]] + TORSO_Z0_M)

    def supply_energy(self) -> float:
        """Hydraulic supply energy drawn since the episode began, J (the ledger's total)."""
        return float(self.buffers.ACC[:, L.A_SUPPLY].sum())

    def ledger(self) -> dict:
        """The ledger since the episode began, J, over all actuators (robot/layout.ACC_NAMES)."""
        buf = self.buffers
        tot = buf.ACC.sum(axis=0)
        tot[LG.A_MECH_MJ] += float(pending_mujoco_work(self._d, buf).sum())   # as at a run's end
        return {name: float(tot[i]) for i, name in enumerate(L.ACC_NAMES)}

    def fallen(self) -> bool:
        """robot/run.py's fall rule: torso below 0.55 m, or a hip or knee touching the floor."""
        if self.torso_height() < FALL_TORSO_Z_M:
            return True
        return bool(self._d.xpos[self._legs, 2].min() < CAPSULE_RADIUS_M)


class WalkTask(control.Task):
    """Walk forward on the gait's start; see the module docstring for actions and reward."""

    def __init__(self, config: RunConfig, action: str = "torque", power_weight: float | None = None,
                 random=None):
        self.config = config
        self.action = action
        self.cycle = load_gait(config.gait, **config.gait_options())
        self.speed_scale = (config.speed_scale if config.speed_scale is not None
                            else float(self.cycle.meta.get("default_speed_scale", 1.0)))
        self.power_weight = power_weight
        self._random = random if isinstance(random, np.random.RandomState) else np.random.RandomState(random)
        self._ff = None
        self._last = None
        self._lim = None
        self._fresh = None   # the buffers as fill_buffers leaves them: restored on later resets

    @property
    def random(self):
        return self._random

    def _limits(self, physics) -> np.ndarray:
        """Torque bounds, N m: the actuators' design capacity, margin x sizing torque."""
        if self._lim is None:
            r = physics.robot
            self._lim = r.margin * r.sizing_torque_Nm
        return self._lim

    def initialize_episode(self, physics: BipedPhysics):
        import dataclasses
        cfg = dataclasses.replace(self.config, speed_scale=self.speed_scale)
        hip = float(self.cycle.meta.get("hip_height_m", 0.86))
        buf = physics.buffers
        arrays = {k: v for k, v in vars(buf).items() if isinstance(v, np.ndarray)}
        if self._fresh is None:
            # fill_buffers tabulates the feedforward (Pinocchio RNEA over the cycle, ~10 ms); the
            # filled buffers depend only on the config, so later episodes restore a copy
            fill_buffers(buf, physics.robot, self.cycle, cfg, hip)
            self._fresh = {k: v.copy() for k, v in arrays.items()}
        else:
            for k, v in arrays.items():
                np.copyto(v, self._fresh[k])
        initial_state(physics.robot, physics._d, self.cycle, cfg, hip)
        self._ff = buf.T[:, L.T_FF:L.T_FF + 6].copy()     # the gait's feedforward table
        if self.action == "torque":                        # the policy is the whole controller,
            buf.JP[:, L.J_KP] = 0.0                        # balance of the free torso included
            buf.JP[:, L.J_KD] = 0.0
            buf.P[L.BAL_ON] = 0.0
            self._ff[:] = 0.0
        buf.T[:, L.T_FF:L.T_FF + 6] = self._ff
        self._ff_view = buf.T[:, L.T_FF:L.T_FF + 6]
        P = buf.P
        self._table = (int(P[L.TABLE_N]), float(P[L.DT]), float(P[L.RATE]), float(P[L.PHASE0]))
        if self.power_weight is None:
            self.power_weight = 1.0 / (physics.robot.mass_kg * G)
        self._last = (float(physics._d.qpos[0]), physics.supply_energy(), physics._d.time)
        self._reward = 0.0

    def action_spec(self, physics):
        lim = self._limits(physics)
        return specs.BoundedArray((6,), np.float64, -lim, lim,
                                  name="joint_torque_Nm: " + ",".join(JOINTS))

    def before_step(self, action, physics: BipedPhysics):
        lim = self._limits(physics)
        a = np.minimum(np.maximum(action, -lim), lim)
        # The step reads its feedforward from the phase table (interpolating rows i, i + 1 at its
        # phase): the action goes into the rows the coming sub-steps read (a few of the 400; all
        # of them when the number of sub-steps is unknown), on top of the gait's own table for
        # "residual" and of zeros for "torque".
        rows = self._rows_ahead(physics)
        if rows is None:
            np.add(self._ff, a, out=self._ff_view)
        else:
            self._ff_view[rows] = self._ff[rows] + a

    sub_steps: int | None = None   # physics steps per environment step (load() sets it)

    def _rows_ahead(self, physics: BipedPhysics):
        """The table rows the coming sub-steps interpolate between, as a slice (None: all)."""
        if not self.sub_steps:
            return None
        n, dt, rate, phase0 = self._table
        p0 = phase0 + rate * float(physics.buffers.S[L.S_STEP]) * dt
        p0 -= math.floor(p0)
        i0 = int(p0 * n) - 1                                          # a row of margin each side
        i1 = int((p0 + rate * (self.sub_steps - 1) * dt) * n) + 2
        if i0 < 0 or i1 >= n:
            return None     # the window wraps around the cycle's end: write the whole table
        return slice(i0, i1 + 1)

    def after_step(self, physics: BipedPhysics):
        x0, e0, t0 = self._last
        x, e, t = float(physics._d.qpos[0]), physics.supply_energy(), physics._d.time
        dt = t - t0
        self._reward = ((x - x0) - self.power_weight * (e - e0)) / dt if dt > 0 else 0.0
        self._last = (x, e, t)

    def get_observation(self, physics: BipedPhysics):
        obs = collections.OrderedDict()
        obs["joint_angles"] = physics.joint_angles()
        obs["joint_velocities"] = physics.joint_velocities()
        obs["pressures"] = physics.pressures(self.config.actuation)
        if not is_cylinder(self.config.actuation):
            obs["active_fibers"] = physics.active_fibers()
        obs["foot_forces"] = physics.foot_forces()
        obs["torso_velocity"] = physics.torso_velocity()
        obs["torso_height"] = np.array([physics.torso_height()])
        phase = 2 * np.pi * (physics.buffers.P[L.RATE] * physics._d.time % 1.0)
        obs["gait_phase"] = np.array([math.sin(phase), math.cos(phase)])
        return obs

    def get_reward(self, physics):
        return self._reward

    def get_termination(self, physics: BipedPhysics):
        return 0.0 if physics.fallen() else None


_ROBOTS: dict = {}   # one validated RobotModel per (file, compiled): loading sizes the muscles


def load(task: str = "walk", actuation: str = "bundle", *, action: str = "torque", gait: str = "walk",
         fibers: int = 4, supply_psi: float = 300.0, control_timestep: float = 0.01, time_limit: float = 20.0,
         power_weight: float | None = None, model: str | None = None, compiled: bool = True,
         random=None, flat_observation: bool = False) -> control.Environment:
    """The biped as a dm_control environment.

    Parameters
    ----------
    task : str
        "walk" (the only task: walk forward from the gait's first pose).
    actuation : str
        "bundle", "single" or "cylinder".
    action : str
        "torque" (per-joint torque demands, N m) or "residual" (added to the gait's controller).
    gait : str
        The gait whose first pose starts an episode (and whose controller "residual" uses).
    fibers : int
        Fibers per bundle (1 to 16).
    supply_psi : float
        Supply pressure, psi (10 to 400).
    control_timestep : float
        Seconds per environment step, a multiple of the 1 ms physics step.
    time_limit : float
        Episode length, s.
    power_weight : float, optional
        Reward weight of the supply power, (m/s) per W; default 1/(m g).
    model : str, optional
        Another MJCF of the robot (same names as the built-in one).
    compiled : bool
        Compiled callbacks (native speed) or the plain-Python reference ones (slow).
    random : int or numpy.random.RandomState, optional
        Seed of the task's random state (the task itself is deterministic).
    flat_observation : bool
        Concatenate the observations into one vector (dm_control's option).

    Returns
    -------
    dm_control.rl.control.Environment
    """
    if task not in TASKS:
        raise InputError("task", task, " | ".join(TASKS))
    if action not in ACTIONS:
        raise InputError("action", action, " | ".join(ACTIONS))
    if actuation not in SCHEMES:
        raise InputError("actuation", actuation, " | ".join(SCHEMES))
    if not (0.0 < time_limit <= 3600.0):
        raise InputError("time_limit", time_limit, "(0, 3600] s")
    cfg = RunConfig(gait=gait, actuation=actuation, fibers=fibers, supply_Pa=psi_to_Pa(supply_psi), model=model,
                    compiled=compiled).validate()
    if not (0.0 < control_timestep <= 1.0):
        raise InputError("control_timestep", control_timestep, "(0, 1] s, a multiple of the physics step")
    key = (str(model or robot_model.default_model_path()), compiled)
    if key not in _ROBOTS:
        _ROBOTS[key] = robot_model.load(model)
    physics = BipedPhysics.from_robot(_ROBOTS[key], compiled=compiled)
    task = WalkTask(cfg, action, power_weight, random)
    try:
        env = control.Environment(physics, task, control_timestep=control_timestep, time_limit=time_limit,
                                  flat_observation=flat_observation, legacy_step=False)
    except ValueError as e:   # dm_control: not a multiple of the physics step
        raise InputError("control_timestep", control_timestep,
                         f"a multiple of the physics step {physics.timestep():g} s", hint=str(e)) from None
    task.sub_steps = int(round(env.control_timestep() / physics.timestep()))
    return env
