"""CLI hook for the robot diagnosis: `mckibben diagnose RUN_DIR` and `--blind-benchmark robot`.

`run_cli(args)` takes an argparse namespace with dataset, json, report, nominal_model,
blind_benchmark and seeds; it prints and returns the exit status.
"""
from __future__ import annotations

import sys


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def format_result(r: dict) -> str:
    v = r["verdict"]
    lines = [f"verdict: {v if v == 'none' else v['effect'] + (' at ' + (v.get('joint') or v.get('segment')) if (v.get('joint') or v.get('segment')) else '')}"]
    if isinstance(v, dict) and v["effect"] == "unexplained":
        lines.append(f"  localised by: {v.get('localised_by')}")
        lines += [f"  points to: {w}" for w in v.get("points_to", [])]
        if v.get("train_only"):
            lines.append("  (the gap is significant in the train cycles only)")
    if isinstance(v, dict) and v.get("params_interval_95"):
        lines.append("  params: " + ", ".join(f"{k} = {v['params'][k]:.4g} +- {h:.2g} (95 %)"
                                               for k, h in v["params_interval_95"].items()))
    fall = r["cycles"].get("fall_time_s")
    if fall is not None:
        lines.append(f"  the run fell at {fall:.2f} s: {r['cycles']['analysed']} whole cycle(s) analysed, up to "
                     f"{r['cycles']['fall_margin_s']:g} s before the fall")
    for x in r.get("untestable", [])[:1]:
        lines.append(f"  untestable: all {len(r['untestable'])} candidates ({x['reason']})")
    nf = r["noise_floor"]
    lines.append(f"nominal held-out gap {nf['nominal_heldout_gap']:.3g} = {nf['nominal_gap_over_floor']:.1f}x the noise floor"
                 if nf["nominal_gap_over_floor"] is not None else "noise floor is zero")
    for e in r["ranking"][:5]:
        f = lambda x: "n/a" if x is None else f"{x:.2f}"
        lines.append(f"  {e['effect']:22s} {(e['joint'] or e['segment'] or '-'):8s} closed {f(e['gap_closed'])} "
                     f"angle {f(e['gap_closed_angle'])} energy {f(e['gap_closed_energy'])} dBIC {f(e['delta_bic'])}"
                     f"{' *' if e['significant'] else ''}")
    en = r["energy"]
    lines.append(f"supply energy log {en['log_supply_J']:.1f} J vs sim {en['sim_supply_J']:.1f} J over {en['window_s']:.2f} s")
    return "\n".join(lines)


def run_cli(args) -> int:
    """Bad input raises InputError; the CLI prints it as one line and exits with status 2."""
    from mckibben_biped.tools.io.files import write_json
    if getattr(args, "blind_benchmark", None):
        from mckibben_biped.tools.diagnosis.robot.blind_benchmark import blind_benchmark_robot, format_benchmark
        seeds = getattr(args, "seeds", None) or 1
        b = blind_benchmark_robot(small=getattr(args, "small", False), seeds=int(seeds),
                                  progress=lambda row: _progress(f"  {row['truth']} -> {row['verdict']}"))
        print(format_benchmark(b))
        if getattr(args, "json", None):
            write_json(args.json, b)
            print(f"wrote {args.json}")
        return 0
    from mckibben_biped.tools.diagnosis.robot.diagnose import diagnose_run
    from mckibben_biped.tools.diagnosis.robot.report import write_report
    r = diagnose_run(args.dataset, nominal_model=getattr(args, "nominal_model", None), progress=_progress)
    print(format_result(r))
    if getattr(args, "json", None):
        write_json(args.json, r)
        print(f"wrote {args.json}")
    if getattr(args, "report", None):
        write_report(r, args.report)
        print(f"wrote {args.report}")
    return 0
