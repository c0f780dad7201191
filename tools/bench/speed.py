"""`mckibben bench`: speed as ratios measured in one run, never as absolute claims.

Every figure is the median of repeated samples, with its interquartile range (`*_iqr`, in
the figure's units; `*_iqr_rel`, over the median):
- step rates: the same MJCF on MuJoCo's native actuators, stepped with no Python per step
  (tools/bench/native_reference.py), against each scheme's full compiled step (playback,
  balance, recruitment, valves, ledger and the per-step log, written into a walk-long log as
  a run writes it, in a run's chunks), the scheme stepping whole 10 s walk segments from the
  start pose (resets are not timed). Two native references, the same native-actuator model
  stepped from different states:
  `step_rate_ratio_<scheme>_vs_native` (the headline, since bench 8) against the
  walk-matched reference: segments of WALK_SEGMENT_STEPS steps, each from a state of that
  scheme's own 10 s walk (record_walk), the servos applying the walk's joint torques there,
  so that the native model steps the walk's contacts; and
  `step_rate_ratio_<scheme>_vs_native_standing` (the headline of bench 7 and before) against
  the robot standing in double support in the first gait pose, with about twice the walk's
  contacts, which makes the native step dearer and the ratio higher than like for like.
  `step_counts` stores, for each, the means per step of contacts (MjData.ncon), constraint
  rows (nefc) and solver iterations, beside those of each scheme's walk: the check that the
  walk-matched reference steps what the walk steps.
  One sample is the ratios of sums t_reference / t_scheme over `SUB_BLOCKS` sub-blocks per
  side, each sub-block a whole number of 10 s segments' steps per side, in the order
  walk-matched reference, scheme, standing reference, and the references swapped on the next
  sub-block (interleaved_ratios), the sums at least `block_s` of stepping per side. Every side steps the same number of
  steps, and load or clock drift that comes and goes within a sample hits all sides alike,
  so it cancels in the ratios instead of in one of their terms. `step_us_native_<scheme>`
  is the walk-matched reference's per-step seconds against that scheme, `step_us_native`
  the median over all four schemes' and `step_us_native_standing` the standing one's;
- the walk figures, from default 10 s bundle walks, each a `tools.walking.walk()` call as
  `mckibben walk` makes it (without the files it then writes):
  `realtime_factor_walk_call` is simulated over wall seconds of the whole `walk()` call
  (what a user who walks repeatedly in one process waits for: the gait loaded, the run's
  setup, its run loop, the result), and
  `realtime_factor_walk` over the seconds of its run loop alone (the stepping into a
  fresh log, the fall checks; the call's own `RunResult.wall_s`); `_cpu`: the same over
  the thread's CPU seconds. A sample is the sums over as many walks as take at least
  `block_s`, and the walks are dealt to the samples in turn (walk i to sample i mod the
  samples), so that a disturbance lasting a few walks (another job on the machine for half
  a second) falls a little on several samples rather than wholly on one. The walks are a
  process's repeated walks, as a library user's or a sweep's: the bench warms up first, so a
  process's first walk of a model and gait, which also computes the feedforward table
  (robot/feedforward.py, 10-15 ms), is not among them.
  `rerun_overhead_ratio`: each walk paired with the same walk recorded (A B, then B A on
  the next pass), one sample the ratio of its recorded walks' sum to its plain walks' sum.
  `native_realtime_factor` is the walk-matched native reference's, from the step-rate
  samples: the walk's run loop cannot beat it by more than its step-rate ratio.
MuJoCo's profiling timer (MjData.timer) is off wherever the schemes step, as in every run
(robot/binding.py), and the native references step with it off too, so that the step-rate
ratios compare like with like.
The load average before and after is stored: a loaded machine slows every figure, and the
ratios less than the absolute rates. Every figure's samples are stored under `samples` (and each
walk's seconds under `samples["walks"]`), so that a wide spread can be traced to the samples
and walks that made it. The JSON is versioned so that figures can be compared.
"""
from __future__ import annotations

import math
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from mckibben_biped.robot.run import SCHEMES, RunConfig
from mckibben_biped.tools import walking
from mckibben_biped.tools.io.files import write_json
from mckibben_biped.tools.bench import native_reference as NR
from mckibben_biped.tools.bench.scheme_steppers import HIP_HEIGHT_M, SEGMENT_S, _scheme_stepper, record_walk
from mckibben_biped.tools.bench.figures import _put, _put_median, spread, walk_figures, walk_schedule  # noqa: F401

# 8: the headline step ratio against the walk-matched native reference (the native model
#    stepped from the scheme's own walk, tools/bench/native_reference.py), the standing one
#    kept as `_vs_native_standing`; contacts, constraint rows and solver iterations per step
#    of every stepped model (`step_counts`); three sides per sub-block
# 7: the whole walk() call's realtime factor (`realtime_factor_walk_call`, `_cpu`) beside the
#    run loop's; walks dealt to the samples in turn, WALK_SAMPLES samples; the native reference
#    stepped with MuJoCo's profiling timer off, as the schemes' steps (robot/binding.py) are
# 6: every figure's samples stored (`samples`, and each walk's seconds under samples["walks"])
# 5: the scheme's step logs into a walk-long log, as a run's step writes its rows in place (4: into
#    the reused chunk buffer the run copied out of); a walk and its recorded twin in A B B A order
# 4: a sample is the ratio of sums over SUB_BLOCKS alternating native / scheme sub-blocks (whole
#    walk segments) totalling >= block_s per side; walk figures summed over walks of >= block_s;
# 3: one native and one scheme block of >= 1 s back to back per sample; 2: 10,000-step pairs
BENCH_VERSION = 8
SUB_BLOCKS = 10         # alternations per sample and side
# Samples of the walk figures: more than the step ratios' 7, since a walk figure is no ratio
# against a reference in the same sample, so a disturbance does not cancel in it; with 11 the
# quartiles stand clear of two disturbed samples.
WALK_SAMPLES = 11
# Step blocks are timed on this thread's CPU clock: on a shared machine the wall clock also
# counts the time other processes hold the core, which is no cost of the step (the walk's
# realtime factor is a wall figure and is timed on the wall clock).
_clock = time.thread_time


def steps_for(stepper, block_s: float, seg: int) -> int:
    """Steps, whole segments of `seg` steps, that take at least block_s with this stepper
    (from a short calibration run)."""
    n = 2000
    t = stepper(n)
    need = max(n, int(math.ceil(n * block_s / max(t, 1e-9))))
    return seg * int(math.ceil(need / seg))


def interleaved_ratios(refs: dict, scheme_step, steps: int, reps: int, seg: int,
                       sub: int = SUB_BLOCKS) -> tuple[dict, dict, list]:
    """The samples of t_ref / t_scheme for each reference stepper in `refs` (name -> stepper)
    over `reps` samples of `steps` steps per side (whole segments of `seg` steps), each side's
    steps split into up to `sub` sub-blocks of whole segments. Within a sub-block the scheme
    steps after the first reference and before the others, and the references swap sides on
    every other sub-block (A S B, B S A, ...), so that a drift within a sample falls on every
    side alike; with one reference that is (reference, scheme) in every sub-block. Returns the
    ratio samples and the per-step seconds per sample of each reference, and the scheme's."""
    names = list(refs)
    nseg = max(1, steps // seg)
    per = [seg * (nseg // sub + (1 if i < nseg % sub else 0)) for i in range(min(sub, nseg))]
    steps = sum(per)
    tr = {name: [] for name in names}
    ts = []
    for _ in range(reps):
        a = dict.fromkeys(names, 0.0)
        b = 0.0
        for i, k in enumerate(per):
            order = names if i % 2 == 0 else names[::-1]
            a[order[0]] += refs[order[0]](k)
            b += scheme_step(k)
            for name in order[1:]:
                a[name] += refs[name](k)
        for name in names:
            tr[name].append(a[name])
        ts.append(b)
    r = {name: [float(x) for x in np.array(tr[name]) / np.array(ts)] for name in names}
    return r, {name: [t / steps for t in tr[name]] for name in names}, [t / steps for t in ts]


def run_bench(quick: bool = False, include_sweep: bool = True, include_diagnosis: bool = True) -> dict:
    block_s = 0.25 if quick else 1.0
    reps = 5 if quick else 7
    walk_reps = 5 if quick else WALK_SAMPLES
    walk_s = 2.0 if quick else 10.0
    out = {"bench_version": BENCH_VERSION, "machine": {"python": platform.python_version(),
           "mujoco": mujoco.__version__, "processor": platform.processor() or platform.machine(),
           "cpus": os.cpu_count(), "load_average_1min_before": os.getloadavg()[0]},
           "quick": quick, "block_s": block_s, "repetitions": reps, "walk_samples": walk_reps,
           "walk_duration_s": walk_s}
    if quick:
        out["quick_note"] = f"quick: blocks of {block_s} s and {walk_s} s walks, shorter than the full bench's 1 s / 10 s"
    fast = walking.runner(None, compiled=True)
    dt = fast.robot.model.opt.timestep
    seg = int(round(SEGMENT_S / dt))
    standing = NR.standing_reference(fast.robot, seg, HIP_HEIGHT_M)
    standing(2000)   # warm
    steps = steps_for(standing, block_s, seg)
    out["steps_per_block"] = steps
    out["sub_blocks"] = SUB_BLOCKS
    out["walk_reference_segment_steps"] = NR.WALK_SEGMENT_STEPS
    counts = {"native_standing": standing.step_counts()}
    native_us, standing_us = [], []
    for s in SCHEMES:
        sch = _scheme_stepper(fast, s)
        sch(2000)   # warm
        walk = record_walk(fast, s)
        ref = NR.walk_reference(standing.m, walk)
        counts[s] = {"walk": walk["step_counts"], "native": ref.step_counts()}
        ref(2000)   # warm
        # both sides of a sample step the same count, each >= block_s
        n = max(steps, steps_for(sch, block_s, seg), steps_for(ref, block_s, seg))
        r, tn, ts = interleaved_ratios({"walk": ref, "standing": standing}, sch, n, reps, seg)
        _put(out, f"step_rate_ratio_{s}_vs_native", r["walk"])
        _put(out, f"step_rate_ratio_{s}_vs_native_standing", r["standing"])
        _put_median(out, f"step_us_{s}", [t * 1e6 for t in ts])
        _put_median(out, f"step_us_native_{s}", [t * 1e6 for t in tn["walk"]])
        native_us += tn["walk"]
        standing_us += tn["standing"]
    out["step_counts"] = counts
    _put_median(out, "step_us_native", [t * 1e6 for t in native_us])
    _put_median(out, "step_us_native_standing", [t * 1e6 for t in standing_us])
    out["native_steps_per_s"] = 1.0 / float(np.median(native_us))
    _put(out, "native_realtime_factor", [dt / t for t in native_us])
    # the Python reference path, a short block against the compiled one: control_step's body runs
    # interpreted but calls the compiled stages, so it is only a few times slower (2.1-2.4x, bench 8)
    slow = walking.runner(None, compiled=False)
    py, cc = _scheme_stepper(slow, "bundle"), _scheme_stepper(fast, "bundle")
    n_py = 200 if quick else 500
    _put_median(out, "step_rate_ratio_compiled_vs_python", [py(n_py) / cc(n_py) for _ in range(3)])
    walk = walk_speed(walk_s, walk_reps, block_s)
    out.setdefault("samples", {}).update(walk.pop("samples"))
    out.update(walk)
    if include_diagnosis:
        _put_median(out, "diagnosis_9trial_s", _diagnosis_times())
    if include_sweep:
        try:
            from mckibben_biped.tools.sweep import engine as sweep_engine
            out["sweep"] = sweep_engine.scaling_benchmark()
        except (ImportError, AttributeError) as e:
            out["sweep"] = {"note": f"not measured: {e}"}
    out["machine"]["load_average_1min_after"] = os.getloadavg()[0]
    return out


def walk_speed(duration_s: float, reps: int = WALK_SAMPLES, block_s: float = 1.0) -> dict:
    """The walk figures (module docstring) from `reps` samples, each summed over as many
    default bundle walks as take >= block_s, the walks dealt to the samples in turn and each
    paired with the same walk recorded (what `mckibben walk --rerun` runs), in the order of
    `walk_schedule`."""
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=duration_s)
    out = {}
    try:
        from mckibben_biped.tools.recording import rrd as recording
    except ImportError as e:
        recording = None
        out["rerun_overhead_note"] = f"not measured: {e}"
    # each timed walk in the order run, with the sample it went to: the plain walks' run loop
    # (wall and thread CPU) and whole call (wall: `plain_s`, thread CPU: `call_cpu_s`), with the
    # thread's kernel seconds and minor page faults over the call (a walk that stalls in the
    # kernel shows there); the recorded walks' whole call and their sample
    walks = {"sample": [], "loop_wall_s": [], "loop_cpu_s": [], "plain_s": [], "call_cpu_s": [], "kernel_s": [],
             "minor_faults": [], "recorded_sample": [], "recorded_s": []}
    with tempfile.TemporaryDirectory() as tmp:
        walking.walk(cfg)   # warm
        t0 = time.perf_counter()
        walking.walk(cfg)
        per = max(1, int(math.ceil(block_s / max(time.perf_counter() - t0, 1e-9))))
        if recording:
            recording.walk_recorded(cfg, Path(tmp) / "warm.rrd", release_streams=True)   # warm: rerun's import and first recording
        k = 0

        def plain(s):
            r0 = _thread_usage()
            c0 = _clock()
            t0 = time.perf_counter()
            res = walking.walk(cfg)
            seconds = time.perf_counter() - t0
            cpu = _clock() - c0
            r1 = _thread_usage()
            walks["sample"].append(s)
            walks["kernel_s"].append(r1.ru_stime - r0.ru_stime)
            walks["minor_faults"].append(r1.ru_minflt - r0.ru_minflt)
            walks["loop_wall_s"].append(float(res.wall_s))
            walks["loop_cpu_s"].append(float(res.meta["cpu_s"]))
            walks["plain_s"].append(seconds)
            walks["call_cpu_s"].append(cpu)

        def recorded(s):
            # a new file each time, as `walk --rerun FILE` writes one (it refuses to replace a
            # file without --force): renaming over an existing file makes ext4 allocate and
            # start writing the new one's blocks at once, 1-8 ms that are not the recording's
            nonlocal k
            rrd = Path(tmp) / f"bench{k}.rrd"
            k += 1
            t0 = time.perf_counter()
            recording.walk_recorded(cfg, rrd, release_streams=True)
            seconds = time.perf_counter() - t0
            rrd.unlink()
            walks["recorded_sample"].append(s)
            walks["recorded_s"].append(seconds)
        for s, kind in walk_schedule(reps, per, recorded=recording is not None):
            (plain if kind == "plain" else recorded)(s)
    out["walks_per_sample"] = per
    out.update(walk_figures(walks, reps, duration_s))
    out["samples"]["walks"] = walks
    return out


def _thread_usage():
    """This thread's resource usage (Linux), else the process's."""
    return resource.getrusage(getattr(resource, "RUSAGE_THREAD", resource.RUSAGE_SELF))


def _diagnosis_times() -> list:
    """Wall times of `diagnose` on a 9-trial dynamometer set with braid friction (3 of them)."""
    from mckibben_biped.tools.diagnosis import diagnose, make_trial_set

    with tempfile.TemporaryDirectory() as d:
        make_trial_set(Path(d) / "set", effect="braid_friction", magnitude="small", form="real", seed=1)

        def once():
            t0 = time.perf_counter()
            diagnose(Path(d) / "set")
            return time.perf_counter() - t0
        once()  # warm: numba compiles the effect loops once per process
        return [once() for _ in range(3)]


def _count_rows(counts: dict):
    """(label, means) for each stepped model in out["step_counts"], for printing."""
    for name, c in counts.items():
        if "ncon" in c:
            yield name, c
        else:
            for side, cc in c.items():
                yield f"{name} {side}", cc


def register(sub):
    p = sub.add_parser("bench", help="speed ratios: callbacks vs native MuJoCo, walk real-time factor, rerun, sweep")
    p.add_argument("--json", nargs="?", const="-", default=None, help="write JSON to FILE (or stdout with no FILE)")
    p.add_argument("--quick", action="store_true", help="blocks of 0.25 s and 2 s walks instead of 1 s and 10 s "
                   "(a smoke test: noisier; the JSON says so)")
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
        print("per step (contacts / constraint rows / solver iterations):")
        for name, c in _count_rows(out["step_counts"]):
            print(f"  {name:40s} {c['ncon']:6.2f} {c['nefc']:7.2f} {c['solver_niter']:6.3f}")
        if args.json:
            write_json(args.json, out)
            print(f"wrote {args.json}")
    return 0
