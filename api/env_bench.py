"""Speed of the dm_control environment, as ratios against native MuJoCo actuators in one process.

`python -m mckibben_biped.env_bench [--json F]` runs a 1,000-step random-action rollout
(uniform over the action spec, reset on every fall) of `env.load()` and of a reference
environment: the same MJCF on native `general` actuators as joint torque motors (the
cylinders' gear, unit gain, no dynamics), under the same dm_control harness, the same
random torques and the same observations. Both robots fall under random torques, so both
step the same kind of contact-rich states; the ratio shows what the package's callbacks and
task code cost beyond MuJoCo's native actuators. Also reported: the bare `mj_step(nstep)`
rate of the native variant standing (the `mckibben bench` reference), whose states are cheaper.
Each figure is the best of `repeats` rollouts. Ratios, not absolute rates, compare machines.
"""
from __future__ import annotations

import argparse
import collections
import json
import time

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_env import specs

from mckibben_biped import env as E
from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot import native_model


def rollout_rate(env, steps: int = 1000, seed: int = 0, repeats: int = 3, hold: bool = False) -> dict:
    """Physics steps per second over a random-action rollout (best of `repeats`), and the falls."""
    spec = env.action_spec()
    acts = np.random.default_rng(seed).uniform(spec.minimum, spec.maximum, size=(steps,) + spec.shape)
    nsub = int(round(env.control_timestep() / env.physics.timestep()))
    best, falls = np.inf, 0
    for _ in range(repeats):
        env.reset()
        falls = 0
        t0 = time.perf_counter()
        i = 0
        while i < steps:
            ctx = env.physics.bound() if hold else _Null()
            with ctx:
                while i < steps:
                    ts = env.step(acts[i])
                    i += 1
                    if ts.last():
                        falls += 1
                        break
            if i < steps and ts.last():
                env.reset()
        best = min(best, time.perf_counter() - t0)
    return {"physics_steps_per_s": steps * nsub / best, "falls": falls, "env_steps": steps, "sub_steps": nsub}


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


class _TorqueTask(control.Task):
    """Reference: joint torque motors on the native variant, the walk task's readings and end."""

    def __init__(self, lim):
        self._random = np.random.RandomState(0)
        self.lim = lim

    def initialize_episode(self, physics):
        m, d = physics.model.ptr, physics.data.ptr
        mujoco.mj_resetDataKeyframe(m, d, 0)
        self.gear = np.array([m.actuator_gear[self.cyl[j], 0] for j in range(6)])

    def action_spec(self, physics):
        return specs.BoundedArray((6,), np.float64, -self.lim, self.lim)

    def before_step(self, action, physics):
        physics.data.ptr.ctrl[self.cyl] = np.minimum(np.maximum(action, -self.lim), self.lim) / self.gear

    def get_observation(self, physics):
        d = physics.data.ptr
        obs = collections.OrderedDict()
        obs["joint_angles"] = d.qpos[self.qadr]
        obs["joint_velocities"] = d.qvel[self.dadr]
        obs["pressures"] = d.act[self.muscle_actadr]
        obs["foot_forces"] = d.sensordata[:2]
        obs["torso_velocity"] = d.qvel[:2]
        obs["torso_height"] = np.array([d.qpos[1] + E.TORSO_Z0_M])
        obs["gait_phase"] = np.array([np.sin(d.time), np.cos(d.time)])
        return obs

    def get_reward(self, physics):
        return float(physics.data.ptr.qvel[0])

    def get_termination(self, physics):
        d = physics.data.ptr
        low = d.qpos[1] + E.TORSO_Z0_M < E.FALL_TORSO_Z_M or d.xpos[self.legs, 2].min() < E.CAPSULE_RADIUS_M
        return 0.0 if low else None


def native_torque_env(path: str, control_timestep: float, lim) -> control.Environment:
    spec, _ = native_model.native_spec()
    for act in spec.actuators:
        if act.name.endswith("_cylinder"):
            act.dyntype = mujoco.mjtDyn.mjDYN_NONE
            act.actdim = 0
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.biastype = mujoco.mjtBias.mjBIAS_NONE
            g = np.zeros(10)
            g[0] = 1.0
            act.gainprm = g
            act.biasprm = np.zeros(10)
    for k in spec.keys:
        k.ctrl = np.zeros(len(spec.actuators))
        k.act = np.zeros(12)   # the 12 muscles keep their pressure state; the motors have none
    physics = dm_mujoco.Physics.from_xml_string(spec.to_xml())
    m = physics.model.ptr
    task = _TorqueTask(lim)
    task.cyl = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{j}_cylinder") for j in JOINTS])
    task.qadr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in JOINTS])
    task.dadr = np.array([m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in JOINTS])
    muscles = [a for a in range(m.nu) if a not in set(task.cyl)]
    task.muscle_actadr = m.actuator_actadr[muscles]
    task.legs = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{b}_{s}") for s in "rl"
                          for b in ("thigh", "shank")])
    return control.Environment(physics, task, control_timestep=control_timestep, time_limit=20.0,
                               legacy_step=False)


def bare_native_rate(steps: int = 10000, repeats: int = 3) -> float:
    spec, _ = native_model.native_spec()
    m = spec.compile()
    d = mujoco.MjData(m)
    best = np.inf
    for _ in range(repeats):
        mujoco.mj_resetDataKeyframe(m, d, 0)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=steps)
        best = min(best, time.perf_counter() - t0)
    return steps / best


def run(control_timestep: float = 0.01, actuations=("bundle", "single", "cylinder"), repeats: int = 5) -> dict:
    """Each repeat runs every environment once, in turn, so that a disturbance on a shared
    machine hits them alike; each figure is its environment's best repeat."""
    out = {"control_timestep_s": control_timestep, "repeats": repeats}
    envs = {a: E.load(actuation=a, control_timestep=control_timestep) for a in actuations}
    first = envs[actuations[0]]
    first.reset()
    lim = first.task._limits(first.physics)
    cases = {"native_torque_env": (native_torque_env(None, control_timestep, lim), False)}
    for a, env in envs.items():
        cases[a] = (env, False)
        cases[f"{a}_held"] = (env, True)
    best: dict = {}
    for _ in range(repeats):
        for name, (env, hold) in cases.items():
            r = rollout_rate(env, repeats=1, hold=hold)
            if name not in best or r["physics_steps_per_s"] > best[name]["physics_steps_per_s"]:
                best[name] = r
    ref = best["native_torque_env"]["physics_steps_per_s"]
    out["native_torque_env"] = best["native_torque_env"]
    out["bare_native_steps_per_s"] = bare_native_rate()
    for a in envs:
        r, h = best[a], best[f"{a}_held"]
        out[a] = {"per_step_binding": r, "held_binding": h,
                  "ratio_vs_native_env": r["physics_steps_per_s"] / ref,
                  "ratio_vs_native_env_held": h["physics_steps_per_s"] / ref,
                  "ratio_vs_bare_native": r["physics_steps_per_s"] / out["bare_native_steps_per_s"]}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m mckibben_biped.env_bench", description=__doc__.splitlines()[0])
    p.add_argument("--control-timestep", type=float, default=0.01)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    out = run(args.control_timestep)
    if args.json:
        from mckibben_biped.tools.io.files import write_json
        write_json(args.json, out)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
