"""The run model has no MuJoCo actuators: the control step computes each actuator's length and
velocity from its tendon or joint and hands the forces to MuJoCo through qfrc_applied.

Each check compares against MuJoCo's own actuators: the MJCF compiled as written (its
<actuator> declarations as MuJoCo force actuators, force = ctrl), in the same state."""
import mujoco
import numpy as np
import pytest

from mckibben_biped.gaits import load_gait
from mckibben_biped.robot import layout as L, model as robot_model, step_logic
from mckibben_biped.robot.run import RunConfig, fill_buffers, initial_state
from mckibben_biped.tools import walking


def _declared_model(robot):
    """The MJCF as written, with MuJoCo's actuators, and the run model's boom settings."""
    md = mujoco.MjModel.from_xml_path(robot.path)
    md.jnt_stiffness[:] = robot.model.jnt_stiffness
    md.dof_damping[:] = robot.model.dof_damping
    return md


def _walked(actuation, steps=300):
    """A runner after `steps` steps of the default walk (the run model's MjData mid-gait)."""
    r = walking.runner(None)
    cyc = load_gait("walk")
    cfg = RunConfig(actuation=actuation, duration_s=1.0, speed_scale=1.0)
    fill_buffers(r.buf, r.robot, cyc, cfg, 0.84)
    initial_state(r.robot, r.d, cyc, cfg, 0.84)
    with r.binding:
        mujoco.mj_step(r.robot.model, r.d, nstep=steps)
    return r


def _same_state(md, dd, d):
    for name in ("qpos", "qvel", "qacc_warmstart"):
        getattr(dd, name)[:] = getattr(d, name)
    dd.time = d.time


def test_the_run_model_has_no_mujoco_actuators_and_18_declared():
    robot = robot_model.load()
    assert robot.model.nu == 0 and robot.model.na == 0 and robot.nact == L.NACT == 18
    md = _declared_model(robot)
    assert md.nu == 18 and robot.actuator_names == tuple(md.actuator(a).name for a in range(md.nu))
    assert robot.model.ntendon == md.ntendon == 12   # the muscles still act through their tendons
    np.testing.assert_array_equal(robot.act_gear, md.actuator_gear[:, 0])


@pytest.mark.parametrize("actuation", ["bundle", "cylinder"])
def test_lengths_and_velocities_are_mujocos_bit_for_bit(actuation):
    """actuator_kinematics on the run model's MjData against MuJoCo's actuator_length and
    actuator_velocity of the declared model in the same state, mid-walk."""
    r = _walked(actuation)
    md = _declared_model(r.robot)
    dd = mujoco.MjData(md)
    _same_state(md, dd, r.d)
    mujoco.mj_forward(md, dd)
    mujoco.mj_forward(r.robot.model, r.d)   # no callback installed: the state's own tendons
    alen, avel = np.full(18, np.nan), np.full(18, np.nan)
    step_logic.actuator_kinematics.py_func(r.d.qpos, r.d.qvel, r.d.ten_length, r.d.ten_velocity, r.buf.AP, alen, avel)
    assert np.abs(avel).min() > 0.0   # every joint moving: the comparison says something
    np.testing.assert_array_equal(alen, dd.actuator_length)
    np.testing.assert_array_equal(avel, dd.actuator_velocity)
    # and the compiled step's own, from the last step (the state before it was integrated)
    assert np.all(np.isfinite(r.buf.ALEN)) and np.abs(r.buf.ALEN - alen).max() < 1e-2


@pytest.mark.parametrize("actuation", ["bundle", "cylinder", "all"])
def test_qfrc_applied_gives_mujocos_qacc_bit_for_bit(actuation):
    """The same state and the same forces: the declared model with ctrl = the step's forces,
    the run model with the step's hand-over in qfrc_applied. qfrc_applied equals MuJoCo's
    qfrc_actuator and qacc (and the contact forces the touch sensors read) are equal, bit for
    bit. 'all': every actuator's force nonzero at once (both schemes' on one joint)."""
    r = _walked("bundle" if actuation == "all" else actuation)
    force = r.buf.FORCE.copy()
    if actuation == "all":
        force = np.random.default_rng(3).uniform(-900.0, 900.0, 18)
        step_logic.hand_over.py_func(force, r.buf.AP, r.buf.JP, r.d.qfrc_applied, r.buf.S.copy())
    active = r.robot.muscle_act.ravel() if actuation != "cylinder" else r.robot.cylinder_act
    assert np.abs(force[active]).min() > 0.0
    md = _declared_model(r.robot)
    dd = mujoco.MjData(md)
    _same_state(md, dd, r.d)
    dd.ctrl[:] = force
    mujoco.mj_forward(md, dd)
    mujoco.mj_forward(r.robot.model, r.d)
    np.testing.assert_array_equal(r.d.qfrc_applied, dd.qfrc_actuator)
    np.testing.assert_array_equal(r.d.qacc, dd.qacc)
    np.testing.assert_array_equal(r.d.sensordata, dd.sensordata)
    # and a whole step from there (no callback installed: the same forces stay applied)
    q0 = r.d.qpos.copy()
    mujoco.mj_step(md, dd, nstep=3)
    mujoco.mj_step(r.robot.model, r.d, nstep=3)
    assert not np.array_equal(r.d.qpos, q0)
    for name in ("qpos", "qvel", "qacc"):
        np.testing.assert_array_equal(getattr(r.d, name), getattr(dd, name))
    _same_state(md, dd, r.d)
    mujoco.mj_forward(md, dd)
    mujoco.mj_forward(r.robot.model, r.d)
    # a wrong sum is seen: one muscle's force handed over with the other sign
    wrong = force.copy()
    wrong[0] = -wrong[0] if wrong[0] else 100.0
    step_logic.hand_over.py_func(wrong, r.buf.AP, r.buf.JP, r.d.qfrc_applied, r.buf.S.copy())
    mujoco.mj_forward(r.robot.model, r.d)
    assert not np.array_equal(r.d.qacc, dd.qacc)


def test_a_step_leaves_the_unactuated_dofs_qfrc_applied_alone():
    """The step owns qfrc_applied at the six joint dofs only: a push on the root stays."""
    r = walking.runner(None)
    cyc = load_gait("walk")
    cfg = RunConfig(actuation="bundle", duration_s=1.0, speed_scale=1.0)
    fill_buffers(r.buf, r.robot, cyc, cfg, 0.84)
    initial_state(r.robot, r.d, cyc, cfg, 0.84)
    r.d.qfrc_applied[:3] = (1.5, -2.0, 0.25)
    with r.binding:
        mujoco.mj_step(r.robot.model, r.d, nstep=20)
    np.testing.assert_array_equal(r.d.qfrc_applied[:3], (1.5, -2.0, 0.25))
    expect = np.zeros(r.robot.model.nv)
    for a in range(18):
        expect[r.robot.act_dofadr[a]] += r.robot.act_moment[a] * r.buf.FORCE[a]
    np.testing.assert_array_equal(r.d.qfrc_applied[r.robot.joint_dofadr], expect[r.robot.joint_dofadr])
    assert np.abs(expect).max() > 10.0
