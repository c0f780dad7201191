"""`mckibben dyno spring|profile`: the simulated dynamometer from the command line."""
from __future__ import annotations

from pathlib import Path

from mckibben_biped.actuators import presets
from mckibben_biped.actuators.params import check
from mckibben_biped.actuators.units import Pa_to_psi, psi_to_Pa
from mckibben_biped.actuators.valve import SupplyParams
from mckibben_biped.tools.report import dyno as dyno_report
from mckibben_biped.tools.io.files import write_json


def register(sub):
    p = sub.add_parser("dyno", help="simulated linear dynamometer: the paper's spring example or a CSV profile")
    ds = p.add_subparsers(dest="dyno_case", metavar="CASE", required=True)
    sp = ds.add_parser("spring", help="single equivalent muscle vs 4-fiber bundle pulling a spring A->C")
    pp = ds.add_parser("profile", help="replay a force-stroke profile (CSV: stroke_m, force_N[, time_s])")
    pp.add_argument("file", nargs="?", help="CSV with columns stroke_m, force_N and optionally time_s")
    pp.add_argument("--fibers", type=int, default=None,
                    help="fibers in the bundle (default 4; with --from-run, the run's own)")
    pp.add_argument("--from-run", metavar="RUN", default=None,
                    help="take joint J's actuator force and stroke from a run folder instead of a CSV")
    pp.add_argument("--joint", default=None, help="with --from-run: hip_r knee_r ankle_r hip_l knee_l ankle_l, or all (a table)")
    pp.add_argument("--side", choices=("flexor", "extensor"), default=None,
                    help="with --from-run: one muscle of the pair (default both)")
    pp.add_argument("--supply-psi", type=float, default=Pa_to_psi(presets.SUPPLY.supply_Pa),
                    help=f"CSV profiles: supply pressure (default {Pa_to_psi(presets.SUPPLY.supply_Pa):.0f} psi)")
    pp.add_argument("--tank-psi", type=float, default=Pa_to_psi(SupplyParams.tank_Pa),
                    help=f"CSV profiles: return-line pressure (default {Pa_to_psi(SupplyParams.tank_Pa):.0f} psi, "
                         "as the robot)")
    for q in (sp, pp):
        q.add_argument("--json", metavar="FILE", help="write the results as JSON")
        q.add_argument("--plots", metavar="PREFIX", help="write PREFIX_fig7.png and PREFIX_fig8.png")
    p.set_defaults(func=run)


def _run_from_run(args) -> int:
    from mckibben_biped.actuators.errors import InputError
    from mckibben_biped.tools.rig import dyno_from_run
    from mckibben_biped.tools.report import dyno_from_run as dyno_from_run_report
    if args.file is not None:
        raise InputError("profile", args.file, "either a CSV file or --from-run RUN, not both")
    if args.joint is None:
        raise InputError("--joint", None, "one of hip_r knee_r ankle_r hip_l knee_l ankle_l (with --from-run)")
    if args.joint == "all":
        table = dyno_from_run.all_joints(args.from_run, args.fibers)
        outs, lines = list(table["joints"].values()), dyno_from_run_report.table_lines(table)
    else:
        sides = (args.side,) if args.side else dyno_from_run.SIDES
        table = dyno_from_run.profile_from_run(args.from_run, args.joint, sides, args.fibers)
        outs, lines = [table], dyno_from_run_report.summary_lines(table)
    for line in lines:
        print(line)
    if args.json:
        write_json(args.json, dyno_from_run_report.without_series(table))
        print(f"wrote {args.json}")
    if args.plots:
        for out in outs:
            prefix = Path(args.plots) if len(outs) == 1 else Path(f"{args.plots}_{out['joint']}")
            for path in dyno_from_run_report.plot(out, prefix):
                print(f"wrote {path}")
    return 0


def run(args) -> int:
    from mckibben_biped.tools.io.outputs import claim_outputs
    if args.dyno_case == "profile" and args.from_run is not None:
        with claim_outputs(args.force, files={"--json": args.json}):
            return _run_from_run(args)
    if args.dyno_case == "profile" and args.file is None:
        from mckibben_biped.actuators.errors import InputError
        raise InputError("profile", None, "a CSV file (stroke_m, force_N[, time_s]) or --from-run RUN --joint J")
    plots = [f"{args.plots}_fig7.png", f"{args.plots}_fig8.png"] if args.plots else None
    with claim_outputs(args.force, files={"--json": args.json, "--plots": plots}):
        return _run(args)


def _run(args) -> int:
    if args.dyno_case == "spring":
        out = dyno_report.spring()
    else:
        t, x, F = dyno_report.read_profile_csv(args.file)
        supply = check(SupplyParams(supply_Pa=psi_to_Pa(args.supply_psi), tank_Pa=psi_to_Pa(args.tank_psi)),
                       args.file)
        out = dyno_report.run_pair(t, x, F, n_fibers=args.fibers or presets.N_FIBERS, source=args.file, supply=supply)
    for line in dyno_report.summary_lines(out):
        print(line)
    if args.json:
        write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.plots:
        for path in dyno_report.plot(out, Path(args.plots)):
            print(f"wrote {path}")
    return 0
