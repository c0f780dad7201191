"""The speed reference: the same MJCF with MuJoCo's own native `general` actuators.

User gain/bias/dynamics become fixed gain, affine bias and a first-order filter (the
same act dimension and time constant as the pressure state). The cylinder actuators
become native PD position servos holding the gait's first pose, so the robot stands
on its feet; the muscle actuators stay at zero. No callback and no Python runs per step.
`servo_ctrl_for_torque` instead sets the servos to apply given joint torques at a given
state, so that the model can be started from a walk's state with the forces the walk's own
actuators apply there (the bench's walk-matched reference, tools/bench/native_reference.py).
robot/native_model.py builds the stand-alone variant (muscles fitted, keyframe ctrl) from the
same servo conversion.
"""
from __future__ import annotations

import mujoco
import numpy as np

from mckibben_biped.actuators.valve import ValveParams
from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot.run import GAINS


def filter_dynamics(act) -> None:
    """A first-order filter state with the valve's time constant (the run's pressure lag)."""
    act.dyntype = mujoco.mjtDyn.mjDYN_FILTER
    dyn = np.zeros(10)
    dyn[0] = ValveParams.tau_s
    act.dynprm = dyn


def servo(act) -> None:
    """Turn one MjsActuator (a `<joint>_cylinder`) into a native PD position servo.

    Length = gear q, so gain kp/r^2 and bias (-kp/r^2, -kd/r^2) give a joint torque
    kp (q_target - q) - kd qdot for ctrl = gear q_target: the run's PD gains (robot/run.GAINS).
    """
    joint = act.name[: -len("_cylinder")]
    kp, kd = GAINS[joint.split("_")[0]]
    r = float(act.gear[0])
    gain, bias = np.zeros(10), np.zeros(10)
    gain[0] = kp / r ** 2
    bias[1], bias[2] = -kp / r ** 2, -kd / r ** 2
    filter_dynamics(act)
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    act.gainprm = gain
    act.biasprm = bias


def native_model(path: str) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(path)
    for act in spec.actuators:
        if act.name.endswith("_cylinder"):
            servo(act)
            continue
        filter_dynamics(act)
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm = np.zeros(10)
        act.biasprm = np.zeros(10)
    return spec.compile()


def servo_ctrl(m: mujoco.MjModel, q_pose: np.ndarray) -> np.ndarray:
    """ctrl holding each joint at q_pose (actuator length = gear * q)."""
    ctrl = np.zeros(m.nu)
    for j, jn in enumerate(JOINTS):
        a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{jn}_cylinder")
        ctrl[a] = m.actuator_gear[a, 0] * q_pose[j]
    return ctrl


def servo_ctrl_for_torque(m: mujoco.MjModel, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """ctrl for which the servos (`servo`) apply joint torques tau (N m) at joint angles q and
    rates qd (rad, rad/s; all in JOINTS order), with their filter state at the command: the
    servo torque kp (q_t - q) - kd qd equals tau for the target q_t = q + (tau + kd qd) / kp.
    Held, it is a PD pull towards q_t from there on."""
    kp = np.array([GAINS[jn.split("_")[0]][0] for jn in JOINTS])
    kd = np.array([GAINS[jn.split("_")[0]][1] for jn in JOINTS])
    q, qd, tau = (np.asarray(x, dtype=float) for x in (q, qd, tau))
    return servo_ctrl(m, q + (tau + kd * qd) / kp)
