"""Speed of the dm_control environment, as ratios against native MuJoCo actuators in one process.

`python -m mckibben_biped.env_bench [--control-timestep S] [--repeats R] [--steps-per-turn K] [--json F]` times
1,000-step random-action rollouts (uniform over the action spec, reset at every episode's
end) of `env.load()` for each scheme and action mode, and compares them with two
references on the same states:

* the native environment (`ratio_vs_native_env`, the headline figure): the same MJCF on
  MuJoCo's native actuators (robot/native_model.py's variant: each muscle a native
  pressure actuator, ctrl = pressure command behind the valve's first-order lag; each
  cylinder a joint torque motor, the cylinder's gear, no dynamics), under the same
  dm_control `Environment` harness, the same control timestep, the same observation set
  (active fibers read as zeros) built the same way (one compiled read into one vector),
  the same reward and fall check. Its action is the same: the joint torques go to the
  motors, the pressure commands to the native muscles (the recruitment levels have no
  native counterpart and are dropped). Like for like: before each of its steps it is put
  into the state the package's environment had before the same step (qpos, qvel, the
  muscles' pressures, the solver's warm start, the time; not timed), and it resets where
  that one reset, so both step the same contact states. Both robots fall under random
  actions, and a fallen robot lying on the floor is dearer to step than a standing one;
  replaying the states keeps that out of the ratio;
* raw `mj_step` (`ratio_vs_raw_mj_step`): the native model stepped `n_sub_steps` from the
  same states with no Python around it: what MuJoCo alone costs.

`ratio_vs_native_env_own_states` is the native environment on its own random rollout (its
own falls), for comparison with earlier figures. The package environment leaves its
control callback installed between steps (api/env.py); `*_held` times it inside
`physics.bound()`, and `*_per_step_install` with another callback installed beside it, so
that each of its steps installs its own and restores the other (the default before
bench version 3).

Interleaving (bench version 4, paired()): the package environment and the native references
on its states take turns of K environment steps (default 20, a few milliseconds): K steps of
the package environment, then the native environment on those K states, then raw `mj_step`
on them. A disturbance on a shared machine (another job on the core or in the caches, a
clock change) lasts longer than a turn, so it falls on both sides of a ratio alike; with
whole 1,000-step rollouts in sequence (version 3) it fell on one of them, and a repeat's
ratio spread by +-0.1 (0.65 to 0.90 measured on a loaded machine, against 0.76 to 0.81 in
turns of 20, same median). Between turns the package environment's callback is uninstalled
(not timed), so the native steps never meet it, and installed again before the next turn
(`physics.install()`, not timed): a rollout installs it once, at its first step, and so does
the first turn of each timed rollout (timed). Before bench version 5 every turn's first step
installed it, timed: 50 installs per rollout instead of one, each 15-20 us in a rollout here
(a cold `mujoco.set_mjcb_control` of a ctypes pointer), about 1 us per environment step
against the package environment. `*_held` and `*_per_step_install` are paired with their own
native replays the same way (inside `bound()`, entered between turns, the callback is
installed once per turn, not timed; per-step install: every step installs and restores). Each repeat runs every case once, in turn; each ratio is the median over the
repeats of that repeat's ratio, with its interquartile range (`*_iqr`), and
`ratio_vs_native_env_repeats` lists every repeat's headline ratio. Before the repeats, each
case runs once untimed (first calls load compiled code).

Resets (bench version 5): each side's resets are also summed apart, in the same turns:
`median_us_per_reset` (package and native environment) and
`ratio_vs_native_env_without_resets`, the headline ratio of the steps alone. The two
environments reset differently: the native one by dm_control's own reset (mj_resetData and a
forward pass, its keyframe, a forward pass), the package one by restoring its first
episode's saved start before one forward pass (api/env.py). The headline ratio, resets
included, is what a rollout costs; the steps-only ratio shows how much of it the resets make.

`stages_us_per_env_step` splits an environment step of both environments, the native one
on the package environment's states (one extra rollout each, timers on, one after the
other, not in turns: the split, not the ratio): the action write
(task.before_step), the physics' step (its checks and MuJoCo's steps) and within it
`mj_step` (MuJoCo's steps, for the package environment with its compiled hydraulics), the
reading (task.after_step: every observation, the reward from the ledger and the fall check
into one vector), the observation dict and reward (get_observation, get_reward), and the
rest: dm_control's Environment.step itself (termination, the dm_env TimeStep) and the
resets, less the timers' own calibrated cost. Both tasks are built the same way: one
compiled action write, one compiled read-out into one vector, arrays bound once, the same
observation dict (api/env.observation_dict).

MuJoCo's profiling timer (bench version 6): inside the package's Binding (robot/binding.py)
MuJoCo's `mjcb_time` is off, which saves about 0.7 us of a 7.6 us MuJoCo step, and the
package environment's steps run inside it where they are held in `bound()` or install their
callback per step; left resident between steps (the default) they run with the timer as
installed. Each native reference step runs under the same timer state as the package step it
is paired with (env_bench_turns.package_timer), so no ratio gains from the timer.

The parts: the native environment in api/env_bench_native.py, the rollouts, replays, turns and
stage timers in api/env_bench_turns.py; their names are importable from here.
Ratios, not absolute rates, compare machines.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from mckibben_biped import env as E
# the bench's parts, importable from here as before they had files of their own
from mckibben_biped.env_bench_native import NativeTask, native_env  # noqa: F401
from mckibben_biped.env_bench_turns import (  # noqa: F401
    CHUNK, STEPS, Turns, _actions, _clock, _clock_cost, _COST, _restorer, _snapshots, _stages, paired, replay,
    rollout)

# 2: like-for-like replay of the same states; medians of interleaved repeats with IQR.
# 3: the package environment's callback stays installed between steps (per-step install timed
#    apart); per-stage timers of both environments; the native task binds its arrays once.
# 4: the package environment and the native one on its states in turns of CHUNK steps
#    (paired()), instead of whole rollouts one after the other; each ratio is a repeat's.
# 5: the package environment's callback installed between turns (not timed) but before the
#    first, as a rollout installs it once; the resets also summed apart (median_us_per_reset,
#    ratio_vs_native_env_without_resets).
# 6: the native references step under the timer state of the package environment's steps
#    (MuJoCo's profiling timer off inside its Binding: held and per-step cases); the parts in
#    api/env_bench_native.py and api/env_bench_turns.py
BENCH_VERSION = 6


def _stats(x) -> dict:
    q25, q50, q75 = np.percentile(np.asarray(x, float), [25, 50, 75])
    return float(q50), float(q75 - q25)


def run(control_timestep: float = 0.01, cases=(("bundle", "torque"), ("single", "torque"), ("cylinder", "torque"),
                                                 ("bundle", "muscle")), repeats: int = 7, chunk: int = CHUNK) -> dict:
    _COST[0] = _clock_cost()
    out = {"bench_version": BENCH_VERSION, "clock": "thread CPU time", "clock_cost_us": 1e6 * _COST[0],
           "control_timestep_s": control_timestep, "repeats": repeats, "env_steps": STEPS,
           "steps_per_turn": chunk}
    setups = {}
    for actuation, action in cases:
        env = E.load(actuation=actuation, action=action, control_timestep=control_timestep)
        env.reset()
        ref = native_env(env)
        setups[f"{actuation}_{action}"] = (env, ref, _actions(env))
        # untimed warm-up: first calls compile or load the compiled functions of both sides
        paired(env, ref, setups[f"{actuation}_{action}"][2], chunk=chunk)
        rollout(ref, setups[f"{actuation}_{action}"][2])
    keys = ("ours", "native_env", "raw", "ours_held", "native_env_held", "ours_per_step", "native_env_per_step",
            "native_own", "resets", "ours_resets", "native_env_resets")
    samples = {name: {k: [] for k in keys} for name in setups}
    for _ in range(repeats):
        for name, (env, ref, acts) in setups.items():
            s = samples[name]
            t_ours, t_ref, t_raw, resets, r_ours, r_ref = paired(env, ref, acts, chunk=chunk)
            t_held, t_ref_held = paired(env, ref, acts, install="held", chunk=chunk, raw=False)[:2]
            t_per_step, t_ref_per_step = paired(env, ref, acts, install="per_step", chunk=chunk, raw=False)[:2]
            t_own, _ = rollout(ref, acts)
            for k, t in (("ours", t_ours), ("native_env", t_ref), ("raw", t_raw), ("ours_held", t_held),
                         ("native_env_held", t_ref_held), ("ours_per_step", t_per_step),
                         ("native_env_per_step", t_ref_per_step), ("native_own", t_own)):
                s[k].append(t.sum())
            s["resets"].append(len(resets))
            s["ours_resets"].append(r_ours)
            s["native_env_resets"].append(r_ref)
    for name, (env, ref, acts) in setups.items():
        s = {k: np.array(v, float) for k, v in samples[name].items()}
        nsub = int(round(env.control_timestep() / env.physics.timestep()))
        r = {"sub_steps": nsub, "resets": int(np.median(s["resets"])),
             "physics_steps_per_s": float(STEPS * nsub / np.median(s["ours"])),
             "native_env_physics_steps_per_s": float(STEPS * nsub / np.median(s["native_env"])),
             "raw_mj_step_physics_steps_per_s": float(STEPS * nsub / np.median(s["raw"]))}
        for key, num, den in (("ratio_vs_native_env", s["native_env"], s["ours"]),
                              ("ratio_vs_native_env_held", s["native_env_held"], s["ours_held"]),
                              ("ratio_vs_native_env_per_step_install", s["native_env_per_step"], s["ours_per_step"]),
                              ("ratio_vs_native_env_without_resets", s["native_env"] - s["native_env_resets"],
                               s["ours"] - s["ours_resets"]),
                              ("ratio_vs_raw_mj_step", s["raw"], s["ours"]),
                              ("ratio_vs_native_env_own_states", s["native_own"], s["ours"])):
            r[key], r[key + "_iqr"] = _stats(num / den)
        # every repeat's headline ratio, so that a reader sees the spread behind the median
        r["ratio_vs_native_env_repeats"] = [round(float(x), 4) for x in s["native_env"] / s["ours"]]
        r["median_us_per_env_step"] = {k: float(1e6 * np.median(s[src]) / STEPS) for k, src in (
            ("package_env", "ours"), ("package_env_held", "ours_held"),
            ("package_env_per_step_install", "ours_per_step"), ("native_env", "native_env"),
            ("raw_mj_step", "raw"))}
        # each side's resets: the package environment's `resets` and the first one of a rollout
        n_resets = s["resets"] + 1
        r["median_us_per_reset"] = {"package_env": float(1e6 * np.median(s["ours_resets"] / n_resets)),
                                    "native_env": float(1e6 * np.median(s["native_env_resets"] / n_resets))}
        r["stages_us_per_env_step"] = _stages(env, ref, acts)
        out[name] = r
    return out


def _refuse(line: str) -> int:
    """Bad input: one line on stderr, exit 2, as the `mckibben` commands do."""
    print(f"env_bench: error: {line}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    from mckibben_biped.actuators.errors import InputError
    from mckibben_biped.tools.io.files import write_json
    from mckibben_biped.tools.io.outputs import claim_outputs
    p = argparse.ArgumentParser(prog="python -m mckibben_biped.env_bench", description=__doc__.splitlines()[0])
    p.add_argument("--control-timestep", type=float, default=0.01,
                   help="s, in (0, 1], a multiple of the physics step (default 0.01)")
    p.add_argument("--repeats", type=int, default=7, help="interleaved samples, 1-1000 (default 7)")
    p.add_argument("--steps-per-turn", type=int, default=CHUNK,
                   help=f"environment steps per turn, 1-{STEPS} (default {CHUNK})")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results here (a new file)")
    p.add_argument("--force", action="store_true", help="replace an existing --json file")
    args = p.parse_args(argv)
    # every argument and the output are checked before the benchmark's minutes, not after
    if not 0.0 < args.control_timestep <= 1.0:    # NaN fails this too
        return _refuse(f"--control-timestep = {args.control_timestep!r} is invalid; accepted: (0, 1] s, "
                       "a multiple of the physics step")
    if not 1 <= args.repeats <= 1000:
        return _refuse(f"--repeats = {args.repeats} is invalid; accepted: [1, 1000]")
    if not 1 <= args.steps_per_turn <= STEPS:
        return _refuse(f"--steps-per-turn = {args.steps_per_turn} is invalid; accepted: [1, {STEPS}]")
    try:
        with claim_outputs(args.force, files={"--json": args.json}):
            out = run(args.control_timestep, repeats=args.repeats, chunk=args.steps_per_turn)
            if args.json:
                write_json(args.json, out)
    except InputError as e:
        if e.field == "control_timestep":    # not a multiple of the physics step (env.load's check)
            return _refuse(f"--control-timestep = {args.control_timestep!r} is invalid; accepted: {e.accepted}")
        return _refuse(str(e))
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

