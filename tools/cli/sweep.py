"""`mckibben sweep SPEC.toml`: a parameter sweep of walking runs on Dask (docs/sweep.md)."""
from __future__ import annotations

import os
import sys
from pathlib import Path


def default_out(spec) -> Path:
    """`<spec stem>_sweep/` beside the spec."""
    spec = Path(spec)
    return spec.with_name(f"{spec.stem}_sweep")


def register(sub):
    p = sub.add_parser("sweep", help="a grid of walking runs on Dask; results.parquet + plots, resumable")
    p.add_argument("spec", metavar="SPEC", help="TOML spec: [grid] lists, [fixed] values, [[points]]")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (default: the CPU count); ignored with --address")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="an existing Dask scheduler, tcp://host:port (default: a local cluster)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: <spec stem>_sweep/ beside SPEC)")
    p.add_argument("--no-retry-failed", action="store_true", help="on resume, keep failed points as they are")
    p.add_argument("--yes", action="store_true",
                   help="run a spec of more than 10,000 points (refused without it)")
    p.set_defaults(func=run)


def run(args) -> int:
    from mckibben_biped.actuators.errors import InputError
    from mckibben_biped.tools.sweep import engine as E, spec as S
    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", args.workers, "an integer >= 1")
    from mckibben_biped.tools.io.outputs import claim_outputs
    out = Path(args.out) if args.out else default_out(args.spec)
    points = S.load_spec(args.spec, max_points=None if args.yes else S.MAX_POINTS)
    # a sweep folder is resumed (its parts/ kept) when its sweep.json matches; any other non-empty
    # folder is refused unless --force, which never lets a folder's results be discarded
    from mckibben_biped.tools.io import interrupts
    try:
        with claim_outputs(getattr(args, "force", False), folders={"--out": out}, resumable={"--out": "parts"}):
            rep = E.run_sweep(points, out, workers=args.workers, address=args.address,
                              retry_failed=not args.no_retry_failed)
    except KeyboardInterrupt:
        sig = interrupts.pending()
        interrupts.clear()   # this is the one line; the CLI adds none
        done = len(E.read_parts(out))
        print(f"mckibben sweep: {interrupts.name(sig)}; {done} of {len(points)} points done are kept in {out} "
              "(run the same command to resume)", file=sys.stderr)
        return interrupts.exit_status(sig)
    print(f"{rep['points']} points: {rep['skipped']} already done, {rep['ran']} run, {rep['failed']} failed "
          f"({rep['wall_s']:.1f} s)")
    if rep.get("invalid"):
        print(f"{rep['invalid']} runs did not walk their gait (valid = false; `invalid_reasons` says why): "
              "their COT is left out of the plots")
    print(f"wrote {rep['results']}")
    for p in rep["plots"]:
        print(f"wrote {p}")
    if rep["failed"]:
        print(f"warning: {rep['failed']} points failed; their `error` column says why", file=sys.stderr)
        return 1
    return 0
