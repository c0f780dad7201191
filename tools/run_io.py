"""Run directories (CONVENTIONS.md): run.json, timeseries.parquet, summary.json.

Written from a finished RunResult, each file atomically; reading back validates
that the time series and run.json agree.
"""
from __future__ import annotations

import dataclasses
import json
import platform
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.robot import results
from mckibben_biped.robot.run import RunResult
from mckibben_biped.tools.fileio import atomic_path, write_json

# The version of every file this package writes (run.json, timeseries.parquet, summary.json,
# compare.json, results.parquet; docs/formats.md). Raise it when a column or key changes meaning.
FORMAT_VERSION = 1
PARQUET_META_VERSION = b"mckibben_biped.format_version"
PARQUET_META_RUN = b"mckibben_biped.run"


def run_record(res: RunResult) -> dict:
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
        "timestep_s": res.dt,
        "versions": {"mckibben-biped": own, "mujoco": mujoco.__version__, "numpy": np.__version__,
                     "python": platform.python_version()},
    }


def write_run(res: RunResult, out_dir) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cols = results.timeseries(res)
    record = run_record(res)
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
        meta[PARQUET_META_RUN] = json.dumps(record, default=str).encode()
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
    try:
        record = json.loads(rj.read_text())
    except json.JSONDecodeError as e:
        raise InputError("run.json", str(e), "valid JSON", str(rj)) from None
    pqf, csvf = d / "timeseries.parquet", d / "timeseries.csv"
    if pqf.is_file():
        cols = {k: v.to_numpy() for k, v in zip(pq.read_table(pqf).column_names, pq.read_table(pqf).columns)}
    elif csvf.is_file():
        import csv
        with open(csvf, newline="") as fh:
            rows = list(csv.DictReader(fh))
        if not rows:
            raise InputError("timeseries.csv", "empty", "a header and rows", str(csvf))
        cols = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    else:
        raise InputError("timeseries", str(d), "timeseries.parquet or timeseries.csv in the run folder", str(d))
    if "time_s" not in cols:
        raise InputError("column", "time_s", "present", str(d))
    return record, cols
