"""The dm_control environment: dm_env's own conformance checks, and what the task claims."""
from __future__ import annotations

import mckibben_biped  # noqa: F401 - first: it picks MuJoCo's GL backend before mujoco is imported
import mujoco
import numpy as np
import pytest
from absl.testing import absltest
from dm_control.rl import control
from dm_env import test_utils

from mckibben_biped import env as E
from mckibben_biped.actuators.ledger import closure_rel
from mckibben_biped.robot import layout as L
from mckibben_biped.robot.run import RunConfig
from mckibben_biped.tools import walking

_SHARED: dict = {}


@pytest.fixture(autouse=True)
def _nothing_left_installed():
    """An environment leaves its callback installed between steps; the other tests' modules
    start from plain MuJoCo."""
    yield
    E.BipedPhysics.release_any()
    assert mujoco.get_mjcb_control() is None


def _physics():
    """One physics for the conformance tests: building one compiles its callbacks (~2 s)."""
    if "p" not in _SHARED:
        _SHARED["p"] = E.load(time_limit=0.3).physics
    return _SHARED["p"]


class WalkEnvConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """dm_env's interface contract: FIRST/MID/LAST, specs, reset and step (residual torques)."""

    action = "residual"
    scale = 0.2   # a fifth of the torque range: the gait's controller still carries the robot

    def make_object_under_test(self):
        cfg = RunConfig(actuation="bundle", duration_s=0.3)
        return control.Environment(_physics(), E.WalkTask(cfg, self.action), control_timestep=0.01,
                                   time_limit=0.3, legacy_step=False)

    def make_action_sequence(self):
        spec = self.environment.action_spec()
        rng = np.random.default_rng(0)
        for _ in range(70):   # past the 30-step time limit: the contract at LAST is checked too
            yield spec.minimum + self.scale * rng.uniform(0.0, 1.0, spec.shape) * (spec.maximum - spec.minimum)


class TorqueEnvConformance(WalkEnvConformance):
    """The same contract for whole joint torque demands over their full range."""

    action = "torque"
    scale = 1.0


class MuscleEnvConformance(WalkEnvConformance):
    """The same contract for per-muscle pressure and recruitment commands over their full range."""

    action = "muscle"
    scale = 1.0


@pytest.fixture(scope="module")
def residual_env():
    return E.load(action="residual", control_timestep=0.01, time_limit=3.0)


def test_zero_residual_walks_like_mckibben_walk(residual_env):
    """A zero residual is the gait's own controller: the env must reproduce walk()'s distance and
    supply energy (same step, same ledger, another driver), and the summed reward must be
    d - E/(m g) from walk()'s summary."""
    env = residual_env
    ts = env.reset()
    rewards = []
    while not ts.last():
        ts = env.step(np.zeros(6))
        rewards.append(ts.reward)
    assert ts.discount == 1.0 and len(rewards) == 300   # the time limit, not a fall
    ph = env.physics
    ref = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=3.0))
    from mckibben_biped.robot import results
    s = results.summary(ref)
    x = float(ph.data.qpos[0])
    # the log row of a step is written before MuJoCo integrates it: the end state is the runner's
    assert x == pytest.approx(float(walking.runner(None).d.qpos[0]), rel=1e-6)
    assert ph.supply_energy() == pytest.approx(s["supply_J"], rel=1e-6)
    assert closure_rel(ph.ledger()) < 1e-12
    mg = ph.robot.mass_kg * 9.81
    assert sum(rewards) * 0.01 == pytest.approx(x - ph.supply_energy() / mg, rel=1e-9, abs=1e-9)
    # walk()'s distance ends one step earlier (its last log row): 1 mm covers that step's travel
    assert sum(rewards) * 0.01 == pytest.approx(s["distance_m"] * (1 - s["cot"]), abs=1e-3)


def test_observations_and_binding_release(residual_env):
    env = residual_env
    ts = env.reset()
    for _ in range(20):
        ts = env.step(np.zeros(6))
    obs = ts.observation
    spec = env.observation_spec()
    assert set(obs) == set(spec) == {"joint_angles", "joint_velocities", "pressures", "active_fibers",
                                      "foot_forces", "torso_velocity", "torso_height", "gait_phase"}
    for k, v in obs.items():
        assert v.shape == spec[k].shape and np.all(np.isfinite(v)), k
    assert obs["pressures"].shape == (12,) and obs["pressures"].min() >= -1.0   # Pa, gauge
    assert obs["pressures"].max() > 1e5                                          # something is pressurised
    f = obs["active_fibers"]
    assert np.all(f == np.round(f)) and f.min() >= 0 and f.max() <= 4 and f.max() >= 1
    assert obs["foot_forces"].sum() > 0.5 * env.physics.robot.mass_kg * 9.81     # it stands on its feet
    # the callback stays installed between steps; a walk() in between binds its own, runs as it
    # would with nothing installed, and puts ours back
    ph = env.physics
    assert mujoco.get_mjcb_control() is ph._cb and mujoco.get_mjcb_act_bias() is None
    cfg = RunConfig(duration_s=0.2)
    between = walking.walk(cfg)
    assert mujoco.get_mjcb_control() is ph._cb
    ts = env.step(np.zeros(6))
    assert ts.mid()
    env.close()   # uninstalls it
    assert mujoco.get_mjcb_control() is None
    alone = walking.walk(cfg)
    assert np.array_equal(between.log, alone.log) and np.array_equal(between.acc, alone.acc)
    ts = env.step(np.zeros(6))   # the next step installs it again
    assert ts.mid() and mujoco.get_mjcb_control() is ph._cb


def test_torque_action_is_the_demand_and_unpowered_falls():
    env = E.load(actuation="cylinder", action="torque", control_timestep=0.01, time_limit=5.0)
    spec = env.action_spec()
    assert spec.shape == (6,) and np.all(spec.maximum > 50.0)
    env.reset()
    a = np.array([20.0, -30.0, 5.0, 1e6, 0.0, -1e6])
    env.step(a)
    demand = env.physics.buffers.TAU   # the controller's demand of the last sub-step, N m
    assert np.allclose(demand, np.clip(a, spec.minimum, spec.maximum))
    assert "active_fibers" not in env.observation_spec()
    # no torque: nothing holds the robot up, so an episode ends on a fall with discount 0
    ts = env.reset()
    n = 0
    while not ts.last():
        ts = env.step(np.zeros(6))
        n += 1
    assert ts.discount == 0.0 and n < 500 and env.physics.fallen()


def test_bad_arguments_are_one_line_errors():
    from mckibben_biped.actuators.errors import InputError
    for kw, field in (({"task": "run"}, "task"), ({"action": "force"}, "action"),
                      ({"actuation": "motor"}, "actuation"), ({"fibers": 40}, "--fibers"),
                      ({"time_limit": 0.0}, "time_limit"), ({"control_timestep": 0.0}, "control_timestep"),
                      ({"control_timestep": 0.0105}, "control_timestep"),
                      ({"action": "muscle", "actuation": "cylinder"}, "action")):
        with pytest.raises(InputError, match=field):
            E.load(**kw)


def test_action_rows_cover_every_row_the_step_reads(residual_env):
    """The action is written only into the table rows the coming sub-steps interpolate between
    (robot/layout.table_rows reads rows floor(phase n) and the next, modulo n): check that
    window against the phases of every sub-step, over more than a whole cycle, the wrap at
    the cycle's end included; and that an action does reach those rows."""
    env = residual_env
    env.reset()
    task, buf = env.task, env.physics.buffers
    P = buf.P
    n, dt, rate, phase0 = int(P[L.TABLE_N]), P[L.DT], P[L.RATE], P[L.PHASE0]
    wrapped = 0
    for start in range(0, 1500, 10):   # 1.5 s of env steps of 10 sub-steps
        buf.S[L.S_STEP] = start
        rows = set(task._rows_ahead(env.physics).tolist())
        assert len(rows) < 20           # a window, not the whole table
        wrapped += (n - 1 in rows and 0 in rows)
        for k in range(start, start + task.sub_steps):
            ph = phase0 + rate * k * dt
            ph -= np.floor(ph)
            i = int(np.floor(ph * n))
            for r in (i % n, (i + 1) % n):
                assert r in rows, (start, k, r, sorted(rows))
    assert wrapped >= 1                 # the cycle's end was crossed
    buf.S[L.S_STEP] = 0
    ff = task._ff.copy()
    task.before_step(np.full(6, 3.0), env.physics)
    rows = task._rows_ahead(env.physics)
    assert np.allclose(buf.T[rows, L.T_FF:L.T_FF + 6], ff[rows] + 3.0)
    env.reset()


def test_muscle_commands_recruit_the_commanded_fibers_and_book_supply():
    """action="muscle": the levels reach the on/off valves through their switching time and
    dwell, the pressures the manifolds through the valve's lag, out-of-range commands are
    clipped to the spec, and the ledger books what the commanded muscles draw."""
    from mckibben_biped.actuators.bundle import MAX_FIBERS
    env = E.load(actuation="bundle", action="muscle", control_timestep=0.001, time_limit=1.0)
    spec = env.action_spec()
    cfg = env.task.config
    pt, ps = cfg.tank_Pa, cfg.supply().supply_Pa
    assert spec.shape == (24,)
    assert np.allclose(spec.minimum, [pt] * 12 + [0] * 12) and np.allclose(spec.maximum, [ps] * 12 + [4] * 12)
    env.reset()
    ph = env.physics
    x_start = float(ph.data.qpos[0])
    k_on, k_big = E.MUSCLES.index("knee_r.flexor"), E.MUSCLES.index("hip_l.extensor")
    a = spec.minimum.copy()
    a[k_on], a[12 + k_on] = 0.6 * ps, 3.0
    a[k_big], a[12 + k_big] = 10 * ps, float(MAX_FIBERS + 5)   # clipped to p_supply and 4 fibers
    sw, dwell = cfg.switch_time_s, cfg.min_dwell_s
    seen, rewards = [], []
    for i in range(120):   # 1 ms steps
        if i == 15:
            a[12 + k_on] = 1.0   # a drop commanded 15 ms after the rise: held until the dwell ends
        ts = env.step(a)
        assert ts.mid()
        rewards.append(ts.reward)
        seen.append((ph.data.time, ts.observation["active_fibers"].copy(), ts.observation["pressures"].copy()))
    t = np.array([x[0] for x in seen])
    n_on = np.array([x[1][k_on] for x in seen])
    # fiber 0 sits on the proportional valve: at once; the other two one switching time later
    assert n_on[0] == 1 and np.all(n_on[t < sw - 1e-9] == 1)
    assert np.all(n_on[(t > sw + 1.5e-3) & (t < dwell + sw - 1e-9)] == 3)
    # the drop is taken at the dwell's end (30 ms after the rise) and done a switch later
    assert np.all(n_on[t > dwell + sw + 1.5e-3] == 1)
    n_big = np.array([x[1][k_big] for x in seen])
    assert np.all(n_big[t > sw + 1.5e-3] == 4)
    others = [k for k in range(12) if k not in (k_on, k_big)]
    assert all(np.all(x[1][others] == 0) for x in seen)
    # the manifold follows its command with the valve's 10 ms lag: 120 ms is twelve of them
    p_end = seen[-1][2]
    assert p_end[k_on] == pytest.approx(0.6 * ps, rel=1e-3)
    assert p_end[k_big] == pytest.approx(ps, rel=1e-3)
    assert np.allclose(p_end[others], pt, rtol=1e-6)
    # the ledger: closes, the commanded muscles drew from the supply, the idle ones only the
    # charge pump's return oil (no meter-in), and the reward is speed minus w x supply power
    led = ph.ledger()
    assert closure_rel(led) < 1e-12
    acc = ph.buffers.ACC
    from mckibben_biped.actuators import ledger as LG
    rows = ph.robot.muscle_act.ravel()
    for k in (k_on, k_big):
        assert acc[rows[k], LG.A_METER_IN] > 0.0 and acc[rows[k], LG.A_SUPPLY] > acc[rows[k], LG.A_CHARGE] > -1e-12
    for k in others:
        assert acc[rows[k], LG.A_SUPPLY] == pytest.approx(acc[rows[k], LG.A_CHARGE], abs=1e-12)
        assert acc[rows[k], LG.A_METER_IN] == 0.0
    assert ph.supply_energy() == pytest.approx(led["supply"], rel=1e-12)
    assert led["switching_loss"] > 0.0   # two fibers joined and two left, charged by the valve rules
    mg = ph.robot.mass_kg * 9.81
    assert sum(rewards) * 0.001 == pytest.approx(
        (float(ph.data.qpos[0]) - x_start) - ph.supply_energy() / mg, rel=1e-9, abs=1e-12)


def test_specs_before_the_first_reset():
    """dm_env lets a caller read the specs before any reset (flat observations too)."""
    env = E.load(actuation="bundle", action="muscle", time_limit=0.1)
    obs_spec = env.observation_spec()
    assert {k: v.shape for k, v in obs_spec.items()} == {k: (n,) for k, n in E._OBS_MUSCLE}
    assert env.action_spec().shape == (24,)
    ts = env.reset()
    assert {k: v.shape for k, v in ts.observation.items()} == {k: v.shape for k, v in obs_spec.items()}
    flat = E.load(actuation="cylinder", flat_observation=True, time_limit=0.1)
    n = sum(k for _, k in E._OBS_CYLINDER)
    assert flat.observation_spec()["observations"].shape == (n,)
    assert flat.reset().observation["observations"].shape == (n,)


def test_action_of_the_wrong_shape_is_refused():
    env = E.load(actuation="single", action="muscle", time_limit=0.1)
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(6))
    assert env.action_spec().maximum[12:].max() == 1.0   # a single muscle is one fiber


def test_load_takes_the_declared_params_in_SI():
    """fibers and supply_Pa default to RunConfig's declared fields, are checked against their
    ranges, and reach the step (the muscle action's bounds are the filled buffers' supply and
    fibers); the torso height is MuJoCo's own torso position (the rest height from the model)."""
    from mckibben_biped.actuators.errors import InputError
    from mckibben_biped.actuators.units import psi_to_Pa
    env = E.load(actuation="bundle", action="muscle", time_limit=0.1)
    assert env.task.config.fibers == RunConfig().fibers
    assert env.task.config.supply_Pa == RunConfig().supply_Pa
    ps = psi_to_Pa(200.0)
    env = E.load(actuation="bundle", action="muscle", fibers=2, supply_Pa=ps, time_limit=0.1)
    ts = env.reset()
    spec = env.action_spec()
    assert np.allclose(spec.maximum, [ps] * 12 + [2] * 12)
    ph = env.physics
    for _ in range(5):
        ts = env.step(spec.minimum)
    torso = ph.robot.torso_body
    mujoco.mj_kinematics(ph.model.ptr, ph.data.ptr)   # mj_step leaves xpos one integration behind
    assert ts.observation["torso_height"][0] == pytest.approx(float(ph.data.xpos[torso, 2]), abs=1e-9)
    assert ph.torso_height() == pytest.approx(float(ph.data.xpos[torso, 2]), abs=1e-9)
    with pytest.raises(InputError, match="supply_Pa"):
        E.load(supply_Pa=psi_to_Pa(5000.0))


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


def test_the_physics_has_its_own_copy_of_the_run_model_with_the_boom_its_buffers_hold():
    """BipedPhysics copies robot.model (it edits its model; environments share a RobotModel). A
    copy carries what a run left on robot.model: here a locked boom's pitch spring and damper
    (run_setup._set_boom). The environment's first episode sets them as its buffers do (free
    pitch), on its own model as on the robot's; everything else is the file's run model, byte
    for byte."""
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
    assert own.jnt_stiffness[j] == physics.buffers.P[L.BOOM_K] == m.jnt_stiffness[j] == 0.0
    assert own.dof_damping[own.jnt_dofadr[j]] == physics.buffers.P[L.BOOM_B] == 0.0
    np.testing.assert_array_equal(saved(own), fresh)
    own.opt.timestep *= 2.0   # an edit of the physics' model stays there
    assert m.opt.timestep == own.opt.timestep / 2.0
    env.close()
