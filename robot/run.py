"""The run loop: one gait, one actuation scheme, fixed-size arrays filled once.

`Runner.run()` fills the buffers (robot/run_setup.py, robot/layout.py), binds the callbacks
and steps MuJoCo in chunks with no Python per step; the step writes the log straight into
the run's array. Everything the user sees (Parquet, summary, plots, rerun) is written later
from the returned `RunResult`. What a run is (`RunConfig`, the schemes) is declared in
robot/run_config.py; its names are importable from here too.
"""
from __future__ import annotations

import dataclasses
import sys
import threading
import time as _time
from dataclasses import dataclass, field

import mujoco
import numpy as np
try:
    from numpy._core import multiarray as _multiarray   # numpy 2
except ImportError:   # numpy 1.26
    from numpy.core import multiarray as _multiarray

from mckibben_biped.actuators import ledger as LG
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators import supply as SUP
from mckibben_biped.gaits import JOINTS, GaitCycle
from mckibben_biped.robot import layout as L
from mckibben_biped.robot.binding import Binding
from mckibben_biped.robot.model import RobotModel
from mckibben_biped.robot.step_logic import applied_work, integrated_work
# what a run is and how it starts, importable from here as before the split
from mckibben_biped.robot.run_config import (  # noqa: F401
    BOOM_PITCH, CYLINDER_SCHEMES, SCHEMES, SUPPLY_KINDS, RunConfig, config_kwargs, is_cylinder)
from mckibben_biped.robot.run_setup import GAINS, fill_buffers, initial_state  # noqa: F401

FALL_TORSO_Z_M = 0.55        # torso origin (hip level) below this: fallen
CAPSULE_RADIUS_M = 0.04      # a hip or knee origin closer to the floor than this: touching
CHUNK_STEPS = 500
# A runner keeps its last run's log for the next run (Runner._fresh_log) up to this size: a
# 10 s walk's is 30 MB, the default 16 s walk's 48 MB; a longer run's is let go with its result.
SPARE_LOG_MAX_BYTES = 128 * 2**20


@dataclass
class RunResult:
    config: RunConfig
    robot: RobotModel
    cycle: GaitCycle
    log: np.ndarray            # (steps, cols), layout.L_*
    acc: np.ndarray            # (nact, ledger.ACC_COLS) ledger totals per actuator, J
    recruitment: np.ndarray    # (12, bundle.BS_SIZE) final bundle states: switch counts, least dwell
    active: np.ndarray         # actuator ids of the scheme in use
    fell: bool
    fall_time_s: float | None
    wall_s: float
    dt: float
    meta: dict = field(default_factory=dict)



class Runner:
    """One MjData, its buffers and (compiled) callbacks, reused across runs of one model."""

    def __init__(self, robot: RobotModel, compiled: bool = True, log_cap: int = CHUNK_STEPS):
        self.robot = robot
        self.d = mujoco.MjData(robot.model)
        self.buf = L.Buffers(robot.nact, robot.model.nbody, log_cap=log_cap)
        self.binding = Binding(robot.model, self.d, self.buf, compiled=compiled)
        self.chunk_steps = log_cap   # steps per chunk: the run checks for a fall and feeds on_chunk after each
        self._spare_log = None       # the last run's log, reused by the next run once nothing else holds it
        self._spare_alone = 0        # sys.getrefcount of the spare, taken where nothing else held it

    def _fresh_log(self, steps: int, unwritten=((0, None),)) -> np.ndarray:
        """A zeroed (steps, log columns) array for a run's log: the last run's own array when
        it has that shape and nothing but this runner refers to it any more (its RunResult,
        every view of it and every recording of it let go), else a new one.

        Why: a 10 s walk's log is 30 MB. Freed and allocated anew each run, it comes back from
        the C heap, and whenever the heap has to grow again the kernel faults the pages in
        while the run steps (about 7,300 faults of 4 KiB, or 642 where numpy asked for huge
        pages: with transparent huge pages on `madvise` a huge-page fault may compact memory
        first, +190-230 ms in about one walk in 60). Reused, the log is written over pages
        that are already mapped. A new log is allocated without numpy's huge-page hint
        (_no_hugepages), so that no run waits for compaction.

        unwritten: the column ranges the control step leaves alone in this run (the other
        scheme's actuators, _unwritten_columns). The step writes every other column of every
        row it steps, and a run's log ends at its last stepped row, so a reused log is zeroed
        only there: a quarter to a half of its columns instead of a 30 MB memset (a 10 s walk's
        setup measured 5 ms of zeroing). tests/robot/test_log_target.py fills a reused log with
        NaN and checks that no NaN is left, for every scheme.
        """
        cols = self.buf.LOG.shape[1]
        spare, self._spare_log = self._spare_log, None
        # the spare's references, counted as they were counted when it was new (a local name
        # and getrefcount's argument): a RunResult, a view (each holds its base) or a buffer
        # export elsewhere adds one
        if spare is not None and spare.shape == (steps, cols) and sys.getrefcount(spare) == self._spare_alone:
            for c0, c1 in unwritten:
                spare[:, c0:c1] = 0.0
            log = spare
        else:
            del spare
            with _no_hugepages():
                log = np.zeros((steps, cols))
            self._spare_alone = sys.getrefcount(log)
        self._spare_log = log if log.nbytes <= SPARE_LOG_MAX_BYTES else None
        return log

    def run(self, cycle: GaitCycle, cfg: RunConfig, progress: bool = False, on_chunk=None) -> RunResult:
        """Play `cycle` under `cfg`. on_chunk(log_so_far), if given, is called in this thread
        as the stepping starts (no rows yet) and after every chunk, with the log's final rows
        so far (a view; those rows never change afterwards): a recording writes while the
        next chunk steps (tools/recording). It must return at once: the next chunk waits.

        The steps run inside the binding, with MuJoCo's profiling timer off: MjData.timer's
        durations read zero for them (robot/binding.py says why)."""
        cfg.validate()
        if cfg.speed_scale is None:
            cfg = dataclasses.replace(cfg, speed_scale=float(cycle.meta.get("default_speed_scale", 1.0)))
        robot, d, buf = self.robot, self.d, self.buf
        m = robot.model
        # only the starting pose depends on it: the robot is then lowered onto the floor
        hip_height = float(cycle.meta.get("hip_height_m", 0.86))
        fill_buffers(buf, robot, cycle, cfg, hip_height)
        initial_state(robot, d, cycle, cfg, hip_height)
        dt = m.opt.timestep
        if cfg.duration_s is None:
            raise InputError("--duration", None, "(0, 600] s")
        steps = int(round(cfg.duration_s / dt))
        active = (robot.cylinder_act if is_cylinder(cfg.actuation) else robot.muscle_act.ravel()).copy()
        # the step writes every row straight into the run's log (buf.log_into): no copy per
        # chunk; the chunks are where the run loop checks for a fall and feeds a recording
        log = self._fresh_log(steps, _unwritten_columns(robot, active))
        chunk = self.chunk_steps
        fallen = _fall_check(robot.nact, robot.torso_rest_z_m)
        fell, t_fall = False, None
        energy0 = _mechanical_energy(m, d)
        bar = _progress(steps, progress)
        t0, c0 = _time.perf_counter(), _time.thread_time()
        done = 0
        log_rows_into(buf, log)
        try:
            with self.binding:
                if on_chunk is not None:
                    on_chunk(log[:0])   # the stepping starts now
                while done < steps:
                    k = min(chunk, steps - done)
                    mujoco.mj_step(m, d, nstep=k)
                    self.binding.check()   # every step of this chunk was the bound MjData's
                    seg = log[done:done + k]
                    i = fallen(seg)
                    done += k
                    if bar:
                        bar.update(k)
                    if i is not None:
                        fell = True
                        t_fall = float(seg[i, L.L_TIME])
                        log = log[:done - k + i + 1]
                    if on_chunk is not None:
                        on_chunk(log[:done])   # after a fall, log ends at the fall
                    if fell:
                        break
                applied_work(buf.P, buf.JP, buf.S, buf.ACC)   # the last step's, booked a step late
                integrated_work(d.qvel, buf.P, buf.JP, buf.S, buf.ACC)
        finally:
            buf.log_into(None)   # the step never writes into the returned log again
        wall, cpu = _time.perf_counter() - t0, _time.thread_time() - c0
        energy1 = _mechanical_energy(m, d)
        if bar:
            bar.close()
        meta = {"hip_height_m": hip_height, "stepped_s": float(buf.S[L.S_STEP] * dt), "cpu_s": cpu,
                "energy_start_J": energy0, "energy_end_J": energy1}
        if cfg.supply_kind == "pump":
            meta["pump"] = pump_totals(buf)
        return RunResult(cfg, robot, cycle, log, buf.ACC.copy(), buf.SB.copy(), active, fell, t_fall, wall, dt, meta)


def _unwritten_columns(robot: RobotModel, active: np.ndarray) -> list[tuple[int, int]]:
    """The log's column ranges that the control step does not write when `active` (actuator
    ids) are the scheme's: the per-actuator blocks (layout.L_ACT0 + a * L_ACT_STRIDE) of the
    other scheme's actuators, adjacent blocks merged."""
    idle = np.setdiff1d(np.concatenate([robot.muscle_act.ravel(), robot.cylinder_act]), active)
    out: list[tuple[int, int]] = []
    for a in sorted(int(x) for x in idle):
        c0 = L.L_ACT0 + a * L.L_ACT_STRIDE
        if out and out[-1][1] == c0:
            out[-1] = (out[-1][0], c0 + L.L_ACT_STRIDE)
        else:
            out.append((c0, c0 + L.L_ACT_STRIDE))
    return out


def _fall_check(nact: int, torso_rest_z_m: float):
    """fallen(rows) -> the first row of `rows` (log rows) where the robot is down, or None: the
    torso (hip level) below FALL_TORSO_Z_M, or a hip or knee origin within CAPSULE_RADIUS_M of
    the floor. It runs after every chunk, so the common case, no row down, is decided from
    one least value per column (np.fmin skips NaN as the row-wise test does not flag it);
    only then is the row found."""
    legz = L.l_legz(nact)
    hips_knees = [legz + i for i in (0, 1, 3, 4)]

    def down(rows):
        return (rows[:, L.L_Z] + torso_rest_z_m < FALL_TORSO_Z_M) | (rows[:, hips_knees].min(axis=1) < CAPSULE_RADIUS_M)

    def fallen(rows):
        if not len(rows):
            return None
        a, b, c, d = (rows[:, j] for j in hips_knees)
        # per row the least of the four, as .min(axis=1) (NaN in, NaN out), then over the rows
        lowest = np.fmin.reduce(np.minimum(np.minimum(a, b), np.minimum(c, d)))
        if not (np.fmin.reduce(rows[:, L.L_Z]) + torso_rest_z_m < FALL_TORSO_Z_M or lowest < CAPSULE_RADIUS_M):
            return None
        bad = down(rows)
        return int(np.argmax(bad)) if bad.any() else None
    return fallen


class _no_hugepages:
    """numpy's huge-page hint (madvise MADV_HUGEPAGE on allocations of 4 MiB and more; the
    switch NUMPY_MADVISE_HUGEPAGE sets at import) off inside the block, as it was after: for
    one large allocation whose first touch must not wait for the kernel to compact memory.
    The switch is process-wide: another thread's allocation meanwhile also goes without it.
    Blocks of several threads nest through one lock and depth count, so that the switch goes
    back to what it was before the first of them, whatever order they leave in."""
    _lock = threading.Lock()
    _depth = 0
    _was = None

    def __enter__(self):
        setter = getattr(_multiarray, "_set_madvise_hugepage", None)
        if setter is not None:
            with _no_hugepages._lock:
                if _no_hugepages._depth == 0:
                    _no_hugepages._was = setter(False)
                _no_hugepages._depth += 1
        self._set = setter
        return self

    def __exit__(self, *exc):
        if self._set is not None:
            with _no_hugepages._lock:
                _no_hugepages._depth -= 1
                if _no_hugepages._depth == 0:
                    self._set(_no_hugepages._was)
        return False


def pump_totals(buf) -> dict:
    """The pump node's ledger (J), its closure, and its pressures (Pa) at the end and at the least."""
    s0 = L.s_sup()
    t = SUP.totals(buf.S[s0 + SUP.SS_SIZE:s0 + SUP.SS_SIZE + SUP.SA_SIZE])
    t["supply_closure_rel"] = SUP.closure_rel(t)
    t["pressure_end_Pa"] = float(buf.S[s0 + SUP.SS_P])
    t["pressure_min_Pa"] = float(buf.S[s0 + SUP.SS_SIZE + SUP.SA_SIZE])
    return t


def log_rows_into(buf: L.Buffers, log: np.ndarray) -> None:
    """The next step writes row 0 of `log`, each later step the next row, up to log's length
    (Buffers.log_into: call buf.log_into(None) before letting log go)."""
    buf.log_into(log)
    buf.S[L.S_LOG_BASE] = buf.S[L.S_STEP]


def pending_mujoco_work(buf, qvel) -> np.ndarray:
    """Per actuator (rows) and ledger term (columns), J: the work of the generalized forces
    MuJoCo applied in the last step, which the step books a step late (robot/step_logic
    applied_work and integrated_work, the rules mujoco_work books by; qvel: MjData's now, the
    velocity MuJoCo integrated them with), on the rows it books them on, in mechanical_applied's
    and mechanical_integrated's columns. Add it to the ledger wherever the stepping stops (a
    run books it with the two functions itself)."""
    acc = np.zeros_like(buf.ACC)
    applied_work(buf.P, buf.JP, buf.S, acc)
    integrated_work(qvel, buf.P, buf.JP, buf.S, acc)
    return acc


def _mechanical_energy(m, d) -> dict:
    """MuJoCo's own kinetic and potential (gravity, springs) energy of the state in d.

    mj_energyPos / mj_energyVel need the positions' derived quantities (mass matrix,
    com), which the last step computed for the state before its integration; recompute
    them for the state in d with the position and velocity stages only, which call no
    actuator callback.
    """
    mujoco.mj_fwdPosition(m, d)
    mujoco.mj_fwdVelocity(m, d)
    mujoco.mj_energyPos(m, d)
    mujoco.mj_energyVel(m, d)
    return {"potential": float(d.energy[0]), "kinetic": float(d.energy[1])}


def _progress(total, enabled):
    if not enabled or not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="step", file=sys.stderr, leave=False)


def actuator_ids(res: RunResult, j: int) -> list:
    robot = res.robot
    return [int(robot.cylinder_act[j])] if is_cylinder(res.config.actuation) else [int(a) for a in robot.muscle_act[j]]


def totals(res: RunResult) -> dict:
    """Ledger totals overall and per joint (J), and both closures of each."""
    def block(ids):
        t = LG.sum_rows(res.acc, ids)
        t["ledger_closure_rel"] = LG.closure_rel(t)
        t["mechanical_closure_rel"] = LG.mechanical_closure_rel(t)
        return t
    per_joint = {jn: block(actuator_ids(res, j)) for j, jn in enumerate(JOINTS)}
    return {"overall": block(res.active), "per_joint": per_joint}
