"""Dynamometer trial sets: read and validate a folder (rig.json + one CSV per trial), write one.

rig.json:
  {"fiber": {"r0_m", "l0_m", "alpha0_deg", "blocked_force_fit": {"kind": "poly", "coef": [...]},
             "free_strain_fit": {...}, optional "fit_min_Pa", "rating_Pa"},
   "n_fibers", "fluid": "hydraulic" | "pneumatic" (optional "polytropic_index", air only), "supply_pressure_Pa",
   "trials": [{"file": "t01.csv", "split": "train" | "heldout"}, ...]}
CSV: header row; time_s, contraction_m, force_N, pressure_Pa, active_fibers required;
flow_m3_s, pressure_command_Pa optional; other columns are ignored with a notice.
Every bad input raises InputError naming the file and the field.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.fiber import FiberParams, validate_fiber
from mckibben_biped.actuators.params import PolyFit

from .model import Rig

REQUIRED = ("time_s", "contraction_m", "force_N", "pressure_Pa", "active_fibers")
OPTIONAL = ("flow_m3_s", "pressure_command_Pa")
SPLITS = ("train", "heldout")
MIN_ROWS = 32


@dataclass
class Dataset:
    path: Path
    rig: Rig
    fiber: FiberParams
    raw: dict                       # rig.json as read
    trials: list                    # dicts: name, split, columns (arrays)
    notices: list = field(default_factory=list)

    def split(self, name: str) -> list:
        return [t for t in self.trials if t["split"] == name]


def _num(obj, key, source, prefix=""):
    name = prefix + key
    if key not in obj:
        raise InputError(name, "missing", "a number", source)
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(name, v, "a finite number", source)
    return float(v)


def load_rig(folder: Path):
    folder = Path(folder)
    rig_path = folder / "rig.json"
    if not folder.is_dir():
        raise InputError("DATASET", str(folder), "a folder holding rig.json and trial CSVs", str(folder))
    if not rig_path.is_file():
        raise InputError("rig.json", "missing", "a rig.json file in the trial-set folder", str(folder))
    src = str(rig_path)
    try:
        raw = json.loads(rig_path.read_text())
    except json.JSONDecodeError as e:
        raise InputError("rig.json", f"line {e.lineno}: {e.msg}", "valid JSON", src) from e
    if not isinstance(raw, dict):
        raise InputError("rig.json", type(raw).__name__, "a JSON object", src)
    fb = raw.get("fiber")
    if not isinstance(fb, dict):
        raise InputError("fiber", fb if fb is None else type(fb).__name__, "an object with r0_m, l0_m, "
                         "alpha0_deg, blocked_force_fit, free_strain_fit", src)
    supply = _num(raw, "supply_pressure_Pa", src)
    if supply <= 0:
        raise InputError("supply_pressure_Pa", supply, "> 0 Pa (gauge)", src)
    kw = dict(r0_m=_num(fb, "r0_m", src, "fiber."), l0_m=_num(fb, "l0_m", src, "fiber."),
              alpha0_deg=_num(fb, "alpha0_deg", src, "fiber."))
    for key in ("blocked_force_fit", "free_strain_fit"):
        if key not in fb:
            raise InputError("fiber." + key, "missing", '{"kind": "poly", "coef": [c0, c1, ...]} (P in Pa)', src)
        kw[key] = PolyFit.from_json(fb[key], "fiber." + key, src, "N" if key.startswith("blocked") else "1")
    kw["fit_min_Pa"] = _num(fb, "fit_min_Pa", src, "fiber.") if "fit_min_Pa" in fb else min(34473.8, 0.05 * supply)
    kw["rating_Pa"] = _num(fb, "rating_Pa", src, "fiber.") if "rating_Pa" in fb else 1.25 * supply
    try:
        fiber = validate_fiber(FiberParams(**kw), src)
    except InputError as e:
        if e.field.startswith("fiber."):
            raise
        raise InputError("fiber." + e.field, e.value, e.accepted, src) from e
    n = raw.get("n_fibers")
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 64:
        raise InputError("n_fibers", n, "an integer in [1, 64]", src)
    fluid, kappa = _fluid(raw, src)
    rig = Rig(r0_m=fiber.r0_m, l0_m=fiber.l0_m, alpha0_deg=fiber.alpha0_deg,
              fcoef=fiber.blocked_force_fit.as_array(), ecoef=fiber.free_strain_fit.as_array(),
              n_fibers=n, supply_Pa=supply, source=src, fluid=fluid, polytropic_index=kappa)
    return rig, fiber, raw


def _fluid(raw: dict, src: str):
    """fluid ("hydraulic" | "pneumatic") and, for air, the polytropic index (default 1, isothermal)."""
    from .model import FLUIDS
    fluid = raw.get("fluid", "hydraulic")
    if fluid not in FLUIDS:
        raise InputError("fluid", fluid, " or ".join(f'"{f}"' for f in FLUIDS), src)
    kappa = 1.0
    if "polytropic_index" in raw:
        kappa = _num(raw, "polytropic_index", src)
        if not 1.0 <= kappa <= 1.4:
            raise InputError("polytropic_index", kappa, "[1, 1.4] (1 isothermal, 1.4 adiabatic air)", src)
    return fluid, kappa


def read_csv(path: Path, rig: Rig, notices: list) -> dict:
    src = str(path)
    text = path.read_text()
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise InputError("header", "empty file", "a header row then data rows", src)
    header = [h.strip() for h in rows[0]]
    for col in REQUIRED:
        if col not in header:
            raise InputError(col, "missing", f"columns {', '.join(REQUIRED)} (optional: {', '.join(OPTIONAL)})",
                             src, f"header is {','.join(header)}")
    extra = [h for h in header if h not in REQUIRED + OPTIONAL]
    if extra:
        notices.append(f"{src}: ignored columns {', '.join(extra)}")
    data = rows[1:]
    if len(data) < MIN_ROWS:
        raise InputError("rows", len(data), f">= {MIN_ROWS} data rows", src)
    cols = {}
    for col in REQUIRED + OPTIONAL:
        if col not in header:
            continue
        j = header.index(col)
        vals = np.empty(len(data))
        for i, r in enumerate(data):
            s = r[j].strip() if j < len(r) else ""
            try:
                vals[i] = float(s) if s else math.nan
            except ValueError:
                raise InputError(col, s, "a number", src, f"row {i + 2}") from None
        bad = ~np.isfinite(vals)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(col, "NaN" if not data[i][j].strip() or np.isnan(vals[i]) else vals[i],
                             "finite values", src, f"row {i + 2}")
        cols[col] = vals
    t = cols["time_s"]
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise InputError("time_s", float(t[i]), "strictly increasing times", src, f"row {i + 2}")
    nf = cols["active_fibers"]
    if np.any(nf != np.round(nf)) or nf.min() < 0 or nf.max() > rig.n_fibers:
        i = int(np.argmax((nf != np.round(nf)) | (nf < 0) | (nf > rig.n_fibers)))
        raise InputError("active_fibers", float(nf[i]), f"integers in [0, n_fibers = {rig.n_fibers}]", src,
                         f"row {i + 2}")
    ps = rig.supply_Pa
    for col in ("pressure_Pa", "pressure_command_Pa"):
        if col not in cols:
            continue
        pmax = float(np.max(cols[col]))
        if ps > 1e5 and pmax < min(5000.0, 0.02 * ps):
            raise InputError(col, pmax, f"gauge pressure in Pa, up to supply_pressure_Pa = {ps:g}", src,
                             "units look wrong: values this small are psi or bar, not Pa "
                             "(convert with actuators.units.psi_to_Pa)")
        if pmax > 5.0 * ps:
            raise InputError(col, pmax, f"gauge pressure in Pa, up to about supply_pressure_Pa = {ps:g}", src,
                             "units look wrong: far above the supply")
    x = cols["contraction_m"]
    if float(np.max(np.abs(x))) >= rig.l0_m:
        raise InputError("contraction_m", float(np.max(np.abs(x))), f"|l0 - l| < l0 = {rig.l0_m:g} m", src,
                         "units look wrong: is it in mm?")
    return cols


def load_dataset(folder) -> Dataset:
    folder = Path(folder)
    rig, fiber, raw = load_rig(folder)
    src = rig.source
    trials_raw = raw.get("trials")
    if not isinstance(trials_raw, list) or not trials_raw:
        raise InputError("trials", trials_raw, 'a non-empty list of {"file": ..., "split": "train"|"heldout"}', src)
    notices, trials = [], []
    for i, tr in enumerate(trials_raw):
        if not isinstance(tr, dict) or "file" not in tr:
            raise InputError(f"trials[{i}].file", "missing", "a CSV file name", src)
        split = tr.get("split")
        if split not in SPLITS:
            raise InputError(f"trials[{i}].split", split, '"train" or "heldout"', src)
        path = folder / str(tr["file"])
        if not path.is_file():
            raise InputError(f"trials[{i}].file", str(tr["file"]), "an existing CSV file in the trial-set folder",
                             src, f"{path} does not exist")
        cols = read_csv(path, rig, notices)
        trials.append(dict(name=str(tr["file"]), split=split, file=str(path), **cols))
    for s in SPLITS:
        if not any(t["split"] == s for t in trials):
            raise InputError("trials", f"no {s} trial", "at least one train and one heldout trial", src)
    return Dataset(path=folder, rig=rig, fiber=fiber, raw=raw, trials=trials, notices=notices)


# --- writing -------------------------------------------------------------------------------

def atomic_write_text(path, text: str):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_json(path, obj):
    atomic_write_text(path, json.dumps(_finite(obj), indent=2, default=_jsonable, allow_nan=False) + "\n")


def _finite(o):
    """Strict JSON: non-finite floats become null."""
    if isinstance(o, dict):
        return {str(k): _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def _jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_trial_csv(path, cols: dict):
    names = [c for c in REQUIRED + OPTIONAL if c in cols] + [c for c in cols if c not in REQUIRED + OPTIONAL]
    arrs = [np.asarray(cols[c]) for c in names]
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    fmt = ["%d" if c == "active_fibers" else "%.9g" for c in names]
    rows = np.column_stack([a.astype(float) for a in arrs])
    for r in rows:
        buf.write(",".join(f % v for f, v in zip(fmt, r)) + "\n")
    atomic_write_text(path, buf.getvalue())


def write_dataset(folder, rig_json: dict, trials: list):
    """trials: dicts with file, split and the CSV columns. rig.json is written last."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for tr in trials:
        cols = {k: v for k, v in tr.items() if k not in ("file", "split")}
        write_trial_csv(folder / tr["file"], cols)
        entries.append({"file": tr["file"], "split": tr["split"]})
    atomic_write_json(folder / "rig.json", dict(rig_json, trials=entries))
    return folder
