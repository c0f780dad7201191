"""The schemes' side of the bench's step rates: the full model stepped under one actuation as a
run steps it (tools/bench/speed.py samples it against the native references), and one walk of
a scheme recorded untimed for the walk-matched native reference (tools/bench/native_reference.py).
"""
from __future__ import annotations

import time

import mujoco
import numpy as np

import mckibben_biped.gaits as gaits
from mckibben_biped.robot.run import RunConfig, Runner, fill_buffers, initial_state, log_rows_into
from mckibben_biped.tools.bench import native_reference as NR

# Step blocks are timed on this thread's CPU clock: on a shared machine the wall clock also
# counts the time other processes hold the core, which is no cost of the step.
_clock = time.thread_time
SEGMENT_S = 10.0        # simulated seconds per segment: a default walk's length, then the pose resets
HIP_HEIGHT_M = 0.84


def _scheme_segment(runner: Runner, actuation: str):
    """(start, steps): start() puts `runner` at the start of a SEGMENT_S walk segment of `steps` steps under
    `actuation` (buffers as filled for the run, the start state, the step logging into a
    segment-long log allocated once: a run's own fresh log is in the walk's figures); the
    caller steps it inside runner.binding and ends with runner.buf.log_into(None)."""
    cyc = gaits.load_gait("walk")
    cfg = RunConfig(actuation=actuation, duration_s=SEGMENT_S, speed_scale=1.0, compiled=runner.binding.compiled)
    buf = runner.buf
    fill_buffers(buf, runner.robot, cyc, cfg, HIP_HEIGHT_M)   # the feedforward table once; state below per segment
    fresh = {k: v.copy() for k, v in vars(buf).items() if isinstance(v, np.ndarray) and k not in ("LOG", "LOG_AT", "log")}
    seg = int(round(SEGMENT_S / runner.robot.model.opt.timestep))
    log = np.zeros((seg, buf.LOG.shape[1]))

    def start():
        for k, v in fresh.items():
            np.copyto(getattr(buf, k), v)
        initial_state(runner.robot, runner.d, cyc, cfg, HIP_HEIGHT_M)
        log_rows_into(buf, log)   # after the state copy: it sets the rows logged
    return start, seg


def _scheme_stepper(runner: Runner, actuation: str):
    """stepper(n) -> seconds spent stepping n steps of the full model under `actuation`: 10 s
    segments from the start state (_scheme_segment), each stepped in chunks of CHUNK_STEPS as
    Runner.run steps, the step logging every row straight into a segment-long log."""
    start, seg = _scheme_segment(runner, actuation)
    m, d = runner.robot.model, runner.d
    chunk = runner.chunk_steps

    def stepper(n: int) -> float:
        spent = 0.0
        try:
            with runner.binding:
                while n > 0:
                    start()
                    left = min(seg, n)
                    n -= left
                    t0 = _clock()
                    while left > 0:
                        k = min(chunk, left)
                        mujoco.mj_step(m, d, nstep=k)
                        left -= k
                    spent += _clock() - t0
        finally:
            runner.buf.log_into(None)
        return spent
    return stepper


def record_walk(runner: Runner, actuation: str, every: int = NR.WALK_SEGMENT_STEPS) -> dict:
    """One SEGMENT_S segment of the scheme's walk as _scheme_stepper steps it, stepped once one
    step at a time, untimed: its state every `every` steps (qpos, qvel, qacc_warmstart), the
    joint torques (N m, JOINTS order) its actuators applied in the step from each of them
    (MjData.qfrc_applied at the joints' dofs, as that step handed them to MuJoCo), and the walk's means
    per step of contacts, constraint rows and solver iterations (`step_counts`). What the
    walk-matched native reference starts from (tools/bench/native_reference.py)."""
    start, seg = _scheme_segment(runner, actuation)
    robot, m, d = runner.robot, runner.robot.model, runner.d
    out = {"every": int(every), "joint_qadr": np.asarray(robot.joint_qadr), "joint_dofadr": np.asarray(robot.joint_dofadr),
           "qpos": [], "qvel": [], "qacc_warmstart": [], "joint_torque": []}
    counts = NR.StepCounts()
    try:
        with runner.binding:
            start()
            for i in range(seg):
                if i % every == 0:
                    out["qpos"].append(d.qpos.copy())
                    out["qvel"].append(d.qvel.copy())
                    out["qacc_warmstart"].append(d.qacc_warmstart.copy())
                mujoco.mj_step(m, d)
                counts.add(d)
                if i % every == 0:
                    out["joint_torque"].append(d.qfrc_applied[robot.joint_dofadr].copy())
    finally:
        runner.buf.log_into(None)
    for k in ("qpos", "qvel", "qacc_warmstart", "joint_torque"):
        out[k] = np.array(out[k])
    out["step_counts"] = counts.means()
    return out
