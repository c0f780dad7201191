"""The one control callback: bound to one MjData, forces handed over through qfrc_applied."""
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
    mark = np.linspace(-3.0, 3.0, m.nv)   # what the other MjData's qfrc_applied holds: left as it is
    other.qfrc_applied[:] = mark
    with pytest.raises(BindingError, match="not bound"):
        with r.binding:
            mujoco.mj_step(m, r.d, nstep=20)        # the bound one: steps normally
            step, acc = r.buf.S[L.S_STEP], r.buf.ACC.copy()
            handed = r.d.qfrc_applied.copy()
            assert step == 20 and np.abs(handed[r.robot.joint_dofadr]).max() > 0.0
            mujoco.mj_step(m, other, nstep=3)
            assert r.binding.refused() == 3
            np.testing.assert_array_equal(other.qfrc_applied, mark)
            np.testing.assert_array_equal(r.d.qfrc_applied, handed)
            assert r.buf.S[L.S_STEP] == step and np.array_equal(r.buf.ACC, acc)
    assert r.binding.refused() == 0   # reported once
    assert mujoco.get_mjcb_control() is None


def test_forces_reach_mujoco_through_qfrc_applied():
    """The run model has no MuJoCo actuator and no act; the step's forces reach MuJoCo as
    qfrc_applied at the joints' dofs (moment x force per actuator, summed), and the log's
    tension is the force handed over (a tendon pulls with negative force)."""
    r = walking.runner(None)
    _ready(r)
    m = r.robot.model
    assert m.na == 0 and m.nu == 0   # the pressure states are the step's own, the actuators too
    with r.binding:
        mujoco.mj_step(m, r.d, nstep=200)
    f = r.buf.FORCE
    assert np.abs(f).max() > 10.0
    for j, dof in enumerate(r.robot.joint_dofadr):
        fl, ex = r.robot.muscle_act[j]
        arm = r.robot.moment_arm_m[j]
        assert r.d.qfrc_applied[dof] == (-arm) * f[fl] + arm * f[ex] + arm * f[r.robot.cylinder_act[j]]
    row = int(r.buf.S[L.S_STEP] - r.buf.S[L.S_LOG_BASE]) - 1
    for a in r.robot.muscle_act.ravel():
        assert r.buf.LOG[row, L.L_ACT0 + a * L.L_ACT_STRIDE + L.LA_FORCE] == -f[a]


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


def _ensure_timer_default():
    """The slot as MuJoCo's Python bindings leave it: their clock-reading timer installed."""
    from mckibben_biped.robot.binding import timer_slot
    slot = timer_slot()
    assert slot is not None, "libmujoco's mjcb_time not found"
    mujoco.set_mjcb_time(None)   # (this restores the bindings' default, it does not null it)
    assert slot.value   # the default is a C function: a non-null pointer
    return slot


def test_mujoco_timer_is_off_while_bound_and_restored_after():
    """Inside a binding MuJoCo's mjcb_time is null, so the steps leave MjData.timer's
    durations at zero; leaving puts back exactly the pointer that was there, and a step then
    times again."""
    slot = _ensure_timer_default()
    before = slot.value
    r = walking.runner(None)
    _ready(r)
    m, d = r.robot.model, r.d
    step_timer = mujoco.mjtTimer.mjTIMER_STEP
    d.timer[step_timer].duration = 0.0
    with r.binding:
        assert slot.value is None
        mujoco.mj_step(m, d, nstep=50)
    assert slot.value == before
    assert d.timer[step_timer].number == 50 and d.timer[step_timer].duration == 0.0
    mujoco.mj_step(m, d, nstep=5)   # outside: MuJoCo's timer runs again (no callback: no control step)
    assert d.timer[step_timer].duration > 0.0


def test_leaving_restores_whatever_timer_was_installed():
    """What was there is what comes back: none, or a user's timer."""
    slot = _ensure_timer_default()
    default = slot.value
    r = walking.runner(None)
    try:
        slot.value = None   # someone turned it off before
        with r.binding:
            assert slot.value is None
        assert slot.value is None
        mujoco.set_mjcb_time(lambda: 0.0)   # a user's Python timer: a trampoline of its own
        users = slot.value
        assert users and users != default
        with r.binding:
            assert slot.value is None
        assert slot.value == users
    finally:
        mujoco.set_mjcb_time(None)
    assert slot.value == default


def test_a_refused_second_binding_leaves_the_timer_to_the_first():
    slot = _ensure_timer_default()
    before = slot.value
    r, ref = walking.runner(None), walking.runner(None, compiled=False)
    with r.binding:
        with pytest.raises(BindingError, match="already bound"):
            with ref.binding:
                pass
        assert slot.value is None   # still off for the first binding's steps
        with pytest.raises(BindingError, match="already bound"):
            with r.binding:   # the same binding entered again: refused too
                pass
        assert slot.value is None
    assert slot.value == before
    assert mujoco.get_mjcb_control() is None


def test_timer_off_block_restores_on_error():
    from mckibben_biped.robot.binding import timer_off
    slot = _ensure_timer_default()
    before = slot.value
    with pytest.raises(RuntimeError):
        with timer_off():
            assert slot.value is None
            raise RuntimeError("inside")
    assert slot.value == before
