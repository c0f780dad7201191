"""How api/env_bench.py times the package environment against its native reference
(api/env_bench_native.py): rollouts, replays of the package environment's states, the two in
turns (`paired`), and the per-stage timers of one environment step. The module docstring of
api/env_bench.py says why each is timed so.
"""
from __future__ import annotations

import contextlib
import time
from typing import NamedTuple

import mujoco
import numpy as np

from mckibben_biped import env as E
from mckibben_biped.robot.binding import timer_off

STEPS = 1000
CHUNK = 20   # environment steps per turn (paired())
_COST = [0.0]   # the clock's own cost per interval, s (run() calibrates it)
# The stepping thread's CPU time, not wall time: on a shared machine, the time the thread
# waits while other jobs run drops out (what they do to its caches does not). One reading
# costs about 0.5 us (a system call); _clock_cost() is subtracted from every timed interval.
_clock = time.thread_time


def _clock_cost(n: int = 20000) -> float:
    """Seconds one timed interval adds by itself: the median of back-to-back readings' differences."""
    t = np.array([_clock() for _ in range(n)])
    return float(np.median(np.diff(t)))



def _actions(env, seed: int = 0) -> np.ndarray:
    spec = env.action_spec()
    return np.random.default_rng(seed).uniform(spec.minimum, spec.maximum, size=(STEPS,) + spec.shape)


def _foreign_callback(m, d):
    """Another control callback installed beside the package environment: its steps then install
    their own for each step and restore this one after (the per-step install, timed apart).
    MuJoCo never calls it during those steps."""


def rollout(env, acts, record=None):
    """Time a rollout step by step: (seconds per step incl. resets, indices after which it reset).
    `record(i)` (not timed) is called before each step. The package environment's callback stays
    installed between its steps, as by default, and is uninstalled afterwards (not timed), so that
    it is not in the way of the native references' steps."""
    ours = isinstance(env.physics, E.BipedPhysics)
    times = np.zeros(STEPS)
    resets = []
    try:
        t0 = _clock()
        env.reset()
        times[0] += _clock() - t0
        for i in range(STEPS):
            if record is not None:
                record(i)
            t0 = _clock()
            ts = env.step(acts[i])
            times[i] += _clock() - t0 - _COST[0]
            if ts.last() and i + 1 < STEPS:
                t0 = _clock()
                env.reset()
                times[i] += _clock() - t0
                resets.append(i)
    finally:
        if ours:
            env.physics.release()
    return times, resets


def replay(ref, acts, states, resets):
    """Time the reference's env steps on the recorded states, per step (reset where the package
    environment reset)."""
    times = np.zeros(STEPS)
    reset_at = set(resets)
    t0 = _clock()
    ref.reset()
    times[0] += _clock() - t0
    for i in range(STEPS):
        states[i]()
        t0 = _clock()
        ref.step(acts[i])
        times[i] += _clock() - t0 - _COST[0]
        ref._reset_next_step = False   # its episodes end where the package environment's did (below)
        if i in reset_at:
            t0 = _clock()
            ref.reset()
            times[i] += _clock() - t0
    return times


class Turns(NamedTuple):
    """What paired() timed: seconds per environment step, resets included where they fell."""
    ours: np.ndarray            # the package environment
    native: np.ndarray          # the native environment on its states
    raw: np.ndarray | None      # raw mj_step of the native model on them (None: not timed)
    resets: list                # indices of the steps after which the package environment reset
    ours_resets_s: float        # the package environment's resets within `ours` (the first included)
    native_resets_s: float      # the native environment's resets within `native`


def package_timer(install: str):
    """A context-manager factory: MuJoCo's profiling timer as the package environment's
    steps under `install` found it, for its native references' steps. Off where those steps
    run inside its Binding (held in bound(), or installed per step beside another callback:
    robot/binding.py turns the timer off while bound); as installed where its callback stays
    resident between steps, which goes in and out without the binding. The resets of both
    sides run outside any binding, with the timer as installed. Like for like: neither side
    of a ratio gains from the timer (about 0.7 us of a 7.6 us MuJoCo step)."""
    return timer_off if install in ("held", "per_step") else contextlib.nullcontext


def paired(env, ref, acts, install: str = "default", chunk: int = CHUNK, raw: bool = True) -> Turns:
    """The package environment's rollout and the native reference on its states, in turns of
    `chunk` environment steps (Turns: seconds per step of the package environment, of the
    native environment, of raw mj_step on the same states; the indices after which it reset;
    each side's resets' seconds).

    Each turn runs `chunk` steps of the package environment (its state recorded before each,
    not timed), then the native environment on those states (put into each, not timed, and
    reset where the package environment reset), then raw `mj_step` on them. A disturbance of
    a shared machine (another job on the core or in its caches, a frequency change) lasts
    milliseconds to seconds, so it hits both sides of a turn alike; whole 1,000-step rollouts
    one after the other (bench version 3) let it fall on one of them. A turn of 20 steps, a
    few milliseconds, keeps each side warm in its own caches, as in a rollout.

    `install`: "default" (the package environment's callback stays installed between steps),
    "held" (inside `physics.bound()`) or "per_step" (a foreign callback installed: ours is
    installed and removed every step). Between turns the package environment's callback is
    uninstalled (not timed), so that the native steps never meet it, and (default) installed
    again before the next turn (not timed): as in a rollout, only the first step of the first
    turn installs it, timed."""
    ph = env.physics
    timer = package_timer(install)
    src, pstate = ph.data.ptr, ph.buffers.PSTATE
    times, t_ref, t_raw = np.zeros(STEPS), np.zeros(STEPS), np.zeros(STEPS)
    resets = []
    nsub = int(round(ref.control_timestep() / ref.physics.timestep()))
    m_ref, d_ref = ref.physics.model.ptr, ref.physics.data.ptr
    t0 = _clock()
    env.reset()
    dt = _clock() - t0
    times[0] += dt
    r_ours = dt
    t0 = _clock()
    ref.reset()
    dt = _clock() - t0
    t_ref[0] += dt
    r_ref = dt
    i = 0
    try:
        while i < STEPS:
            j0, shots, ends = i, [], []
            if install == "per_step":
                mujoco.set_mjcb_control(_foreign_callback)
            elif install == "default" and i > 0:
                ph.install()   # as it stays installed in a rollout (its first step installed it)
            with contextlib.ExitStack() as held:
                if install == "held":
                    held.enter_context(ph.bound())
                while i < STEPS and i - j0 < chunk:
                    shots.append((src.qpos.copy(), src.qvel.copy(), pstate.copy(), src.qacc_warmstart.copy(),
                                  src.time))
                    t0 = _clock()
                    ts = env.step(acts[i])
                    times[i] += _clock() - t0 - _COST[0]
                    ends.append(ts.last())
                    if ts.last():
                        resets.append(i)
                        held.close()   # a reset is refused inside bound()
                        t0 = _clock()
                        env.reset()
                        dt = _clock() - t0
                        times[i] += dt
                        r_ours += dt
                        if install == "held":
                            held.enter_context(ph.bound())
                    i += 1
            if install == "per_step":
                mujoco.set_mjcb_control(None)
            ph.release()
            for n, shot in enumerate(shots):
                put = _restorer(env, ref, shot)
                put()
                with timer():   # as the package environment's step had it (its reset: as installed)
                    t0 = _clock()
                    ref.step(acts[j0 + n])
                    t_ref[j0 + n] += _clock() - t0 - _COST[0]
                ref._reset_next_step = False   # its episodes end where the package environment's did
                if ends[n]:
                    t0 = _clock()
                    ref.reset()
                    dt = _clock() - t0
                    t_ref[j0 + n] += dt
                    r_ref += dt
            if raw:
                for n, shot in enumerate(shots):
                    _restorer(env, ref, shot)()
                    ref.task.before_step(acts[j0 + n], ref.physics)
                    with timer():
                        t0 = _clock()
                        mujoco.mj_step(m_ref, d_ref, nsub)
                        t_raw[j0 + n] += _clock() - t0 - _COST[0]
    finally:
        if install == "per_step":
            mujoco.set_mjcb_control(None)
        ph.release()
    return Turns(times, t_ref, t_raw if raw else None, resets, r_ours, r_ref)


def _snapshots(env):
    """Record the package environment's state before each step, as copy-into-reference closures."""
    src = env.physics.data.ptr
    pstate = env.physics.buffers.PSTATE   # the muscles' pressure states live in the step's buffers
    shots = [None] * STEPS

    def record(i):
        shots[i] = (src.qpos.copy(), src.qvel.copy(), pstate.copy(), src.qacc_warmstart.copy(), src.time)
    return shots, record


def _restorer(env, ref, shot):
    dst = ref.physics.data.ptr
    ours, theirs = env.physics._act_muscle, ref.task.muscle_actadr
    qpos, qvel, pstate, warm, t = shot

    def put():
        dst.qpos[:] = qpos
        dst.qvel[:] = qvel
        dst.act[theirs] = pstate[ours]
        dst.qacc_warmstart[:] = warm
        dst.time = t
    return put


_STAGES = ("action", "physics_step", "mj_step", "reading", "observation_reward")


class _Timers:
    """Per-stage timers of an environment step, put on one environment's instance (and on
    mujoco.mj_step, which both physics call through the module) and taken off after. Stages:
    "action" (task.before_step: the action into the step's inputs), "physics_step" (the
    physics' step: its checks, the callback's install where one is done, MuJoCo's steps),
    "mj_step" (MuJoCo's steps within it, with the control callback: for the package
    environment its hydraulics), "reading" (task.after_step: observations, reward and fall
    into one vector), "observation_reward" (get_reward and get_observation: the observation
    dict). The rest of an environment step is dm_control's Environment.step itself (its
    termination check and the dm_env TimeStep)."""

    def __init__(self, env):
        self.env, self.acc = env, dict.fromkeys(_STAGES, 0.0)

    def _wrap(self, fn, *keys):
        acc = self.acc

        def timed(*args):
            t0 = _clock()
            r = fn(*args)
            dt = _clock() - t0 - _COST[0]
            for k in keys:
                acc[k] += dt
            return r
        return timed

    def __enter__(self):
        task, ph = self.env.task, self.env.physics
        task.before_step = self._wrap(task.before_step, "action")
        task.after_step = self._wrap(task.after_step, "reading")
        task.get_observation = self._wrap(task.get_observation, "observation_reward")
        task.get_reward = self._wrap(task.get_reward, "observation_reward")
        ph.step = self._wrap(ph.step, "physics_step")
        self._mj_step = mujoco.mj_step
        mujoco.mj_step = self._wrap(self._mj_step, "mj_step")
        return self

    def __exit__(self, *exc):
        mujoco.mj_step = self._mj_step
        for name in ("before_step", "after_step", "get_observation", "get_reward"):
            delattr(self.env.task, name)
        del self.env.physics.step
        return False


def _timer_cost() -> float:
    """Seconds a timed wrapper adds outside its own timed interval (subtracted from the rest)."""
    acc = {"x": 0.0}

    def noop():
        return None
    timers = _Timers.__new__(_Timers)
    timers.acc = acc
    wrapped = timers._wrap(noop, "x")
    n = 20000
    t0 = _clock()
    for _ in range(n):
        wrapped()
    t_wrapped = _clock() - t0
    t0 = _clock()
    for _ in range(n):
        noop()
    t_plain = _clock() - t0
    return max((t_wrapped - t_plain - acc["x"]) / n, 0.0)


def _stages(env, ref, acts) -> dict:
    """Where an environment step goes, for the package environment (its own rollout) and the
    native one (replaying the same states, resetting where it did), us per environment step."""
    shots, record = _snapshots(env)
    with _Timers(env) as ours:
        t_ours, resets = rollout(env, acts, record=record)
    states = [_restorer(env, ref, sh) for sh in shots]
    with _Timers(ref) as theirs:
        t_ref = replay(ref, acts, states, resets)
    cost = _timer_cost()
    out = {}
    for name, timers, times in (("package_env", ours, t_ours), ("native_env", theirs, t_ref)):
        acc = timers.acc
        row = {"total": 1e6 * times.sum() / STEPS}
        row.update({k: 1e6 * acc[k] / STEPS for k in _STAGES})
        row["physics_step_outside_mj_step"] = row["physics_step"] - row["mj_step"]
        # five timed calls per step (six with mj_step inside physics.step), resets not split out
        row["rest"] = row["total"] - row["action"] - row["physics_step"] - row["reading"] \
            - row["observation_reward"] - 1e6 * 6 * cost
        out[name] = row
    out["resets"] = len(resets)
    out["timer_cost_us"] = 1e6 * cost
    return out


