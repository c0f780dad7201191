"""The per-process cache of generated gait cycles (gaits.load_gait's presets).

Every walk loads its gait, and a preset is generated afresh each time: the ankle path, the
leg's inverse kinematics and the cycle's periodic spline, about 1.2-1.7 ms, a sixth of what
a 10 s walk's call spends outside its run loop. `generated()` keeps what it built for the
process (at most CACHE_MAX cycles, the least recently used let go first), as
robot/feedforward.py keeps its tables.

The key (`generated_key`) is everything the cycle is built from:
- the call's arguments: the preset's name, the speed and step asked for (None or a float's
  bits), and the leg geometry passed (None, or every field's bits) with the default
  geometry's fields (what None means: LegGeometry() is built from the class's defaults);
- the code that builds it: the source files of gaits/generator.py, gaits/retarget.py
  (the ankle's limit margin) and gaits/reference.py (the cycle and its spline), read as
  they are now, and the code objects of their module-level functions as they run now (a
  function replaced at run time, or a module reloaded, changes the key);
- their module-level settings (the upper-case names of generator and retarget, such as
  PRESETS, N_SAMPLES and ANKLE_SOFT_LIMIT) by value as they are now;
- the shipped MJCF's bytes, whose ankle range the generator saturates the reference at
  (gaits.retarget.robot_joint_limit_rad reads it at every generation).
A cycle's arrays are read-only already (GaitCycle); the cache hands each caller its own
copy of the cycle object with its own copy of `meta` (a dict, which a caller may change),
sharing the read-only arrays and the spline built from them, whose coefficient arrays are
made read-only too.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import os
import struct
import types
from importlib import resources
from pathlib import Path

from mckibben_biped.actuators.lru_store import LruStore

from . import generator, reference, retarget
from .generator import LegGeometry
from .reference import GaitCycle

CACHE_MAX = 16   # cycles kept per process: the presets at a few speeds (each about 20 KB)
_cache = LruStore()   # generated_key -> GaitCycle
# the modules whose code and settings build a generated cycle
_MODULES = (generator, retarget, reference)


def _float(h, x) -> None:
    """x by its IEEE bits (None apart): 0.0 and -0.0 differ, a NaN finds itself. A value that is
    no number is keyed by its repr, so that the generator, not the key, refuses it (InputError)."""
    if x is None:
        h.update(b"N")
        return
    try:
        h.update(b"F" + struct.pack("<d", float(x)))
    except (TypeError, ValueError, OverflowError):
        h.update(b"R" + repr(x).encode())


def _geometry(h, g: LegGeometry) -> None:
    h.update(type(g).__qualname__.encode())
    for f in dataclasses.fields(g):
        h.update(f.name.encode())
        _float(h, getattr(g, f.name))


_file_digests: dict = {}   # path -> (its os.stat signature, the digest of its bytes)


def _file(h, path) -> None:
    """The file's bytes as they are now: re-read whenever its size, time or inode changed."""
    st = os.stat(path)
    sig = (st.st_size, st.st_mtime_ns, st.st_ino, st.st_dev)
    known = _file_digests.get(path)
    if known is None or known[0] != sig:
        known = (sig, hashlib.sha256(Path(path).read_bytes()).digest())
        _file_digests[path] = known
    h.update(known[1])


def _function(f: types.FunctionType) -> str:
    """A function by its code's value (bytecode, constants, names: CPython hashes code objects by
    value, where an id could be reused by a later function) and its defaults."""
    return f"{hash(f.__code__)}:{f.__defaults__!r}:{f.__kwdefaults__!r}"


def _code(h, mod: types.ModuleType) -> None:
    """The module's source file as it is now, its functions' code objects as they run now,
    and its upper-case settings by value."""
    _file(h, mod.__file__)
    parts = []
    for name, v in sorted(vars(mod).items()):
        if isinstance(v, types.FunctionType):
            parts.append(f"{name}:{_function(v)}")
        elif isinstance(v, type) and v.__module__ == mod.__name__:   # a class's methods
            parts += [f"{name}.{a}:{_function(f)}" for a, f in vars(v).items() if isinstance(f, types.FunctionType)]
        elif name.isupper():
            parts.append(f"{name}={v!r}")
    h.update("\n".join(parts).encode())


def generated_key(name: str, geometry: LegGeometry | None, speed_m_s: float | None,
                  step_length_m: float | None) -> bytes:
    """A digest of every input of a generated cycle (module docstring)."""
    h = hashlib.sha256()
    h.update(name.encode() + b"\0")
    _float(h, speed_m_s)
    _float(h, step_length_m)
    if geometry is None:
        h.update(b"default geometry")
    else:
        _geometry(h, geometry)
    _geometry(h, LegGeometry())
    for mod in _MODULES:
        _code(h, mod)
    _file(h, _mjcf())
    return h.digest()


def _mjcf() -> str:
    """The shipped MJCF's path (what gaits.retarget.robot_joint_limit_rad reads)."""
    global _MJCF
    if _MJCF is None:
        _MJCF = str(resources.files("mckibben_biped.mjcf").joinpath("biped.xml"))
    return _MJCF


_MJCF = None


def _handed_out(cycle: GaitCycle) -> GaitCycle:
    """The cached cycle as one caller gets it: its own object and meta, the arrays shared."""
    out = copy.copy(cycle)   # no __init__: the spline is shared, not rebuilt
    object.__setattr__(out, "meta", copy.deepcopy(cycle.meta))
    return out


def generated(name: str, geometry: LegGeometry | None, speed_m_s: float | None, step_length_m: float | None,
              build) -> GaitCycle:
    """The cycle build() makes for these inputs: built once per distinct key
    (generated_key), then taken from the cache. build() must build it from these inputs."""
    key = generated_key(name, geometry, speed_m_s, step_length_m)
    hit = _cache.get(key)
    if hit is not None:
        return _handed_out(hit)
    cycle = build()
    spline = getattr(cycle, "_spline", None)
    for attr in ("c", "x"):
        arr = getattr(spline, attr, None)
        if arr is not None:
            arr.setflags(write=False)
    _cache.put(key, cycle, CACHE_MAX)
    return _handed_out(cycle)


def clear_cache() -> None:
    """Forget every cycle generated so far."""
    _cache.clear()
