"""Rerun recordings (.rrd) of one walk, written from a finished RunResult.

`write_rrd(res, path)` writes, on the `sim_time` timeline:

* world/robot/<body>/<geom>: every body's geoms from the compiled model, static, in body
  coordinates; world/robot/<body> carries the body's pose (Transform3D) per 3D frame.
  Poses are the body poses the control step logged as MuJoCo computed them (fk()).
* world/muscles: one segment per muscle between two attachment points (muscle_path();
  a drawing only: the model's tendons are fixed tendons), coloured by pressure from 0
  (blue) to the supply pressure (red).
* world/grf: ground reaction force arrows from the feet's logged touch sensors (grf()).
* time series, one entity per leg and quantity (series named "<joint> <signal>"):
  joints/<leg> (angle, reference), muscles/<leg>/pressure and /active_fibers (flexor,
  extensor) or cylinders/<leg>/pressure, power/<leg> (supply, throttling, mechanical);
  and ledger (cumulative J), cot/so_far, grf/vertical. <leg> is right or left.
* a default blueprint: the 3D view beside tabs of time-series panels.

Everything goes through `send_columns` with numpy arrays; a 10 s recording adds about a
fifth to the walk's wall time (overhead_ratio(); docs/recording.md has the breakdown).
The file is written atomically.
"""
from __future__ import annotations

import time
from pathlib import Path

import mujoco
import numpy as np

from actuators.units import psi_to_Pa
from gaits import JOINTS
from robot import layout as L
from robot import results
from robot.run import RunResult

APP_ID = "mckibben-biped"
TIMELINE = "sim_time"
FRAME_HZ = 50.0        # 3D poses, muscles: a frame per 20 ms is smooth at walking speeds
SCALAR_HZ = 100.0      # time series: 10 ms, the valve's time constant (the log itself is 1 kHz)
GRF_HZ = 25.0          # ground reaction arrows
GRF_SCALE_M_PER_N = 0.0005   # arrow length: 0.5 m per kN
COT_MIN_DISTANCE_M = 0.5
G = results.G

# Muscle drawing: (origin, insertion), each (body, local point) or a site name.
# Torso points are not sites (the torso has only torso_site): they sit 0.09 m in front of
# / behind the hip axis, 0.12 m up. Knee muscles are long (hip to upper shank, like
# quadriceps / hamstrings); ankle muscles run from the upper shank to toe / heel.
_TORSO_FRONT, _TORSO_BACK = (0.09, 0.12), (-0.09, 0.12)


def muscle_path(joint: str, side: str):
    """(origin, insertion) of the drawn muscle: each a site name or ("torso", (x, y, z))."""
    s = joint.split("_")[1]
    y = -0.09 if s == "r" else 0.09
    kind = joint.split("_")[0]
    front = side == "flexor"
    if kind == "hip":
        tx, tz = _TORSO_FRONT if front else _TORSO_BACK
        return ("torso", (tx, y, tz)), f"thigh_{s}_{'front' if front else 'back'}"
    if kind == "knee":   # knee flexor behind (hamstring), extensor in front (quadriceps)
        return (f"hip_{s}_back", f"shank_{s}_back") if front else (f"hip_{s}_front", f"shank_{s}_front")
    # ankle: flexor = dorsiflexor in front (tibialis), extensor behind (calf)
    return (f"shank_{s}_front", f"foot_{s}_toe") if front else (f"shank_{s}_back", f"foot_{s}_heel")


# ---------------------------------------------------------------------------------------
# replay


def qpos_from_log(res: RunResult, rows=slice(None)) -> np.ndarray:
    lg = res.log[rows]
    m = res.robot.model
    q = np.zeros((len(lg), m.nq))
    q[:, 0] = lg[:, L.L_X]
    q[:, 1] = lg[:, L.L_Z]
    q[:, res.robot.joint_qadr] = lg[:, L.L_Q:L.L_Q + 6]
    return q


def fk(res: RunResult, rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body xpos (F, nbody, 3), xquat wxyz (F, nbody, 4), xmat (F, nbody, 3, 3) at log rows.

    The control step logs every body's pose as MuJoCo computed it (robot/layout.l_pose), so
    nothing is replayed; the world body (0) is the identity.
    """
    m = res.robot.model
    lg = res.log[rows]
    n = len(lg)
    c0 = L.l_pose(m.nu)
    poses = lg[:, c0:c0 + (m.nbody - 1) * L.POSE_STRIDE].reshape(n, m.nbody - 1, L.POSE_STRIDE)
    xpos = np.zeros((n, m.nbody, 3))
    xquat = np.zeros((n, m.nbody, 4))
    xquat[:, 0, 0] = 1.0
    xpos[:, 1:] = poses[:, :, :3]
    xquat[:, 1:] = poses[:, :, 3:]
    return xpos, xquat, _quat_to_mat(xquat)


def _quat_to_mat(q):
    """Rotation matrices from unit quaternions wxyz, vectorised."""
    w, x, y, z = (q[..., i] for i in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def grf(res: RunResult, rows) -> tuple[np.ndarray, np.ndarray]:
    """Ground reaction force on each foot (F, 2, 3) N and where it is drawn (F, 2, 3), feet r, l.

    The force is the feet's touch sensors as the simulation computed them (the normal
    contact force summed over each sole, logged by the control step one step late): the
    vertical component only, since a touch sensor does not see friction. It is drawn from
    the sole's centre on the floor; NaN while the foot carries under 1 N.
    """
    m = res.robot.model
    lg = res.log[rows]
    n = len(lg)
    c = L.l_touch(m.nu)
    fz = lg[:, c:c + 2]
    force = np.zeros((n, 2, 3))
    force[:, :, 2] = fz
    xpos, _, xmat = fk(res, rows)
    point = np.empty((n, 2, 3))
    for k, g in enumerate(res.robot.foot_geoms):
        b = int(m.geom_bodyid[g])
        point[:, k] = xpos[:, b] + np.einsum("fij,j->fi", xmat[:, b], m.geom_pos[g])
    point[:, :, 2] = 0.0
    point[fz <= 1.0] = np.nan
    return force, point


# ---------------------------------------------------------------------------------------
# derived series


def ledger_series(res: RunResult) -> dict:
    """The ledger so far (J) at every step: supply, throttling, delivered, mechanical_positive.

    Read from the running totals the control step logs (robot/layout.l_ledger), which are the
    same accumulators the run's totals come from.
    """
    m = res.robot.model
    c = L.l_ledger(m.nu, m.nbody)
    names = ("supply", "throttling", "delivered", "mechanical_positive")
    return {n: res.log[:, c + i] for i, n in enumerate(names)}


def cot_so_far(res: RunResult, supply_cum: np.ndarray | None = None) -> np.ndarray:
    """Cumulative supply / (m g distance so far); NaN until 0.5 m travelled."""
    if supply_cum is None:
        supply_cum = ledger_series(res)["supply"]
    dist = res.log[:, L.L_X] - res.log[0, L.L_X]
    with np.errstate(divide="ignore", invalid="ignore"):
        cot = supply_cum / (res.robot.mass_kg * G * dist)
    cot[dist < COT_MIN_DISTANCE_M] = np.nan
    return cot


def pressure_colors(p: np.ndarray, p_max: float) -> np.ndarray:
    """RGBA uint8: 0 Pa blue, half supply yellow, supply red (linear between)."""
    stops = np.array([[40, 80, 220], [240, 220, 40], [220, 30, 30]], dtype=float)
    x = np.clip(np.asarray(p, float) / p_max, 0.0, 1.0) * 2.0
    i = np.minimum(x.astype(int), 1)
    f = (x - i)[..., None]
    rgb = stops[i] * (1 - f) + stops[i + 1] * f
    out = np.empty(rgb.shape[:-1] + (4,), dtype=np.uint8)
    out[..., :3] = rgb.round()
    out[..., 3] = 255
    return out


def _packed(rgba: np.ndarray) -> np.ndarray:
    """RGBA uint8 (..., 4) as rerun's packed 0xRRGGBBAA uint32 (no per-colour conversion)."""
    c = rgba.astype(np.uint32)
    return ((c[..., 0] << 24) | (c[..., 1] << 16) | (c[..., 2] << 8) | c[..., 3]).reshape(-1)


def _segments(rr, seg: np.ndarray):
    """(N, 2, 3) segments as a LineStrip3D arrow array, built without a Python loop."""
    import pyarrow as pa
    dt = rr.components.LineStrip3DBatch._ARROW_DATATYPE
    n = len(seg)
    pts = pa.FixedSizeListArray.from_arrays(pa.array(seg.astype(np.float32).reshape(-1)), type=dt.value_type)
    return pa.ListArray.from_arrays(pa.array(np.arange(0, 2 * n + 1, 2, dtype=np.int32)), pts,
                                    type=dt)


def _stride(res: RunResult, hz: float) -> int:
    return max(1, int(round(1.0 / (hz * res.dt))))


def muscle_points(res: RunResult, xpos, xmat) -> dict:
    """{'<joint>.<side>': (F, 2, 3)} world end points of each drawn muscle."""
    m = res.robot.model
    out = {}
    for jn in JOINTS:
        for side in ("flexor", "extensor"):
            ends = []
            for a in muscle_path(jn, side):
                if isinstance(a, tuple):
                    b, local = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, a[0]), np.array(a[1])
                else:
                    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, a)
                    b, local = int(m.site_bodyid[sid]), m.site_pos[sid]
                ends.append(xpos[:, b] + np.einsum("fij,j->fi", xmat[:, b], local))
            out[f"{jn}.{side}"] = np.stack(ends, axis=1)
    return out


# ---------------------------------------------------------------------------------------
# writing


def _xyzw(wxyz):
    w = np.asarray(wxyz)
    return np.concatenate([w[..., 1:], w[..., :1]], axis=-1)


def _static_geometry(rec, rr, m):
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        gname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
        size, pos, quat = m.geom_size[g], m.geom_pos[g], _xyzw(m.geom_quat[g])
        color = (np.asarray(m.geom_rgba[g]) * 255).round().astype(np.uint8)
        typ = m.geom_type[g]
        path = f"world/robot/{bname}/{gname}" if b > 0 else f"world/{gname}"
        rot = rr.Quaternion(xyzw=quat)
        if typ == mujoco.mjtGeom.mjGEOM_PLANE:
            hx, hy = (size[0] or 50.0), (size[1] or 50.0)
            rec.log(path, rr.Boxes3D(half_sizes=[[hx, hy, 0.001]], centers=[pos - [0, 0, 0.001]],
                                     colors=[color], fill_mode="solid"), static=True)
        elif typ == mujoco.mjtGeom.mjGEOM_BOX:
            rec.log(path, rr.Boxes3D(half_sizes=[size], centers=[pos], quaternions=[rot], colors=[color],
                                     fill_mode="solid"), static=True)
        elif typ == mujoco.mjtGeom.mjGEOM_CAPSULE or typ == mujoco.mjtGeom.mjGEOM_CYLINDER:
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, m.geom_quat[g])
            axis = R.reshape(3, 3)[:, 2]
            rec.log(path, rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]],
                                        translations=[pos - size[1] * axis], quaternions=[rot],
                                        colors=[color]), static=True)
        elif typ == mujoco.mjtGeom.mjGEOM_SPHERE:
            rec.log(path, rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], centers=[pos], colors=[color],
                                          fill_mode="solid"), static=True)
        elif typ == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            rec.log(path, rr.Ellipsoids3D(half_sizes=[size], centers=[pos], quaternions=[rot], colors=[color],
                                          fill_mode="solid"), static=True)


LEGS = (("right", "_r"), ("left", "_l"))


def series_layout(robot, actuation: str) -> dict:
    """{entity path: (series names, log columns, step plot?)}: what needs no run data.

    One entity per leg and quantity, its series named `<joint> <signal>`: rerun's cost is
    mostly per entity (~0.4 ms each), so grouping the six joints into two legs keeps a
    recording cheap. Log columns are a list (one per series) or, for power, a list of lists
    summed per series; `ledger` and `cot/so_far` are derived (None).
    """
    labels = dict((name, a) for a, name in results.labels_for(robot, actuation))
    cyl = actuation == "cylinder"
    sides = ("cylinder",) if cyl else ("flexor", "extensor")
    out = {}
    for leg, suffix in LEGS:
        joints = [(j, jn) for j, jn in enumerate(JOINTS) if jn.endswith(suffix)]
        out[f"joints/{leg}"] = ([f"{jn} {w}" for _, jn in joints for w in ("angle", "reference")],
                                [c for j, _ in joints for c in (L.L_Q + j, L.L_QREF + j)], False)
        act = [(jn, side, L.L_ACT0 + L.L_ACT_STRIDE * labels[f"{jn}.{side}"]) for _, jn in joints for side in sides]
        names = [f"{jn} {side}" for jn, side, _ in act]
        pressure = [c + L.LA_PRESSURE for *_, c in act]
        if cyl:
            out[f"cylinders/{leg}/pressure"] = (names, pressure, False)
        else:
            out[f"muscles/{leg}/pressure"] = (names, pressure, False)
            out[f"muscles/{leg}/active_fibers"] = (names, [c + L.LA_NACT for *_, c in act], True)
        out[f"power/{leg}"] = ([f"{jn} {sig}" for _, jn in joints for sig in POWER_SERIES],
                               [[c + f for j2, _, c in act if j2 == jn]
                                for _, jn in joints for f in (L.LA_SUPPLY, L.LA_THROTTLING, L.LA_MECH)], False)
    out["ledger"] = (["supply", "throttling", "delivered", "mechanical_positive"], None, False)
    out["cot/so_far"] = (["COT so far"], None, False)
    return out


def series_groups(res: RunResult, rows=slice(None)) -> dict:
    """{entity path: (series names, values (samples, k), step plot?)} at log rows `rows`.

    The values are robot.results.timeseries() columns (tests/test_recording.py checks it),
    read straight from the log.
    """
    lg = res.log[rows]
    out = {}
    for ent, (names, cols, step) in series_layout(res.robot, res.config.actuation).items():
        if cols is None:
            continue
        if isinstance(cols[0], list):
            v = np.column_stack([lg[:, c].sum(axis=1) for c in cols])
        else:
            v = lg[:, cols]
        out[ent] = (names, v, step)
    led = ledger_series(res)
    cot = cot_so_far(res, led["supply"])
    out["ledger"] = (list(led), np.column_stack(list(led.values()))[rows], False)
    out["cot/so_far"] = (["COT so far"], cot[rows][:, None], False)
    return out


POWER_SERIES = ("supply", "throttling", "mechanical")


def blueprint(actuation: str):
    """The 3D view beside tabs of time series; each tab a right-leg and a left-leg panel."""
    import rerun.blueprint as rrb

    def legs(title, path, unit):
        return [rrb.TimeSeriesView(origin=path.format(leg), name=f"{title} {leg} ({unit})") for leg, _ in LEGS]

    if actuation == "cylinder":
        pressure = [rrb.Vertical(*legs("cylinder pressure", "cylinders/{}/pressure", "Pa"), name="pressure")]
    else:
        pressure = [rrb.Vertical(*legs("muscle pressure", "muscles/{}/pressure", "Pa"), name="pressure"),
                    rrb.Vertical(*legs("active fibers", "muscles/{}/active_fibers", "-"), name="fibers")]
    tabs = [rrb.Vertical(*legs("joint angle", "joints/{}", "rad"), name="joints"), *pressure,
            rrb.Vertical(*legs("power", "power/{}", "W"), name="power"),
            rrb.Vertical(rrb.TimeSeriesView(origin="ledger", name="ledger (J, cumulative)"),
                         rrb.TimeSeriesView(origin="cot", name="COT so far"),
                         rrb.TimeSeriesView(origin="grf", name="vertical GRF (N)"), name="ledger")]
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Spatial3DView(origin="world", name="robot"), rrb.Tabs(*tabs), column_shares=[1, 1]),
        collapse_panels=True)


class Recording:
    """A recording being written: the part that needs no run data first, the run after.

    `Recording(path, robot, actuation)` opens the file (a temporary name beside `path`) and,
    in a background thread, writes the blueprint, the static geometry and every entity's
    names and styles. MuJoCo releases the GIL while it steps, so started before a run this
    overlaps the simulation on another core. `finish(res)` then sends the run's columns and
    renames the file into place; `abort()` removes it. `write_rrd` does both in sequence.
    """

    def __init__(self, path, robot, actuation: str):
        import threading

        from tools.fileio import atomic_path

        self.path = Path(path)
        self.robot, self.actuation = robot, actuation
        self._ctx = atomic_path(self.path, ".rrd")
        self._tmp = self._ctx.__enter__()
        self._rec = None
        self._error = None
        self._thread = threading.Thread(target=self._prelude, name="rrd-prelude", daemon=True)
        self._thread.start()

    def _prelude(self):
        import rerun as rr
        try:
            rec = rr.RecordingStream(APP_ID, send_properties=False)
            rec.save(self._tmp, default_blueprint=blueprint(self.actuation))
            self._rec = rec
            m = self.robot.model
            rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            _static_geometry(rec, rr, m)
            if self.actuation != "cylinder":
                rec.log("world/muscles", rr.LineStrips3D.from_fields(
                    radii=[0.012], labels=[n for _, n in results.labels_for(self.robot, self.actuation)],
                    show_labels=False), static=True)
            rec.log("world/grf", rr.Arrows3D.from_fields(colors=[[20, 160, 60]], radii=[0.01],
                                                          labels=["foot_r", "foot_l"], show_labels=False),
                    static=True)
            rec.log("grf/vertical", rr.SeriesLines(names=["foot_r", "foot_l"]), static=True)
            for ent, (names, _, step) in series_layout(self.robot, self.actuation).items():
                rec.log(ent, rr.SeriesLines(names=names, interpolation_mode="StepAfter" if step else "Linear"),
                        static=True)
        except BaseException as e:   # re-raised in finish(), in the caller's thread
            self._error = e

    def _join(self):
        self._thread.join()
        if self._error is not None:
            raise self._error

    def finish(self, res: RunResult, every_n: int | None = None, scalar_every: int | None = None) -> Path:
        """Send the run's columns and put the file in place. every_n: log steps per 3D frame
        (default: FRAME_HZ); scalar_every: per time-series sample (default: SCALAR_HZ)."""
        import rerun as rr
        try:
            self._join()
            if res.config.actuation != self.actuation or res.robot is not self.robot:
                raise ValueError("Recording.finish: the run is not the one the recording was opened for")
            _send_run(self._rec, rr, res, every_n or _stride(res, FRAME_HZ), scalar_every or _stride(res, SCALAR_HZ))
            # disconnect() flushes the file sink; a separate flush() would block twice
            self._rec.disconnect()
        except BaseException as e:
            self._close(e)
            raise
        self._ctx.__exit__(None, None, None)
        return self.path

    def abort(self):
        """Drop the recording: no file is left behind."""
        try:
            self._thread.join()
        finally:
            self._close(RuntimeError("recording aborted"))

    def _close(self, exc):
        if self._rec is not None:
            self._rec.disconnect()
        try:
            self._ctx.__exit__(type(exc), exc, None)
        except BaseException:
            pass


def _send_run(rec, rr, res: RunResult, every_n: int, scalar_every: int):
    m = res.robot.model
    lg = res.log
    t = lg[:, L.L_TIME]
    rows3 = slice(0, len(lg), every_n)
    rowss = slice(0, len(lg), scalar_every)
    rowsg = slice(0, len(lg), max(every_n, _stride(res, GRF_HZ)))
    t3, ts, tg = t[rows3], t[rowss], t[rowsg]
    p_max = psi_to_Pa(res.config.supply_psi)
    xpos, xquat, xmat = fk(res, rows3)
    idx3 = [rr.TimeColumn(TIMELINE, duration=t3)]
    for b in range(1, m.nbody):
        bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        rec.send_columns(f"world/robot/{bname}", indexes=idx3,
                         columns=rr.Transform3D.columns(translation=xpos[:, b], quaternion=_xyzw(xquat[:, b])))
    if res.config.actuation != "cylinder":
        pts = muscle_points(res, xpos, xmat)
        labels = results.actuator_labels(res)
        strips = np.stack([pts[name] for _, name in labels], axis=1)          # (F, 12, 2, 3)
        p = lg[rows3][:, [L.L_ACT0 + a * L.L_ACT_STRIDE + L.LA_PRESSURE for a, _ in labels]]
        nf, nm = p.shape
        rec.send_columns("world/muscles", indexes=idx3, columns=rr.LineStrips3D.columns(
            strips=_segments(rr, strips.reshape(nf * nm, 2, 3)),
            colors=_packed(pressure_colors(p.reshape(-1), p_max))).partition([nm] * nf))
    force, point = grf(res, rowsg)
    idxg = [rr.TimeColumn(TIMELINE, duration=tg)]
    origin = np.where(np.isnan(point), 0.0, point)
    vec = np.where(np.isnan(point), 0.0, force * GRF_SCALE_M_PER_N)
    rec.send_columns("world/grf", indexes=idxg, columns=rr.Arrows3D.columns(
        vectors=vec.reshape(-1, 3), origins=origin.reshape(-1, 3)).partition([2] * len(tg)))
    rec.send_columns("grf/vertical", indexes=idxg, columns=rr.Scalars.columns(scalars=force[:, :, 2]))
    idxs = [rr.TimeColumn(TIMELINE, duration=ts)]
    for ent, (_, v, _) in series_groups(res, rowss).items():
        rec.send_columns(ent, indexes=idxs, columns=rr.Scalars.columns(scalars=v))


def write_rrd(res: RunResult, path, every_n: int | None = None, scalar_every: int | None = None) -> Path:
    """Write a finished run as a rerun recording at `path` (atomically). Returns the path."""
    return Recording(path, res.robot, res.config.actuation).finish(res, every_n, scalar_every)


# ---------------------------------------------------------------------------------------
# measurement and a static rendering


def walk_recorded(cfg, path, progress: bool = False):
    """A walk with its recording (`mckibben walk --rerun`): the recording's prelude overlaps
    the simulation. Returns the RunResult; on an error no file is left behind."""
    from tools import walking
    rec = Recording(path, walking.runner(cfg.model, cfg.compiled).robot, cfg.actuation)
    try:
        res = walking.walk(cfg, progress=progress)
    except BaseException:
        rec.abort()
        raise
    rec.finish(res)
    return res


def overhead_ratio(duration_s: float = 10.0, repeats: int = 3, gait: str = "walk",
                   actuation: str = "bundle") -> float:
    """(walk with recording) / walk wall time, best of `repeats` each, in one process."""
    import tempfile

    from robot.run import RunConfig
    from tools import walking

    cfg = RunConfig(gait=gait, actuation=actuation, duration_s=duration_s)
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "bench.rrd"
        write_rrd(walking.walk(cfg), out)   # warm: compile callbacks, import rerun
        walk_t, both_t = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            walking.walk(cfg)
            walk_t.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            walk_recorded(cfg, out)
            both_t.append(time.perf_counter() - t0)
    return min(both_t) / min(walk_t)


def snapshot_png(res: RunResult, t_s: float, path) -> Path:
    """A matplotlib rendering of the recording's content at t_s (not a viewer screenshot):
    side view of the robot with muscles coloured by pressure and GRF arrows, plus joint
    angles, pressures and the cumulative ledger with a cursor at t_s."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tools.fileio import save_figure

    lg = res.log
    k = int(np.clip(np.searchsorted(lg[:, L.L_TIME], t_s), 0, len(lg) - 1))
    rows = slice(k, k + 1)
    xpos, _, xmat = fk(res, rows)
    m = res.robot.model
    p_max = psi_to_Pa(res.config.supply_psi)
    fig = plt.figure(figsize=(13, 6.5))
    ax = fig.add_axes([0.03, 0.08, 0.42, 0.85])
    x0 = xpos[0, 1, 0]
    ax.fill_between([x0 - 1, x0 + 1], -0.05, 0, color="0.8")
    for b in range(1, m.nbody):
        for g in np.where(m.geom_bodyid == b)[0]:
            R, c = xmat[0, b], xpos[0, b]
            col = m.geom_rgba[g][:3] * (0.75 if mujoco.mj_id2name(m, 1, b).endswith("_l") else 1.0)
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                h = m.geom_size[g]
                corners = np.array([[-h[0], 0, -h[2]], [h[0], 0, -h[2]], [h[0], 0, h[2]], [-h[0], 0, h[2]]])
                gm = np.empty(9)
                mujoco.mju_quat2Mat(gm, m.geom_quat[g])
                w = c + (m.geom_pos[g] + corners @ gm.reshape(3, 3).T) @ R.T
                ax.fill(w[:, 0], w[:, 2], color=col, alpha=0.6, zorder=2)
            elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                gm = np.empty(9)
                mujoco.mju_quat2Mat(gm, m.geom_quat[g])
                axis = gm.reshape(3, 3)[:, 2] * m.geom_size[g][1]
                e = np.array([m.geom_pos[g] - axis, m.geom_pos[g] + axis]) @ R.T + c
                ax.plot(e[:, 0], e[:, 2], color=col, lw=m.geom_size[g][0] * 400, solid_capstyle="round",
                        alpha=0.7, zorder=2)
    if res.config.actuation != "cylinder":
        pts = muscle_points(res, xpos, xmat)
        for a, name in results.actuator_labels(res):
            p = lg[k, L.L_ACT0 + a * L.L_ACT_STRIDE + L.LA_PRESSURE]
            c = pressure_colors(np.array([p]), p_max)[0, :3] / 255
            e = pts[name][0]
            ax.plot(e[:, 0], e[:, 2], color=c, lw=3, zorder=3)
    force, point = grf(res, rows)
    for i in range(2):
        if np.isfinite(point[0, i, 0]):
            f = force[0, i] * GRF_SCALE_M_PER_N
            ax.arrow(point[0, i, 0], point[0, i, 2], f[0], f[2], color="tab:green", width=0.008, zorder=4)
    ax.set_aspect("equal")
    ax.set_xlim(x0 - 0.6, x0 + 0.6)
    ax.set_ylim(-0.1, 1.4)
    ax.set_title(f"world (side view) at t = {lg[k, L.L_TIME]:.2f} s; muscles 0 (blue) to "
                 f"{res.config.supply_psi:.0f} psi (red), GRF green")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    cols = results.timeseries(res)
    tt = cols["time_s"]
    axes = [fig.add_axes([0.52, 0.70 - 0.31 * i, 0.45, 0.25]) for i in range(3)]
    for jn in ("hip_r", "knee_r", "ankle_r"):
        ln, = axes[0].plot(tt, cols[f"{jn}.angle_rad"], label=jn)
        axes[0].plot(tt, cols[f"{jn}.ref_angle_rad"], "--", color=ln.get_color(), lw=0.8)
    axes[0].set_ylabel("joints/*/angle (rad)")
    labels = results.actuator_labels(res)
    for a, name in labels[:6]:
        axes[1].plot(tt, lg[:, L.L_ACT0 + a * L.L_ACT_STRIDE + L.LA_PRESSURE] / 1e6, label=name, lw=0.8)
    axes[1].set_ylabel("pressure (MPa)")
    for kk, v in ledger_series(res).items():
        axes[2].plot(tt, v, label=kk)
    axes[2].set_ylabel("ledger (J)")
    axes[2].set_xlabel("sim_time (s)")
    for a in axes:
        a.axvline(lg[k, L.L_TIME], color="k", lw=0.8)
        a.legend(fontsize=7, loc="upper left", ncol=3)
    save_figure(fig, path)
    return Path(path)
