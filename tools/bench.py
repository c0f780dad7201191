"""`mckibben bench`: speed as ratios measured in one run, never as absolute claims.

Step rates are compared with the same MJCF on MuJoCo's native actuators stepped with
no Python per step. Each figure is the best of a few repeats (the least disturbed).
The JSON is versioned so that figures can be compared over time.
"""
from __future__ import annotations

import platform
import time

import mujoco

import mckibben_biped.gaits as gaits
from mckibben_biped.robot import native
from mckibben_biped.robot.run import RunConfig, Runner, fill_buffers, initial_state
from mckibben_biped.tools import walking
from mckibben_biped.tools.fileio import write_json

BENCH_VERSION = 1


def _best(fn, repeats=3):
    return min(fn() for _ in range(repeats))


def step_rate_native(path: str, steps: int) -> float:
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
    return steps / _best(once)


def step_rate_scheme(runner: Runner, actuation: str, steps: int) -> float:
    """Steps/s of the full model (playback, recruitment, valve, ledger, log) under callbacks."""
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
    return steps / _best(once)


def run_bench(quick: bool = False, include_sweep: bool = True, include_diagnosis: bool = True) -> dict:
    steps = 2000 if quick else 10000
    path = str(walking.runner(None).robot.path)
    out = {"bench_version": BENCH_VERSION, "machine": {"python": platform.python_version(),
           "mujoco": mujoco.__version__, "processor": platform.processor() or platform.machine()},
           "steps": steps}
    native_rate = step_rate_native(path, steps)
    fast = walking.runner(None, compiled=True)
    rates = {s: step_rate_scheme(fast, s, steps) for s in ("bundle", "single", "cylinder")}
    slow = walking.runner(None, compiled=False)
    py_rate = step_rate_scheme(slow, "bundle", max(200, steps // 20))
    out["native_steps_per_s"] = native_rate
    out.update({f"step_rate_ratio_{s}_vs_native": r / native_rate for s, r in rates.items()})
    out["step_rate_ratio_compiled_vs_python"] = rates["bundle"] / py_rate
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=10.0))
    walls = [res.wall_s] + [walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=10.0)).wall_s
                            for _ in range(2)]
    out["realtime_factor_walk"] = 10.0 / min(walls)
    try:
        from mckibben_biped.tools import recording
        out["rerun_overhead_ratio"] = recording.overhead_ratio(10.0, repeats=5)
    except (ImportError, AttributeError) as e:
        out["rerun_overhead_ratio"] = None
        out["rerun_overhead_note"] = f"not measured: {e}"
    if include_diagnosis:
        out.update(_diagnosis_time())
    if include_sweep:
        try:
            from mckibben_biped.tools import sweep_engine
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
    from mckibben_biped.tools.outputs import claim_outputs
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
