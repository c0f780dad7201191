"""What a recording shows, computed from a run's log: no rerun here (tools/recording writes it).

Every function reads `res.robot`, `res.config` and `res.log` only, so it takes a finished
RunResult or, while a run is being recorded, a LogView of the rows logged so far; `rows`
selects log rows (a slice).

* fk(): body poses as the control step logged them (MuJoCo's xpos/xquat; nothing replayed);
* grf(): ground reaction forces from the feet's touch sensors, and where to draw them;
* muscle_path()/muscle_points(): the drawn muscle segments between attachment points;
* ledger_series(), cot_so_far(): the running ledger and COT;
* series_layout()/SeriesReader: the time series, one entity per leg and quantity.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot import results
from mckibben_biped.robot.model import RobotModel
from mckibben_biped.robot.run import RunConfig, RunResult, is_cylinder

GRF_SCALE_M_PER_N = 0.0005   # arrow length: 0.5 m per kN
COT_MIN_DISTANCE_M = 0.5
G = results.G


@dataclass(frozen=True)
class LogView:
    """The part of a run these functions read: a RunResult has it, and so does a run's log so
    far (a recording in progress sends rows while the run goes on)."""
    robot: RobotModel
    config: RunConfig
    log: np.ndarray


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
# poses and forces (as logged by the control step)


def fk(res: RunResult, rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body xpos (F, nbody, 3), xquat wxyz (F, nbody, 4), xmat (F, nbody, 3, 3) at log rows.

    The control step logs every body's pose as MuJoCo computed it (robot/results.body_poses),
    so nothing is replayed; the world body (0) is the identity.
    """
    m = res.robot.model
    poses = results.body_poses(res.log[rows], res.robot.nact, m.nbody)
    n = len(poses)
    xpos = np.zeros((n, m.nbody, 3))
    xquat = np.zeros((n, m.nbody, 4))
    xquat[:, 0, 0] = 1.0
    xpos[:, 1:] = poses[:, :, :3]
    xquat[:, 1:] = poses[:, :, 3:]
    return xpos, xquat, _quat_to_mat(xquat)


def _quat_to_mat(q):
    """Rotation matrices from unit quaternions wxyz, vectorised (written into one array: a
    recording converts a piece of frames at a time, where numpy's per-call cost dominates)."""
    w, x, y, z = (q[..., i] for i in range(4))
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def grf(res: RunResult, rows, poses=None) -> tuple[np.ndarray, np.ndarray]:
    """Ground reaction force on each foot (F, 2, 3) N and where it is drawn (F, 2, 3), feet r, l.

    The force is the feet's touch sensors as the simulation computed them (the normal
    contact force summed over each sole, logged by the control step one step late): the
    vertical component only, since a touch sensor does not see friction. It is drawn from
    the sole's centre on the floor; NaN while the foot carries under 1 N. poses: fk()'s
    (xpos, xmat) at these rows where the caller has them already (a recording's piece has
    them for its 3D frames, of which these rows are every other one), else computed here.
    """
    m = res.robot.model
    fz = results.foot_normal_forces_N(res.log[rows], res.robot.nact)
    n = len(fz)
    force = np.zeros((n, 2, 3))
    force[:, :, 2] = fz
    if poses is None:
        xpos, _, xmat = fk(res, rows)
    else:
        xpos, xmat = poses
    point = np.empty((n, 2, 3))
    for k, g in enumerate(res.robot.foot_geoms):
        b = int(m.geom_bodyid[g])
        point[:, k] = xpos[:, b] + np.einsum("fij,j->fi", xmat[:, b], m.geom_pos[g])
    point[:, :, 2] = 0.0
    point[fz <= 1.0] = np.nan
    return force, point


# ---------------------------------------------------------------------------------------
# drawing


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


@functools.lru_cache(maxsize=8)
def _muscle_ends(m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Body id (M, 2) and body-frame point (M, 2, 3) of each drawn muscle's two ends, muscles
    in robot.results.labels_for order (joint, then flexor, extensor)."""
    bodies, points = [], []
    for jn in JOINTS:
        for side in ("flexor", "extensor"):
            for a in muscle_path(jn, side):
                if isinstance(a, tuple):
                    bodies.append(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, a[0]))
                    points.append(a[1])
                else:
                    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, a)
                    bodies.append(int(m.site_bodyid[sid]))
                    points.append(m.site_pos[sid].copy())
    n = len(bodies) // 2
    return np.array(bodies).reshape(n, 2), np.array(points, dtype=float).reshape(n, 2, 3)


def muscle_points(res: RunResult, xpos, xmat) -> np.ndarray:
    """World end points (F, M, 2, 3) of each drawn muscle at the frames of fk()'s xpos, xmat;
    muscles in robot.results.labels_for order."""
    b, p = _muscle_ends(res.robot.model)
    return xpos[:, b] + np.einsum("fmkij,mkj->fmki", xmat[:, b], p)


# ---------------------------------------------------------------------------------------
# series


def ledger_series(res: RunResult) -> dict:
    """The ledger so far (J) at every step: supply, throttling, delivered, mechanical_positive.

    Read from the running totals the control step logs (robot/results.running_ledger_J), which
    are the same accumulators the run's totals come from.
    """
    m = res.robot.model
    return results.running_ledger_J(res.log, res.robot.nact, m.nbody)


def cot_so_far(res: RunResult, rows=slice(None)) -> np.ndarray:
    """Cumulative supply / (m g distance so far) at log rows `rows`; NaN until 0.5 m travelled."""
    supply_cum = ledger_series(res)["supply"][rows]
    x = results.torso_x_m(res.log)
    dist = x[rows] - x[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        cot = supply_cum / (res.robot.mass_kg * G * dist)
    cot[dist < COT_MIN_DISTANCE_M] = np.nan
    return cot


LEGS = (("right", "_r"), ("left", "_l"))
POWER_SERIES = ("supply", "throttling", "mechanical")


def series_layout(robot, actuation: str) -> dict:
    """{entity path: (series names, robot.results series per name, step plot?)}: what needs
    no run data.

    One entity per leg and quantity, its series named `<joint> <signal>`: rerun's cost is
    mostly per entity (~0.4 ms each), so grouping the six joints into two legs keeps a
    recording cheap. Each drawn series is one robot.results.timeseries() name; `ledger` and
    `cot/so_far` are derived (None).
    """
    cyl = is_cylinder(actuation)
    sides = ("cylinder",) if cyl else ("flexor", "extensor")
    out = {}
    for leg, suffix in LEGS:
        joints = [jn for jn in JOINTS if jn.endswith(suffix)]
        out[f"joints/{leg}"] = ([f"{jn} {w}" for jn in joints for w in ("angle", "reference")],
                                [f"{jn}.{s}" for jn in joints for s in ("angle_rad", "ref_angle_rad")], False)
        act = [(jn, side) for jn in joints for side in sides]
        names = [f"{jn} {side}" for jn, side in act]
        pressure = [f"{jn}.{side}.pressure_Pa" for jn, side in act]
        if cyl:
            out[f"cylinders/{leg}/pressure"] = (names, pressure, False)
        else:
            out[f"muscles/{leg}/pressure"] = (names, pressure, False)
            out[f"muscles/{leg}/active_fibers"] = (names, [f"{jn}.{side}.active_fibers" for jn, side in act], True)
        out[f"power/{leg}"] = ([f"{jn} {sig}" for jn in joints for sig in POWER_SERIES],
                               [f"{jn}.{sig}_power_W" for jn in joints for sig in POWER_SERIES], False)
    out["ledger"] = (list(results.RUNNING_LEDGER), None, False)
    out["cot/so_far"] = (["COT so far"], None, False)
    return out


class SeriesReader:
    """The time series of series_layout() for one robot and scheme, with what needs no run
    data worked out once: a recording reads the series of many pieces of one run. Every drawn series is one log
    column or the sum of a few (robot.results.series_columns); all of them are gathered with
    one indexing per column position, summed in the order robot.results.read sums them."""

    def __init__(self, robot, actuation: str):
        where = results.series_columns(robot, actuation)
        self.layout = series_layout(robot, actuation)
        cols, self.blocks = [], {}
        for ent, (names, series, step) in self.layout.items():
            if series is not None:
                self.blocks[ent] = (names, len(cols), len(cols) + len(series), step)
                cols += [where[s] for s in series]
        self.n = len(cols)
        width = max(len(c) for c in cols)
        # position k of every series that has more than k columns: (which series, which log column)
        self.terms = [(np.array([i for i, c in enumerate(cols) if len(c) > k]),
                       np.array([c[k] for c in cols if len(c) > k])) for k in range(width)]

    def values(self, res, rows) -> dict:
        """{entity path: values (samples, k)} at log rows `rows`, entities in series_layout order."""
        lg = res.log[rows]
        v = np.zeros((len(lg), self.n))
        for k, (which, col) in enumerate(self.terms):   # a series of no columns stays 0 (results.read)
            if k == 0:
                v[:, which] = lg[:, col]
            else:
                v[:, which] += lg[:, col]
        out = {ent: v[:, a:b] for ent, (_, a, b, _) in self.blocks.items()}
        led = ledger_series(res)
        out["ledger"] = np.column_stack([s[rows] for s in led.values()])
        out["cot/so_far"] = cot_so_far(res, rows)[:, None]
        return out
