"""Output paths are claimed before any work starts: checked, locked, never silently replaced.

    with claim_outputs(args.force, folders={"--out": args.out}, files={"--json": args.json}):
        ...  # simulate, then write

Before anything runs, every output path named on the command line is checked:
- a file output must not be a folder, a folder output must not be a file;
- the nearest existing folder above it must be a folder we may write in;
- an existing file, or a folder holding anything, is refused unless --force is given
  (the refusal says what exists and how to keep both). A `resumable` folder (a sweep's)
  is accepted when it already holds that kind of output: it is resumed, not replaced.
Then each output is locked: a folder by `FOLDER/.mckibben.lock`, a file by
`.NAME.lock` beside it, created exclusively and holding the owner's process id. A
second command on the same output is refused while the first runs; a lock left by a
process that is gone is taken over. Stale temporary files from a crashed writer are
removed (tools/fileio.sweep_stale). On leaving, the locks are removed. If the command
failed or was stopped, the files it newly wrote into its outputs are removed again, and
the folders it created (a file output's missing parent folders too): a stopped command leaves no half-made output (a file it replaced
under --force stays replaced, whole). A resumable output (a sweep) keeps what it wrote.
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.tools.io import files as fileio
from mckibben_biped.tools.io.files import _pid_alive, is_temp_name, sweep_stale

LOCK_NAME = ".mckibben.lock"


def _nearest_existing(p: Path) -> Path:
    q = p.absolute()
    while not q.exists() and q != q.parent:
        q = q.parent
    return q


def _may_write(d: Path) -> bool:
    """Whether a file can be created in folder d, asked of the OS itself: os.access answers
    for the mode bits only (always yes for root), not for read-only mounts or ACLs."""
    import tempfile
    try:
        fd, name = tempfile.mkstemp(dir=d, prefix=f".mckibben-probe.{os.getpid()}.tmp")
    except OSError:
        return False
    os.close(fd)
    os.unlink(name)
    return True


def _check_parent(flag: str, p: Path):
    """Every existing folder above p must be a folder, and the nearest one writable."""
    anc = _nearest_existing(p.parent)
    if not anc.is_dir():
        raise InputError(flag, str(p), "a path whose parent is a folder", hint=f"{anc} is a file")
    if not _may_write(anc):
        raise InputError(flag, str(p), "a path in a folder you may write in", hint=f"{anc} is not writable")


def _contents(d: Path) -> list[str]:
    """What a folder holds, less our lock and our temporary files."""
    try:
        return sorted(n for n in os.listdir(d) if n != LOCK_NAME and not is_temp_name(n))
    except OSError as e:
        raise InputError("output folder", str(d), "a readable folder", hint=e.strerror) from None


def check_file(flag: str, path, force: bool) -> Path:
    p = Path(path)
    if p.is_dir():
        raise InputError(flag, str(p), "a file path", hint="it is a folder")
    _check_parent(flag, p)
    if p.exists() and not force:
        raise InputError(flag, str(p), "a path that does not exist yet",
                         hint=f"{p} exists: use --force to replace it, or another {flag} to keep both")
    if p.exists() and not _may_write(p.parent):
        raise InputError(flag, str(p), "a path in a folder you may write in", hint=f"{p.parent} is not writable")
    return p


def check_folder(flag: str, path, force: bool, resumable: str | None = None) -> Path:
    """resumable: a name inside the folder that marks a resumable output of this kind."""
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise InputError(flag, str(d), "a folder path", hint="it is a file")
    if d.is_dir():
        if not _may_write(d):
            raise InputError(flag, str(d), "a folder you may write in", hint="permission denied")
        held = _contents(d)
        if held and not force and not (resumable and (d / resumable).exists()):
            shown = ", ".join(held[:3]) + (", ..." if len(held) > 3 else "")
            raise InputError(flag, str(d), "a new or empty folder",
                             hint=f"it already holds {shown}: use --force to replace it, or another {flag} "
                                  "to keep both")
    else:
        _check_parent(flag, d)
    return d


def _publish_lock(lock: Path) -> bool:
    """Create `lock` holding this process's id, atomically; False if it exists already.

    The pid is written to a temporary file first and hard-linked into place, so no other
    command can ever read the lock empty (an empty lock read between an exclusive create and
    its write looked stale, and two commands then both took it). Where the file system has
    no hard links, an exclusive create followed by the write."""
    fd, tmp = tempfile.mkstemp(prefix=f".{lock.name}.{os.getpid()}.tmp", suffix="", dir=lock.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(f"{os.getpid()}\n")
        try:
            os.link(tmp, lock)
            return True
        except FileExistsError:
            return False
        except OSError:
            pass
    finally:
        os.unlink(tmp)
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as fh:
        fh.write(f"{os.getpid()}\n")
    return True


def _take_lock(lock: Path, what: Path):
    for _ in range(2):
        if _publish_lock(lock):
            return
        try:
            pid = int(lock.read_text().strip() or "0")
        except (OSError, ValueError):
            pid = 0
        if pid and _pid_alive(pid):
            raise InputError("output", str(what), "an output no other command is writing",
                             hint=f"in use by process {pid} (lock {lock}); wait for it or choose another path"
                             ) from None
        try:
            lock.unlink()      # left by a process that is gone
        except FileNotFoundError:
            pass
    raise InputError("output", str(what), "an output no other command is writing", hint=f"could not take {lock}")


def _flag_of(d: Path, folders: dict | None) -> str | None:
    for flag, v in (folders or {}).items():
        for p in ([] if v is None else v if isinstance(v, (list, tuple)) else [v]):
            if Path(p) == d:
                return flag
    return None


def _make_folder(d: Path, created: list):
    """Make folder d and the missing ones above it, noting each in `created` (deepest first)
    so that a failed command removes them again: a file output's missing parents included."""
    if d.exists():
        return
    top = _nearest_existing(d)
    try:
        d.mkdir(parents=True)
        q = d.absolute()
        while q != top:
            created.append(q)
            q = q.parent
    except FileExistsError:  # another command made it a moment ago: the lock decides
        pass


@contextmanager
def claim_outputs(force: bool = False, folders: dict | None = None, files: dict | None = None,
                  resumable: dict | None = None):
    """folders / files: {flag: path or None or [paths]}; resumable: {flag: marker name}."""
    force = bool(force)
    resumable = resumable or {}
    fol, fil, flags = [], [], {}
    for flag, v in (folders or {}).items():
        for p in ([] if v is None else v if isinstance(v, (list, tuple)) else [v]):
            fol.append(check_folder(flag, p, force, resumable.get(flag)))
            flags[fol[-1]] = flag
    for flag, v in (files or {}).items():
        for p in ([] if v is None else v if isinstance(v, (list, tuple)) else [v]):
            fil.append(check_file(flag, p, force))
            flags[fil[-1]] = flag
    created, locks = [], []
    ok = False
    journal = len(fileio.WRITTEN)
    try:
        for d in fol:
            _make_folder(d, created)
            lock = d / LOCK_NAME
            _take_lock(lock, d)
            locks.append(lock)
            # checked again under the lock: a command that held it may have just written here
            check_folder(flags[d], d, force, resumable.get(flags[d]))
            sweep_stale(d)
        for f in fil:
            _make_folder(f.parent, created)
            lock = f.parent / f".{f.name}.lock"
            _take_lock(lock, f)
            locks.append(lock)
            check_file(flags[f], f, force)
            sweep_stale(f.parent)
        yield
        ok = True
    finally:
        for lock in reversed(locks):
            try:
                lock.unlink()
            except OSError:
                pass
        if not ok:
            keep = [d.absolute() for d in fol if resumable.get(_flag_of(d, folders))]
            for path, existed in fileio.WRITTEN[journal:]:
                inside = any(path.is_relative_to(d.absolute()) for d in fol) or path in [f.absolute() for f in fil]
                if inside and not existed and not any(path.is_relative_to(k) for k in keep):
                    try:
                        path.unlink()
                    except OSError:
                        pass
                    q = path.parent       # and the subfolders the writes made, once empty
                    while any(q != d.absolute() and q.is_relative_to(d.absolute()) for d in fol):
                        try:
                            q.rmdir()
                        except OSError:
                            break
                        q = q.parent
            for d in sorted(created, key=lambda q: len(q.parts), reverse=True):
                try:
                    d.rmdir()          # only if still empty: nothing written is removed
                except OSError:
                    pass
