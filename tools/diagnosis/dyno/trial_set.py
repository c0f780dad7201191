"""Dynamometer trial sets: read and validate a folder (rig.json + one CSV per trial), write one.

rig.json:
  {"fiber": {"r0_m", "l0_m", "alpha0_deg", "blocked_force_fit": {"kind": "poly", "coef": [...]},
             "free_strain_fit": {...}, optional "fit_min_Pa", "rating_Pa"},
   "n_fibers", "fluid": "hydraulic" | "pneumatic" (optional "polytropic_index", air only), "supply_pressure_Pa",
   "trials": [{"file": "t01.csv", "split": "train" | "heldout"}, ...]}
A static force map (equilibria at held lengths, no time axis) declares "static_points" in
rig.json and drops time_s from its CSVs: see static_points.py.
CSV: header row; time_s, contraction_m, force_N, pressure_Pa, active_fibers required;
flow_m3_s, pressure_command_Pa optional; other columns are ignored with a notice.
Every bad input raises InputError naming the file and the field.

Every cell must be finite and inside its channel's physical range (LIMITS, SI): a value
outside it is a logging or units fault, never a model gap, and one such cell (a 1e308
from a failed conversion) would otherwise overflow the fits' sums of squares. The time
column must be strictly increasing at a near-uniform rate (SAMPLING), because the strain
and pressure rates are Savitzky-Golay derivatives at the median interval.
"""
from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.fiber import FiberParams, validate_fiber
from mckibben_biped.actuators.params import PolyFit
from mckibben_biped.tools.io.files import csv_table, read_json, read_text, write_json, write_text

from .nominal_model import Rig

REQUIRED = ("time_s", "contraction_m", "force_N", "pressure_Pa", "active_fibers")
OPTIONAL = ("flow_m3_s", "pressure_command_Pa")
SPLITS = ("train", "heldout")
MIN_ROWS = 32
P_ATM_PA = 101325.0

# Physical limits of each channel, SI. Far beyond any braided muscle and its rig (the
# strongest McKibben muscles pull tens of kN, hydraulic ones run below 35 MPa), so that a
# real trial never meets them; tighter, rig-relative checks follow (5 x the supply, l0,
# 3 x the bundle's blocked force). Gauge pressure cannot be below vacuum: -P_atm.
LIMITS = {
    "time_s": (-1e10, 1e10, "s (a Unix time stamp fits)"),
    "contraction_m": (-10.0, 10.0, "m"),
    "force_N": (-1e6, 1e6, "N"),
    "pressure_Pa": (-P_ATM_PA, 1e8, "Pa gauge (not below vacuum, at most 100 MPa)"),
    "pressure_command_Pa": (-P_ATM_PA, 1e8, "Pa gauge (not below vacuum, at most 100 MPa)"),
    "active_fibers": (0.0, 64.0, "fibers"),
    "flow_m3_s": (-1.0, 1.0, "m^3/s (60,000 L/min)"),
}
# Sampling: the median interval between 1 us and 10 s, a trial at most 1e6 s long, every
# interval within [0.2, 5] x the median (logger jitter and a few dropped samples pass; a
# burst of samples or a long gap means a spliced or re-timed file: resample it uniformly).
SAMPLING = {"dt_min_s": 1e-6, "dt_max_s": 10.0, "duration_max_s": 1e6, "interval_ratio": (0.2, 5.0)}


@dataclass
class Dataset:
    path: Path
    rig: Rig
    fiber: FiberParams
    raw: dict                       # rig.json as read
    trials: list                    # dicts: name, split, columns (arrays)
    notices: list = field(default_factory=list)
    static: dict | None = None      # rig.json "static_points" (static_points.py); None: time series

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
    raw = read_json(rig_path, "rig.json")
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
    if supply > kw["rating_Pa"]:
        raise InputError("supply_pressure_Pa", supply, f"<= fiber.rating_Pa = {kw['rating_Pa']:g} Pa", src,
                         "above the fiber's pressure rating")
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
    from .nominal_model import FLUIDS
    fluid = raw.get("fluid", "hydraulic")
    if fluid not in FLUIDS:
        raise InputError("fluid", fluid, " or ".join(f'"{f}"' for f in FLUIDS), src)
    kappa = 1.0
    if "polytropic_index" in raw:
        kappa = _num(raw, "polytropic_index", src)
        if not 1.0 <= kappa <= 1.4:
            raise InputError("polytropic_index", kappa, "[1, 1.4] (1 isothermal, 1.4 adiabatic air)", src)
    return fluid, kappa


def parse_column(header: list, data: list, col: str, src: str) -> np.ndarray:
    """One column of a trial CSV as floats: every cell a finite number inside LIMITS[col]."""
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
        cell = data[i][j].strip() if j < len(data[i]) else ""
        raise InputError(col, "NaN" if not cell or np.isnan(vals[i]) else vals[i],
                         "finite values", src, f"row {i + 2}")
    lo, hi, unit = LIMITS[col]
    out = (vals < lo) | (vals > hi)
    if out.any():
        i = int(np.argmax(out))
        raise InputError(col, float(vals[i]), f"[{lo:g}, {hi:g}] {unit}", src,
                         f"row {i + 2}: physically impossible, a logging or units fault")
    return vals


def check_fibers(nf: np.ndarray, rig: Rig, src: str):
    """active_fibers: whole numbers up to the rig's n_fibers (negatives are refused by LIMITS)."""
    if np.any(nf != np.round(nf)) or nf.max() > rig.n_fibers:
        i = int(np.argmax((nf != np.round(nf)) | (nf > rig.n_fibers)))
        raise InputError("active_fibers", float(nf[i]), f"integers in [0, n_fibers = {rig.n_fibers}]", src,
                         f"row {i + 2}")


def read_table(path) -> tuple[str, list, list]:
    """A trial file's (source name, header, data rows); an empty file is refused."""
    src = str(path)
    header, data = csv_table(read_text(path, "trial file", "a readable UTF-8 CSV file"), src)
    if not header:
        raise InputError("header", "empty file", "a header row then data rows", src)
    return src, header, data


def check_contraction(x: np.ndarray, rig: Rig, src: str):
    """contraction_m below the fiber's rest length in size (a larger one is in other units)."""
    if float(np.max(np.abs(x))) >= rig.l0_m:
        raise InputError("contraction_m", float(np.max(np.abs(x))), f"|l0 - l| < l0 = {rig.l0_m:g} m", src,
                         "units look wrong: is it in mm?")


def read_csv(path: Path, rig: Rig, notices: list) -> dict:
    src, header, data = read_table(path)
    for col in REQUIRED:
        if col not in header:
            raise InputError(col, "missing", f"columns {', '.join(REQUIRED)} (optional: {', '.join(OPTIONAL)})",
                             src, f"header is {','.join(header)}")
    extra = [h for h in header if h not in REQUIRED + OPTIONAL]
    if extra:
        notices.append(f"{src}: ignored columns {', '.join(extra)}")
    if len(data) < MIN_ROWS:
        raise InputError("rows", len(data), f">= {MIN_ROWS} data rows", src)
    cols = {}
    for col in REQUIRED + OPTIONAL:
        if col not in header:
            continue
        cols[col] = parse_column(header, data, col, src)
    check_sampling(cols["time_s"], src)
    check_fibers(cols["active_fibers"], rig, src)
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
    check_contraction(cols["contraction_m"], rig, src)
    check_signs(cols, rig, src, notices)
    return cols


def check_sampling(t: np.ndarray, src: str):
    """Strictly increasing times at a near-uniform rate (SAMPLING)."""
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise InputError("time_s", float(t[i]), "strictly increasing times", src, f"row {i + 2}")
    dur = float(t[-1] - t[0])
    if dur > SAMPLING["duration_max_s"]:
        raise InputError("time_s", f"a trial {dur:.4g} s long", f"<= {SAMPLING['duration_max_s']:g} s per trial",
                         src, "units look wrong: is it in ms or us?")
    med = float(np.median(d))
    if not SAMPLING["dt_min_s"] <= med <= SAMPLING["dt_max_s"]:
        raise InputError("time_s", f"median sample interval {med:.4g} s",
                         f"[{SAMPLING['dt_min_s']:g}, {SAMPLING['dt_max_s']:g}] s", src,
                         "units look wrong: is it in ms or us?" if med > SAMPLING["dt_max_s"]
                         else "units look wrong: is it in minutes or hours?")
    a, b = SAMPLING["interval_ratio"]
    odd = (d < a * med) | (d > b * med)
    if odd.any():
        i = int(np.argmax(odd)) + 1
        raise InputError("time_s", float(t[i]), f"a sample interval within [{a:g}, {b:g}] x the median "
                         f"{med:.4g} s", src, f"row {i + 2}: interval {d[i - 1]:.4g} s; resample the trial "
                         "uniformly, since the rates are derivatives at the median interval")


def check_signs(cols: dict, rig: Rig, src: str, notices: list):
    """Negated or implausible signals. A muscle only pulls and gauge pressure is >= 0 (sensor
    noise gives small negatives, so the test is on the median and on the loaded samples): a
    channel that is mostly negative was logged with the wrong sign and would be diagnosed
    as a model gap. Tension rising against pressure is flagged, not refused: a trial can
    legitimately hold pressure while the stroke changes."""
    f, p = cols["force_N"], cols["pressure_Pa"]
    for name, v in (("force_N", f), ("pressure_Pa", p)):
        scale = float(np.max(np.abs(v)))
        big = np.abs(v) > 0.05 * scale   # above the noise: the signal's sign shows
        if big.sum() >= 10 and np.mean(v[big] < 0) > 0.5:
            raise InputError(name, f"{np.mean(v[big] < 0):.0%} of the loaded samples < 0",
                             "mostly >= 0 (tension and gauge pressure)", src, "the signal looks negated")
    loaded = (cols["active_fibers"] > 0) & (p > 0.1 * rig.supply_Pa)
    if loaded.sum() >= 8 and np.std(f[loaded]) > 0 and np.std(p[loaded]) > 0:
        r = float(np.corrcoef(f[loaded], p[loaded])[0, 1])
        if r < -0.5:
            notices.append(f"{src}: force_N falls as pressure_Pa rises (correlation {r:.2f}): "
                           "is one of them negated or swapped?")
    # the most a bundle of n fibers could pull: its blocked force at the supply, with margin for
    # a load cell's dynamics; far above it is a units or scale error, not a model gap. A fiber
    # characterization (mckibben fiber fit) reads the same CSVs before any fit exists: no check.
    fcoef = getattr(rig, "fcoef", None)
    if fcoef is None:
        return
    from mckibben_biped.actuators import kernels as K
    fmax = rig.n_fibers * float(K.poly(np.asarray(fcoef, dtype=float), rig.supply_Pa))
    if fmax > 0 and float(np.max(np.abs(f))) > 3.0 * fmax:
        i = int(np.argmax(np.abs(f)))
        raise InputError("force_N", float(f[i]), f"|force| <= about {fmax:.4g} N (n_fibers x the blocked force at "
                         "supply_pressure_Pa)", src, f"row {i + 2}: implausible, units or scale wrong?")


def _contained(folder: Path, name, field: str, src: str) -> Path:
    """A trial file named in rig.json, which must resolve inside the trial-set folder: a
    dataset never makes the program read (or print a line of) a file outside it."""
    if not isinstance(name, str) or not name.strip():
        raise InputError(field, name, "a CSV file name inside the trial-set folder", src)
    root = folder.resolve()
    p = (folder / name).resolve()
    if Path(name).is_absolute() or not p.is_relative_to(root):
        raise InputError(field, name, "a file inside the trial-set folder", src,
                         "absolute paths, '..' and links leading out of the folder are refused")
    return p


def load_dataset(folder) -> Dataset:
    folder = Path(folder)
    rig, fiber, raw = load_rig(folder)
    src = rig.source
    trials_raw = raw.get("trials")
    if not isinstance(trials_raw, list) or not trials_raw:
        raise InputError("trials", trials_raw, 'a non-empty list of {"file": ..., "split": "train"|"heldout"}', src)
    from .static_points import read_static_csv, static_block
    static = static_block(raw, src)
    notices, trials = [], []
    for i, tr in enumerate(trials_raw):
        if not isinstance(tr, dict) or "file" not in tr:
            raise InputError(f"trials[{i}].file", "missing", "a CSV file name", src)
        split = tr.get("split")
        if split not in SPLITS:
            raise InputError(f"trials[{i}].split", split, '"train" or "heldout"', src)
        path = _contained(folder, tr["file"], f"trials[{i}].file", src)
        if not path.is_file():
            raise InputError(f"trials[{i}].file", str(tr["file"]), "an existing CSV file in the trial-set folder",
                             src, f"{path} does not exist")
        cols = read_static_csv(path, rig, notices) if static else read_csv(path, rig, notices)
        trials.append(dict(name=str(tr["file"]), split=split, file=str(path), **cols))
    for s in SPLITS:
        if not any(t["split"] == s for t in trials):
            raise InputError("trials", f"no {s} trial", "at least one train and one heldout trial", src)
    return Dataset(path=folder, rig=rig, fiber=fiber, raw=raw, trials=trials, notices=notices, static=static)


# --- writing -------------------------------------------------------------------------------

# the project's one atomic writer and strict JSON encoder (tools/fileio), under the names
# the diagnosis modules import
atomic_write_text = write_text
atomic_write_json = write_json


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
