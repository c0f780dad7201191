"""`mckibben compare`: the two cylinder circuits, the single muscle and the bundle on one gait;
the cost-of-transport table, JSON, plots, run folders and recordings."""
from __future__ import annotations

import sys
from pathlib import Path

from mckibben_biped.tools import walking
from mckibben_biped.tools.cli.run_options import add_run_options, config_from_args
from mckibben_biped.tools.io.files import write_json


def register(sub):
    c = sub.add_parser("compare", help="two cylinder circuits vs single muscle vs bundle on one gait: COT table")
    add_run_options(c)
    c.add_argument("--json", default=None, help="write the comparison as JSON")
    c.add_argument("--plots", default=None, metavar="PREFIX", help="PREFIX_energy.png, PREFIX_joint_power.png")
    c.add_argument("--out", default=None, help="folder: one run folder per scheme")
    c.add_argument("--rerun", default=None, metavar="DIR", help="one rerun recording per scheme")
    c.set_defaults(func=run_compare)


def _record(res, path):
    from mckibben_biped.tools.recording import rrd as recording
    recording.write_rrd(res, path, release_streams=True)
    print(f"wrote {path}")


def run_compare(args) -> int:
    from mckibben_biped.tools.io.outputs import claim_outputs
    plots = [f"{args.plots}_energy.png", f"{args.plots}_joint_power.png"] if args.plots else None
    with claim_outputs(args.force, folders={"--out": args.out, "--rerun": args.rerun},
                       files={"--json": args.json, "--plots": plots}):
        return _compare(args)


def _compare(args) -> int:
    runs, out = walking.compare(config_from_args(args, "bundle"), progress=True)
    for line in walking.table_lines(out):
        print(line)
    if args.json:
        write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.plots:
        for p in walking.plots(runs, out, args.plots):
            print(f"wrote {p}")
    if args.out:
        from mckibben_biped.tools.io import run_dir as run_io
        for s, r in runs.items():
            run_io.write_run(r, Path(args.out) / s)
        print(f"wrote {args.out}/{{{','.join(runs)}}}")
    if args.rerun:
        for s, r in runs.items():
            _record(r, Path(args.rerun) / f"{s}.rrd")
    if out["invalid_runs"]:
        print("warning: invalid runs (no saving against them): " + "; ".join(
            f"{k}: {', '.join(v)}" for k, v in out["invalid_runs"].items()), file=sys.stderr)
    return 0
