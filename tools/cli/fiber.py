"""`mckibben fiber fit|plots|synth`: characterize a fiber from tester data; the paper's Figs. 4, 5.

    mckibben fiber fit TESTS [--json fiber.json] [--plots DIR] [--degree 1] [--force]
    mckibben fiber plots [--fiber FILE] [--out DIR] [--force]
    mckibben fiber synth OUTDIR [--kind isobaric|isometric] [--seed 0]

TESTS is a folder: specimen.json ({"l0_m": ..., optional "r0_m", "alpha0_deg", "fit_min_Pa",
"rating_Pa", "tests": ["a.csv", ...]}) and test CSVs in the trial-set format (time_s,
contraction_m, force_N, pressure_Pa, active_fibers; optional flow_m3_s). Without a "tests"
list every *.csv in the folder is a test. The JSON written holds {"fiber": <the fiber block
of rig.json, or null when a needed parameter is not identifiable>, "fit": <the report>}.
"""
from __future__ import annotations

from pathlib import Path

from mckibben_biped.actuators.fiber import FiberParams
from mckibben_biped.actuators.units import Pa_to_psi
from mckibben_biped.tools.io.files import write_json
from mckibben_biped.tools.rig.fiber_tests import fit_folder, load_fiber_json

def register(sub):
    p = sub.add_parser("fiber", help="fit a fiber from isobaric/isometric tests; the paper's Figs. 4 and 5")
    fs = p.add_subparsers(dest="fiber_case", metavar="CASE", required=True)
    f = fs.add_parser("fit", help="fit blocked force, free strain, alpha0, r0 (with intervals) from a TESTS folder")
    f.add_argument("tests", metavar="TESTS", help="folder with specimen.json and test CSVs")
    f.add_argument("--json", metavar="FILE", help="write {fiber: block, fit: report}")
    f.add_argument("--plots", metavar="DIR", help="write the fit's Figs. 4 and 5 with the data into DIR")
    f.add_argument("--degree", type=int, default=1, help="polynomial degree of both fits in P (1-3, default 1)")
    f.add_argument("--force", action="store_true", help="replace existing outputs")
    g = fs.add_parser("plots", help="Figs. 4 and 5 from a fiber JSON (default: the preset fiber)")
    g.add_argument("--fiber", metavar="FILE", default=None,
                   help="fiber JSON: the output of `fiber fit`, a rig.json, or a bare fiber block")
    g.add_argument("--out", metavar="DIR", default="fiber_plots", help="output folder (default fiber_plots)")
    g.add_argument("--force", action="store_true", help="replace existing outputs")
    s = fs.add_parser("synth", help="write a synthetic TESTS folder from the preset fiber (known truth)")
    s.add_argument("outdir", metavar="OUTDIR")
    s.add_argument("--kind", choices=("isobaric", "isometric"), default="isobaric")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--force", action="store_true", help="replace existing outputs")
    p.set_defaults(func=run)


def report_lines(out: dict) -> list[str]:
    fit = out["fit"]
    lines = ["tests: " + ", ".join(f"{t['name']} ({t['kind']}, {Pa_to_psi(t['pressure_median_Pa']):.0f} psi)"
                                   for t in fit["tests"])]
    lines.append(f"{'parameter':24s} {'value':>12s} {'95 % interval':>27s}  source")
    for name, e in fit["parameters"].items():
        if e.get("sd") is None:
            v = "-" if e.get("value") is None else f"{e['value']:.5g}"
            lines.append(f"{name:24s} {v:>12s} {'':>27s}  {e.get('source', 'fitted')}: {e.get('reason', '')}")
        else:
            lo, hi = e["ci95"]
            lines.append(f"{name:24s} {e['value']:12.5g} [{lo:12.5g}, {hi:12.5g}]  {e.get('source', 'fitted')}"
                         + (f" (stated {e['stated']:g}, {'inside' if e['stated_within_ci95'] else 'OUTSIDE'} "
                            "the interval)" if "stated" in e else ""))
    res = fit["residuals"]
    lines.append(f"residuals: force RMS {res['force_rms_N']:.3g} N (NRMSE {res['force_nrmse']:.3g})"
                 + (f", flow RMS {res['flow_rms_m3_s']:.3g} m^3/s (NRMSE {res['flow_nrmse']:.3g})"
                    if "flow_rms_m3_s" in res else ", no flow data used"))
    for u in fit["unidentifiable"]:
        lines.append(f"not identifiable: {u['parameter']}: {u['reason']}; used: {u['used']}")
    if out["fiber"] is None:
        lines.append("no fiber block written: " + ", ".join(fit["incomplete"])
                     + " cannot be identified from these tests; state it in specimen.json or add tests that move "
                       "the fiber (isobaric, with flow)")
    return lines


def run(args) -> int:
    """Every output is claimed before any work (tools/io/outputs.claim_outputs): an existing file
    or a folder holding anything is refused without --force, and a failed command leaves none."""
    from mckibben_biped.tools.io.outputs import claim_outputs
    if args.fiber_case == "fit":
        with claim_outputs(args.force, folders={"--plots": args.plots}, files={"--json": args.json}):
            return _fit(args)
    if args.fiber_case == "plots":
        fiber = load_fiber_json(args.fiber) if args.fiber else FiberParams()
        with claim_outputs(args.force, folders={"--out": args.out}):
            return _plots(fiber, Path(args.out))
    with claim_outputs(args.force, folders={"OUTDIR": args.outdir}):
        return _synth(args)


def _fit(args) -> int:
    from mckibben_biped.tools.report import fiber_figures as fiber_plots
    out, tests, notices = fit_folder(args.tests, args.degree)
    for n in notices:
        print(n)
    for line in report_lines(out):
        print(line)
    if args.json:
        write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.plots:
        for path in fiber_plots.fit_plots(out, tests, Path(args.plots)):
            print(f"wrote {path}")
    return 0 if out["fiber"] is not None else 1


def _plots(fiber: FiberParams, out_dir: Path) -> int:
    from mckibben_biped.tools.report import fiber_figures as fiber_plots
    for path in fiber_plots.paper_figures(fiber, out_dir):
        print(f"wrote {path}")
    return 0


def _synth(args) -> int:
    from mckibben_biped.tools.rig import fiber_synth
    out_dir = Path(args.outdir)
    if args.kind == "isobaric":
        fiber_synth.paper_isobaric_set(out_dir, FiberParams(), seed=args.seed)
    else:
        fiber_synth.isometric_set(out_dir, FiberParams(), seed=args.seed)
    print(f"wrote {out_dir} (truth: the preset fiber, actuators/presets.py)")
    return 0
