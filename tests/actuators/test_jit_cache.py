"""The package's numba cache lives in a directory keyed by all of its source (actuators/jit_cache.py).

numba's own cache checks only the decorated function's file; these tests show that plain
numba serves stale machine code after a change to a file the function depends on, and that
the keyed directory recompiles it instead.
"""
from __future__ import annotations

import importlib
import json
import os
import shutil
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

from mckibben_biped.actuators import jit_cache as J

REPO = Path(__file__).resolve().parents[2]


def test_any_changed_source_byte_changes_the_key(tmp_path):
    roots = J.source_roots()
    copy = tmp_path / "pkg"
    for i, r in enumerate(roots):
        shutil.copytree(r, copy / str(i), ignore=shutil.ignore_patterns("__pycache__"))
    croots = [copy / str(i) for i in range(len(roots))]
    key = J.source_key(croots)
    assert key == J.source_key(roots), "the key depends on the tree's location, not only its content"
    bundle = next(f for f in J.source_files(croots) if f.name == "bundle.py")   # actuators/bundle.py
    original = bundle.read_bytes()
    bundle.write_bytes(original.replace(b"prompt_recruitment", b"prompt_recruitmenT", 1))
    assert J.source_key(croots) != key
    bundle.write_bytes(original)
    assert J.source_key(croots) == key
    (bundle.parent / "new_module.py").write_text("X = 1\n")   # a new file counts too
    assert J.source_key(croots) != key


_A = "from mckibben_biped.actuators.jit_cache import keyed\nimport numba\n{deco}\n@jit\ndef f():\n    return {value}\n"
_B = textwrap.dedent("""\
    import a
    import numba
    from mckibben_biped.actuators.jit_cache import keyed
    {deco}

    @jit
    def g():
        return a.f() + 0.5
    """)
_RUN = textwrap.dedent("""\
    import json, sys
    from pathlib import Path
    sys.path.insert(0, sys.argv[1])
    from mckibben_biped.actuators import jit_cache as J
    J.source_roots = lambda: [Path(sys.argv[1])]   # this toy package stands for the package's source
    import b
    v = b.g()
    print(json.dumps({"value": v, "hits": sum(b.g.stats.cache_hits.values()),
                      "misses": sum(b.g.stats.cache_misses.values()), "dir": J.cache_dir()}))
    """)


def _toy_run(src: Path, env: dict) -> dict:
    out = subprocess.run([sys.executable, str(src / "run.py"), str(src)], capture_output=True, text=True,
                         env=env, cwd=src, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("deco,stale", [("jit = numba.njit(cache=True)", True),
                                        ("jit = keyed(numba.njit(cache=True))", False)])
def test_a_changed_callee_file_recompiles_its_caller(tmp_path, deco, stale):
    """g (b.py) calls f (a.py); after a.py changes, plain numba loads g's old code, keyed recompiles."""
    src = tmp_path / "src"
    src.mkdir()
    (src / "a.py").write_text(_A.format(deco=deco, value="1.0"))
    (src / "b.py").write_text(_B.format(deco=deco))
    (src / "run.py").write_text(_RUN)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    first = _toy_run(src, env)
    assert (first["value"], first["misses"]) == (1.5, 1)
    again = _toy_run(src, env)
    assert (again["value"], again["hits"], again["misses"]) == (1.5, 1, 0), "an unchanged tree loads its cache"
    (src / "a.py").write_text(_A.format(deco=deco, value="2.0"))
    changed = _toy_run(src, env)
    if stale:   # numba's own behaviour, the defect keyed() removes: b.py is unchanged, so g is loaded
        assert (changed["value"], changed["hits"]) == (1.5, 1)
    else:
        assert (changed["value"], changed["misses"], changed["hits"]) == (2.5, 1, 0)
        assert changed["dir"] != first["dir"]
        assert Path(changed["dir"]).parent == tmp_path / "cache"


def _dispatchers():
    from numba.core.dispatcher import Dispatcher
    seen = []
    for root in J.source_roots():
        for f in J.source_files([root]):
            text = f.read_text()
            if "jit" not in text and "numba" not in text:
                continue
            top = ("mckibben_biped",) if root.name in ("api", "mckibben_biped") else ("mckibben_biped", root.name)
            name = ".".join(top + f.relative_to(root).with_suffix("").parts)
            name = name.removesuffix(".__init__")
            mod = importlib.import_module(name)
            seen += [(name, k, v) for k, v in vars(mod).items()
                     if isinstance(v, Dispatcher) and v.py_func.__module__ == name]
    return seen


def test_every_cached_function_of_the_package_caches_in_the_keyed_directory():
    found = _dispatchers()
    assert len(found) > 50   # kernels, bundle, step logic, dyno diagnosis...
    outside = [(m, k) for m, k, d in found
               if type(d._cache).__name__ == "FunctionCache"
               and not d._cache._impl.locator.get_cache_path().startswith(J.cache_dir() + os.sep)]
    assert not outside, f"cached outside {J.cache_dir()} (use kernels.jit* or jit_cache.keyed): {outside}"


def test_the_hashed_roots_are_every_top_level_package_of_pyproject():
    dirs = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    assert {k.removeprefix("mckibben_biped.") for k in dirs if k != "mckibben_biped"} == set(J.SUBPACKAGES)


def test_an_unwritable_base_falls_to_the_next_keyed_base(tmp_path, monkeypatch):
    """A read-only install (no writable __pycache__) caches in numba's user-wide directory, still keyed."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocker / "cache"))   # cannot be made: a file is in the way
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    in_tree = Path(J.__file__).resolve().parent / "__pycache__"
    writable = J._writable
    monkeypatch.setattr(J, "_writable", lambda p: in_tree not in p.parents and writable(p))
    monkeypatch.setattr(J, "_dir", None)
    d = Path(J.cache_dir())
    assert d.name == J.PREFIX + J.source_key()
    assert (tmp_path / "xdg") in d.parents and d.is_dir()
