"""`mckibben bench`: speed as ratios measured in one run, never as absolute claims.

Step rates are compared with the same MJCF on MuJoCo's native actuators stepped with
no Python per step: the ratio is the median of interleaved native/scheme pairs, with its
interquartile range (`*_iqr`). Other figures are the best of a few repeats.
The JSON is versioned so that figures can be compared over time.
"""
from __future__ import annotations

import platform
import time

import mujoco
import numpy as np

import mckibben_biped.gaits as gaits
from mckibben_biped.robot import native
from mckibben_biped.robot.run import SCHEMES, RunConfig, Runner, fill_buffers, initial_state
from mckibben_biped.tools import walking
from mckibben_biped.tools.io.files import write_json

BENCH_VERSION = 2   # 2: step-rate ratios are medians of interleaved native/scheme pairs


def _best(fn, repeats=3):
    return min(fn() for _ in range(repeats))


def _native_timer(path: str, steps: int):
    """A function that steps the native-actuator model `steps` times and returns the seconds."""
    m = native.native_model(path)
    d = mujoco.MjData(m)
    cyc = gaits.load_gait("walk")
    robot = walking.runner(None).robot
    initial_state(robot, d, cyc, RunConfig(speed_scale=1.0), 0.84)
    d.ctrl[:] = native.servo_ctrl(m, cyc.sample(0.0)[0])
    d.act[:] = d.ctrl
    start = (d.qpos.copy(), d.qvel.copy(), d.act.copy())

    def once():
        d.qpos[:], d.qvel[:], d.act[:] = start
        d.time = 0.0
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=steps)
        return time.perf_counter() - t0
    return once


def _scheme_timer(runner: Runner, actuation: str, steps: int):
    """Seconds for `steps` steps of the full model (playback, recruitment, valves, ledger, log)."""
    cyc = gaits.load_gait("walk")
    cfg = RunConfig(actuation=actuation, duration_s=steps * runner.robot.model.opt.timestep, speed_scale=1.0,
                    compiled=runner.binding.compiled)

    def once():
        fill_buffers(runner.buf, runner.robot, cyc, cfg, 0.84)   # state, ledger and log reset as for a run
        initial_state(runner.robot, runner.d, cyc, cfg, 0.84)
        with runner.binding:
            t0 = time.perf_counter()
            mujoco.mj_step(runner.robot.model, runner.d, nstep=steps)
            return time.perf_counter() - t0
    return once


def interleaved_ratio(native_once, scheme_once, reps: int) -> tuple[float, float]:
    """Median and interquartile range of t_native / t_scheme over `reps` back-to-back pairs.

    Pairing each scheme block with a native block measured just before it cancels most of
    what a shared machine does to both; the median drops the pairs a stall hit."""
    r = np.array([native_once() / scheme_once() for _ in range(reps)])
    q25, q50, q75 = np.percentile(r, [25, 50, 75])
    return float(q50), float(q75 - q25)


def step_rate_native(path: str, steps: int) -> float:
    return steps / _best(_native_timer(path, steps))


def step_rate_scheme(runner: Runner, actuation: str, steps: int) -> float:
    return steps / _best(_scheme_timer(runner, actuation, steps))


def run_bench(quick: bool = False, include_sweep: bool = True, include_diagnosis: bool = True) -> dict:
    steps = 2000 if quick else 10000
    path = str(walking.runner(None).robot.path)
    out = {"bench_version": BENCH_VERSION, "machine": {"python": platform.python_version(),
           "mujoco": mujoco.__version__, "processor": platform.processor() or platform.machine()},
           "steps": steps}
    nat = _native_timer(path, steps)
    fast = walking.runner(None, compiled=True)
    reps = 5 if quick else 9
    for s in SCHEMES:
        once = _scheme_timer(fast, s, steps)
        once()   # warm
        med, iqr = interleaved_ratio(nat, once, reps)
        out[f"step_rate_ratio_{s}_vs_native"] = med
        out[f"step_rate_ratio_{s}_vs_native_iqr"] = iqr
    native_rate = steps / _best(nat)
    out["native_steps_per_s"] = native_rate
    slow = walking.runner(None, compiled=False)
    py_rate = step_rate_scheme(slow, "bundle", max(200, steps // 20))
    out["step_rate_ratio_compiled_vs_python"] = step_rate_scheme(fast, "bundle", steps) / py_rate
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=10.0))
    walls = [res.wall_s] + [walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=10.0)).wall_s
                            for _ in range(2)]
    out["realtime_factor_walk"] = 10.0 / min(walls)
    try:
        from mckibben_biped.tools.recording import rrd as recording
        out["rerun_overhead_ratio"] = recording.overhead_ratio(10.0, repeats=5)
    except (ImportError, AttributeError) as e:
        out["rerun_overhead_ratio"] = None
        out["rerun_overhead_note"] = f"not measured: {e}"
    if include_diagnosis:
        out.update(_diagnosis_time())
    if include_sweep:
        try:
            from mckibben_biped.tools.sweep import engine as sweep_engine
            out["sweep"] = sweep_engine.scaling_benchmark()
        except (ImportError, AttributeError) as e:
            out["sweep"] = {"note": f"not measured: {e}"}
    return out


def _diagnosis_time() -> dict:
    """Wall time of `diagnose` on a 9-trial dynamometer set with braid friction (best of 3)."""
    import tempfile
    from pathlib import Path

    from mckibben_biped.tools.diagnosis import diagnose, make_trial_set

    with tempfile.TemporaryDirectory() as d:
        make_trial_set(Path(d) / "set", effect="braid_friction", magnitude="small", form="real", seed=1)

        def once():
            t0 = time.perf_counter()
            diagnose(Path(d) / "set")
            return time.perf_counter() - t0
        once()  # warm: numba compiles the effect loops once per process
        return {"diagnosis_9trial_s": _best(once)}


def register(sub):
    p = sub.add_parser("bench", help="speed ratios: callbacks vs native MuJoCo, walk real-time factor, rerun, sweep")
    p.add_argument("--json", nargs="?", const="-", default=None, help="write JSON to FILE (or stdout with no FILE)")
    p.add_argument("--quick", action="store_true", help="fewer steps (for a smoke test)")
    p.add_argument("--no-sweep", action="store_true", help="skip the sweep scaling measurement")
    p.add_argument("--no-diagnosis", action="store_true", help="skip the diagnosis timing")
    p.set_defaults(func=run)


def run(args) -> int:
    from mckibben_biped.tools.io.outputs import claim_outputs
    with claim_outputs(getattr(args, "force", False), files={"--json": None if args.json == "-" else args.json}):
        return _run(args)


def _run(args) -> int:
    out = run_bench(quick=args.quick, include_sweep=not args.no_sweep, include_diagnosis=not args.no_diagnosis)
    if args.json == "-":
        import json
        print(json.dumps(out, indent=2, default=float))
    else:
        for k, v in out.items():
            if isinstance(v, float):
                print(f"{k:42s} {v:10.3f}")
        if args.json:
            write_json(args.json, out)
            print(f"wrote {args.json}")
    return 0
