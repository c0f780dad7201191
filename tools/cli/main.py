"""`mckibben`: the command line. Thin: parse, call the library, format.

Each subcommand lives in a module with `register(subparsers)` that sets
`func=run`. Bad input anywhere raises `InputError`, printed here as one line
with exit status 2 and no traceback. Ctrl-C and SIGTERM are honoured at any moment
(tools/io/interrupts.py): one line, exit 130 or 143, temporary files removed. Every
command that writes gets `--force` (tools/io/outputs.py: outputs are never replaced
without it).
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.tools.io import interrupts

# Subcommand modules, in the order `mckibben --help` lists them.
COMMANDS = (
    "mckibben_biped.tools.cli.dyno",
    "mckibben_biped.tools.cli.fiber",
    "mckibben_biped.tools.cli.walk",
    "mckibben_biped.tools.cli.compare",
    "mckibben_biped.tools.cli.cot_speed",
    "mckibben_biped.tools.bench.speed",
    "mckibben_biped.tools.cli.energetics",
    "mckibben_biped.tools.cli.diagnose",
    "mckibben_biped.tools.cli.diagnose_synth",
    "mckibben_biped.tools.cli.sweep",
    "mckibben_biped.tools.cli.mjcf",
)


def _add_force(parser: argparse.ArgumentParser):
    """--force on every leaf command (a nested one like `dyno spring` takes it after its case)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if subs:
        for a in subs:
            for p in set(a.choices.values()):
                _add_force(p)
    elif "--force" not in parser._option_string_actions:
        parser.add_argument("--force", action="store_true",
                            help="replace existing outputs (otherwise an existing output is refused)")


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
    for p in set(sub.choices.values()):
        _add_force(p)
    return parser


def _stopped(command) -> int:
    sig = interrupts.pending()
    print(f"mckibben{' ' + command if command else ''}: {interrupts.name(sig)}", file=sys.stderr)
    return interrupts.exit_status(sig)


def main(argv=None) -> int:
    interrupts.install()
    words = sys.argv[1:] if argv is None else list(argv)
    command = next((w for w in words if not w.startswith("-")), None)  # until the parser says
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command = args.command
        level = logging.DEBUG if args.verbose else logging.ERROR if args.quiet else logging.WARNING
        logging.basicConfig(level=level, format="mckibben: %(levelname)s: %(name)s: %(message)s")
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        status = int(args.func(args) or 0)
        interrupts.check()   # a signal swallowed on the way still counts
        return status
    except InputError as e:
        if interrupts.pending():
            return _stopped(command)
        print(f"mckibben {command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _stopped(command)
    except (OSError, UnicodeError) as e:
        if interrupts.pending():
            return _stopped(command)
        # A file the readers did not anticipate (a full disk, a vanished folder...): one line.
        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        print(f"mckibben {command}: error: {where}{getattr(e, 'strerror', None) or e}", file=sys.stderr)
        return 2
    except BaseException:
        if interrupts.pending():   # e.g. an import or a compile that wrapped the KeyboardInterrupt
            return _stopped(command)
        raise


def entry():
    """The console script: main(), then an exit that no late signal can turn into a lie.

    Once main() has returned, its outputs are complete (or cleaned up) and its status is
    final. A signal arriving while the interpreter shuts down (rerun's and numba's exit
    hooks, or after Python has restored the default handlers) would otherwise kill the
    process with a status that says "interrupted" about finished work, or -SIGINT."""
    try:
        status = main()
    except KeyboardInterrupt:   # landed in the instant between main's return and this line
        status = interrupts.exit_status(interrupts.pending())
    interrupts.ignore()
    sys.exit(status)


if __name__ == "__main__":
    entry()
