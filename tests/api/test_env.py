"""The dm_control environment: dm_env's own conformance checks, and what the task claims (its
actions, observations, specs and arguments). Its callback and resets: test_env_callbacks.py; its
physics' own model and the boom: test_env_boom.py."""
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

pytestmark = pytest.mark.usefixtures("nothing_left_installed")

_SHARED: dict = {}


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
