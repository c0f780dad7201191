"""The environment and the step's ownership of qfrc_applied at the joint dofs: the run model
has no MuJoCo actuators, so the step hands its forces over there (robot/step_logic.hand_over)."""
from __future__ import annotations

import mckibben_biped  # noqa: F401 - first: it picks MuJoCo's GL backend before mujoco is imported
import mujoco
import numpy as np
import pytest

from mckibben_biped import env as E
from mckibben_biped.robot import layout as L
from mckibben_biped.robot.binding import BindingError


def _stepped_env(n: int):
    """A walking environment after its reset and n zero-action steps (the hand-over in place)."""
    env = E.load(time_limit=0.5)
    env.reset()
    for _ in range(n):
        env.step(np.zeros(6))
    return env


def test_disabled_actuation_steps_without_the_last_hand_over():
    """With mjDSBL_ACTUATION MuJoCo runs no control callback but still adds qfrc_applied:
    the physics takes the last hand-over back, so the robot moves as with no actuator force
    (the same step of a copy whose joint dofs' qfrc_applied is zero), the work of the step
    already taken stays in the ledger, and actuated steps then resume unchecked."""
    env = _stepped_env(5)
    ph = env.physics
    m, d = ph.model.ptr, ph.data.ptr
    dadr = ph.robot.joint_dofadr
    assert np.abs(d.qfrc_applied[dadr]).max() > 1.0   # a hand-over to take back
    mech = ph.ledger()["mechanical_applied"]
    mech_int = ph.ledger()["mechanical_integrated"]
    ref = mujoco.MjData(m)
    mujoco.mj_copyData(ref, m, d)
    ref.qfrc_applied[dadr] = 0.0
    steps = ph.buffers.S[L.S_STEP]
    flags = m.opt.disableflags
    m.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    try:
        ph.step(3)
        saved = mujoco.get_mjcb_control()
        mujoco.set_mjcb_control(None)
        try:
            mujoco.mj_step(m, ref, nstep=3)
        finally:
            mujoco.set_mjcb_control(saved)
    finally:
        m.opt.disableflags = flags
    assert ph.buffers.S[L.S_STEP] == steps   # no control step ran
    np.testing.assert_array_equal(d.qfrc_applied[dadr], 0.0)
    np.testing.assert_array_equal(d.qpos, ref.qpos)
    assert ph.ledger()["mechanical_applied"] == pytest.approx(mech, rel=1e-12, abs=1e-12)
    # the last actuated step's integrated work was booked at the qvel MuJoCo integrated it
    # with, before the disabled steps changed qvel: the same as the ledger read before them
    assert ph.ledger()["mechanical_integrated"] == pytest.approx(mech_int, rel=1e-12, abs=1e-12)
    env.step(np.zeros(6))   # actuated again: no write between steps is reported
    assert ph.buffers.S[L.S_STEP] > steps and np.abs(d.qfrc_applied[dadr]).max() > 1.0
    env.close()


def test_a_write_at_an_actuated_dof_between_env_steps_is_caught():
    """The step owns qfrc_applied at the joint dofs: a push written there between env steps
    raises BindingError at the next step; a push at the root's dofs does not."""
    env = E.load(time_limit=0.5)
    env.reset()
    env.step(np.zeros(6))
    d = env.physics.data.ptr
    d.qfrc_applied[0] = 4.0   # the root's x: free for a push
    env.step(np.zeros(6))
    d.qfrc_applied[int(env.physics.robot.joint_dofadr[2])] += 10.0
    with pytest.raises(BindingError, match="qfrc_applied at an actuated joint dof"):
        env.step(np.zeros(6))
    env.close()


def test_a_physics_reset_then_a_step_is_not_taken_for_a_write_between_steps():
    """dm_control's own reset (mj_resetData zeroes qfrc_applied) forgets the kept hand-over:
    the next steps run, and their hand-over is there again."""
    env = _stepped_env(3)
    ph = env.physics
    dadr = ph.robot.joint_dofadr
    assert np.abs(ph.data.ptr.qfrc_applied[dadr]).max() > 1.0
    ph.reset()
    assert np.all(ph.data.ptr.qfrc_applied[dadr] == 0.0)
    ph.step(2)   # raised BindingError when the kept torques outlived the reset
    assert np.abs(ph.data.ptr.qfrc_applied[dadr]).max() > 1.0
    env.close()


def test_a_push_at_a_joint_dof_survives_disabled_actuation_and_is_reported_after():
    """With actuation disabled only the step's own hand-over is taken back: a push written at a
    joint dof stays in qfrc_applied while MuJoCo steps, and the first actuated step reports it."""
    env = _stepped_env(3)
    ph = env.physics
    m, d = ph.model.ptr, ph.data.ptr
    knee = int(ph.robot.joint_dofadr[1])
    d.qfrc_applied[knee] += 7.0
    flags = m.opt.disableflags
    m.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    try:
        ph.step(2)
        assert d.qfrc_applied[knee] == 7.0
    finally:
        m.opt.disableflags = flags
    with pytest.raises(BindingError, match="qfrc_applied at an actuated joint dof"):
        env.step(np.zeros(6))
    env.close()


def test_episode_integrated_work_is_torque_times_joint_displacement():
    """An environment episode's ledger has a walk's terms (tests/robot/test_energy_balance.py):
    mechanical_integrated, each step's torques tau_k times the qvel MuJoCo integrated them with,
    booked a step late, and the last step's added by the ledger at the episode's end, equals
    sum tau_k (q_{k+1} - q_k) from MuJoCo's qpos (semi-implicit Euler moves q by qvel_{k+1} dt):
    to rounding, 1e-9 relative. The last step's term alone is far above that, so a ledger that
    left it out fails."""
    env = E.load(time_limit=0.5)
    env.reset()
    ph = env.physics
    d = ph.data.ptr
    qa = ph.robot.joint_qadr
    q = [d.qpos[qa].copy()]
    tau = []
    env.step(np.full(6, 0.3))   # an action the following steps keep: the task wrote it
    # the env step's own sub-steps are not seen one by one: the sum starts after them, from the
    # ledger read there (which books their last step's pending work as the episode's end would)
    w0 = ph.ledger()["mechanical_integrated"]
    q = [d.qpos[qa].copy()]
    for _ in range(40):
        ph.step(1)
        tau.append(ph.buffers.S[L.S_QFRC0:L.S_QFRC0 + 6].copy())
        q.append(d.qpos[qa].copy())
    w = sum(float(t @ (q[k + 1] - q[k])) for k, t in enumerate(tau))
    last = float(tau[-1] @ (q[-1] - q[-2]))
    assert abs(last) > 1e-6 * abs(w) > 0.0
    assert ph.ledger()["mechanical_integrated"] - w0 == pytest.approx(w, rel=1e-9)
    env.close()
