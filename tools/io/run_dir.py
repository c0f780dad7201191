"""Run directories (CONVENTIONS.md): run.json, timeseries.parquet, summary.json.

Written from a finished RunResult, each file atomically; reading back validates
that the time series and run.json agree.
"""
from __future__ import annotations

import dataclasses
import json
import os
import platform
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.robot import results
from mckibben_biped.robot.run import RunResult
from mckibben_biped.tools.io.files import atomic_path, csv_table, read_json, read_text, sha256, to_json, write_json

# The version of every file this package writes (run.json, timeseries.parquet, summary.json,
# compare.json, results.parquet; docs/formats.md). Raise it when a column or key changes meaning.
# 2: run.json's config holds the supply in Pa (supply_Pa, was supply_psi) and no seed; the
# readers (robot/run.config_kwargs) still take a version-1 config.
FORMAT_VERSION = 2
PARQUET_META_VERSION = b"mckibben_biped.format_version"
PARQUET_META_RUN = b"mckibben_biped.run"
GAIT_FILE_SUFFIXES = (".csv", ".mot", ".sto")


def _file_ref(path, run_dir) -> dict:
    """A file input as run.json keeps it: its path relative to the run folder and its content hash."""
    p = Path(path).resolve()
    return {"path": os.path.relpath(p, Path(run_dir).resolve()), "sha256": sha256(p)}


def input_refs(res: RunResult, run_dir) -> dict:
    """The run's file inputs (gait, its ground reactions, the model), for replay and its check."""
    refs = {}
    g = str(res.config.gait)
    if Path(g).suffix.lower() in GAIT_FILE_SUFFIXES and Path(g).is_file():
        refs["gait"] = _file_ref(g, run_dir)
    grf = res.cycle.meta.get("grf_path") if isinstance(res.cycle.meta, dict) else None
    if grf and "gait" in refs:
        refs["grf"] = _file_ref(grf, run_dir)
    if res.robot.path and Path(str(res.robot.path)).is_file():
        refs["model"] = _file_ref(res.robot.path, run_dir)
    return refs


def resolve_input(record: dict, key: str, run_dir, source: str) -> Path | None:
    """The file run.json's inputs[key] names, relative to the run folder, checked against its hash.

    None when run.json records no such input. A missing or changed file is refused: replaying
    another gait than the one that was run would diagnose the wrong thing."""
    refs = record.get("inputs")
    if refs is None:
        return None
    if not isinstance(refs, dict):
        raise InputError("inputs", type(refs).__name__, "an object of {path, sha256} entries", source)
    ref = refs.get(key)
    if ref is None:
        return None
    if not (isinstance(ref, dict) and isinstance(ref.get("path"), str) and isinstance(ref.get("sha256"), str)):
        raise InputError(f"inputs.{key}", ref, '{"path": relative to the run folder, "sha256": hex}', source)
    p = Path(run_dir) / ref["path"]
    if not p.is_file():
        raise InputError(f"inputs.{key}.path", ref["path"], "a file that exists, relative to the run folder",
                         source, f"{p} not found")
    if sha256(p) != ref["sha256"]:
        raise InputError(f"inputs.{key}.sha256", ref["sha256"][:12] + "...", f"the content hash of {p}", source,
                         "the file changed since the run")
    return p


def run_record(res: RunResult, run_dir=None) -> dict:
    """Every input needed to replay the run."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        own = version("mckibben-biped")
    except PackageNotFoundError:
        own = "source"
    return {
        "format_version": FORMAT_VERSION,
        "config": dataclasses.asdict(res.config),
        "model_path": res.robot.path,
        "gait": {"name": res.cycle.name, "source": res.cycle.source, "period_s": res.cycle.period_s,
                 "speed_m_s": res.cycle.speed_m_s},
        "grf_path": (res.cycle.meta.get("grf_path") if isinstance(res.cycle.meta, dict) else None),
        "inputs": input_refs(res, run_dir) if run_dir is not None else {},
        "timestep_s": res.dt,
        "versions": {"mckibben-biped": own, "mujoco": mujoco.__version__, "numpy": np.__version__,
                     "python": platform.python_version()},
    }


def write_run(res: RunResult, out_dir) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cols = results.timeseries(res)
    record = run_record(res, out)
    table = pa.table({k: pa.array(np.asarray(v, dtype=np.float64)) for k, v in cols.items()})
    # the file says what it is without run.json beside it: format version and the run record
    table = table.replace_schema_metadata(parquet_metadata(record))
    with atomic_path(out / "timeseries.parquet") as tmp:
        pq.write_table(table, tmp, compression="zstd")
    write_json(out / "run.json", record)
    write_json(out / "summary.json", {"format_version": FORMAT_VERSION, **results.summary(res)})
    return out


def parquet_metadata(record: dict | None = None) -> dict:
    """Parquet key-value metadata: the format version and, for a run, its run.json record."""
    meta = {PARQUET_META_VERSION: str(FORMAT_VERSION).encode()}
    if record is not None:
        meta[PARQUET_META_RUN] = to_json(record).encode()   # the same strict encoder as run.json
    return meta


def read_parquet_metadata(path) -> dict:
    """{"format_version": int, "run": dict or None} from a Parquet file this package wrote."""
    meta = pq.read_schema(path).metadata or {}
    if PARQUET_META_VERSION not in meta:
        raise InputError("parquet metadata", sorted(k.decode(errors="replace") for k in meta),
                         f"a key {PARQUET_META_VERSION.decode()} (a file written by mckibben-biped)", str(path))
    run = meta.get(PARQUET_META_RUN)
    return {"format_version": int(meta[PARQUET_META_VERSION]), "run": json.loads(run) if run else None}


def read_run(run_dir) -> tuple[dict, dict]:
    """(run.json, columns) of a run folder; a CSV time series is accepted too."""
    d = Path(run_dir)
    rj = d / "run.json"
    if not rj.is_file():
        raise InputError("run.json", str(rj), "an existing file in the run folder", str(d))
    record = read_json(rj, "run.json")
    if not isinstance(record, dict):
        raise InputError("run.json", type(record).__name__, "a JSON object", str(rj))
    pqf, csvf = d / "timeseries.parquet", d / "timeseries.csv"
    if pqf.is_file():
        try:
            table = pq.read_table(pqf)
            cols = {k: np.asarray(v.to_numpy(), dtype=np.float64) for k, v in zip(table.column_names, table.columns)}
        except (pa.ArrowException, OSError, ValueError, TypeError) as e:
            raise InputError("timeseries.parquet", type(e).__name__, "a readable Parquet file of numeric columns",
                             str(pqf), str(e).splitlines()[0][:120] if str(e) else "") from None
    elif csvf.is_file():
        header, rows = csv_table(read_text(csvf, "timeseries.csv"), str(csvf))
        if not rows:
            raise InputError("timeseries.csv", "empty", "a header and rows", str(csvf))
        cols = {}
        for j, k in enumerate(header):
            vals = np.empty(len(rows))
            for i, r in enumerate(rows):
                try:
                    vals[i] = float(r[j]) if j < len(r) else float("nan")
                except ValueError:
                    raise InputError(f"column {k}", r[j], "numbers", str(csvf), f"line {i + 2}") from None
            cols[k] = vals
    else:
        raise InputError("timeseries", str(d), "timeseries.parquet or timeseries.csv in the run folder", str(d))
    if "time_s" not in cols:
        raise InputError("column", "time_s", "present", str(d))
    return record, cols
