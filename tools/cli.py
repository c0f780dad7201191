"""`mckibben`: the command line. Thin: parse, call the library, format.

Each subcommand lives in a module with `register(subparsers)` that sets
`func=run`. Bad input anywhere raises `InputError`, printed here as one line
with exit status 2 and no traceback.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys

from mckibben_biped.actuators.errors import InputError

# Subcommand modules, in the order `mckibben --help` lists them.
COMMANDS = (
    "mckibben_biped.tools.dyno_cmd",
    "mckibben_biped.tools.fiber_cmd",
    "mckibben_biped.tools.walk_cmd",
    "mckibben_biped.tools.bench",
    "mckibben_biped.tools.energetics",
    "mckibben_biped.tools.diagnosis.cli",
    "mckibben_biped.tools.sweep",
    "mckibben_biped.tools.mjcf_cmd",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mckibben",
        description="Hydraulic McKibben-bundle biped: dynamometer, walking, energy, diagnosis.")
    from mckibben_biped import __version__
    parser.add_argument("--version", action="version", version=f"mckibben-biped {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log what the library does (to stderr)")
    parser.add_argument("-q", "--quiet", action="store_true", help="log errors only")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.ERROR if args.quiet else logging.WARNING
    logging.basicConfig(level=level, format="mckibben: %(levelname)s: %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except InputError as e:
        print(f"mckibben {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mckibben {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
