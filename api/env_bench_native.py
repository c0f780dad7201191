"""The native reference of the package environment, for api/env_bench.py: the same MJCF on
MuJoCo's native actuators (robot/native_model.py's variant: each muscle a native pressure
actuator, ctrl = pressure command behind the valve's first-order lag; each cylinder a joint
torque motor, the cylinder's gear, no dynamics), under the same dm_control `Environment`
harness, control timestep, observation set (active fibers read as zeros, one compiled read
into one vector), reward and fall check. Its action is the same: the joint torques go to the
motors, the pressure commands to the native muscles (the recruitment levels have no native
counterpart and are dropped).
"""
from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_env import specs

from mckibben_biped import env as E
from mckibben_biped.actuators.kernels import jit
from mckibben_biped.gaits import JOINTS
from mckibben_biped.actuators import ledger as LG
from mckibben_biped.robot import env_step as ES
from mckibben_biped.robot import native_model


@jit
def _native_write(mode, action, lo, hi, ctrl, cyl, gear, muscles):
    """The action into the native model's ctrl: joint torques onto the motors (mode 0), or
    the 12 pressure commands onto the native muscles (mode 1)."""
    if mode == 1:
        for k in range(12):
            ctrl[muscles[k]] = ES.clip(action[k], lo[k], hi[k])
        return
    for j in range(6):
        ctrl[cyl[j]] = ES.clip(action[j], lo[j], hi[j]) / gear[j]


class NativeTask(control.Task):
    """The walk task's action, observations, reward and fall check on the native variant."""

    def __init__(self, physics, mode: int, lo, hi, power_weight: float, rate: float, muscle_obs: bool,
                 torso_z0: float):
        m = physics.model.ptr
        self._random = np.random.RandomState(0)
        self.mode, self.lo, self.hi = mode, lo, hi
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINTS]
        self.cyl = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{j}_cylinder") for j in JOINTS])
        self.muscles = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{j}_{s}")
                                 for j in JOINTS for s in ("flexor", "extensor")])
        self.gear = m.actuator_gear[self.cyl, 0].copy()
        self.muscle_actadr = m.actuator_actadr[self.muscles].astype(np.int64)
        touch = [m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"foot_{s}_touch")] for s in "rl"]
        root = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in ("rootx", "rootz")]
        legs = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{b}_{s}") for s in "rl" for b in ("thigh", "shank")]
        d = self.d = physics.data.ptr   # the raw MjData, bound once as the package task binds its arrays
        self.ctrl = d.ctrl
        self.layout = E._OBS_MUSCLE if muscle_obs else E._OBS_CYLINDER
        self.size = sum(n for _, n in self.layout)
        act_adr = self.muscle_actadr if muscle_obs else np.zeros(6, np.int64)   # cylinders: no pressure state
        self.read = (d.qpos, d.qvel, d.act, d.sensordata, d.xpos, np.zeros((12, 1 + E.BS_N_ACT)),
                     np.zeros((1, LG.ACC_COLS)), rate, m.jnt_qposadr[jid].astype(np.int64),
                     m.jnt_dofadr[jid].astype(np.int64), act_adr, np.array(touch, np.int64),
                     np.array(legs, np.int64), np.array(root, np.int64))
        self.power_weight = power_weight
        self.torso_z0 = torso_z0
        self.last = np.zeros(3)
        self.out = None

    def initialize_episode(self, physics):
        mujoco.mj_resetDataKeyframe(physics.model.ptr, physics.data.ptr, 0)
        self.out = None

    def action_spec(self, physics):
        return specs.BoundedArray(self.lo.shape, np.float64, self.lo, self.hi)

    def before_step(self, action, physics):
        _native_write(self.mode, np.asarray(action, dtype=np.float64), self.lo, self.hi, self.ctrl,
                      self.cyl, self.gear, self.muscles)

    def _reading(self, physics):
        out = np.empty(self.size)
        r, f = ES.read_out(out, self.layout is E._OBS_MUSCLE, *self.read, self.d.time, self.last,
                           self.power_weight, self.torso_z0, E.FALL_TORSO_Z_M, E.CAPSULE_RADIUS_M)
        self.out = (out, r, f)

    def after_step(self, physics):
        self._reading(physics)

    def get_observation(self, physics):
        if self.out is None:
            self._reading(physics)
        return E.observation_dict(self.out[0], self.layout)

    def get_reward(self, physics):
        return self.out[1]

    def get_termination(self, physics):
        return 0.0 if self.out[2] else None


def native_env(env: control.Environment) -> control.Environment:
    """The native reference of a package environment: same timestep, action and observations."""
    spec, _ = native_model.native_spec()
    for act in spec.actuators:
        if act.name.endswith("_cylinder"):   # a joint torque motor: ctrl = torque / gear
            act.dyntype = mujoco.mjtDyn.mjDYN_NONE
            act.actdim = 0
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.biastype = mujoco.mjtBias.mjBIAS_NONE
            g = np.zeros(10)
            g[0] = 1.0
            act.gainprm = g
            act.biasprm = np.zeros(10)
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for k in spec.keys:
        k.ctrl = np.zeros(len(spec.actuators))
        k.act = np.zeros(12)   # the 12 muscles keep their pressure state; the motors have none
    physics = dm_mujoco.Physics.from_xml_string(spec.to_xml())
    task = env.task
    spec_a = env.action_spec()
    muscle_obs = "active_fibers" in env.observation_spec()
    ntask = NativeTask(physics, 1 if task.action == "muscle" else 0, spec_a.minimum, spec_a.maximum,
                       task.power_weight, ES.gait_rate(env.physics.buffers), muscle_obs,
                       env.physics.robot.torso_rest_z_m)
    return control.Environment(physics, ntask, control_timestep=env.control_timestep(), time_limit=float("inf"),
                               legacy_step=False)

