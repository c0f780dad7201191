"""Parameter sweeps of `walking.walk` on Dask distributed (docs/sweep.md).

A spec (TOML) expands to points; each point is one `RunConfig`. Points run in Dask
worker *processes* (MuJoCo callbacks are process-global: never threads), results come
back to the client, which writes one Parquet part file per finished point
(`DIR/parts/<point_id>.parquet`, atomically) and consolidates them into
`DIR/results.parquet`. A rerun skips every point whose part file holds a success, so an
interrupted sweep resumes where it stopped; failed points are retried.
"""
from __future__ import annotations

import itertools
import math
import os
import sys
import threading
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.tools.sweep import manifest
from mckibben_biped.tools.sweep.figures import plot_results
from mckibben_biped.tools.sweep.spec import KEYS, load_spec, point_id, points_from_spec, to_config
from mckibben_biped.tools.io.files import atomic_path

SCHEMA = pa.schema([
    ("point_id", pa.string()),
    ("gait", pa.string()),
    ("actuation", pa.string()),
    ("fibers", pa.int64()),
    ("supply_psi", pa.float64()),
    ("duration", pa.float64()),
    ("speed_scale", pa.float64()),
    ("hysteresis_band", pa.float64()),
    ("model", pa.string()),
    ("speed", pa.float64()),
    ("boom_pitch", pa.string()),
    ("cot", pa.float64()),
    ("mechanical_cot", pa.float64()),
    ("supply_J", pa.float64()),
    ("mechanical_positive_J", pa.float64()),
    ("throttling_J", pa.float64()),
    ("distance_m", pa.float64()),
    ("duration_run_s", pa.float64()),
    ("fell", pa.bool_()),
    ("ledger_closure_rel", pa.float64()),
    ("tracking_rms_rad", pa.float64()),
    # validity (robot/validity.py)
    ("nominal_distance_m", pa.float64()),
    ("distance_ratio", pa.float64()),
    ("foot_slip_mean_m", pa.float64()),
    ("foot_slip_max_m", pa.float64()),
    ("torso_pitch_rms_deg", pa.float64()),
    ("boom_moment_rms_Nm", pa.float64()),
    ("valid", pa.bool_()),
    ("invalid_reasons", pa.string()),
    ("wall_s", pa.float64()),
    ("worker", pa.string()),
    ("error", pa.string()),
])


# ---------------------------------------------------------------- one point (on a worker)

_LOCK = threading.Lock()   # a worker with several threads still runs one walk at a time


def _blank(point: dict, error: str = "") -> dict:
    row = {f.name: None for f in SCHEMA}
    row.update(point)
    row["point_id"] = point_id(point)
    row["error"] = error
    row["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    return row


def run_point(point: dict) -> dict:
    """Run one point and return its flat row; any exception becomes the row's `error`."""
    from mckibben_biped.robot import results
    from mckibben_biped.tools import walking
    row = _blank(point)
    t0 = time.perf_counter()
    try:
        with _LOCK:
            res = walking.walk(to_config(point))
        s = results.summary(res)
        for k in ("cot", "mechanical_cot", "supply_J", "mechanical_positive_J", "throttling_J", "distance_m",
                  "ledger_closure_rel", "nominal_distance_m", "distance_ratio", "torso_pitch_rms_deg",
                  "boom_moment_rms_Nm"):
            row[k] = None if s[k] is None else float(s[k])   # cot is None for a run that went backwards
        row["foot_slip_mean_m"] = s["foot_slip_m_per_step"]["mean"]
        row["foot_slip_max_m"] = s["foot_slip_m_per_step"]["max"]
        row["valid"] = bool(s["valid"])
        row["invalid_reasons"] = "; ".join(s["invalid_reasons"])
        row["fell"] = bool(s["fell"])
        row["duration_run_s"] = float(s["duration_s"])
        tr = list(s["tracking_rms_rad"].values())
        row["tracking_rms_rad"] = float(sum(tr) / len(tr))
    except Exception as e:  # noqa: BLE001 - recorded, never raised: one bad point must not end a sweep
        row["error"] = f"{type(e).__name__}: {e}"
    row["wall_s"] = time.perf_counter() - t0
    return row


def _warm(duration: float = 0.2) -> str:
    """Load the default model and compile its callbacks in this process."""
    run_point({**{k: d for k, (_, _, d) in KEYS.items()}, "duration": duration})
    return f"{os.getpid()}"


# ---------------------------------------------------------------- storage

def parts_dir(out_dir) -> Path:
    return Path(out_dir) / "parts"


def write_part(out_dir, row: dict) -> Path:
    path = parts_dir(out_dir) / f"{row['point_id']}.parquet"
    table = pa.Table.from_pylist([row], schema=SCHEMA)
    with atomic_path(path, ".parquet") as tmp:
        pq.write_table(table, tmp)
    return path


def read_parts(out_dir) -> dict[str, dict]:
    """{point_id: row} from every part file (temporary files of an interrupted write are skipped)."""
    rows = {}
    d = parts_dir(out_dir)
    if not d.is_dir():
        return rows
    for p in sorted(d.glob("*.parquet")):
        if p.name.startswith("."):
            continue
        try:
            for r in pq.read_table(p).cast(SCHEMA).to_pylist():
                rows[r["point_id"]] = r
        except Exception:  # noqa: BLE001 - an unreadable part is simply run again
            continue
    return rows


def consolidate(out_dir, points: list[dict] | None = None) -> pa.Table:
    """Write DIR/results.parquet: the rows of `points` (spec order) or of every part file."""
    rows = read_parts(out_dir)
    if points is not None:
        ids = [point_id(p) for p in points]
        rows = {i: rows[i] for i in ids if i in rows}
    from mckibben_biped.tools.io.run_dir import parquet_metadata
    table = pa.Table.from_pylist(list(rows.values()), schema=SCHEMA)
    table = table.replace_schema_metadata(parquet_metadata())   # format version (docs/formats.md)
    with atomic_path(Path(out_dir) / "results.parquet", ".parquet") as tmp:
        pq.write_table(table, tmp)
    return table


def _restore_parts(out_dir):
    """Rows in results.parquet whose part file is gone get their part file back (nothing reruns)."""
    res = Path(out_dir) / "results.parquet"
    if not res.exists():
        return
    try:
        table = pq.read_table(res).cast(SCHEMA)
    except Exception:  # noqa: BLE001
        return
    have = read_parts(out_dir)
    for r in table.to_pylist():
        if r["point_id"] not in have:
            write_part(out_dir, r)


# ---------------------------------------------------------------- the engine

def _client(workers: int | None, address: str | None):
    """(client, cluster or None). Local: one single-threaded worker process per core."""
    from distributed import Client, LocalCluster
    if address:
        try:
            return Client(address, timeout="15s"), None
        except (OSError, TimeoutError) as e:
            raise InputError("--address", address, "a reachable Dask scheduler (tcp://host:port)",
                             hint=str(e)) from None
    # Worker processes start with SIGINT ignored (they inherit it): a Ctrl-C at the terminal
    # reaches the whole process group, and only this process should handle it (consolidate,
    # print one line), not every worker with its own traceback.
    import signal
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        cluster = LocalCluster(n_workers=max(1, int(workers or os.cpu_count() or 1)), threads_per_worker=1,
                               processes=True, dashboard_address=None, silence_logs=40)
        client = Client(cluster)
    finally:
        signal.signal(signal.SIGINT, old)
    return client, cluster


def _bar(total, enabled):
    if not enabled or not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="run", file=sys.stderr, desc="sweep")


def run_sweep(spec, out_dir, workers: int | None = None, address: str | None = None,
              progress: bool = True, retry_failed: bool = True, plots: bool = True) -> dict:
    """Run every point of `spec` (a path, a parsed dict or a list of points) not already done in `out_dir`.

    A folder whose results other code or other input files made is refused before anything in it
    changes (tools/sweep/manifest.py); nothing in a folder is ever deleted.

    Returns {"points", "skipped", "ran", "failed", "results", "plots", "wall_s"}. A KeyboardInterrupt
    consolidates what has finished and is re-raised.
    """
    t0 = time.perf_counter()
    if isinstance(spec, (str, os.PathLike)):
        points = load_spec(spec)
    elif isinstance(spec, dict):
        points = points_from_spec(spec)
    else:
        points = list(spec)
    out_dir = Path(out_dir)
    manifest.claim(out_dir, points)   # first: a refused folder is left exactly as it was
    parts_dir(out_dir).mkdir(parents=True, exist_ok=True)
    _restore_parts(out_dir)
    have = read_parts(out_dir)
    todo = [p for p in points
            if point_id(p) not in have or (retry_failed and have[point_id(p)]["error"])]
    report = {"points": len(points), "skipped": len(points) - len(todo), "ran": 0, "failed": 0}
    try:
        if todo:
            client, cluster = _client(min(workers or os.cpu_count() or 1, len(todo)), address)
            bar = _bar(len(todo), progress)
            try:
                from distributed import as_completed
                futs = {client.submit(run_point, p, pure=False, retries=0): p for p in todo}
                for fut in as_completed(futs):
                    p = futs[fut]
                    try:
                        row = fut.result()
                    except Exception as e:  # noqa: BLE001 - e.g. the worker process died
                        row = _blank(p, f"{type(e).__name__}: {e}")
                    write_part(out_dir, row)
                    report["ran"] += 1
                    if bar:
                        bar.update(1)
                    fut.release()
            finally:
                if bar:
                    bar.close()
                client.close()
                if cluster is not None:
                    cluster.close()
    finally:
        table = consolidate(out_dir, points)
    report["failed"] = sum(1 for e in table.column("error").to_pylist() if e)
    report["invalid"] = sum(1 for e, v in zip(table.column("error").to_pylist(), table.column("valid").to_pylist())
                            if not e and not v)
    report["results"] = str(out_dir / "results.parquet")
    report["plots"] = [str(p) for p in plot_results(table, out_dir)] if plots else []
    report["wall_s"] = time.perf_counter() - t0
    return report


# ---------------------------------------------------------------- scaling

def _bench_points(n: int, duration: float) -> list[dict]:
    base = {k: d for k, (_, _, d) in KEYS.items()}
    combos = itertools.cycle(itertools.product(("bundle", "single", "cylinder"), (1, 2, 4, 8),
                                               (200.0, 300.0)))
    return [{**base, "actuation": a, "fibers": f, "supply_psi": s, "duration": float(duration),
             "hysteresis_band": 0.10 + 1e-3 * i}      # distinct point_ids even when combos repeat
            for i, (a, f, s) in zip(range(n), combos)]


def _timed_batch(n_workers: int, points: list[dict], repeats: int = 3) -> dict:
    from distributed import Client, LocalCluster, wait
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=40)
    client = Client(cluster)
    try:
        client.wait_for_workers(n_workers)
        t_up = time.perf_counter()
        client.run(_warm)                    # every worker: load the model, compile the callbacks
        t_warm = time.perf_counter()
        best = math.inf
        for _ in range(max(1, int(repeats))):   # best of a few: the least disturbed batch
            t1 = time.perf_counter()
            futs = client.map(run_point, points, pure=False)
            wait(futs)
            rows = client.gather(futs)
            best = min(best, time.perf_counter() - t1)
            if _ == 0:
                t_done = time.perf_counter()     # cold: cluster start to the first batch's last result
    finally:
        client.close()
        cluster.close()
    errors = [r["error"] for r in rows if r["error"]]
    if errors:
        raise RuntimeError(f"scaling benchmark: {len(errors)} runs failed, first: {errors[0]}")
    n = len(points)
    return {"workers": n_workers,
            "cluster_start_s": t_up - t0, "warm_s": t_warm - t_up, "runs_s": best,
            "runs_per_min_warm": 60.0 * n / best,
            "runs_per_min_cold": 60.0 * n / (t_done - t0),
            "mean_run_wall_s": sum(r["wall_s"] for r in rows) / n}


def scaling_benchmark(points: int = 24, duration: float = 10.0, repeats: int = 3) -> dict:
    """Throughput at 1 and 2 local workers on the same points.

    "warm" rates exclude cluster start and the per-process model load + callback compile (each
    worker runs one short walk first) and are the best of `repeats` batches; "cold" rates include
    both (cluster start to the first batch's last result).
    Efficiency is rate2 / (2 * rate1) on the warm rates. The 1,000-point estimate uses the
    2-worker warm rate and charges each worker for the time it is held, plus one warm-up per worker.
    """
    pts = _bench_points(int(points), float(duration))
    one = _timed_batch(1, pts, repeats)
    two = _timed_batch(2, pts, repeats)
    r1, r2 = one["runs_per_min_warm"], two["runs_per_min_warm"]
    per_run_core_s = 2 * 60.0 / r2
    core_hours = (1000 * per_run_core_s + 2 * (two["cluster_start_s"] + two["warm_s"])) / 3600.0
    return {"points": len(pts), "duration_s": float(duration), "cores": os.cpu_count(),
            "one_worker": one, "two_workers": two,
            "runs_per_min_1": r1, "runs_per_min_2": r2,
            "runs_per_min_1_cold": one["runs_per_min_cold"], "runs_per_min_2_cold": two["runs_per_min_cold"],
            "scaling_efficiency": r2 / (2.0 * r1),
            "core_hours_per_1000_points": core_hours,
            "repeats": int(repeats),
            "note": "warm rates: best of `repeats` batches, excluding cluster start and per-worker compile; "
                    "cold rates: first batch, including them; "
                    f"each point simulates {float(duration):g} s of walking"}
