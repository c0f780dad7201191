"""The bench's native references: the same MJCF on MuJoCo's native actuators (robot/native.py),
stepped with `mj_step(nstep=...)` and no Python per step, MuJoCo's profiling timer off (as the
schemes step inside their binding), timed on the thread's CPU clock.

Two references, both the same native-actuator model and differing only in the states stepped:
- **walk-matched** (`walk_reference`, the headline since bench 8): short segments of
  `WALK_SEGMENT_STEPS` steps, each started from a state of the scheme's own walk (qpos, qvel,
  the solver's warm start), taken every `WALK_SEGMENT_STEPS` steps along it, so that the
  segments together cover the walk's time. The servos are set to apply, at that state, the
  joint torques the scheme's actuators applied in the walk's step from it
  (robot/native.servo_ctrl_for_torque), and hold that command through the segment. So the
  reference steps the walk's phases (single and double support, swing, heel strike) with
  about the walk's contacts: its mean contacts, constraint rows and solver iterations per
  step are measured beside the walk's (`step_counts`) and stored. Servos that only hold the
  logged pose do not match: without the walk's joint torques the stance foot tips within a
  few steps (a fifth fewer contacts than the walk's after 20 steps) and later the robot drops
  into double support (measured over the default bundle walk: 20 % fewer contacts per step
  than the walk's in segments of 50 steps, 7 % fewer in 100, 9 % more in 200).
- **standing** (`standing_reference`, the reference of bench 7 and before): one 10 s segment
  from the gait's first pose, servos holding it, in double support the whole time: about
  twice the walk's contacts (both feet flat), so each of its steps costs more than a walking
  step's MuJoCo part and a ratio against it flatters the schemes.
Only `mj_step` is timed: setting a segment's start state (`mj_setState`, one C call that
disturbs the caches less than a Python reset of MjData would) is not. What a segment start
still costs inside the timed window (a clock reading, the call into MuJoCo, caches that the
Python in between has touched) was measured by splitting every segment in two at the state
it reached (the same steps, bit for bit, 150 more starts per 10 s): 5-13 us per start
(medians of 120-200 interleaved pairs, loaded machine, IQR about +-20 us), 0.25-1 % of the
walk-matched reference's time at 50 starts per 10 s. The reference is slower by that much,
so its ratio is higher by at most that much.
"""
from __future__ import annotations

import time

import mujoco
import numpy as np

import mckibben_biped.gaits as gaits
from mckibben_biped.robot import native
from mckibben_biped.robot.binding import timer_off
from mckibben_biped.robot.model import RobotModel
from mckibben_biped.robot.run import RunConfig, initial_state

# Steps per walk-matched segment: long enough that a segment's start is small against its
# ~1.5 ms of stepping (module docstring), short enough that the native model, its servos
# holding the command they started with, stays near the walk. Measured on the default walk,
# contacts per step of the reference against the walk's: at 200 steps bundle 4.10 / 4.10,
# single 4.02 / 4.03, cylinder 4.32 / 4.35 (constraint rows within 0.4 %, solver iterations
# within 4 %); at 100 and 250 steps within 3.3 %, at 500 within 4 %, at 1000 within 9 %.
WALK_SEGMENT_STEPS = 200
STATE = mujoco.mjtState.mjSTATE_INTEGRATION   # everything mj_step reads: time, qpos, qvel, act, warm start, ctrl, ...
# Steps are timed on this thread's CPU clock (tools/bench/speed.py says why).
_clock = time.thread_time


class Reference:
    """stepper(n) -> seconds spent in mj_step for n steps of `m`, in segments of `seg_steps`
    steps, the k-th started from starts[k % len(starts)] (full integration states, STATE):
    every call starts at the first, so that each call of whole cycles steps the same steps."""

    def __init__(self, m: mujoco.MjModel, starts: np.ndarray, seg_steps: int):
        self.m, self.d = m, mujoco.MjData(m)
        self.starts = np.ascontiguousarray(starts, dtype=float)
        self.seg_steps = int(seg_steps)

    @property
    def cycle_steps(self) -> int:
        """Steps that run every start once."""
        return self.seg_steps * len(self.starts)

    def _segments(self, n: int):
        k = 0
        while n > 0:
            yield self.starts[k % len(self.starts)], min(self.seg_steps, n)
            n -= self.seg_steps
            k += 1

    def __call__(self, n: int) -> float:
        m, d = self.m, self.d
        spent = 0.0
        with timer_off():   # as the schemes step, inside their binding
            for start, k in self._segments(n):
                mujoco.mj_setState(m, d, start, STATE)
                t0 = _clock()
                mujoco.mj_step(m, d, nstep=k)
                spent += _clock() - t0
        return spent

    def step_counts(self, n: int | None = None) -> dict:
        """The means per step of contacts, constraint rows and solver iterations over the
        stepper's first n steps (default: one cycle), stepped one at a time, untimed."""
        m, d = self.m, self.d
        counts = StepCounts()
        for start, k in self._segments(self.cycle_steps if n is None else n):
            mujoco.mj_setState(m, d, start, STATE)
            for _ in range(k):
                mujoco.mj_step(m, d)
                counts.add(d)
        return counts.means()


class StepCounts:
    """Running sums of what a MuJoCo step's cost grows with: contacts (d.ncon), constraint rows
    (d.nefc) and the constraint solver's iterations (d.solver_niter[0]), read after each step."""

    def __init__(self):
        self.steps, self.ncon, self.nefc, self.niter = 0, 0, 0, 0

    def add(self, d: mujoco.MjData) -> None:
        self.steps += 1
        self.ncon += int(d.ncon)
        self.nefc += int(d.nefc)
        self.niter += int(d.solver_niter[0])

    def means(self) -> dict:
        s = max(self.steps, 1)
        return {"steps": self.steps, "ncon": self.ncon / s, "nefc": self.nefc / s, "solver_niter": self.niter / s}


def _state(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    out = np.empty(mujoco.mj_stateSize(m, STATE))
    mujoco.mj_getState(m, d, out, STATE)
    return out


def standing_reference(robot: RobotModel, seg_steps: int, hip_height_m: float) -> Reference:
    """The native model of `robot`'s MJCF standing in the gait's first pose, servos holding it,
    muscles at zero: segments of `seg_steps` from there (bench 7's reference)."""
    m = native.native_model(str(robot.path))
    d = mujoco.MjData(m)
    cyc = gaits.load_gait("walk")
    initial_state(robot, d, cyc, RunConfig(speed_scale=1.0), hip_height_m)
    d.ctrl[:] = native.servo_ctrl(m, cyc.sample(0.0)[0])
    d.act[:] = d.ctrl
    return Reference(m, _state(m, d)[None, :], seg_steps)


def walk_reference(m: mujoco.MjModel, walk: dict) -> Reference:
    """The native model `m` (robot/native.native_model of the walk's MJCF) stepped from a
    walk's states (module docstring). walk: what
    tools/bench/scheme_steppers.record_walk returns: per start, qpos, qvel, qacc_warmstart (the full
    model's coordinates, which the native model shares) and the joint torques (JOINTS order)
    the walk's actuators applied in the step from there; `every`, the steps between starts."""
    d = mujoco.MjData(m)
    qadr, dofadr = walk["joint_qadr"], walk["joint_dofadr"]
    starts = []
    for qpos, qvel, warm, tau in zip(walk["qpos"], walk["qvel"], walk["qacc_warmstart"], walk["joint_torque"]):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = qpos, qvel, warm
        d.ctrl[:] = native.servo_ctrl_for_torque(m, qpos[qadr], qvel[dofadr], tau)
        d.act[:] = d.ctrl   # the filter at its command: the torque applies from the first step
        starts.append(_state(m, d))
    return Reference(m, np.array(starts), walk["every"])
