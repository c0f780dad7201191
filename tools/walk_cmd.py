"""`mckibben walk` and `mckibben compare`: headless gait runs and the COT comparison."""
from __future__ import annotations

import sys
from pathlib import Path

from mckibben_biped.robot.run import DEFAULT_SUPPLY_PSI, SCHEMES, RunConfig
from mckibben_biped.tools import walking
from mckibben_biped.tools.fileio import write_json


def _common(p):
    p.add_argument("--gait", default="walk", help="walk | walk-slow | walk-fast | opensim | FILE.csv/.mot/.sto")
    p.add_argument("--fibers", type=int, default=4, help="fibers per bundle (default 4)")
    p.add_argument("--supply-psi", type=float, default=DEFAULT_SUPPLY_PSI, help="supply pressure (default 300 psi)")
    p.add_argument("--duration", type=float, default=None, help="seconds (default: long enough for 10 m)")
    p.add_argument("--speed-scale", type=float, default=None, help="playback speed factor (default: the gait's)")
    p.add_argument("--hysteresis-band", type=float, default=0.10, help="recruitment hysteresis (default 0.10)")
    p.add_argument("--model", default=None, help="an MJCF replacing the built-in robot")
    p.add_argument("--grf", default=None, metavar="FILE.mot",
                   help="ground reactions of an OpenSim gait (default: exactly NAME_grf.mot beside NAME_IK.mot)")
    p.add_argument("--reference-callbacks", action="store_true",
                   help="use the plain-Python callbacks instead of the compiled ones (slow; for checking)")


def _cfg(args, actuation) -> RunConfig:
    return RunConfig(gait=args.gait, actuation=actuation, fibers=args.fibers, supply_psi=args.supply_psi,
                     duration_s=args.duration, speed_scale=args.speed_scale, hysteresis_band=args.hysteresis_band,
                     model=args.model, grf=args.grf, compiled=not args.reference_callbacks)


def register(sub):
    w = sub.add_parser("walk", help="one headless gait run; writes a run folder")
    _common(w)
    w.add_argument("--actuation", default="bundle", choices=SCHEMES)
    w.add_argument("--out", default=None, help="run folder: run.json, timeseries.parquet, summary.json")
    w.add_argument("--rerun", default=None, metavar="FILE.rrd", help="write a rerun recording")
    w.set_defaults(func=run_walk)
    c = sub.add_parser("compare", help="cylinder vs single muscle vs bundle on one gait: COT table")
    _common(c)
    c.add_argument("--json", default=None, help="write the comparison as JSON")
    c.add_argument("--plots", default=None, metavar="PREFIX", help="PREFIX_energy.png, PREFIX_joint_power.png")
    c.add_argument("--out", default=None, help="folder: one run folder per scheme")
    c.add_argument("--rerun", default=None, metavar="DIR", help="one rerun recording per scheme")
    c.set_defaults(func=run_compare)


def _record(res, path):
    from mckibben_biped.tools import recording
    recording.write_rrd(res, path)
    print(f"wrote {path}")


def run_walk(args) -> int:
    from mckibben_biped.tools.outputs import claim_outputs
    with claim_outputs(args.force, folders={"--out": args.out}, files={"--rerun": args.rerun}):
        return _walk(args)


def _walk(args) -> int:
    from mckibben_biped.robot import results
    from mckibben_biped.tools import run_io
    cfg = _cfg(args, args.actuation)
    if args.rerun:
        from mckibben_biped.tools import recording
        res = recording.walk_recorded(cfg, args.rerun, progress=True)
    else:
        res = walking.walk(cfg, progress=True)
    s = results.summary(res)
    print(f"{args.actuation}: {s['distance_m']:.2f} m in {s['duration_s']:.1f} s, fell={s['fell']}, "
          f"supply {s['supply_J']:.0f} J, COT {s['cot']:.3f}, closure {s['ledger_closure_rel']:.1e}, "
          f"real-time x{s['realtime_factor']:.0f}")
    if args.out:
        print(f"wrote {run_io.write_run(res, args.out)}")
    if args.rerun:
        print(f"wrote {args.rerun}")
    return 0


def run_compare(args) -> int:
    from mckibben_biped.tools.outputs import claim_outputs
    plots = [f"{args.plots}_energy.png", f"{args.plots}_joint_power.png"] if args.plots else None
    with claim_outputs(args.force, folders={"--out": args.out, "--rerun": args.rerun},
                       files={"--json": args.json, "--plots": plots}):
        return _compare(args)


def _compare(args) -> int:
    runs, out = walking.compare(_cfg(args, "bundle"), progress=True)
    for line in walking.table_lines(out):
        print(line)
    if args.json:
        write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.plots:
        for p in walking.plots(runs, out, args.plots):
            print(f"wrote {p}")
    if args.out:
        from mckibben_biped.tools import run_io
        for s, r in runs.items():
            run_io.write_run(r, Path(args.out) / s)
        print(f"wrote {args.out}/{{{','.join(runs)}}}")
    if args.rerun:
        for s, r in runs.items():
            _record(r, Path(args.rerun) / f"{s}.rrd")
    if any(r["fell"] for r in out["schemes"].values()):
        print("warning: a scheme fell", file=sys.stderr)
    return 0
