"""The dm_control environment's physics: its own copy of the run model, and the boom's pitch
settings on it."""
from __future__ import annotations

import mckibben_biped  # noqa: F401 - first: it picks MuJoCo's GL backend before mujoco is imported
import mujoco
import numpy as np
import pytest
from dm_control.rl import control

from mckibben_biped import env as E
from mckibben_biped.robot import layout as L
from mckibben_biped.robot.run import RunConfig

pytestmark = pytest.mark.usefixtures("nothing_left_installed")


def test_the_physics_has_its_own_copy_of_the_run_model_with_the_boom_its_buffers_hold():
    """BipedPhysics copies robot.model (it edits its model; environments share a RobotModel). A
    copy carries what a run left on robot.model: here a locked boom's pitch spring and damper
    (run_setup._set_boom). The environment's first episode sets them as its buffers do (free
    pitch) on its own model only: robot.model, which other users of the robot hold, keeps what
    they left; the physics' model is otherwise the file's run model, byte for byte."""
    from mckibben_biped.robot import model as robot_model

    def saved(m):
        out = np.zeros(mujoco.mj_sizeModel(m), dtype=np.uint8)
        mujoco.mj_saveModel(m, None, out)
        return out

    robot = robot_model.load()
    fresh = saved(robot_model.load().model)
    m = robot.model
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "rooty")
    m.jnt_stiffness[j], m.dof_damping[m.jnt_dofadr[j]] = 2.0e4, 300.0   # as a locked run leaves them
    physics = E.BipedPhysics.from_robot(robot)
    assert physics._m is not m and physics._m.jnt_stiffness[j] == 2.0e4
    env = control.Environment(physics, E.WalkTask(RunConfig(actuation="bundle", duration_s=0.1), "residual"),
                              control_timestep=0.01, time_limit=0.1, legacy_step=False)
    env.reset()
    own = physics._m
    assert own.jnt_stiffness[j] == physics.buffers.P[L.BOOM_K] == 0.0
    assert own.dof_damping[own.jnt_dofadr[j]] == physics.buffers.P[L.BOOM_B] == 0.0
    assert m.jnt_stiffness[j] == 2.0e4 and m.dof_damping[m.jnt_dofadr[j]] == 300.0
    np.testing.assert_array_equal(saved(own), fresh)
    own.opt.timestep *= 2.0   # an edit of the physics' model stays there
    assert m.opt.timestep == own.opt.timestep / 2.0
    env.close()


def test_a_locked_boom_environment_integrates_its_own_spring():
    """boom_pitch="locked": the physics' own model, which MuJoCo integrates, gets the boom's stiff
    pitch spring and damper, and balance is off; a free one's gets none. Each is set on that
    physics' model only: robot.model, shared by both, is left as loaded (no spring), and the
    locked one keeps its spring after the free one's reset and its own later resets. Held by the
    spring, the torso's pitch stays within 0.01 rad over 0.2 s of zero residual."""
    from mckibben_biped.robot import balance
    from mckibben_biped.robot import model as robot_model

    robot = robot_model.load()
    m = robot.model
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "rooty")
    shared = (float(m.jnt_stiffness[j]), float(m.dof_damping[m.jnt_dofadr[j]]))
    assert shared == (0.0, 0.0)   # the file's boom: free

    def env_for(boom):
        return control.Environment(E.BipedPhysics.from_robot(robot),
                                   E.WalkTask(RunConfig(actuation="bundle", duration_s=0.2, boom_pitch=boom), "residual"),
                                   control_timestep=0.01, time_limit=0.2, legacy_step=False)
    locked = env_for("locked")
    locked.reset()
    own, P = locked.physics._m, locked.physics.buffers.P
    assert own.jnt_stiffness[j] == P[L.BOOM_K] == balance.BOOM_K
    assert own.dof_damping[own.jnt_dofadr[j]] == P[L.BOOM_B] == balance.BOOM_B
    assert P[L.BAL_ON] == 0.0
    assert (m.jnt_stiffness[j], m.dof_damping[m.jnt_dofadr[j]]) == shared
    free = env_for("free")
    free.reset()
    fm = free.physics._m
    assert fm.jnt_stiffness[j] == fm.dof_damping[fm.jnt_dofadr[j]] == free.physics.buffers.P[L.BOOM_K] == 0.0
    assert free.physics.buffers.P[L.BAL_ON] == 1.0
    assert (m.jnt_stiffness[j], m.dof_damping[m.jnt_dofadr[j]]) == shared
    assert own.jnt_stiffness[j] == balance.BOOM_K and own.dof_damping[own.jnt_dofadr[j]] == balance.BOOM_B
    q = own.jnt_qposadr[j]
    pitch = []
    ts = locked.reset()
    while not ts.last():
        ts = locked.step(np.zeros(6))
        pitch.append(float(locked.physics._d.qpos[q]))
    assert len(pitch) == 20 and max(map(abs, pitch)) < 0.01, pitch
    assert own.jnt_stiffness[j] == balance.BOOM_K and (m.jnt_stiffness[j], m.dof_damping[m.jnt_dofadr[j]]) == shared
    locked.close()
    free.close()
