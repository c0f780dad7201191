"""MP4 video of a finished run, rendered offscreen with MuJoCo's renderer from the logged poses.

One run, many views: nothing is simulated again. Each frame takes the body poses the
control step logged (tools/recording_data.fk), turns them back into qpos (the inverse of
the joints' kinematics, `qpos_from_poses`), and lets MuJoCo place the geoms and the
model's tracking camera (`track`, mjcf/biped.xml) from it. The muscles are drawn as
capsules between their attachment points, coloured by pressure (blue 0, yellow half the
supply, red the supply, as in the rerun recording), and the time and the cost of transport
so far are written onto each frame with matplotlib's FreeType (no figure, no new dependency).

OpenGL: MuJoCo picks its backend from MUJOCO_GL when it is imported. The package sets
MUJOCO_GL=egl only when it is unset, no display is there and libEGL is (api/__init__.py); set
MUJOCO_GL=osmesa for software rendering. Where no backend works the error is one line
(exit 2 in the CLI), raised before any simulation starts (`check_backend`).
"""
from __future__ import annotations

import logging
import os
from pathlib import Path

import mujoco
import numpy as np

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.units import Pa_to_psi
from mckibben_biped.robot import results
from mckibben_biped.robot.run import RunResult, is_cylinder
from mckibben_biped.tools.recording import content as D

log = logging.getLogger(__name__)
CAMERA = "track"
MUSCLE_RADIUS_M = 0.012
FPS_RANGE = (1.0, 120.0)


class RenderBackendError(InputError):
    """No OpenGL backend could make an offscreen context."""


def check_backend(width: int = 64, height: int = 48) -> str:
    """Make (and drop) a tiny offscreen context; the backend's name, or RenderBackendError."""
    backend = os.environ.get("MUJOCO_GL", "") or "glfw (MuJoCo's default)"
    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
    import warnings
    try:
        with warnings.catch_warnings():   # GLFW warns before it fails: the error below says it all
            warnings.simplefilter("ignore")
            r = mujoco.Renderer(m, height, width)
    except Exception as e:  # noqa: BLE001 - every backend failure reads the same to the user
        raise RenderBackendError("MUJOCO_GL", os.environ.get("MUJOCO_GL", ""),
                                 "egl or osmesa with a working OpenGL library (e.g. libegl1 or libosmesa6), "
                                 "set before Python starts", hint=f"{backend}: {str(e).splitlines()[0][:90]}") from None
    r.close()
    return backend


def qpos_from_poses(m: mujoco.MjModel, xpos: np.ndarray, xquat: np.ndarray) -> np.ndarray:
    """qpos (F, nq) whose forward kinematics gives the body poses xpos (F, nbody, 3), xquat wxyz.

    Each body's pose relative to its parent, against its pose at qpos0 (body_pos, body_quat),
    gives its joints: a slide's displacement along its axis, a hinge's angle about its axis
    (hinges pivot at the body origin in this model). A free joint takes the pose as it is.
    """
    F = xpos.shape[0]
    qpos = np.tile(m.qpos0, (F, 1))
    mats = D._quat_to_mat(xquat)
    for b in range(1, m.nbody):
        n, j0 = int(m.body_jntnum[b]), int(m.body_jntadr[b])
        if n == 0:
            continue
        p = int(m.body_parentid[b])
        rel_pos = np.einsum("fji,fj->fi", mats[:, p], xpos[:, b] - xpos[:, p])
        rel_q = _qmul(_qconj(xquat[:, p]), xquat[:, b])
        local = _qmul(np.broadcast_to(_qconj(m.body_quat[b]), rel_q.shape), rel_q)
        frame = D._quat_to_mat(m.body_quat[b][None])[0]
        for j in range(j0, j0 + n):
            adr, kind, axis = int(m.jnt_qposadr[j]), m.jnt_type[j], m.jnt_axis[j]
            if kind == mujoco.mjtJoint.mjJNT_SLIDE:
                qpos[:, adr] = (rel_pos - m.body_pos[b]) @ (frame @ axis)
            elif kind == mujoco.mjtJoint.mjJNT_HINGE:
                if np.any(m.jnt_pos[j] != 0):
                    raise InputError(f"joint {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)} pos",
                                     m.jnt_pos[j].tolist(), "0 0 0 (a hinge at its body's origin) for video")
                qpos[:, adr] = 2.0 * np.arctan2(local[:, 1:] @ axis, local[:, 0])
            elif kind == mujoco.mjtJoint.mjJNT_FREE:
                qpos[:, adr:adr + 3], qpos[:, adr + 3:adr + 7] = xpos[:, b], xquat[:, b]
            else:
                raise InputError("joint type", int(kind), "slide, hinge or free for video")
    return qpos


def _qconj(q):
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _qmul(a, b):
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], -1)


def frame_rows(res: RunResult, fps: float) -> np.ndarray:
    """Log rows of the frames: t = k / fps for every k with t inside the run."""
    if not (FPS_RANGE[0] <= fps <= FPS_RANGE[1]):
        raise InputError("--fps", fps, f"[{FPS_RANGE[0]:g}, {FPS_RANGE[1]:g}] frames per second")
    T = len(res.log) * res.dt
    n = int(np.floor(T * fps + 1e-9))
    return np.minimum(np.round(np.arange(n) / fps / res.dt).astype(int), len(res.log) - 1)


class _Text:
    """White text on a dark band, drawn with FreeType straight into the frame."""

    def __init__(self, size_px: int):
        from matplotlib import font_manager, ft2font
        self.font = ft2font.FT2Font(font_manager.findfont("DejaVu Sans Mono"))
        self.font.set_size(size_px, 72)

    def draw(self, img: np.ndarray, lines: list[str], x: int = 8, y: int = 6):
        for line in lines:
            self.font.set_text(line, 0.0)
            self.font.draw_glyphs_to_bitmap()
            a = np.asarray(self.font.get_image(), dtype=np.float32) / 255.0
            h, w = min(a.shape[0], img.shape[0] - y - 2), min(a.shape[1], img.shape[1] - x - 2)
            if h <= 0 or w <= 0:
                return
            band = img[y - 2:y + h + 2, x - 4:x + w + 4].astype(np.float32)
            img[y - 2:y + h + 2, x - 4:x + w + 4] = (0.35 * band).astype(np.uint8)
            region = img[y:y + h, x:x + w].astype(np.float32)
            img[y:y + h, x:x + w] = (region * (1 - a[:h, :w, None]) + 255.0 * a[:h, :w, None]).astype(np.uint8)
            y += h + 8


def _add_muscles(scene, ends: np.ndarray, rgba: np.ndarray):
    """Append one capsule per muscle (ends (M, 2, 3) m, rgba (M, 4) uint8) to the scene."""
    eye = np.eye(3).ravel()
    for k in range(len(ends)):
        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), eye,
                            rgba[k].astype(np.float32) / 255.0)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, MUSCLE_RADIUS_M, ends[k, 0], ends[k, 1])
        scene.ngeom += 1


def render_frames(res: RunResult, fps: float = 25.0, width: int = 640, height: int = 480):
    """Yield the frames (height, width, 3) uint8 of the run at `fps`."""
    m = res.robot.model
    rows = frame_rows(res, fps)
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA) < 0:
        raise InputError("camera", CAMERA, "a camera of that name in the MJCF (tracking the robot)", res.robot.path)
    xpos, xquat, xmat = D.fk(res, rows)
    qpos = qpos_from_poses(m, xpos, xquat)
    muscles = not is_cylinder(res.config.actuation)
    supply = res.config.supply_Pa
    if muscles:
        ends = D.muscle_points(res, xpos, xmat)
        colours = D.pressure_colors(results.pressures_Pa(res.log[rows], res.robot, res.config.actuation), supply)
    cot = D.cot_so_far(res, rows)
    fibers = f", {res.config.fibers} fibers" if res.config.actuation == "bundle" else ""
    title = f"{res.config.gait}: {res.config.actuation}{fibers}, {Pa_to_psi(res.config.supply_Pa):g} psi"
    legend = f"muscle pressure: blue 0 .. red {Pa_to_psi(supply):.0f} psi" if muscles else "cylinders (not drawn)"
    text = _Text(max(10, height // 32))
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
    m.vis.global_.offheight = max(m.vis.global_.offheight, height)
    d = mujoco.MjData(m)
    renderer = mujoco.Renderer(m, height, width)
    try:
        for i, row in enumerate(rows):
            d.qpos[:] = qpos[i]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_camlight(m, d)
            renderer.update_scene(d, camera=CAMERA)
            if muscles:
                _add_muscles(renderer.scene, ends[i], colours[i])
            img = renderer.render().copy()
            c = "-" if not np.isfinite(cot[i]) else f"{cot[i]:.2f}"
            text.draw(img, [title, f"t = {results.time_s(res.log)[row]:6.2f} s   COT so far {c}", legend])
            yield img
    finally:
        renderer.close()


def write_video(res: RunResult, path, fps: float = 25.0, width: int = 640, height: int = 480) -> Path:
    """Render the run to an H.264 MP4 at `path` (written to a temporary name, then renamed)."""
    import imageio.v2 as imageio

    from mckibben_biped.tools.io.files import atomic_path
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise InputError("--video", str(path), "a file name ending in .mp4")
    for name, v, lo, hi in (("width", width, 64, 3840), ("height", height, 48, 2160)):
        if not (lo <= int(v) <= hi) or int(v) % 16:
            raise InputError(f"video {name}", v, f"a multiple of 16 in [{lo}, {hi}] px")
    check_backend()
    n = 0
    with atomic_path(path, ".mp4") as tmp:
        writer = imageio.get_writer(str(tmp), format="FFMPEG", fps=fps, codec="libx264", quality=7,
                                    macro_block_size=16, ffmpeg_log_level="error")
        try:
            for img in render_frames(res, fps, width, height):
                writer.append_data(img)
                n += 1
        finally:
            writer.close()
    log.info("wrote %s: %d frames at %g fps", path, n, fps)
    return path
