"""A stand-alone MJCF of the robot on MuJoCo's native actuators, for viewers, MJX and dm_control.

The project's own MJCF (mjcf/biped.xml) declares its actuators as plain force actuators
whose force this package's control step computes (its runs compile the model without them
and hand the forces to MuJoCo in qfrc_applied: robot/model.py), so outside this package
its robot has no force and collapses. This generator turns the same declarations into a
variant that needs no callback:

* each muscle becomes a native pressure actuator: ctrl = pressure command (Pa, 0 to the
  supply), act = manifold pressure behind a first-order filter (the valve's 10 ms lag),
  and tension = act (g0 + g1 L), a gain affine in tendon length L, fitted by least squares
  to the equivalent single muscle's force law (actuators/kernels.tuned_force) over the
  joint's range and 10 %-100 % of the supply. The fit's error is returned and documented:
  it is a straight-line fit of a curved law, good for control and learning, not for energy.
  No ledger runs on this model; energy figures come only from the package's own runs;
* each cylinder becomes a native PD position servo (robot/native.servo, the run's gains);
* the keyframe `gait_start` holds the first gait pose with the servos' ctrl set to hold
  it, so the robot stands in MuJoCo's viewer when loaded and reset to the keyframe.

`keyframe_qpos()` generates the pose that the static keyframe in mjcf/biped.xml holds.
"""
from __future__ import annotations

import mujoco
import numpy as np

from mckibben_biped.actuators import kernels as K
from mckibben_biped.gaits import JOINTS, load_gait
from mckibben_biped.robot import model as robot_model
from mckibben_biped.robot.model import DESIGN_SUPPLY_PA
from mckibben_biped.robot.native import filter_dynamics, servo, servo_ctrl
from mckibben_biped.robot.run import RunConfig, initial_state

KEY_NAME = "gait_start"


def keyframe_qpos(robot: robot_model.RobotModel | None = None, gait: str = "walk") -> np.ndarray:
    """qpos of the gait's first pose with the lowest foot corner on the floor (m, rad).

    The same pose a run starts from (robot/run.initial_state), standing still.
    """
    robot = robot or robot_model.load()
    cycle = load_gait(gait)
    d = mujoco.MjData(robot.model)
    cfg = RunConfig(gait=gait, speed_scale=float(cycle.meta.get("default_speed_scale", 1.0)))
    initial_state(robot, d, cycle, cfg, float(cycle.meta.get("hip_height_m", 0.86)))
    return d.qpos.copy()


def fit_muscle_gain(design, joint_range, supply_Pa: float, sign: float, n: int = 41) -> tuple[np.ndarray, dict]:
    """(g0 N/Pa, g1 N/(Pa m)) with tension ~= p (g0 + g1 L) for one muscle, and the fit's error.

    L is the tendon length, sign * r q (flexor sign -1, extensor +1); strain eps = eps0 - L / l0
    as in the run. Error: RMS and max of (fit - law) over the grid, relative to the law's max.
    """
    fib = design.fiber
    fc, ec = fib.blocked_force_fit.as_array(), fib.free_strain_fit.as_array()
    r = design.moment_arm_m
    q = np.linspace(joint_range[0], joint_range[1], n)
    p = np.linspace(0.1, 1.0, n) * supply_Pa
    P, LL = np.meshgrid(p, sign * r * q, indexing="ij")
    eps = design.eps0 - LL / fib.l0_m
    F = np.vectorize(lambda pp, ee: K.tuned_force(pp, ee, fib.r0_m, fib.alpha0_rad, fc, ec))(P, eps)
    A = np.stack([P.ravel(), (P * LL).ravel()], axis=1)
    g, *_ = np.linalg.lstsq(A, F.ravel(), rcond=None)
    err = A @ g - F.ravel()
    scale = float(F.max())
    return g, {"rms_rel": float(np.sqrt(np.mean(err ** 2)) / scale), "max_rel": float(np.abs(err).max() / scale),
               "max_force_N": scale}


def native_spec(path=None, supply_Pa: float = DESIGN_SUPPLY_PA, gait: str = "walk"):
    """(MjSpec of the native variant, fit report per muscle). See the module docstring."""
    robot = robot_model.load(path)
    supply = supply_Pa
    spec = mujoco.MjSpec.from_file(str(robot.path))
    fits = {}
    for act in spec.actuators:
        if act.name.endswith("_cylinder"):
            servo(act)
            continue
        jn, side = act.name.rsplit("_", 1)
        j = JOINTS.index(jn)
        design = robot.muscles[2 * j + (0 if side == "flexor" else 1)]
        g, err = fit_muscle_gain(design, robot.joint_range[j], supply, -1.0 if side == "flexor" else 1.0)
        fits[act.name] = {"g0_N_per_Pa": float(g[0]), "g1_N_per_Pa_m": float(g[1]), **err}
        gain = np.zeros(10)
        gain[0], gain[1] = -g[0], -g[1]   # a tendon actuator pulls with negative force
        filter_dynamics(act)
        act.gaintype = mujoco.mjtGain.mjGAIN_AFFINE
        act.biastype = mujoco.mjtBias.mjBIAS_NONE
        act.gainprm = gain
        act.biasprm = np.zeros(10)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = np.array([0.0, supply])
    m = spec.compile()
    q = keyframe_qpos(robot, gait)
    ctrl = servo_ctrl(m, q[robot.joint_qadr])
    keys = [k for k in spec.keys if k.name == KEY_NAME]
    key = keys[0] if keys else spec.add_key(name=KEY_NAME)
    key.qpos = q
    key.qvel = np.zeros(m.nv)
    key.ctrl = ctrl
    key.act = ctrl.copy()   # the servos' filter state starts at its command: no start-up jerk
    return spec, fits


def native_mjcf_xml(path=None, supply_Pa: float = DESIGN_SUPPLY_PA, gait: str = "walk") -> tuple[str, dict]:
    """(the native variant as MJCF text, the muscle fit report). Writing it is the caller's:
    the command line claims and writes the file (tools/cli/mjcf.py)."""
    spec, fits = native_spec(path, supply_Pa, gait)
    spec.compile()
    return spec.to_xml(), fits


__all__ = ["keyframe_qpos", "fit_muscle_gain", "native_spec", "native_mjcf_xml", "KEY_NAME"]
