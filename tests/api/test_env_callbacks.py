"""The dm_control environment's control callback (installed per step, left installed, beside
other code's) and its resets (what a later reset restores and skips)."""
from __future__ import annotations

import mckibben_biped  # noqa: F401 - first: it picks MuJoCo's GL backend before mujoco is imported
import mujoco
import numpy as np
import pytest
from dm_control.rl import control

from mckibben_biped import env as E
from mckibben_biped.actuators.ledger import closure_rel
from mckibben_biped.robot import layout as L

pytestmark = pytest.mark.usefixtures("nothing_left_installed")


def test_a_step_restores_what_was_installed_and_bound_refuses_another_mjdata():
    """A control callback installed by other code is back after each step and never runs
    inside it (ours is installed for that step only). Held (bound()): another MjData stepped
    meanwhile gets no force from our callback, and the block raises when it ends."""
    from mckibben_biped.robot.binding import BindingError
    env = E.load(time_limit=0.5)
    env.reset()
    calls = []

    def foreign(m, d):
        calls.append(d)
    mujoco.set_mjcb_control(foreign)
    try:
        step0 = env.physics.data.time
        ts = env.step(np.zeros(6))
        assert calls == [] and mujoco.get_mjcb_control() is foreign
        assert ts.mid() and env.physics.data.time == pytest.approx(step0 + 0.01)
        assert env.physics.supply_energy() > 0.0   # our step ran: the ledger drew from the supply
    finally:
        mujoco.set_mjcb_control(None)
    env.step(np.zeros(6))   # nothing installed: ours again, and it stays
    assert mujoco.get_mjcb_control() is env.physics._cb
    m = env.physics.model.ptr
    other = mujoco.MjData(m)
    # a pattern at every dof, the actuated joints' included: the refused step writes none of it
    pattern = 0.25 + 0.5 * np.arange(m.nv)
    other.qfrc_applied[:] = pattern
    with pytest.raises(BindingError, match="not bound"):
        with env.physics.bound():
            env.step(np.zeros(6))
            mujoco.mj_step(m, other, nstep=2)
            np.testing.assert_array_equal(other.qfrc_applied, pattern)
    assert mujoco.get_mjcb_control() is env.physics._cb   # as before the block
    env.close()
    assert mujoco.get_mjcb_control() is None


def _rollout(env, acts):
    """Observations and rewards of a rollout from reset, to its end or the actions' end."""
    ts = env.reset()
    seen = []
    for a in acts:
        ts = env.step(a)
        seen.append(np.concatenate([*ts.observation.values(), [ts.reward]]))
        if ts.last():
            break
    return np.array(seen), env.physics.ledger()


@pytest.fixture(scope="module")
def torque_pair():
    return E.load(time_limit=1.0), E.load(time_limit=1.0)


def test_the_steps_are_the_same_however_the_callback_is_installed(torque_pair):
    """Left installed between steps, installed per step beside another callback, or two
    environments taking it from each other step by step: the same actions give bit-identical
    observations, rewards and ledger; a native MjData stepped in between gets nothing from
    ours (as with nothing installed) and raises nothing."""
    a, b = torque_pair
    acts = np.random.default_rng(3).uniform(a.action_spec().minimum, a.action_spec().maximum, (100, 6))
    ref, led = _rollout(a, acts)
    assert len(ref) > 20 and closure_rel(led) < 1e-12
    # per step beside a foreign callback
    mujoco.set_mjcb_control(lambda m, d: None)
    try:
        again, led2 = _rollout(a, acts)
    finally:
        mujoco.set_mjcb_control(None)
    assert np.array_equal(again, ref) and led2 == led
    # two environments alternating, with a native model stepped between their steps
    from mckibben_biped.robot import native_model
    spec, _ = native_model.native_spec()
    nm = spec.compile()
    nd, nd_plain = mujoco.MjData(nm), mujoco.MjData(nm)
    ta, tb = a.reset(), b.reset()
    seen_a, seen_b = [], []
    for act in acts:
        ta, tb = a.step(act), b.step(act)
        mujoco.mj_step(nm, nd, 2)   # reaches our callback, which refuses it
        seen_a.append(np.concatenate([*ta.observation.values(), [ta.reward]]))
        seen_b.append(np.concatenate([*tb.observation.values(), [tb.reward]]))
        if ta.last():
            break
    assert mujoco.get_mjcb_control() is b.physics._cb
    b.close()
    mujoco.mj_step(nm, nd_plain, 2 * len(seen_a))   # nothing installed
    assert np.array_equal(nd.qpos, nd_plain.qpos) and np.array_equal(nd.ctrl, nd_plain.ctrl)
    assert np.array_equal(np.array(seen_a), ref) and np.array_equal(np.array(seen_b), ref)
    assert a.physics.ledger() == led == b.physics.ledger()
    assert a.physics.binding.refused() == 0 and b.physics.binding.refused() == 0


def test_a_control_step_outside_the_steps_is_refused(torque_pair):
    """While the callback sits installed, a raw mj_forward on the physics' MjData runs a control
    step: the next step says so (BindingError) instead of stepping on. physics.forward() runs
    none, and a reset starts clean."""
    from mckibben_biped.robot.binding import BindingError
    env = torque_pair[0]
    ph = env.physics
    env.reset()
    env.step(np.zeros(6))
    before = (ph._count[0], ph.supply_energy(), ph.pressures("bundle").copy())
    ph.forward()
    assert (ph._count[0], ph.supply_energy()) == before[:2] and np.array_equal(ph.pressures("bundle"), before[2])
    env.step(np.zeros(6))
    mujoco.mj_forward(ph.model.ptr, ph.data.ptr)
    with pytest.raises(BindingError, match="outside its steps"):
        env.step(np.zeros(6))
    with pytest.raises(BindingError, match="outside its steps"):   # until the episode is reset
        env.step(np.zeros(6))
    env.reset()
    assert env.step(np.zeros(6)).mid()
    with ph.bound():   # claimed: forward() still runs no control step, and a reset is refused
        env.step(np.zeros(6))
        n = ph._count[0]
        ph.forward()
        assert ph._count[0] == n and mujoco.get_mjcb_control() is ph._cb
        assert env.step(np.zeros(6)).mid()
        with pytest.raises(RuntimeError, match="inside bound"):
            env.reset()
    env.close()


def test_a_reset_restores_every_buffer_and_runs_no_control_step(torque_pair):
    """After a rollout a reset puts every array of the step's buffers back as the episode
    started (the control-step count and the ledger included), while our callback stays
    installed: dm_control's forward passes in a reset run with actuation disabled, and MuJoCo
    then calls no control callback."""
    env = torque_pair[0]
    ph = env.physics
    env.reset()
    start = {k: v.copy() for k, v in vars(ph.buffers).items() if isinstance(v, np.ndarray)}
    spec = env.action_spec()
    for a in np.random.default_rng(5).uniform(spec.minimum, spec.maximum, (30, 6)):
        if env.step(a).last():
            break
    assert mujoco.get_mjcb_control() is ph._cb
    moved = {k for k, v in start.items() if not np.array_equal(v, getattr(ph.buffers, k))}
    assert {"S", "ACC", "PSTATE", "SB", "T"} <= moved   # the rollout changed them
    env.reset()
    assert mujoco.get_mjcb_control() is ph._cb
    for k, v in start.items():
        assert np.array_equal(getattr(ph.buffers, k), v), k
    assert ph.supply_energy() == 0.0 and env.step(np.zeros(6)).mid()


def _rows(env, acts, reset):
    """Observations and rewards of a rollout over `acts`, reset with `reset()` at each episode's end."""
    ts = reset()
    seen = [np.concatenate([*ts.observation.values()])]
    for a in acts:
        ts = env.step(a)
        seen.append(np.concatenate([*ts.observation.values(), [ts.reward]]))
        if ts.last():
            ts = reset()
            seen.append(np.concatenate([*ts.observation.values()]))
    return seen


def test_a_later_reset_skips_dm_controls_clearing_and_leaves_the_same_mjdata(torque_pair, monkeypatch):
    """A reset that restores the first episode's start skips dm_control's mj_resetData and the
    forward pass after it (BipedEnvironment.reset): MjData is then what dm_control's whole
    reset leaves, field for field, but for the scratch arrays the step's integrator and Newton
    solver overwrite before reading (qDeriv, qH, qHDiagInv), the solver's and the memory's
    statistics; and rollouts over several episodes are bit-identical either way."""
    a, b = torque_pair
    calls = []
    reset_data = mujoco.mj_resetData
    monkeypatch.setattr(mujoco, "mj_resetData", lambda m, d: (calls.append(d), reset_data(m, d)))
    acts = np.random.default_rng(11).uniform(a.action_spec().minimum, a.action_spec().maximum, (250, 6))
    a.reset()   # the first episodes build their start: from here on both restore it
    b.reset()
    calls.clear()
    fast = _rows(a, acts, a.reset)
    n_fast = len(calls)
    full = _rows(b, acts, lambda: control.Environment.reset(b))   # dm_control's own reset
    episodes = sum(r.size == fast[0].size for r in fast)
    assert episodes >= 3 and n_fast == 0 and len(calls) - n_fast == episodes
    assert len(fast) == len(full) and all(np.array_equal(x, y) for x, y in zip(fast, full))
    assert a.physics.ledger() == b.physics.ledger()
    a.reset()
    control.Environment.reset(b)
    da, db = a.physics.data.ptr, b.physics.data.ptr
    scratch = {"qDeriv", "qH", "qHDiagInv", "solver_nnz", "maxuse_arena", "maxuse_con", "maxuse_efc",
               "maxuse_stack", "maxuse_threadstack"}
    differ, compared = [], 0
    for name in dir(da):
        if name.startswith("_") or name in scratch:
            continue
        va, vb = getattr(da, name), getattr(db, name)
        if isinstance(va, np.ndarray):
            compared += 1
            if va.shape != vb.shape or not np.array_equal(va, vb, equal_nan=True):
                differ.append(name)
        elif isinstance(va, (int, float)) and va != vb:
            differ.append(name)
    assert compared > 50 and differ == []
    assert np.all(a.physics.data.warning.number == 0)


def test_the_environment_writes_no_log_row_and_the_log_changes_nothing(torque_pair):
    """The environment's steps write no log row (robot/env_step.log_off): LOG stays as filled.
    The log only observes the step: with a row written at every environment step's last
    sub-step (as the environment did before), the same actions give bit-identical
    observations, rewards and ledger."""
    from mckibben_biped.robot import env_step as ES
    env = torque_pair[0]
    ph, buf = env.physics, env.physics.buffers
    acts = np.random.default_rng(4).uniform(env.action_spec().minimum, env.action_spec().maximum, (60, 6))
    off, led_off = _rollout(env, acts)
    assert not ES.logs(buf) and np.all(buf.LOG == 0.0)
    env.reset()
    buf.S[L.S_LOG_CAP] = 1.0   # the one row: each step's last sub-step logs into it
    seen = []
    for act in acts:
        buf.S[L.S_LOG_BASE] = buf.S[L.S_STEP] + env.task.sub_steps - 1
        ts = env.step(act)
        seen.append(np.concatenate([*ts.observation.values(), [ts.reward]]))
        assert buf.LOG[0, L.L_TIME] == pytest.approx(ph.data.time - 0.001)   # the row was written
        if ts.last():
            break
    assert np.array_equal(np.array(seen), off) and ph.ledger() == led_off
    env.reset()
    assert not ES.logs(buf)   # an episode starts with the log off again


def test_install_puts_the_callback_in_place_unless_other_code_holds_it(torque_pair):
    """physics.install() installs the callback as a step would (and the step then finds it);
    with other code's callback installed it installs nothing and says so (each step then
    installs ours for itself); another environment's is replaced; inside bound() it is there."""
    a, b = torque_pair
    a.reset()
    b.reset()
    assert a.physics.install() and mujoco.get_mjcb_control() is a.physics._cb
    assert b.physics.install() and mujoco.get_mjcb_control() is b.physics._cb   # takes a's place
    assert a.step(np.zeros(6)).mid() and mujoco.get_mjcb_control() is a.physics._cb
    a.close()
    assert mujoco.get_mjcb_control() is None

    def foreign(m, d):
        pass
    mujoco.set_mjcb_control(foreign)
    try:
        assert not a.physics.install() and mujoco.get_mjcb_control() is foreign
        assert a.step(np.zeros(6)).mid() and mujoco.get_mjcb_control() is foreign
    finally:
        mujoco.set_mjcb_control(None)
    with a.physics.bound():
        assert a.physics.install() and mujoco.get_mjcb_control() is a.physics._cb
    a.close()


def test_a_task_that_overrides_the_episode_start_gets_dm_controls_full_reset(monkeypatch):
    """Only WalkTask's own initialize_episode restores every integration input of MjData: a
    subclass that overrides it (here one that only calls it) gets dm_control's mj_resetData
    on every reset, and so does a model that lets trees sleep (the integration state does not
    hold which trees are asleep)."""
    class OwnStart(E.WalkTask):
        def initialize_episode(self, physics):
            super().initialize_episode(physics)

    calls = []
    reset_data = mujoco.mj_resetData
    monkeypatch.setattr(mujoco, "mj_resetData", lambda m, d: (calls.append(d), reset_data(m, d)))
    env = E.load(time_limit=0.05)
    env.reset()
    calls.clear()
    env.reset()
    assert calls == []   # WalkTask's own start: the shortcut
    env.task.__class__ = OwnStart
    env.reset()
    assert len(calls) == 1
    env.task.__class__ = E.WalkTask
    flags = env.physics._m.opt.enableflags
    env.physics._m.opt.enableflags = flags | mujoco.mjtEnableBit.mjENBL_SLEEP
    try:
        calls.clear()
        env.reset()
        assert len(calls) == 1
    finally:
        env.physics._m.opt.enableflags = flags
    env.close()
