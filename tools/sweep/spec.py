"""Sweep specs (TOML, docs/sweep.md): the keys, their checks, the points a spec expands to,
each point's RunConfig and its stable id."""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from pathlib import Path


from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.units import Pa_to_psi, psi_to_Pa
from mckibben_biped.robot.run import RunConfig, is_cylinder

# spec key -> (RunConfig field, accepted python types, default)
KEYS = {
    "gait": ("gait", (str,), "walk"),
    "actuation": ("actuation", (str,), "bundle"),
    "fibers": ("fibers", (int,), 4),
    "supply_psi": ("supply_Pa", (int, float), Pa_to_psi(RunConfig.supply_Pa)),   # psi in the spec, Pa in RunConfig
    "duration": ("duration_s", (int, float), None),
    "speed_scale": ("speed_scale", (int, float), None),
    "hysteresis_band": ("hysteresis_band", (int, float), RunConfig.hysteresis_band),
    "model": ("model", (str,), None),
    "speed": ("speed_m_s", (int, float), None),
    "boom_pitch": ("boom_pitch", (str,), "free"),
}
TABLES = ("grid", "fixed", "points")
# A spec that expands to more points than this is run only when confirmed (`--yes`): the
# expansion alone of a million points takes tens of seconds and a gigabyte, and each
# point is a walk of seconds to minutes.
MAX_POINTS = 10_000
GAIT_FILE_SUFFIXES = (".csv", ".mot", ".sto")



def _check_value(key, value, source, where):
    types = KEYS[key][1]
    ok = isinstance(value, types) and not isinstance(value, bool)
    if not ok:
        names = " | ".join(t.__name__ for t in types)
        raise InputError(f"{where}.{key}", value, f"a {names}", source=source)
    return float(value) if float in types else value


def _resolve(key, value, base: Path | None):
    """Relative model / gait-file paths are relative to the spec's folder."""
    if base is None or not isinstance(value, str):
        return value
    if key == "model" or (key == "gait" and value.lower().endswith(GAIT_FILE_SUFFIXES)):
        p = Path(value).expanduser()
        return str(p if p.is_absolute() else (base / p).resolve())
    return value


def _check_keys(table: dict, where: str, source):
    for k in table:
        if k not in KEYS:
            raise InputError(f"{where}.{k}", table[k], "keys " + ", ".join(KEYS), source=source,
                             hint="unknown key")


def count_points(spec: dict) -> int:
    """How many points a spec expands to (before duplicates are dropped), without expanding it."""
    grid, explicit = spec.get("grid", {}), spec.get("points", [])
    n = math.prod(len(v) for v in grid.values()) if grid or not explicit else 0
    return n + len(explicit)


def points_from_spec(spec: dict, source: str | None = None, base: Path | None = None,
                     max_points: int | None = MAX_POINTS) -> list[dict]:
    """Expand a parsed spec into validated points (full dicts over KEYS), duplicates dropped.

    More than max_points (None: no limit) is refused before anything is expanded."""
    for k in spec:
        if k in TABLES:
            continue
        if k in KEYS:   # a key written above the tables: it belongs in one of them
            raise InputError(k, spec[k], "a key inside [fixed] (one value) or [grid] (a list), not at the top "
                             "level", source=source, hint=f"write it under [fixed] as {k} = ...")
        is_table = isinstance(spec[k], dict) or (isinstance(spec[k], list) and spec[k]
                                                 and all(isinstance(v, dict) for v in spec[k]))
        raise InputError(k, spec[k], "tables [grid], [fixed], [[points]]", source=source,
                         hint="unknown table" if is_table else "unknown key, and keys belong in a table")
    grid, fixed, explicit = spec.get("grid", {}), spec.get("fixed", {}), spec.get("points", [])
    if not isinstance(grid, dict) or not isinstance(fixed, dict) or not isinstance(explicit, list):
        raise InputError("spec", {k: type(v).__name__ for k, v in spec.items()},
                         "[grid] and [fixed] tables, [[points]] an array of tables", source=source)
    _check_keys(grid, "grid", source)
    _check_keys(fixed, "fixed", source)
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise InputError(f"grid.{k}", v, "a non-empty list of values", source=source)
        if k in fixed:
            raise InputError(f"fixed.{k}", fixed[k], "a key in [grid] or in [fixed], not both", source=source)
    n = count_points(spec)
    if max_points is not None and n > max_points:
        raise InputError("points", n, f"at most {max_points:,} points", source=source,
                         hint="add --yes to run them all")
    raw: list[tuple[str, dict]] = []
    if grid or not explicit:
        keys = list(grid)
        for combo in itertools.product(*(grid[k] for k in keys)):
            raw.append(("grid", dict(zip(keys, combo))))
    for i, p in enumerate(explicit):
        if not isinstance(p, dict):
            raise InputError(f"points[{i}]", p, "a table of walk options", source=source)
        _check_keys(p, f"points[{i}]", source)
        raw.append((f"points[{i}]", p))
    out, seen = [], set()
    for where, own in raw:
        point = {k: d for k, (_, _, d) in KEYS.items()}
        for k, v in {**fixed, **own}.items():
            point[k] = _resolve(k, _check_value(k, v, source, where if k in own else "fixed"), base)
        try:
            to_config(point).validate()
        except InputError as e:
            key = str(e.field).lstrip("-").replace("-", "_")
            at = where if key in own or key not in fixed else "fixed"
            raise InputError(f"{at}.{key}", e.value, e.accepted, source=source) from None
        # fibers are a property of the bundle: one muscle is one fiber and a cylinder has none, so
        # those points are the same run whatever "fibers" says (run once, plotted flat)
        if point["actuation"] == "single":
            point["fibers"] = 1
        elif is_cylinder(point["actuation"]):
            point["fibers"] = None
        pid = point_id(point)
        if pid not in seen:
            seen.add(pid)
            out.append(point)
    if not out:
        raise InputError("spec", spec, "at least one point ([grid] lists or [[points]])", source=source)
    return out


def load_spec(path, max_points: int | None = MAX_POINTS) -> list[dict]:
    from mckibben_biped.tools.io.files import read_text
    path = Path(path)
    text = read_text(path, "SPEC", "an existing, readable UTF-8 TOML file")
    try:
        spec = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError("TOML", str(e), "valid TOML", source=str(path)) from None
    return points_from_spec(spec, str(path), path.parent.resolve(), max_points)


def to_config(point: dict) -> RunConfig:
    # a cylinder point has no fibers (None): RunConfig keeps its default, which a cylinder ignores
    kw = {KEYS[k][0]: v for k, v in point.items() if not (k == "fibers" and v is None)}
    if "supply_Pa" in kw:
        kw["supply_Pa"] = psi_to_Pa(kw["supply_Pa"])
    return RunConfig(**kw)


def point_id(point: dict) -> str:
    """Stable over processes and machines: sha256 of the canonical JSON of the inputs."""
    canon = {}
    for k, (_, types, default) in KEYS.items():
        v = point.get(k, default)
        canon[k] = float(v) if float in types and v is not None else v
    return hashlib.sha256(json.dumps(canon, sort_keys=True).encode()).hexdigest()[:16]
