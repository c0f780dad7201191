"""What the hand-over through qfrc_applied relies on, checked: the MJCF's declarations act where
the step assumes (refused otherwise, one line naming the file and the field), the actuated
joints neither limit nor gravity-compensate actuator force, and the step owns qfrc_applied at
the joint dofs (a write between steps is caught, an untouched run is not)."""
import mujoco
import numpy as np
import pytest

from mckibben_biped.actuators import ledger as LG
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.gaits import load_gait
from mckibben_biped.robot import layout as L, model as robot_model
from mckibben_biped.robot.binding import BindingError
from mckibben_biped.robot.run import RunConfig, fill_buffers, initial_state
from mckibben_biped.tools import walking
from mckibben_biped.tools.cli.main import main

_PLAIN = 'gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"'


def _edited(tmp_path, old, new):
    src = robot_model.default_model_path().read_text()
    assert src.count(old) >= 1, old
    p = tmp_path / "biped.xml"
    p.write_text(src.replace(old, new, 1))
    return p


@pytest.mark.parametrize("old, new, field", [
    # a muscle on another muscle's tendon
    ('name="hip_r_flexor" tendon="hip_r_flexor"', 'name="hip_r_flexor" tendon="knee_r_flexor"',
     "actuator hip_r_flexor tendon"),
    # a muscle on a joint
    ('name="knee_l_extensor" tendon="knee_l_extensor"', 'name="knee_l_extensor" joint="knee_l"',
     "actuator knee_l_extensor tendon"),
    # a muscle's tendon (its own) on another joint
    ('<fixed name="ankle_r_flexor"><joint joint="ankle_r"', '<fixed name="ankle_r_flexor"><joint joint="knee_r"',
     "tendon ankle_r_flexor joint"),
    # an extensor's tendon with another moment arm than its flexor's
    ('<fixed name="hip_l_extensor"><joint joint="hip_l" coef="0.05"/>', '<fixed name="hip_l_extensor"><joint joint="hip_l" coef="0.06"/>',
     "tendon hip_l_extensor coef"),
    # a cylinder on another joint, with that joint's arm
    ('name="hip_l_cylinder" joint="hip_l" gear="0.05"', 'name="hip_l_cylinder" joint="knee_l" gear="0.04"',
     "actuator hip_l_cylinder joint"),
    # a cylinder on its joint with a gear other than the joint's moment arm
    ('name="knee_r_cylinder" joint="knee_r" gear="0.04"', 'name="knee_r_cylinder" joint="knee_r" gear="0.05"',
     "actuator knee_r_cylinder gear"),
    # a muscle with a gear (its length would be gear x its tendon's, its force gear x the tension)
    ('name="knee_r_flexor" tendon="knee_r_flexor"', 'name="knee_r_flexor" tendon="knee_r_flexor" gear="2"',
     "actuator knee_r_flexor gear"),
    # a nineteenth declaration
    ('<general name="hip_r_cylinder"', f'<general name="extra" joint="hip_r" gear="0.05" {_PLAIN}/>\n'
     '    <general name="hip_r_cylinder"', "actuator declarations"),
])
def test_a_declaration_acting_elsewhere_is_refused(tmp_path, old, new, field):
    p = _edited(tmp_path, old, new)
    with pytest.raises(InputError, match=field) as e:
        robot_model.load(p)
    assert str(p) in str(e.value) and "accepted" in str(e.value) and "\n" not in str(e.value)


def test_the_cli_refuses_a_misdeclared_model_in_one_line(tmp_path, capsys):
    p = _edited(tmp_path, 'name="hip_r_flexor" tendon="hip_r_flexor"', 'name="hip_r_flexor" tendon="knee_r_flexor"')
    assert main(["walk", "--model", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert "actuator hip_r_flexor tendon" in err and str(p) in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_a_missing_model_file_is_one_line(tmp_path):
    with pytest.raises(InputError, match="--model.*an existing MJCF file"):
        robot_model.load(tmp_path / "none.xml")


@pytest.mark.parametrize("old, new, field", [
    ('<joint name="knee_r" type="hinge" axis="0 1 0" range="0 2.0"/>',
     '<joint name="knee_r" type="hinge" axis="0 1 0" range="0 2.0" actuatorfrclimited="true" actuatorfrcrange="-50 50"/>',
     "joint knee_r actuatorfrclimited"),
    ('<joint name="hip_l" type="hinge" axis="0 -1 0" range="-0.9 1.3"/>',
     '<joint name="hip_l" type="hinge" axis="0 -1 0" range="-0.9 1.3" actuatorgravcomp="true"/>',
     "joint hip_l actuatorgravcomp"),
    # the existing refusals of a declaration that is no plain force actuator
    ('name="knee_r_flexor" tendon="knee_r_flexor" gaintype="fixed"',
     'name="knee_r_flexor" tendon="knee_r_flexor" damping="2" gaintype="fixed"', "actuator knee_r_flexor"),
    ('name="ankle_l_cylinder" joint="ankle_l" gear="0.04" gaintype="fixed"',
     'name="ankle_l_cylinder" joint="ankle_l" gear="0.04" armature="0.01" gaintype="fixed"', "actuator ankle_l_cylinder"),
    ('name="hip_r_extensor" tendon="hip_r_extensor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" '
     'ctrllimited="false"',
     'name="hip_r_extensor" tendon="hip_r_extensor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" '
     'ctrllimited="true" ctrlrange="-900 900"', "actuator hip_r_extensor"),
    ('name="hip_l_cylinder" joint="hip_l" gear="0.05" ' + _PLAIN,
     'name="hip_l_cylinder" joint="hip_l" gear="0.05" ' + _PLAIN.replace('forcelimited="false"',
                                                                        'forcelimited="true" forcerange="-400 400"'),
     "actuator hip_l_cylinder"),
    ('name="knee_r_flexor" tendon="knee_r_flexor" ' + _PLAIN,
     'name="knee_r_flexor" tendon="knee_r_flexor" ' + _PLAIN.replace('forcelimited="false"',
                                                                    'forcelimited="true" forcerange="-400 400"'),
     "actuator knee_r_flexor"),
])
def test_a_force_nothing_would_apply_is_refused(tmp_path, old, new, field):
    """MuJoCo would clamp, compensate, damp or limit qfrc_actuator (or the actuator's force);
    the step hands its forces over in qfrc_applied, which none of that touches."""
    p = _edited(tmp_path, old, new)
    with pytest.raises(InputError, match=field) as e:
        robot_model.load(p)
    assert str(p) in str(e.value)


def _bound_walk(actuation="bundle"):
    r = walking.runner(None)
    cyc = load_gait("walk")
    cfg = RunConfig(actuation=actuation, duration_s=1.0, speed_scale=1.0)
    fill_buffers(r.buf, r.robot, cyc, cfg, 0.84)
    initial_state(r.robot, r.d, cyc, cfg, 0.84)
    return r


def test_an_untouched_run_is_not_caught():
    r = _bound_walk()
    with r.binding:
        mujoco.mj_step(r.robot.model, r.d, nstep=200)
        r.binding.check()
    assert r.buf.S[L.S_STEP] == 200 and r.binding.overwritten() == 0
    # the kept torques are what qfrc_applied holds at the joint dofs, and not all zero
    kept = r.buf.S[L.S_QFRC0:L.S_QFRC0 + 6]
    np.testing.assert_array_equal(kept, r.d.qfrc_applied[r.robot.joint_dofadr])
    assert np.abs(kept).max() > 1.0


def test_a_write_at_a_joint_dof_between_steps_is_caught_and_not_booked():
    """A push through qfrc_applied at a knee: the next step finds it, check() raises, and the
    ledger books the torque the step handed over, not the push."""
    r = _bound_walk()
    with r.binding:
        mujoco.mj_step(r.robot.model, r.d, nstep=100)
        r.binding.check()
        knee = int(r.robot.joint_dofadr[1])
        kept = float(r.buf.S[L.S_QFRC0 + 1])
        qvel0 = float(r.buf.S[L.S_QVEL0 + 1])
        row = int(r.buf.JP[1, L.J_ACT_FLEX])
        mech0 = float(r.buf.ACC[row, LG.A_MECH_MJ])
        r.d.qfrc_applied[knee] += 25.0
        mujoco.mj_step(r.robot.model, r.d)
        assert r.binding.overwritten() == 1
        assert float(r.buf.ACC[row, LG.A_MECH_MJ]) == mech0 + kept * qvel0 * r.buf.P[L.DT]
        with pytest.raises(BindingError, match="qfrc_applied at an actuated joint dof"):
            r.binding.check()
        assert r.binding.overwritten() == 0   # reported once
        # the root's dofs are free for a push: not caught
        r.d.qfrc_applied[0] = 5.0
        mujoco.mj_step(r.robot.model, r.d, nstep=3)
        r.binding.check()
    # leaving the block with an uncaught write raises too
    with pytest.raises(BindingError, match="qfrc_applied"):
        with r.binding:
            r.d.qfrc_applied[int(r.robot.joint_dofadr[4])] -= 3.0
            mujoco.mj_step(r.robot.model, r.d)


def test_an_integrator_that_does_not_move_by_the_next_qvel_is_refused(tmp_path, capsys):
    """The step books MuJoCo's work as tau_k qvel_{k+1} dt, which is tau_k delta q only where
    qpos moves by qvel_{k+1} dt (Euler, implicit, implicitfast): any other integrator is
    refused in one line naming the file, option/integrator and the accepted ones; exit 2.
    RK4 moves qpos by a blend of four stage velocities."""
    p = _edited(tmp_path, 'integrator="implicitfast"', 'integrator="RK4"')
    with pytest.raises(InputError, match="option/integrator") as e:
        robot_model.load(p)
    msg = str(e.value)
    assert str(p) in msg and "Euler | implicit | implicitfast" in msg and "\n" not in msg
    assert main(["walk", "--model", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert "option/integrator" in err and str(p) in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("integrator", ["Euler", "implicit"])
def test_the_integrators_that_move_by_the_next_qvel_load(tmp_path, integrator):
    p = _edited(tmp_path, 'integrator="implicitfast"', f'integrator="{integrator}"')
    assert int(robot_model.load(p).model.opt.integrator) == int(getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}"))
