"""The bench's native references (tools/bench/native_reference.py) on the real models: what they
step, not how fast (no timing)."""
import mckibben_biped  # noqa: F401 - first: it picks MuJoCo's GL backend before mujoco is imported
import mujoco
import numpy as np
import pytest

from mckibben_biped.tools import walking
from mckibben_biped.tools.bench import native_reference as NR
from mckibben_biped.tools.bench import scheme_steppers


@pytest.fixture(scope="module")
def runner():
    return walking.runner(None, compiled=True)


@pytest.fixture(scope="module")
def standing(runner):
    return NR.standing_reference(runner.robot, 10000, scheme_steppers.HIP_HEIGHT_M)


@pytest.fixture(scope="module")
def bundle_walk(runner):
    return scheme_steppers.record_walk(runner, "bundle")


def test_record_walk_takes_a_state_every_segment_of_the_walk(runner, bundle_walk):
    w, every = bundle_walk, NR.WALK_SEGMENT_STEPS
    assert w["every"] == every and len(w["qpos"]) == len(w["qvel"]) == len(w["joint_torque"]) == 10000 // every
    assert w["step_counts"]["steps"] == 10000
    # the first state is the walk's start state; the robot walks forward from it, 10 s of walking
    start, _ = scheme_steppers._scheme_segment(runner, "bundle")
    start()
    runner.buf.log_into(None)
    assert np.array_equal(w["qpos"][0], runner.d.qpos) and np.array_equal(w["qvel"][0], runner.d.qvel)
    assert np.all(np.diff(w["qpos"][:, 0]) > 0.0) and w["qpos"][-1, 0] - w["qpos"][0, 0] > 5.0
    # the muscles pull: every joint has torque somewhere along the walk
    assert np.all(np.abs(w["joint_torque"]).max(axis=0) > 1.0)


def test_servo_ctrl_for_torque_applies_the_walks_joint_torques(standing, bundle_walk):
    """At each of the walk's states, the native model's servos set by servo_ctrl_for_torque
    apply the joint torques the walk's muscles applied there (and nothing at the root)."""
    m, w = standing.m, bundle_walk
    ref = NR.walk_reference(m, w)
    d = mujoco.MjData(m)
    for k in range(0, len(w["qpos"]), 7):
        mujoco.mj_setState(m, d, ref.starts[k], NR.STATE)
        mujoco.mj_forward(m, d)
        tau = d.qfrc_actuator[w["joint_dofadr"]]
        assert tau == pytest.approx(w["joint_torque"][k], rel=1e-9, abs=1e-9)
        assert np.all(np.delete(d.qfrc_actuator, w["joint_dofadr"]) == 0.0)


def test_a_segment_depends_on_its_start_alone(standing, bundle_walk):
    """Each segment starts from its full state (mj_setState): stepping it after another segment
    gives bit for bit what a fresh MjData set to that start gives, and a call steps the same
    steps every time."""
    m = standing.m
    ref = NR.Reference(m, NR.walk_reference(m, bundle_walk).starts[[3, 20]], 50)
    ref(100)   # segment from start 3, then from start 20
    after = ref.d.qpos.copy(), ref.d.qvel.copy()
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, ref.starts[1], NR.STATE)
    mujoco.mj_step(m, d, nstep=50)
    assert np.array_equal(after[0], d.qpos) and np.array_equal(after[1], d.qvel)
    ref(100)
    assert np.array_equal(after[0], ref.d.qpos)
    assert ref.cycle_steps == 100 and ref.step_counts()["steps"] == 100 and ref.step_counts(130)["steps"] == 130


@pytest.mark.parametrize("scheme", ["bundle", "cylinder"])
def test_the_walk_reference_makes_the_walks_contacts_and_standing_does_not(runner, standing, scheme):
    """The point of the walk-matched reference: its contacts and constraint rows per step are
    the walk's within 5 % (measured: within 1 %), and its solver iterations within 10 %,
    where the standing reference, in double support all the time, makes 1.5 times the
    walk's contacts or more (measured: 7.8 against 4.1-4.3)."""
    walk = scheme_steppers.record_walk(runner, scheme)
    ref = NR.walk_reference(standing.m, walk)
    got, want = ref.step_counts(), walk["step_counts"]
    assert got["steps"] == want["steps"] == 10000
    for key, tol in (("ncon", 0.05), ("nefc", 0.05), ("solver_niter", 0.10)):
        assert got[key] == pytest.approx(want[key], rel=tol), key
    stand = standing.step_counts()
    assert stand["ncon"] > 1.5 * want["ncon"] and stand["nefc"] > 1.5 * want["nefc"]
