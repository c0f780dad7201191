"""What made a sweep folder: `DIR/sweep.json`, checked before a sweep resumes in it.

A point's id hashes its spec keys only, so a folder's part files say nothing of the code or
the gait and model files that computed them. Resuming after either changed would mix rows of
two programs in one results.parquet. The manifest records
* `source_key`: actuators/jit_cache.source_key(), the hash of every .py file of the package;
* `package_data_key`: a hash of the package's other files (mjcf/biped.xml, gaits/data/...);
* `inputs`: sha256 of each gait and model file a point names (absolute path -> hash, or
  "missing"), so that a user's edited gait CSV is noticed too.
A folder holding results is resumed only when both keys match and every input file the
folder's manifest and the current spec share has the same hash (files new to the folder are
added: one folder may hold several specs' points). Otherwise the sweep is refused with one
line naming the folder, what differs and what to do; a folder with results but no manifest
(an older sweep) cannot be vouched for and is refused too. The sweep never deletes results:
`--force` does not override this refusal (it only lets a sweep start in a non-empty folder
that holds no results); a user who wants a fresh start gives another --out, or moves or
deletes the old folder themselves.

The source key is meant to be strict: an editable install edited between two sweeps is
exactly the case to refuse, since the rows before and after the edit come from different
programs.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from mckibben_biped.actuators.errors import InputError

NAME = "sweep.json"
FORMAT = 1


def package_data_key() -> str:
    """Hash of the package's files other than .py (relative paths and bytes)."""
    from mckibben_biped.actuators.jit_cache import source_roots
    h = hashlib.sha256()
    for i, root in enumerate(source_roots()):
        for f in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix not in (".py", ".pyc")
                        and "__pycache__" not in p.parts and not any(s.startswith(".") for s in p.relative_to(root).parts)):
            h.update(f"\0{i}/{f.relative_to(root).as_posix()}\0".encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:20]


def input_files(points: list[dict]) -> list[str]:
    """The gait and model files the points name (absolute paths, as spec.py resolved them)."""
    from mckibben_biped.tools.sweep.spec import GAIT_FILE_SUFFIXES
    files = set()
    for p in points:
        if p.get("model"):
            files.add(str(Path(p["model"]).absolute()))
        g = p.get("gait")
        if isinstance(g, str) and g.lower().endswith(GAIT_FILE_SUFFIXES):
            files.add(str(Path(g).absolute()))
    return sorted(files)


def _file_hash(path: str) -> str:
    from mckibben_biped.tools.io.files import sha256
    try:
        return sha256(path)
    except OSError:
        return "missing"   # such a point fails and its row says why; the manifest notes the absence


def manifest_for(points: list[dict]) -> dict:
    from mckibben_biped.actuators.jit_cache import source_key
    return {"format": FORMAT, "source_key": source_key(), "package_data_key": package_data_key(),
            "inputs": {f: _file_hash(f) for f in input_files(points)}}


def differences(old: dict, new: dict) -> list[str]:
    """What differs between a folder's manifest and the current one, in words (empty: nothing)."""
    out = []
    if old.get("format") != new["format"]:
        out.append(f"the manifest's format ({old.get('format')} there, {new['format']} now)")
    if old.get("source_key") != new["source_key"]:
        out.append(f"the package's code (source key {old.get('source_key')} there, {new['source_key']} now)")
    if old.get("package_data_key") != new["package_data_key"]:
        out.append(f"the package's model or gait data files (package_data_key {old.get('package_data_key')} "
                   f"there, {new['package_data_key']} now)")
    old_inputs = old.get("inputs") if isinstance(old.get("inputs"), dict) else {}
    changed = [f for f, h in new["inputs"].items() if f in old_inputs and old_inputs[f] != h]
    if changed:
        out.append("input file" + ("s " if len(changed) > 1 else " ") + ", ".join(changed))
    return out


def _results(out_dir: Path) -> list[Path]:
    from mckibben_biped.tools.sweep.engine import parts_dir
    parts = sorted(p for p in parts_dir(out_dir).glob("*.parquet") if not p.name.startswith("."))
    res = out_dir / "results.parquet"
    return parts + ([res] if res.exists() else [])


def claim(out_dir, points: list[dict]) -> dict:
    """Check that `out_dir` may be resumed by this code with these inputs, then record them.

    Raises InputError (and changes nothing in the folder) when its results were made by other
    code or inputs, or cannot be vouched for. Returns the manifest written."""
    from mckibben_biped.tools.io.files import read_json, to_json, write_text
    out_dir = Path(out_dir)
    new = manifest_for(points)
    results = _results(out_dir)
    path = out_dir / NAME
    old = {}
    if results:
        if path.exists():
            try:
                old = read_json(path, NAME)
            except InputError as e:
                old, diff = {}, [f"its {NAME}, which cannot be read ({e})"]
            else:
                if isinstance(old, dict):
                    diff = differences(old, new)
                else:
                    old, diff = {}, [f"its {NAME}, which holds no JSON object"]
        else:
            diff = [f"its code and inputs, which no {NAME} records (made by an older version)"]
        if diff:
            n = len(results)
            raise InputError("--out", str(out_dir), "a new folder, or a sweep folder made by this code and these inputs",
                             hint=f"its {n} result file{'s' if n != 1 else ''} differ in " + "; ".join(diff)
                             + "; nothing was changed (--force does not discard results): give another --out, "
                             "or move or delete this folder yourself to start afresh")
        kept = old.get("inputs") if isinstance(old.get("inputs"), dict) else {}
        new["inputs"] = {**kept, **new["inputs"]}
    write_text(path, to_json(new))
    return new
