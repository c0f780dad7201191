"""The model outside the project: the static keyframe, the tracking camera, the native variant."""
from __future__ import annotations

import mckibben_biped  # noqa: F401 - first: it picks MuJoCo's GL backend before mujoco is imported
import mujoco
import numpy as np
import pytest

from mckibben_biped.actuators import kernels as K
from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot import model as robot_model
from mckibben_biped.robot import native_model as N
from mckibben_biped.tools.cli.main import main


@pytest.fixture(scope="module")
def robot():
    return robot_model.load()


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    path = tmp_path_factory.mktemp("native") / "biped_native.xml"
    xml, fits = N.native_mjcf_xml()
    path.write_text(xml)
    return path, fits


def test_static_keyframe_is_the_gait_start(robot):
    """The keyframe written in mjcf/biped.xml is what keyframe_qpos() generates (rounded to 1e-6)."""
    m = robot.model
    k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, N.KEY_NAME)
    assert k >= 0, "mjcf/biped.xml lacks its keyframe"
    want = N.keyframe_qpos(robot)
    got = m.key_qpos[k]
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(j)) for j in range(m.njnt)]
    assert np.allclose(got, want, atol=1e-6), (
        f"mjcf/biped.xml <key name='{N.KEY_NAME}'> qpos is stale for joints {names}: write "
        f"qpos=\"{' '.join(f'{v:.6g}' for v in want)}\"")


def test_tracking_camera_follows_the_robot(robot):
    m = robot.model
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "track")
    assert cam >= 0 and m.cam_mode[cam] == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    x0 = d.cam_xpos[cam].copy()
    d.qpos[0] += 2.0
    mujoco.mj_forward(m, d)
    assert d.cam_xpos[cam][0] == pytest.approx(x0[0] + 2.0, abs=1e-9)


def _settle(m, seconds=2.0):
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, N.KEY_NAME))
    start = d.qpos.copy()
    mujoco.mj_step(m, d, nstep=int(seconds / m.opt.timestep))
    return start, d.qpos.copy()


def test_native_variant_stands_without_callbacks_and_the_user_model_does_not(native, robot):
    for name in ("control", "act_dyn", "act_gain", "act_bias"):
        assert getattr(mujoco, f"get_mjcb_{name}")() is None   # plain MuJoCo, as a viewer has it
    m = mujoco.MjModel.from_xml_path(str(native[0]))
    assert all(m.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_USER and m.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_USER
               for a in range(m.nu))
    start, end = _settle(m)
    assert abs(end[1] - start[1]) < 0.02, "the native variant sags more than 2 cm in 2 s"
    # The first pose of the default gait is a deep crouch (knees 0.86 and 1.0 rad), and the torso
    # pitch is free: the fixed-pressure muscles give a little and the torso leans until the pose
    # holds (measured: pitch -0.06 rad, left knee +0.094 rad, then still). Standing = settled
    # there, neither collapsing (the callback model below drops 0.40 m) nor still moving.
    assert np.abs(end[2:] - start[2:]).max() < 0.12
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, N.KEY_NAME))
    d.qpos[:] = end       # the keyframe's ctrl holds the pose; start from where it settled
    mujoco.mj_step(m, d, nstep=int(0.5 / m.opt.timestep))
    assert np.abs(d.qpos - end).max() < 0.01, "the native variant is still moving after 2 s"
    # the callback model, with no callbacks, has no actuator force: it collapses (the issue saw -0.40 m)
    start_u, end_u = _settle(robot.model)
    assert end_u[1] - start_u[1] < -0.2


def test_native_muscle_force_follows_the_force_law(native, robot):
    """MuJoCo's own actuator force on the native variant against actuators/kernels.tuned_force."""
    path, fits = native
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    supply = 2.0684e6
    worst = 0.0
    for j, jn in enumerate(JOINTS):
        for s, side in enumerate(("flexor", "extensor")):
            a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{jn}_{side}")
            des = robot.muscles[2 * j + s]
            fib = des.fiber
            lo, hi = robot.joint_range[j]
            for q in np.linspace(lo, hi, 5):
                for p in (0.3 * supply, 0.9 * supply):
                    mujoco.mj_resetData(m, d)
                    d.qpos[robot.joint_qadr[j]] = q
                    d.act[m.actuator_actadr[a]] = p
                    mujoco.mj_forward(m, d)
                    eps = des.eps0 - d.actuator_length[a] / fib.l0_m
                    law = K.tuned_force(p, eps, fib.r0_m, fib.alpha0_rad, fib.blocked_force_fit.as_array(),
                                        fib.free_strain_fit.as_array())
                    worst = max(worst, abs(-d.actuator_force[a] - law) / fits[f"{jn}_{side}"]["max_force_N"])
    # the fit is a plane in (p, p L) through a curved law: 5.5 % of peak tension at worst on its grid
    assert worst < 0.06
    assert all(f["rms_rel"] < 0.02 for f in fits.values())


def test_cli_writes_the_native_variant(tmp_path, capsys):
    out = tmp_path / "n.xml"
    assert main(["mjcf", "--native", str(out)]) == 0
    assert mujoco.MjModel.from_xml_path(str(out)).nkey == 1
    assert main(["mjcf", "--native", str(tmp_path / "x.xml"), "--supply-psi", "900"]) == 2
    assert "--supply-psi" in capsys.readouterr().err and not (tmp_path / "x.xml").exists()


def test_servo_ctrl_for_torque_gives_those_joint_torques_and_a_pd_pull(robot):
    """robot/native.servo_ctrl_for_torque: at a bent, moving pose the servos apply the torques
    asked for; moved away from that pose they pull back with the run's PD gains."""
    from mckibben_biped.robot import native as NA
    from mckibben_biped.robot.run import GAINS
    m = NA.native_model(str(robot.path))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    lo, hi = robot.joint_range[:, 0], robot.joint_range[:, 1]
    q = lo + (hi - lo) * rng.uniform(0.2, 0.8, len(JOINTS))
    qd = rng.normal(0.0, 2.0, len(JOINTS))
    tau = rng.normal(0.0, 50.0, len(JOINTS))
    d.qpos[robot.joint_qadr], d.qvel[robot.joint_dofadr] = q, qd
    d.ctrl[:] = NA.servo_ctrl_for_torque(m, q, qd, tau)
    d.act[:] = d.ctrl
    mujoco.mj_forward(m, d)
    assert d.qfrc_actuator[robot.joint_dofadr] == pytest.approx(tau, rel=1e-9, abs=1e-9)
    kp = np.array([GAINS[jn.split("_")[0]][0] for jn in JOINTS])
    d.qpos[robot.joint_qadr] = q + 0.01
    mujoco.mj_forward(m, d)
    assert d.qfrc_actuator[robot.joint_dofadr] == pytest.approx(tau - 0.01 * kp, rel=1e-9, abs=1e-9)
