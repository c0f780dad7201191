"""`mckibben cot-speed`: cost of transport against speed for every scheme, on generated gaits."""
from __future__ import annotations

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.tools.cli.run_options import add_run_options, config_from_args
from mckibben_biped.tools.io.files import write_json
from mckibben_biped.tools.sweep import cot_speed


def register(sub):
    v = sub.add_parser("cot-speed", help="cost of transport against speed, every scheme, generated gaits")
    add_run_options(v)
    v.add_argument("--speeds", default=",".join(f"{s:g}" for s in cot_speed.DEFAULT_SPEEDS),
                   help="m/s, comma-separated (default %(default)s)")
    v.add_argument("--json", default=None, help="write the rows as JSON")
    v.add_argument("--plot", default=None, metavar="FILE.png", help="COT against speed")
    v.set_defaults(func=run_cot_speed)


def run_cot_speed(args) -> int:
    speeds = cot_speed.parse_speeds(args.speeds)
    if args.speed is not None:
        raise InputError("--speed", args.speed, "not with cot-speed (use --speeds)")
    rows = cot_speed.cot_against_speed(config_from_args(args, "bundle"), speeds, progress=True)
    for line in cot_speed.table_lines(rows):
        print(line)
    if args.json:
        write_json(args.json, {"gait": args.gait, "boom_pitch": args.boom_pitch, "rows": rows})
        print(f"wrote {args.json}")
    if args.plot:
        print(f"wrote {cot_speed.plot(rows, args.plot)}")
    return 0
