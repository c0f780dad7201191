"""Every file the project reads from a user or writes for one goes through here.

Writing: `atomic_path` writes to a temporary name beside the target and renames it
into place, so a crash, a SIGTERM or a bad input never leaves a half-written file
where the user expects one. Temporary names carry the writer's process id
(`.NAME.PID.tmpXXXXXXXX.EXT`): a later run removes those whose process is gone
(`sweep_stale`). `to_json` is the one strict JSON encoder (NaN and inf become null).

Reading: `read_text` turns a missing, unreadable, non-UTF-8 or folder path into an
`InputError` naming the file and the field, and strips a UTF-8 byte-order mark.

Claiming outputs (`claim_outputs`) is in tools/io/outputs.py.
"""
from __future__ import annotations

import json
import math
import os
import re
import tempfile
from contextlib import contextmanager
from pathlib import Path

from mckibben_biped.actuators.errors import InputError

BOM = "\ufeff"
# .NAME.PID.tmpXXXXXXXX[.EXT]: what mkstemp makes from the prefix and suffix below.
_TMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.tmp[a-z0-9_]{8}(\.[A-Za-z0-9]+)?$")


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def is_temp_name(name: str) -> bool:
    return bool(_TMP_RE.match(name))


def sweep_stale(folder) -> list[Path]:
    """Remove the temporary files in `folder` left by writers that are no longer running."""
    folder = Path(folder)
    removed = []
    if not folder.is_dir():
        return removed
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        m = _TMP_RE.match(e.name)
        if m and e.is_file(follow_symlinks=False) and not _pid_alive(int(m["pid"])):
            try:
                os.unlink(e.path)
                removed.append(Path(e.path))
            except OSError:
                pass
    return removed


# (path, existed before) of every file renamed into place, in order: tools/io/outputs.py removes
# the new ones again when the command that claimed their folder fails or is stopped.
WRITTEN: list[tuple[Path, bool]] = []


@contextmanager
def atomic_path(path, suffix: str = ""):
    """Yield a temporary path in the target's folder; rename it over `path` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    existed = path.exists()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.tmp", suffix=suffix or path.suffix,
                               dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; the result should be an ordinary file
    try:
        yield Path(tmp)
        os.replace(tmp, path)
        WRITTEN.append((path.absolute(), existed))
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text(path, text: str) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            fh.write(text)
    return path


def _strict(o):
    """Plain JSON values: numpy scalars and arrays unwrapped, non-finite floats as null."""
    import numpy as np
    if isinstance(o, dict):
        return {str(k): _strict(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_strict(v) for v in o]
    if isinstance(o, np.ndarray):
        return _strict(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, Path):
        return str(o)
    return o


def to_json(obj) -> str:
    """The project's one JSON encoder: strict (no NaN / Infinity tokens), indented."""
    return json.dumps(_strict(obj), indent=2, allow_nan=False) + "\n"


def write_json(path, obj) -> Path:
    return write_text(path, to_json(obj))


def save_figure(fig, path, dpi: int = 120, tight: bool = True):
    """Write a matplotlib figure as PNG (atomically) and close it: every caller is done with it."""
    import matplotlib.pyplot as plt
    try:
        with atomic_path(path, ".png") as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight" if tight else None, format="png")
    finally:
        plt.close(fig)
    return Path(path)


# ------------------------------------------------------------------ reading user files

def read_text(path, field: str = "path", what: str = "a readable UTF-8 text file") -> str:
    """The text of a user's file, BOM stripped; any failure is an InputError naming the file."""
    p = Path(path)
    src = str(p)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputError(field, src, what, source=src, hint="file not found") from None
    except IsADirectoryError:
        raise InputError(field, src, what, source=src, hint="it is a folder") from None
    except PermissionError:
        raise InputError(field, src, what, source=src, hint="permission denied") from None
    except OSError as e:
        raise InputError(field, src, what, source=src, hint=e.strerror or str(e)) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise InputError("encoding", f"byte 0x{data[e.start]:02x}", "UTF-8 text", source=src,
                         hint=f"line {line}") from None
    return text[1:] if text.startswith(BOM) else text


def read_json(path, field: str = "JSON") -> object:
    src = str(path)
    text = read_text(path, field, "a readable UTF-8 JSON file")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(field, f"line {e.lineno}: {e.msg}", "valid JSON", source=src) from None


def csv_table(text: str, src: str) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of CSV text: blank rows dropped, header cells stripped, duplicates refused."""
    import csv
    import io
    try:
        rows = [r for r in csv.reader(io.StringIO(text, newline="")) if any(c.strip() for c in r)]
    except csv.Error as e:
        raise InputError("CSV", str(e), "comma-separated rows", source=src) from None
    if not rows:
        return [], []
    header = [h.strip() for h in rows[0]]
    seen = set()
    for h in header:
        if h in seen and h:
            raise InputError("header", h, "each column named once", source=src, hint="duplicate column")
        seen.add(h)
    return header, rows[1:]


def finite_column(values, field: str, src: str, row0: int = 2):
    """Floats of a column's cells; Inf is refused like NaN, with the row named."""
    import numpy as np
    out = np.empty(len(values))
    for i, cell in enumerate(values):
        s = cell.strip() if isinstance(cell, str) else cell
        try:
            v = float(s)
        except (TypeError, ValueError):
            raise InputError(field, s, "a number", source=src, hint=f"line {i + row0}") from None
        if not math.isfinite(v):
            raise InputError(field, s, "a finite number (no NaN or inf)", source=src, hint=f"line {i + row0}")
        out[i] = v
    return out


def sha256(path) -> str:
    import hashlib
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
