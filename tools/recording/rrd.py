"""Rerun recordings (.rrd) of a walk: `mckibben walk --rerun`, `mckibben compare --rerun`.

On the `sim_time` timeline a recording holds:

* world/robot/<body>/<geom>: every body's geoms from the compiled model, static, in body
  coordinates; world/robot/<body> carries the body's pose (Transform3D) per 3D frame, as
  MuJoCo computed it (recording_data.fk; wxyz turned into rerun's xyzw here).
* world/muscles: one segment per muscle between two attachment points, coloured by pressure
  from 0 (blue) to the supply pressure (red); world/grf: ground reaction force arrows.
* time series, one entity per leg and quantity (series named "<joint> <signal>"):
  joints/<leg> (angle, reference), muscles/<leg>/pressure and /active_fibers (flexor,
  extensor) or cylinders/<leg>/pressure, power/<leg> (supply, throttling, mechanical);
  and ledger (cumulative J), cot/so_far, grf/vertical. <leg> is right or left.
* a default blueprint: the 3D view beside tabs of time-series panels.

What is drawn is computed in tools/recording/content.py; this module only writes it, all
through `send_columns` over numpy arrays. A `Recording` opened before a run writes the
static part and then the run's rows while the run goes on (MuJoCo releases the GIL while it
steps, so this runs on the second core); only the rows since the last piece, the file's
footer and the rename are left when the run ends (docs/recording.md has the figures). The file is written
atomically.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path

import mujoco
import numpy as np

from mckibben_biped.actuators.units import Pa_to_psi
from mckibben_biped.robot import results
from mckibben_biped.robot.run import RunResult, is_cylinder
from mckibben_biped.tools.recording import content as D

APP_ID = "mckibben-biped"
TIMELINE = "sim_time"
FRAME_HZ = 50.0        # 3D poses, muscles: a frame per 20 ms is smooth at walking speeds
SCALAR_HZ = 100.0      # time series: 10 ms, the valve's time constant (the log itself is 1 kHz)
GRF_HZ = 25.0          # ground reaction arrows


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


def _stride(timestep: float, hz: float) -> int:
    """Log steps (of `timestep` s) per recorded sample at `hz`."""
    return max(1, int(round(1.0 / (hz * timestep))))


def _rows(lo: int, hi: int, stride: int) -> slice:
    """The rows in [lo, hi) on the run-wide grid 0, stride, 2 stride, ...: a recording sent
    in pieces samples the same rows as one sent at once."""
    return slice(-(-lo // stride) * stride, hi, stride)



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


def blueprint(actuation: str):
    """The 3D view beside tabs of time series; each tab a right-leg and a left-leg panel."""
    import rerun.blueprint as rrb

    def legs(title, path, unit):
        return [rrb.TimeSeriesView(origin=path.format(leg), name=f"{title} {leg} ({unit})") for leg, _ in D.LEGS]

    if is_cylinder(actuation):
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


BATCH_S = 2.0   # while the run goes on, rows are sent in pieces of at least this much sim time


class Recording:
    """A recording written while its run goes on.

    `Recording(path, robot, config)` opens the file (a temporary name beside `path`) and
    starts a writer thread. Pass `feed` as the run's `on_chunk` (robot.run.Runner.run).
    `finish(res)` sends what is left, closes the file and renames it into place; `abort()`
    removes it. `write_rrd` opens and finishes at once, for a run that is already over.

    Why the writer works the way it does: MuJoCo releases the GIL while it steps a chunk
    (~6 ms for 0.5 s of sim on the development machine), so Python on the second core is
    free then, but when the chunk ends the run's thread needs the GIL back at once, and a
    thread holding it gives it up only every few ms (sys.getswitchinterval()). So the writer
    does one short piece of work per chunk, started by feed() just as the next chunk begins:
    a part of the static content (blueprint, geometry, styles), or the rows logged so far once
    there are BATCH_S of them. When the run ends only the rows since the last piece, the
    file's footer and the rename are left.
    """

    def __init__(self, path, robot, config, every_n: int | None = None, scalar_every: int | None = None):
        from mckibben_biped.tools.io.files import atomic_path

        self.path = Path(path)
        self.robot, self.config = robot, config
        dt = robot.model.opt.timestep
        self.every_n = every_n or _stride(dt, FRAME_HZ)
        self.scalar_every = scalar_every or _stride(dt, SCALAR_HZ)
        self.batch_rows = max(1, round(BATCH_S / dt))
        self._ctx = atomic_path(self.path, ".rrd")
        self._tmp = self._ctx.__enter__()
        self._rec = None
        self._error = None
        self._fed = None          # the run's log so far (rows final), set by feed()
        self._final = None        # the finished run, set by finish()
        self._stop = False        # set by abort()
        self._sent = 0            # log rows sent so far
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._write, name="rrd-writer", daemon=True)
        self._thread.start()

    def feed(self, log_so_far: np.ndarray):
        """The run's log so far (called in the run's thread; it only hands the rows over)."""
        self._fed = log_so_far
        self._wake.set()

    def _write(self):
        import rerun as rr
        try:
            opening = self._opening(rr)
            while True:
                self._wake.wait()
                self._wake.clear()
                if self._stop:
                    return
                final = self._final
                if final is not None:
                    for _ in opening:
                        pass
                    self._send(rr, final.log)
                    return
                if next(opening, False):
                    continue          # one piece per chunk: this one was part of the opening
                log = self._fed
                if log is not None and len(log) - self._sent >= self.batch_rows:
                    self._send(rr, log)
        except BaseException as e:   # re-raised in finish(), in the caller's thread
            self._error = e

    def _opening(self, rr):
        """The static content in three pieces (each a few ms): stream and blueprint, geometry,
        series names and styles."""
        rec = rr.RecordingStream(APP_ID, send_properties=False)
        rec.save(self._tmp, default_blueprint=blueprint(self.config.actuation))
        _send_properties(rec, rr, self.config)
        self._rec = rec
        yield True
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _static_geometry(rec, rr, self.robot.model)
        yield True
        _static_styles(rec, rr, self.robot, self.config.actuation)
        rec.flush()   # rows logged with log() wait in rerun's batcher; out of it now, not at the end
        yield True

    def _send(self, rr, log):
        if len(log) > self._sent:
            view = D.LogView(self.robot, self.config, log)
            _send_rows(self._rec, rr, view, self._sent, len(log), self.every_n, self.scalar_every)
            self._sent = len(log)

    def finish(self, res: RunResult) -> Path:
        """Send the rest of the run, close the file and put it in place. Returns the path."""
        try:
            if (res.robot is not self.robot or res.config.actuation != self.config.actuation
                    or res.config.supply_Pa != self.config.supply_Pa):
                raise ValueError("Recording.finish: the run is not the one the recording was opened for")
            self._final = res
            self._wake.set()
            self._thread.join()
            if self._error is not None:
                raise self._error
            # disconnect() flushes the file sink; a separate flush() would block twice
            self._rec.disconnect()
        except BaseException as e:
            self._close(e)
            raise
        self._ctx.__exit__(None, None, None)
        return self.path

    def abort(self):
        """Drop the recording: no file is left behind."""
        self._close(RuntimeError("recording aborted"))

    def _close(self, exc):
        self._stop = True
        self._wake.set()
        self._thread.join()
        if self._rec is not None:
            self._rec.disconnect()
        try:
            self._ctx.__exit__(type(exc), exc, None)
        except BaseException:
            pass


def _send_properties(rec, rr, config):
    """What run this is, readable in the viewer's recording panel and by `rr.dataframe`:
    a recording name ("walk bundle 4 fibers 300 psi") and a `run` property holding the run's
    gait, scheme, fibers, supply and its whole RunConfig as JSON (docs/formats.md)."""
    import dataclasses
    import json

    from mckibben_biped.tools.io.run_dir import FORMAT_VERSION
    fibers = f" {config.fibers} fibers" if config.actuation == "bundle" else ""
    rec.send_recording_name(f"{config.gait} {config.actuation}{fibers} {Pa_to_psi(config.supply_Pa):g} psi")
    rec.send_property("run", rr.AnyValues(
        gait=str(config.gait), actuation=config.actuation, fibers=int(config.fibers),
        supply_psi=float(Pa_to_psi(config.supply_Pa)), format_version=int(FORMAT_VERSION),
        config_json=json.dumps(dataclasses.asdict(config), default=str)))


def _static_styles(rec, rr, robot, actuation: str):
    """Names, colours and plot styles of every temporal entity, logged once as static."""
    if not is_cylinder(actuation):
        rec.log("world/muscles", rr.LineStrips3D.from_fields(
            radii=[0.012], labels=[n for _, n in results.labels_for(robot, actuation)], show_labels=False),
            static=True)
    rec.log("world/grf", rr.Arrows3D.from_fields(colors=[[20, 160, 60]], radii=[0.01],
                                                  labels=["foot_r", "foot_l"], show_labels=False), static=True)
    rec.log("grf/vertical", rr.SeriesLines(names=["foot_r", "foot_l"]), static=True)
    for ent, (names, _, step) in D.series_layout(robot, actuation).items():
        rec.log(ent, rr.SeriesLines(names=names, interpolation_mode="StepAfter" if step else "Linear"), static=True)


def _send_rows(rec, rr, res, lo: int, hi: int, every_n: int, scalar_every: int):
    """Send log rows [lo, hi) of `res` (a RunResult or recording_data.LogView)."""
    m = res.robot.model
    lg = res.log
    t = results.time_s(lg)
    rows3 = _rows(lo, hi, every_n)
    rowss = _rows(lo, hi, scalar_every)
    rowsg = _rows(lo, hi, max(every_n, _stride(m.opt.timestep, GRF_HZ)))
    t3, ts, tg = t[rows3], t[rowss], t[rowsg]
    if len(t3):
        xpos, xquat, xmat = D.fk(res, rows3)
        idx3 = [rr.TimeColumn(TIMELINE, duration=t3)]
        for b in range(1, m.nbody):
            rec.send_columns(f"world/robot/{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)}", indexes=idx3,
                             columns=_transform_columns(rr, xpos[:, b], _xyzw(xquat[:, b])))
        if not is_cylinder(res.config.actuation):
            strips = D.muscle_points(res, xpos, xmat)                          # (F, 12, 2, 3)
            labels = results.labels_for(res.robot, res.config.actuation)
            p = results.pressures_Pa(lg[rows3], res.robot, res.config.actuation)
            nf, nm = p.shape
            rec.send_columns("world/muscles", indexes=idx3, columns=rr.LineStrips3D.columns(
                strips=_segments(rr, strips.reshape(nf * nm, 2, 3)),
                colors=_packed(D.pressure_colors(p.reshape(-1), res.config.supply_Pa))
            ).partition([nm] * nf))
    if len(tg):
        force, point = D.grf(res, rowsg)
        idxg = [rr.TimeColumn(TIMELINE, duration=tg)]
        origin = np.where(np.isnan(point), 0.0, point)
        vec = np.where(np.isnan(point), 0.0, force * D.GRF_SCALE_M_PER_N)
        rec.send_columns("world/grf", indexes=idxg, columns=rr.Arrows3D.columns(
            vectors=vec.reshape(-1, 3), origins=origin.reshape(-1, 3)).partition([2] * len(tg)))
        rec.send_columns("grf/vertical", indexes=idxg, columns=_scalars_column(rr, force[:, :, 2]))
    if len(ts):
        idxs = [rr.TimeColumn(TIMELINE, duration=ts)]
        for ent, (_, v, _) in D.series_groups(res, rowss).items():
            rec.send_columns(ent, indexes=idxs, columns=_scalars_column(rr, v))


# The archetypes' .columns() validate and convert every field of the archetype, about a third
# of a send's cost; these build the same columns from the component batches directly.

def _transform_columns(rr, translation: np.ndarray, quaternion_xyzw: np.ndarray) -> list:
    """Transform3D columns, one pose per row: translation (n, 3), quaternion xyzw (n, 4)."""
    return [rr.ComponentColumn(rr.Transform3D.descriptor_translation(), rr.components.Translation3DBatch(translation)),
            rr.ComponentColumn(rr.Transform3D.descriptor_quaternion(), rr.components.RotationQuatBatch(quaternion_xyzw))]


def _scalars_column(rr, v: np.ndarray) -> list:
    """A Scalars column: row i holds the k series values v[i] (v is (n, k))."""
    n, k = v.shape
    return [rr.ComponentColumn(rr.Scalars.descriptor_scalars(), rr.components.ScalarBatch(np.ascontiguousarray(v).reshape(-1)),
                               offsets=np.arange(0, n * k + 1, k, dtype=np.int32))]


def write_rrd(res: RunResult, path, every_n: int | None = None, scalar_every: int | None = None) -> Path:
    """Write a finished run as a rerun recording at `path` (atomically). Returns the path.
    every_n: log steps per 3D frame (default: FRAME_HZ); scalar_every: per time-series sample
    (default: SCALAR_HZ)."""
    return Recording(path, res.robot, res.config, every_n, scalar_every).finish(res)


def walk_recorded(cfg, path, progress: bool = False):
    """A walk with its recording written as it runs (`mckibben walk --rerun`). Returns the
    RunResult; on an error no file is left behind."""
    from mckibben_biped.tools import walking
    rec = Recording(path, walking.runner(cfg.model, cfg.compiled).robot, cfg)
    try:
        res = walking.walk(cfg, progress=progress, on_chunk=rec.feed)
    except BaseException:
        rec.abort()
        raise
    rec.finish(res)
    return res


def overhead_ratio(duration_s: float = 10.0, repeats: int = 5, gait: str = "walk",
                   actuation: str = "bundle") -> float:
    """Wall time of `walk_recorded` (what `mckibben walk --rerun` runs) over `walking.walk`,
    best of `repeats` each, alternating, in one process."""
    import tempfile

    from mckibben_biped.robot.run import RunConfig
    from mckibben_biped.tools import walking

    cfg = RunConfig(gait=gait, actuation=actuation, duration_s=duration_s)
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "bench.rrd"
        walk_recorded(cfg, out)   # warm: compile callbacks, import rerun
        walk_t, both_t = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            walking.walk(cfg)
            walk_t.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            walk_recorded(cfg, out)
            both_t.append(time.perf_counter() - t0)
    return min(both_t) / min(walk_t)
