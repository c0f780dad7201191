"""The one control callback: bound to one MjData, forces handed over through ctrl."""
import mujoco
import numpy as np
import pytest

from mckibben_biped.gaits import load_gait
from mckibben_biped.robot import layout as L
from mckibben_biped.robot.binding import BindingError
from mckibben_biped.robot.run import RunConfig, fill_buffers, initial_state
from mckibben_biped.tools import walking


def _ready(runner, actuation="bundle"):
    cyc = load_gait("walk")
    cfg = RunConfig(actuation=actuation, duration_s=0.1, speed_scale=1.0, compiled=runner.binding.compiled)
    fill_buffers(runner.buf, runner.robot, cyc, cfg, 0.84)
    initial_state(runner.robot, runner.d, cyc, cfg, 0.84)
    return cyc, cfg


@pytest.mark.parametrize("compiled", [True, False])
def test_a_second_mjdata_is_refused_while_bound(compiled):
    """Stepping another MjData while bound: its step gets no force, the bound state is
    untouched, and the binding raises when its block ends."""
    r = walking.runner(None, compiled=compiled)
    cyc, cfg = _ready(r)
    m = r.robot.model
    other = mujoco.MjData(m)
    initial_state(r.robot, other, cyc, cfg, 0.84)
    with pytest.raises(BindingError, match="not bound"):
        with r.binding:
            mujoco.mj_step(m, r.d, nstep=20)        # the bound one: steps normally
            step, acc = r.buf.S[L.S_STEP], r.buf.ACC.copy()
            assert step == 20 and np.abs(r.d.ctrl).max() > 0.0
            mujoco.mj_step(m, other, nstep=3)
            assert r.binding.refused() == 3
            assert np.all(other.ctrl == 0.0) and np.all(other.actuator_force == 0.0)
            assert r.buf.S[L.S_STEP] == step and np.array_equal(r.buf.ACC, acc)
    assert r.binding.refused() == 0   # reported once
    assert mujoco.get_mjcb_control() is None


def test_forces_reach_mujoco_through_ctrl_unchanged():
    """MuJoCo's force actuators apply exactly what the step wrote (gain 1, no bias), so the
    MuJoCo-side work actuator_force x actuator_velocity is of the computed forces."""
    r = walking.runner(None)
    _ready(r)
    m = r.robot.model
    assert m.na == 0   # no act: the pressure states are the step's own
    with r.binding:
        mujoco.mj_step(m, r.d, nstep=200)
    assert np.abs(r.d.actuator_force).max() > 10.0
    np.testing.assert_array_equal(r.d.actuator_force, r.d.ctrl)
    # the last log row's tension is the force MuJoCo applied (a tendon pulls with negative force)
    row = int(r.buf.S[L.S_STEP] - r.buf.S[L.S_LOG_BASE]) - 1
    for a in r.robot.muscle_act.ravel():
        assert r.buf.LOG[row, L.L_ACT0 + a * L.L_ACT_STRIDE + L.LA_FORCE] == -r.d.actuator_force[a]


def test_model_with_user_actuators_is_refused(tmp_path):
    from mckibben_biped.actuators.errors import InputError
    from mckibben_biped.robot import model as robot_model
    src = robot_model.default_model_path().read_text()
    bad = src.replace('name="knee_r_flexor" tendon="knee_r_flexor" gaintype="fixed" gainprm="1"',
                      'name="knee_r_flexor" tendon="knee_r_flexor" gaintype="fixed" gainprm="2"', 1)
    assert bad != src
    p = tmp_path / "biped.xml"
    p.write_text(bad)
    with pytest.raises(InputError, match="knee_r_flexor"):
        robot_model.load(p)
