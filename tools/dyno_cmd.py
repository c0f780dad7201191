"""`mckibben dyno spring|profile`: the simulated dynamometer from the command line."""
from __future__ import annotations

from pathlib import Path

from mckibben_biped.tools import dyno_report
from mckibben_biped.tools.fileio import write_json


def register(sub):
    p = sub.add_parser("dyno", help="simulated linear dynamometer: the paper's spring example or a CSV profile")
    ds = p.add_subparsers(dest="dyno_case", metavar="CASE", required=True)
    sp = ds.add_parser("spring", help="single equivalent muscle vs 4-fiber bundle pulling a spring A->C")
    pp = ds.add_parser("profile", help="replay a force-stroke profile (CSV: stroke_m, force_N[, time_s])")
    pp.add_argument("file", help="CSV with columns stroke_m, force_N and optionally time_s")
    pp.add_argument("--fibers", type=int, default=4, help="fibers in the bundle (default 4)")
    for q in (sp, pp):
        q.add_argument("--json", metavar="FILE", help="write the results as JSON")
        q.add_argument("--plots", metavar="PREFIX", help="write PREFIX_fig7.png and PREFIX_fig8.png")
    p.set_defaults(func=run)


def run(args) -> int:
    from mckibben_biped.tools.outputs import claim_outputs
    plots = [f"{args.plots}_fig7.png", f"{args.plots}_fig8.png"] if args.plots else None
    with claim_outputs(args.force, files={"--json": args.json, "--plots": plots}):
        return _run(args)


def _run(args) -> int:
    if args.dyno_case == "spring":
        out = dyno_report.spring()
    else:
        t, x, F = dyno_report.read_profile_csv(args.file)
        out = dyno_report.run_pair(t, x, F, n_fibers=args.fibers, source=args.file)
    for line in dyno_report.summary_lines(out):
        print(line)
    if args.json:
        write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.plots:
        for path in dyno_report.plot(out, Path(args.plots)):
            print(f"wrote {path}")
    return 0
