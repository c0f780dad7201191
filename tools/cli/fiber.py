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

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from mckibben_biped.actuators import fiber_fit
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.fiber import FiberParams
from mckibben_biped.actuators.params import check
from mckibben_biped.actuators.units import Pa_to_psi
from mckibben_biped.tools.io.files import write_json

SPEC_FIELDS = ("l0_m", "r0_m", "alpha0_deg", "fit_min_Pa", "rating_Pa", "friction_slip_m_s")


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


def _refuse_existing(paths, force: bool):
    for path in paths:
        if path is not None and Path(path).exists() and not force:
            raise InputError("output", str(path), "a path that does not exist yet (or pass --force)", str(path))


def _number(raw, key, src):
    v = raw[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(key, v, "a finite number", src)
    return float(v)


def read_spec(folder: Path, degree: int) -> tuple[fiber_fit.Spec, list[Path]]:
    if not folder.is_dir():
        raise InputError("TESTS", str(folder), "a folder holding specimen.json and test CSVs", str(folder))
    sp = folder / "specimen.json"
    if not sp.is_file():
        raise InputError("specimen.json", "missing", 'a specimen.json with at least {"l0_m": ...}', str(folder))
    src = str(sp)
    try:
        raw = json.loads(sp.read_text())
    except json.JSONDecodeError as e:
        raise InputError("specimen.json", f"line {e.lineno}: {e.msg}", "valid JSON", src) from None
    if not isinstance(raw, dict):
        raise InputError("specimen.json", type(raw).__name__, "a JSON object", src)
    if "l0_m" not in raw:
        raise InputError("l0_m", "missing", "the fiber's resting active length in m", src)
    vals = {k: _number(raw, k, src) for k in SPEC_FIELDS if k in raw and raw[k] is not None}
    # the ranges are FiberParams' own (actuators/fiber.py), checked by its declarations
    check(FiberParams(**{k: v for k, v in vals.items()}), src)
    names = raw.get("tests")
    if names is None:
        files = sorted(folder.glob("*.csv"))
    elif isinstance(names, list) and all(isinstance(n, str) for n in names):
        files = [folder / n for n in names]
        for n, f in zip(names, files):
            if not f.is_file() or f.resolve().parent != folder.resolve():
                raise InputError("tests", n, "CSV files inside the TESTS folder", src)
    else:
        raise InputError("tests", names, 'a list of CSV file names, e.g. ["iso_15psi.csv"]', src)
    if not files:
        raise InputError("tests", "no CSV", ">= 1 test CSV in the folder", str(folder))
    spec = fiber_fit.Spec(l0_m=vals["l0_m"], r0_m=vals.get("r0_m"), alpha0_deg=vals.get("alpha0_deg"),
                          fit_min_Pa=vals.get("fit_min_Pa"), rating_Pa=vals.get("rating_Pa"),
                          friction_slip_m_s=vals.get("friction_slip_m_s"), degree=degree,
                          source=src)
    return spec, files


def read_tests(spec: fiber_fit.Spec, files: list[Path], notices: list) -> list:
    from mckibben_biped.tools.diagnosis.dyno.trial_set import read_csv   # the trial-set reader, one parser
    ceiling = spec.rating_Pa or FiberParams().rating_Pa
    rig = SimpleNamespace(n_fibers=64, supply_Pa=ceiling, l0_m=spec.l0_m)
    tests = []
    for f in files:
        c = read_csv(f, rig, notices)
        if np.any(c["force_N"] < -0.05 * max(float(np.max(np.abs(c["force_N"]))), 1e-300)):
            i = int(np.argmin(c["force_N"]))
            raise InputError("force_N", float(c["force_N"][i]), ">= 0 N (a muscle only pulls)", str(f), f"row {i + 2}")
        if np.any(c["active_fibers"] < 1):
            i = int(np.argmin(c["active_fibers"]))
            raise InputError("active_fibers", float(c["active_fibers"][i]), ">= 1 (a tested fiber is pressurised)",
                             str(f), f"row {i + 2}")
        tests.append(fiber_fit.Test(name=f.name, time_s=c["time_s"], contraction_m=c["contraction_m"],
                                    force_N=c["force_N"], pressure_Pa=c["pressure_Pa"],
                                    active_fibers=c["active_fibers"], flow_m3_s=c.get("flow_m3_s")))
    return tests


def fit_folder(folder, degree: int = 1) -> tuple[dict, list, list]:
    if degree not in (1, 2, 3):
        raise InputError("--degree", degree, "1, 2 or 3 (the fits are polynomials in P, at most cubic)")
    spec, files = read_spec(Path(folder), degree)
    notices = []
    tests = read_tests(spec, files, notices)
    return fiber_fit.fit(tests, spec), tests, notices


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


def fiber_from_block(block: dict) -> FiberParams:
    """FiberParams from a block this module wrote (already validated when it was written)."""
    from mckibben_biped.actuators.params import PolyFit
    return FiberParams(r0_m=block["r0_m"], l0_m=block["l0_m"], alpha0_deg=block["alpha0_deg"],
                       blocked_force_fit=PolyFit(tuple(block["blocked_force_fit"]["coef"]), "N"),
                       free_strain_fit=PolyFit(tuple(block["free_strain_fit"]["coef"]), "1"),
                       fit_min_Pa=block["fit_min_Pa"], rating_Pa=block["rating_Pa"],
                       friction_slip_m_s=block.get("friction_slip_m_s", FiberParams().friction_slip_m_s))


def load_fiber_json(path) -> FiberParams:
    """A `fiber fit` output, a rig.json or a bare fiber block, parsed by the trial-set reader."""
    import tempfile

    from mckibben_biped.tools.diagnosis.dyno.trial_set import load_rig
    p = Path(path)
    if not p.is_file():
        raise InputError("--fiber", str(p), "an existing JSON file", str(p))
    try:
        raw = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise InputError("--fiber", f"line {e.lineno}: {e.msg}", "valid JSON", str(p)) from None
    if isinstance(raw, dict) and "fiber" in raw:
        block = raw["fiber"]
    else:
        block = raw
    if not isinstance(block, dict):
        raise InputError("fiber", block, "a fiber block (r0_m, l0_m, alpha0_deg, blocked_force_fit, free_strain_fit)",
                         str(p), "a fit that identified everything it needs writes one")
    rating = block.get("rating_Pa") if isinstance(block.get("rating_Pa"), (int, float)) else None
    rig = {"fiber": block, "n_fibers": 1, "supply_pressure_Pa": float(rating) / 1.25 if rating else 1e6,
           "trials": []}
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "rig.json").write_text(json.dumps(rig))
        try:
            _, fiber, _ = load_rig(Path(d))
        except InputError as e:
            raise InputError(e.field, e.value, e.accepted, str(p)) from None
    return fiber


def run(args) -> int:
    from mckibben_biped.tools.report import fiber_figures as fiber_plots
    if args.fiber_case == "fit":
        _refuse_existing([args.json] + ([Path(args.plots) / n for n in fiber_plots.FIG_NAMES] if args.plots else []),
                         args.force)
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
    if args.fiber_case == "plots":
        fiber = load_fiber_json(args.fiber) if args.fiber else FiberParams()
        out_dir = Path(args.out)
        _refuse_existing([out_dir / n for n in fiber_plots.FIG_NAMES], args.force)
        for path in fiber_plots.paper_figures(fiber, out_dir):
            print(f"wrote {path}")
        return 0
    from mckibben_biped.tools.rig import fiber_synth
    out_dir = Path(args.outdir)
    _refuse_existing([out_dir / "specimen.json"], args.force)
    if args.kind == "isobaric":
        fiber_synth.paper_isobaric_set(out_dir, FiberParams(), seed=args.seed)
    else:
        fiber_synth.isometric_set(out_dir, FiberParams(), seed=args.seed)
    print(f"wrote {out_dir} (truth: the preset fiber, actuators/presets.py)")
    return 0
