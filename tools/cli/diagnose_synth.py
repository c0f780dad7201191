"""`mckibben diagnose-synth OUTDIR --effect ID --magnitude small|large|X [--form library|real] [--seed N]`:
a synthetic dynamometer trial set with chosen effects on (tools/diagnosis/dyno/synthetic_trials.py)."""
from __future__ import annotations

from pathlib import Path

from mckibben_biped.actuators.errors import InputError


def register(subparsers):
    q = subparsers.add_parser(
        "diagnose-synth", help="write a synthetic dynamometer trial set with chosen effects on",
        description="Simulated dyno runs (nine trials, train and held-out) written in the trial-set format, "
                    "with an effect switched on, sensor noise on every channel, and truth.json.")
    q.add_argument("outdir", metavar="OUTDIR")
    q.add_argument("--effect", default="none",
                   help="a library effect id, 'none' or 'calibration' (the rig's fits wrong)")
    q.add_argument("--magnitude", default="small", help="small, large or a number (the effect's knob)")
    q.add_argument("--form", choices=("library", "real"), default="library",
                   help="library: the registry's own model form; real: the blind benchmark's forms")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--calibration-error", type=float, default=0.0,
                   help="extra fractional error of the declared fits, random sign")
    q.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="exact library parameter of the effect (library form), repeatable")
    q.set_defaults(func=run)


def run(args) -> int:
    from mckibben_biped.tools.io.outputs import claim_outputs
    with claim_outputs(getattr(args, "force", False), folders={"OUTDIR": args.outdir}):
        return _run_synth(args)


def _run_synth(args) -> int:
    from mckibben_biped.tools.diagnosis.dyno.effects import REGISTRY
    from mckibben_biped.tools.diagnosis.dyno.synthetic_trials import make_trial_set
    params = {}
    for item in args.param:
        if "=" not in item:
            raise InputError("--param", item, "NAME=VALUE")
        k, v = item.split("=", 1)
        try:
            params[k.strip()] = float(v)
        except ValueError:
            raise InputError("--param", item, "NAME=<number>") from None
    if params:
        e = REGISTRY.get(args.effect)
        if e is None or args.form != "library":
            raise InputError("--param", ",".join(args.param), "parameters of a library effect with --form library")
        names = {p.name for p in e.params}
        bad = set(params) - names
        if bad:
            raise InputError("--param", ",".join(sorted(bad)), ", ".join(sorted(names)))
        params = {args.effect: {**e.defaults(), **params}}
    mag = args.magnitude
    try:
        mag = float(mag)
    except ValueError:
        pass
    truth = make_trial_set(Path(args.outdir), args.effect, mag, form=args.form, seed=args.seed,
                           calibration_error=args.calibration_error, params=params or None)
    print(f"wrote {args.outdir} (9 trials, effect {truth['effect']}, form {truth['form']})")
    for k, v in truth["effects"].items():
        print(f"  {k}: " + ", ".join(f"{a}={b:.4g}" if isinstance(b, float) else f"{a}={b}" for a, b in v.items()))
    return 0
