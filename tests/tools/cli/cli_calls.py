"""What the CLI tests call: the command in-process with its exit code and output, the check that
a command was refused as the house rules say, and a folder's files for "nothing changed"."""
from __future__ import annotations

from pathlib import Path

from mckibben_biped.tools.cli.main import main


def cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def refused(capsys, *argv, names=()):
    """Exit 2, one line on stderr, no traceback; the line names each of `names`."""
    rc, out, err = cli(capsys, *argv)
    lines = err.strip().splitlines()
    assert rc == 2, (rc, out, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in names:
        assert str(n) in lines[0], (n, lines[0])
    return lines[0]


def snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}
