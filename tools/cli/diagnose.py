"""`mckibben diagnose`: the sim-to-real gap of a trial set or a run folder, or a blind benchmark.

    mckibben diagnose DATASET [--json OUT] [--report DIR]
    mckibben diagnose --blind-benchmark [dyno] [--seeds N] [--small] [--workers K] [--json OUT]

Thin: parses, calls the library (diagnosis/dyno/diagnose.diagnose, diagnosis/dyno/blind_benchmark,
cli/diagnose_robot for a run folder) and formats what they return. Bad input raises actuators.errors.InputError (exit 2 upstream;
`main` here does the same when the module is run on its own).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mckibben_biped.actuators.errors import InputError


def register(subparsers):
    p = subparsers.add_parser(
        "diagnose", help="sim-to-real gap of a dynamometer trial set or of a walking-robot run folder",
        description="Where the nominal model misses a dynamometer trial set (rig.json) or a robot run folder "
                    "(run.json + time series), which candidate effect explains it and how far it closes the "
                    "gap; or run a blind benchmark.")
    p.add_argument("dataset", metavar="DATASET", nargs="?",
                   help="folder with rig.json and trial CSVs, or a run folder with run.json")
    p.add_argument("--nominal-model", metavar="FILE", default=None,
                   help="robot runs: the MJCF to replay as the nominal (default: the built-in robot)")
    p.add_argument("--json", metavar="OUT", help="write the full result as JSON")
    p.add_argument("--report", metavar="DIR", help="write report.md and PNG figures into DIR")
    p.add_argument("--blind-benchmark", nargs="?", const="dyno", metavar="KIND",
                   help="run the blind benchmark instead (KIND: dyno or robot)")
    p.add_argument("--seeds", type=int, default=None,
                   help="blind benchmark: seeds per class and magnitude (dyno 3, robot 1)")
    p.add_argument("--small", action="store_true", help="blind benchmark: one seed per class and magnitude")
    p.add_argument("--workers", type=int, default=1, help="blind benchmark: worker processes (1)")
    p.add_argument("--seed-offset", type=int, default=0,
                   help="dyno blind benchmark: added to every case's seed (a fresh draw of cases)")
    p.add_argument("--generator", choices=("independent", "synth"), default="independent",
                   help="dyno blind benchmark: the independent rig simulator (default) or the older "
                        "generator built on the diagnoser's kernels")
    p.set_defaults(func=run)


def run(args) -> int:
    from mckibben_biped.tools.io.outputs import claim_outputs
    force = getattr(args, "force", False)
    with claim_outputs(force, folders={"--report": args.report}, files={"--json": args.json}):
        return _run(args)


def _run(args) -> int:
    kind = getattr(args, "blind_benchmark", None)
    if kind is not None:
        if kind == "robot":
            from .diagnose_robot import run_cli
            return run_cli(args)
        if kind != "dyno":
            raise InputError("--blind-benchmark", kind, "dyno | robot")
        if args.seeds is None:
            args.seeds = 3
        return _run_blind(args)
    if not args.dataset:
        raise InputError("DATASET", None, "a trial-set folder (rig.json + CSVs), a run folder (run.json), "
                         "or --blind-benchmark")
    if (Path(args.dataset) / "run.json").is_file() and not (Path(args.dataset) / "rig.json").is_file():
        from .diagnose_robot import run_cli
        return run_cli(args)
    from mckibben_biped.tools.diagnosis.dyno.diagnose import diagnose
    res = diagnose(Path(args.dataset), json_out=args.json, report_dir=args.report)
    for n in res["notices"]:
        print(f"notice: {n}", file=sys.stderr)
    print(format_result(res))
    if args.json:
        print(f"wrote {args.json}")
    if args.report:
        print(f"wrote {res['report']}")
    return 0


def _gc(x):
    return "-" if x is None else f"{x:.2f}"


def format_result(res: dict) -> str:
    L = [f"verdict: {res['verdict']}" + (f" ({res['verdict_signal']})" if res.get("verdict_signal") else "")]
    if res.get("validated_on_heldout") is False:
        L.append("  (the gap is in the train trials only: not validated on held-out trials)")
    for u in res.get("unexplained", []):
        g = u["gap"]
        L.append(f"  unexplained {u['signal']} gap: train {g['train_nrmse']:.4g} / held-out {g['heldout_nrmse']:.4g} "
                 f"(floor {g['floor_nrmse']:.4g}); best candidates close: "
                 + ", ".join(f"{c['effect']} {_gc(c['gap_closed'])}" for c in u["best_candidates"]))
        for h in u["points_to"]:
            L.append(f"    points to: {h}")
    for s_ in res.get("train_only_gap", []):
        L.append(f"  {s_}: significant gap in the train trials only (held-out at the floor)")
    for x in res.get("untestable", []):
        L.append(f"  untestable {x['effect']}: {x['reason']}")
    d = res.get("verdict_detail")
    if d:
        L.append(f"  held-out NRMSE {d['heldout_nrmse_before']:.4g} -> {d['heldout_nrmse_after']:.4g} "
                 f"(floor {d['floor_nrmse']:.4g}), gap closed {d['gap_closed']:.3f}")
        L.append("  params: " + ", ".join(f"{k}={v:.4g}" for k, v in d["params"].items()))
    L.append("gap per signal (NRMSE train / held-out / floor):")
    for w in res["where"]:
        L.append(f"  {w['signal']:<9s} {w['nrmse']['train']:.4g} / {w['nrmse']['heldout']:.4g} / "
                 f"{w['floor_nrmse']:.4g}  {'significant' if w['significant_gap'] else 'at the noise floor'}")
    for s, why in res.get("signals_not_tested", {}).items():
        L.append(f"  {s:<9s} not tested: {why}")
    L.append("ranking (held-out NRMSE before -> after, gap closed, significant):")
    for r in res["ranking"]:
        gc = "-" if r["gap_closed"] is None else f"{r['gap_closed']:.3f}"
        L.append(f"  {r['effect']:<22s} {r['signal']:<9s} {r['heldout_nrmse_before']:.4g} -> "
                 f"{r['heldout_nrmse_after']:.4g}  {gc:>6s}  {'yes' if r['significant'] else 'no'}")
    L.append(f"({res['elapsed_s']:.2f} s)")
    return "\n".join(L)


def _run_blind(args) -> int:
    from mckibben_biped.tools.diagnosis.dyno.blind_benchmark import blind_benchmark, format_benchmark
    from mckibben_biped.tools.diagnosis.dyno.trial_set import atomic_write_json, atomic_write_text
    if args.seeds < 1:
        raise InputError("--seeds", args.seeds, "an integer >= 1")

    def progress(r):
        gc = "-" if r["gap_closed"] is None else f"{r['gap_closed']:.3f}"
        print(f"  {r['class']:<22s} {r['magnitude']:<5s} seed {r['seed']:<6d} -> {r['verdict']:<22s} "
              f"gap_closed {gc:>6s}  {r['diagnose_s']:.2f} s", flush=True)

    res = blind_benchmark(seeds=args.seeds, small=args.small, workers=max(1, args.workers), progress=progress,
                          generator=getattr(args, "generator", "independent"),
                          seed_offset=getattr(args, "seed_offset", 0))
    text = format_benchmark(res)
    print(text)
    if args.json:
        atomic_write_json(Path(args.json), res)
        print(f"wrote {args.json}")
    if args.report:
        path = Path(args.report) / "benchmark.md"
        atomic_write_text(path, "# Blind benchmark (dynamometer)\n\n```\n" + text + "\n```\n")
        print(f"wrote {path}")
    return 0


def main(argv=None) -> int:
    from mckibben_biped.tools.cli import diagnose_synth
    parser = argparse.ArgumentParser(prog="python -m tools.cli.diagnose")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    diagnose_synth.register(sub)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
