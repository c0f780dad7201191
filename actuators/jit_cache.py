"""Where numba keeps the package's compiled functions: a directory keyed by the package's source.

numba's on-disk cache (`cache=True`) checks only the source file of the function it
compiled. A function that inlines or calls jitted code from other files (step_logic.py
calling bundle.py's step, which inlines kernels.py's formulas; constants of layout.py
and balance.py frozen into the code) keeps loading its old machine code after those
files change: a tree that had pulled a change to bundle.py reported the old bundle
energy from a stale cache. Here every jitted function of the package is cached under

    <base>/mckibben_biped-jit-<key>/

where <key> hashes every .py file of the package (their paths and bytes) and the
Python, numba and numpy versions. Any change to any of them selects a new, empty
directory, so everything compiles afresh; an unchanged tree finds its compiled code
again. All .py files count, not only those with jitted functions: compiled code bakes
in module constants from files that hold no jitted function, and missing one would
bring the defect back. Hashing the ~1 MB of source costs a few milliseconds per process.

<base> is the first writable of: NUMBA_CACHE_DIR when the user set it; the package's own
`actuators/__pycache__` when writable (a development tree, an editable install, a
writable site-packages); numba's user-wide cache directory otherwise (a read-only
installed wheel). In the package's own `__pycache__`, keyed directories unused for a
day are removed when a new one is made, so editing does not pile up old builds; the
other bases are shared with other installs and are left alone.

numba fixes a function's cache directory when it is decorated (not when it compiles),
so `keyed` sets numba.config.CACHE_DIR only around the decoration and restores it:
numba code outside this package keeps numba's own cache placement.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy

PREFIX = "mckibben_biped-jit-"
STALE_AFTER_S = 86400.0   # an in-tree keyed directory untouched this long is an old build
# The package's top-level sub-packages besides mckibben_biped itself (pyproject's
# package-dir; tests/test_jit_cache.py checks this list against pyproject).
SUBPACKAGES = ("actuators", "robot", "gaits", "tools", "mjcf")

_dir: str | None = None


def source_roots() -> list[Path]:
    """Directories holding the package's modules (wheel: one tree; editable install: one per sub-package)."""
    import importlib.util
    roots = []
    for name in ("mckibben_biped",) + tuple("mckibben_biped." + s for s in SUBPACKAGES):
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.submodule_search_locations:
            roots.extend(Path(p).resolve() for p in spec.submodule_search_locations)
    # a wheel nests the sub-packages inside mckibben_biped/: keep only the outermost roots
    roots = sorted(set(roots))
    return [r for r in roots if not any(o != r and o in r.parents for o in roots)]


def source_files(roots: list[Path]) -> list[Path]:
    files = []
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames[:] = sorted(d for d in dirnames if d != "__pycache__" and not d.startswith("."))
            files.extend(Path(dirpath, f) for f in sorted(filenames) if f.endswith(".py"))
    return files


def source_key(roots: list[Path] | None = None) -> str:
    """Hash of the package's .py files (relative paths and bytes) and the interpreter/numba/numpy versions."""
    roots = source_roots() if roots is None else roots
    h = hashlib.sha256()
    h.update(f"{sys.implementation.cache_tag} numba {numba.__version__} numpy {numpy.__version__}".encode())
    for i, root in enumerate(roots):
        for f in source_files([root]):
            h.update(f"\0{i}/{f.relative_to(root).as_posix()}\0".encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:20]


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()   # numba's own test of a cache directory
        return True
    except OSError:
        return False


def _prune(base: Path, keep: Path) -> None:
    """Remove keyed directories in `base` other than `keep` that nobody used for STALE_AFTER_S."""
    now = time.time()
    for d in base.glob(PREFIX + "*"):
        try:
            if d != keep and now - d.stat().st_mtime > STALE_AFTER_S:
                shutil.rmtree(d, ignore_errors=True)
        except OSError:
            pass


def cache_dir() -> str:
    """The keyed cache directory of this process (computed once)."""
    global _dir
    if _dir is not None:
        return _dir
    key = PREFIX + source_key()
    in_tree = Path(__file__).resolve().parent / "__pycache__"
    from numba.misc.appdirs import AppDirs
    user_wide = Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)
    bases = [Path(os.environ["NUMBA_CACHE_DIR"])] if os.environ.get("NUMBA_CACHE_DIR") else []
    # the first writable base: were none writable, numba would fall back to its own unkeyed
    # places, so a base that refuses a write is skipped here rather than left to numba
    chosen = next((b / key for b in bases + [in_tree, user_wide] if _writable(b / key)), user_wide / key)
    if chosen.parent == in_tree:
        _prune(in_tree, chosen)
    try:
        os.utime(chosen)   # marks the build as in use (see _prune)
    except OSError:
        pass
    _dir = str(chosen)
    return _dir


def keyed(decorator):
    """Wrap a `numba.njit(cache=True, ...)` decorator so its functions cache in cache_dir()."""
    def decorate(func):
        saved = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = cache_dir()
        try:
            return decorator(func)
        finally:
            numba.config.CACHE_DIR = saved
    return decorate
