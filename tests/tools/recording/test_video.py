"""Video from a run's logged poses: the pose inversion, the MP4 read back, no-GL as one line."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from mckibben_biped.robot import layout as L
from mckibben_biped.robot.run import RunConfig
from mckibben_biped.tools.recording import content as D
from mckibben_biped.tools import walking
from mckibben_biped.tools.recording import video
from mckibben_biped.tools.cli.main import main


@pytest.fixture(scope="module")
def run():
    return walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=1.0))


def _gl_or_skip():
    try:
        video.check_backend()
    except video.RenderBackendError as e:
        pytest.skip(f"no offscreen OpenGL here: {e}")


def test_qpos_from_logged_poses_is_the_simulated_qpos(run):
    """Inverting the logged body poses gives back the root slides and joint angles the step logged
    from qpos directly (no backlash, so the logged angle is the joint's own)."""
    rows = np.arange(0, len(run.log), 7)
    xpos, xquat, _ = D.fk(run, rows)
    q = video.qpos_from_poses(run.robot.model, xpos, xquat)
    lg = run.log[rows]
    assert np.allclose(q[:, 0], lg[:, L.L_X], atol=1e-9)
    assert np.allclose(q[:, 1], lg[:, L.L_Z], atol=1e-9)
    assert np.allclose(q[:, run.robot.joint_qadr], lg[:, L.L_Q:L.L_Q + 6], atol=1e-9)
    assert np.ptp(q[:, run.robot.joint_qadr[1]]) > 0.3   # the knee really moved: not a constant pose


def test_frame_rows_cover_the_run_at_the_rate(run):
    assert len(video.frame_rows(run, 25.0)) == 25
    assert len(video.frame_rows(run, 30.0)) == 30
    with pytest.raises(video.InputError, match="--fps"):
        video.frame_rows(run, 0.0)


def test_walk_video_reads_back_with_its_frame_count(tmp_path):
    _gl_or_skip()
    import imageio.v2 as imageio
    out = tmp_path / "run.mp4"
    assert main(["walk", "--duration", "1.2", "--video", str(out), "--fps", "20"]) == 0
    reader = imageio.get_reader(str(out))
    frames = [f for f in reader]
    assert len(frames) == 24 and frames[0].shape == (480, 640, 3)
    assert reader.get_meta_data()["fps"] == pytest.approx(20.0)
    # the robot moved and the overlay changed: the frames are not all alike
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temporary left


def test_no_gl_backend_is_one_line_and_exit_2(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "glfw"   # GLFW needs a display: none here
    out = tmp_path / "x.mp4"
    p = subprocess.run([sys.executable, "-m", "mckibben_biped.tools.cli.main", "walk", "--duration", "0.2",
                        "--video", str(out)], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "MUJOCO_GL" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()


def test_video_refuses_a_wrong_suffix(tmp_path, capsys):
    assert main(["walk", "--duration", "0.2", "--video", str(tmp_path / "x.avi")]) == 2
    assert "--video" in capsys.readouterr().err
