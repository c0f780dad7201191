"""A run's log rows as rerun component columns, a piece of rows at a time (tools/recording/rrd.py
writes them): entity paths, descriptors and Arrow types worked out once per recording, every
column handed to `send_columns` as an Arrow array of the component's own type."""
from __future__ import annotations

import mujoco
import numpy as np

from mckibben_biped.robot import results
from mckibben_biped.robot.run import is_cylinder
from mckibben_biped.tools.recording import content as D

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
    pts = _fixed(seg.astype(np.float32), dt.value_type)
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


class Rows:
    """Sends log rows of one run, a piece at a time, through `send_columns`.

    What does not depend on the rows (entity paths, component descriptors, Arrow types, which
    log columns each series reads) is worked out once here, so a piece costs a few array
    operations per time grid and one send_columns per entity, every column handed over as an
    Arrow array of the component's own type (nothing left for rerun to convert or validate).
    """

    def __init__(self, rr, robot, actuation: str, every_n: int, scalar_every: int):
        m = robot.model
        self.rr = rr
        self.every_n, self.scalar_every = every_n, scalar_every
        self.grf_every = max(every_n, _stride(m.opt.timestep, GRF_HZ))
        self.bodies = [f"world/robot/{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)}" for b in range(1, m.nbody)]
        self.muscles = not is_cylinder(actuation)
        self.series = D.SeriesReader(robot, actuation)
        self.vec3 = rr.components.Translation3DBatch._ARROW_DATATYPE      # fixed_size_list<float32, 3>
        self.quat = rr.components.RotationQuatBatch._ARROW_DATATYPE
        self.d_translation = rr.Transform3D.descriptor_translation()
        self.d_quaternion = rr.Transform3D.descriptor_quaternion()
        self.d_strips, self.d_colors = rr.LineStrips3D.descriptor_strips(), rr.LineStrips3D.descriptor_colors()
        self.d_vectors, self.d_origins = rr.Arrows3D.descriptor_vectors(), rr.Arrows3D.descriptor_origins()
        self.d_scalars = rr.Scalars.descriptor_scalars()
        self._offsets = {}

    def _column(self, descriptor, values, n: int, k: int):
        """A component column of n rows of k values each: `values`, an Arrow array of the
        component's type."""
        offsets = self._offsets.get((n, k))
        if offsets is None:   # an Arrow array: ListArray.from_arrays converts a numpy one every time (~15 us)
            import pyarrow as pa
            offsets = self._offsets[(n, k)] = pa.array(np.arange(0, n * k + 1, k, dtype=np.int32))
        return self.rr.ComponentColumn(descriptor, _Arrow(values), offsets=offsets)

    def _grf_poses(self, rows3: slice, rowsg: slice, ng: int, xpos, xmat):
        """fk()'s (xpos, xmat) at the GRF rows, taken from the piece's 3D frames where the GRF
        grid is a coarser grid of the same run-wide rows (25 Hz of 50 Hz: every other frame),
        so that the poses are converted once per piece. Copied out contiguous, so that the
        foot points are computed as from their own fk() call, bit for bit. None otherwise."""
        if self.grf_every % self.every_n or (rowsg.start - rows3.start) % self.every_n:
            return None
        k = self.grf_every // self.every_n
        first = (rowsg.start - rows3.start) // self.every_n
        sel = slice(first, first + (ng - 1) * k + 1, k)
        if len(xpos[sel]) != ng:
            return None
        return np.ascontiguousarray(xpos[sel]), np.ascontiguousarray(xmat[sel])

    def send(self, rec, res, lo: int, hi: int):
        """Send log rows [lo, hi) of `res` (a RunResult or content.LogView)."""
        import pyarrow as pa
        rr = self.rr
        t = results.time_s(res.log)
        rows3 = _rows(lo, hi, self.every_n)
        n = len(t[rows3])
        if n:
            xpos, xquat, xmat = D.fk(res, rows3)
            idx = [rr.TimeColumn(TIMELINE, duration=t[rows3])]
            # every body's poses in one Arrow array for translations and one for quaternions, sliced per body
            tr = _fixed(np.ascontiguousarray(xpos[:, 1:].transpose(1, 0, 2), dtype=np.float32), self.vec3)
            q = _fixed(np.ascontiguousarray(_xyzw(xquat[:, 1:]).transpose(1, 0, 2), dtype=np.float32), self.quat)
            for b, ent in enumerate(self.bodies):
                rec.send_columns(ent, indexes=idx, columns=[self._column(self.d_translation, tr.slice(b * n, n), n, 1),
                                                            self._column(self.d_quaternion, q.slice(b * n, n), n, 1)])
            if self.muscles:
                strips = D.muscle_points(res, xpos, xmat)                          # (F, 12, 2, 3)
                p = results.pressures_Pa(res.log[rows3], res.robot, res.config.actuation)
                nm = p.shape[1]
                colors = pa.array(_packed(D.pressure_colors(p.reshape(-1), res.config.supply_Pa)))
                rec.send_columns("world/muscles", indexes=idx, columns=[
                    self._column(self.d_strips, _segments(rr, strips.reshape(n * nm, 2, 3)), n, nm),
                    self._column(self.d_colors, colors, n, nm)])
        rowsg = _rows(lo, hi, self.grf_every)
        ng = len(t[rowsg])
        if ng:
            force, point = D.grf(res, rowsg, self._grf_poses(rows3, rowsg, ng, xpos, xmat) if n else None)
            idx = [rr.TimeColumn(TIMELINE, duration=t[rowsg])]
            gone = np.isnan(point)
            origin = np.where(gone, 0.0, point).astype(np.float32).reshape(-1)
            vec = np.where(gone, 0.0, force * D.GRF_SCALE_M_PER_N).astype(np.float32).reshape(-1)
            rec.send_columns("world/grf", indexes=idx, columns=[
                self._column(self.d_vectors, _fixed(vec, self.vec3), ng, 2),
                self._column(self.d_origins, _fixed(origin, self.vec3), ng, 2)])
            rec.send_columns("grf/vertical", indexes=idx, columns=[
                self._column(self.d_scalars, pa.array(np.ascontiguousarray(force[:, :, 2]).reshape(-1)), ng, 2)])
        rowss = _rows(lo, hi, self.scalar_every)
        n = len(t[rowss])
        if n:
            idx = [rr.TimeColumn(TIMELINE, duration=t[rowss])]
            for ent, v in self.series.values(res, rowss).items():
                k = v.shape[1]
                rec.send_columns(ent, indexes=idx, columns=[
                    self._column(self.d_scalars, pa.array(np.ascontiguousarray(v).reshape(-1)), n, k)])


def _fixed(values: np.ndarray, arrow_type):
    """values (..., k), flattened into an Arrow fixed-size-list array of `arrow_type` (k per item)."""
    import pyarrow as pa
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), type=arrow_type)


class _Arrow:
    """An Arrow array of a component's own type, as rerun's ComponentBatchLike."""
    __slots__ = ("array",)

    def __init__(self, array):
        self.array = array

    def as_arrow_array(self):
        return self.array
