"""Parameter sweeps of `walking.walk` on Dask distributed (docs/sweep.md).

A spec (TOML) expands to points; each point is one `RunConfig`. Points run in Dask
worker *processes* (MuJoCo callbacks are process-global: never threads), results come
back to the client, which writes one Parquet part file per finished point
(`DIR/parts/<point_id>.parquet`, atomically) and consolidates them into
`DIR/results.parquet`. A rerun skips every point whose part file holds a success, so an
interrupted sweep resumes where it stopped; failed points are retried.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
import threading
import time
import tomllib
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.units import Pa_to_psi, psi_to_Pa
from mckibben_biped.robot.run import RunConfig, is_cylinder
from mckibben_biped.tools.io.files import atomic_path, save_figure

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


# ---------------------------------------------------------------- spec -> points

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
        if k not in TABLES:
            raise InputError(k, spec[k], "tables [grid], [fixed], [[points]]", source=source, hint="unknown table")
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


# ---------------------------------------------------------------- plots

def pareto_front(xs, ys) -> list[int]:
    """Indices of the points not dominated when minimising both x and y, sorted by x."""
    order = sorted(range(len(xs)), key=lambda i: (xs[i], ys[i]))
    front, best = [], math.inf
    for i in order:
        if ys[i] < best:
            front.append(i)
            best = ys[i]
    return front


def plot_results(table: pa.Table, out_dir) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # only runs that walked their gait carry a cost of transport worth plotting
    rows = [r for r in table.to_pylist() if not r["error"] and r["cot"] is not None and math.isfinite(r["cot"])
            and r.get("valid", True)]
    out_dir = Path(out_dir)
    paths = []
    # COT against fibers, one line per (actuation, supply); mean over any other varied keys
    fig, ax = plt.subplots(figsize=(7, 4.5))
    groups: dict = {}
    flat: dict = {}   # the cylinder and the single muscle have no fiber count: one level each
    for r in rows:
        if r["actuation"] == "bundle":
            groups.setdefault((r["actuation"], r["supply_psi"]), {}).setdefault(r["fibers"], []).append(r["cot"])
        else:
            flat.setdefault((r["actuation"], r["supply_psi"]), []).append(r["cot"])
    for (act, psi), byf in sorted(groups.items()):
        f = sorted(byf)
        ax.plot(f, [sum(byf[x]) / len(byf[x]) for x in f], "o-", label=f"{act}, {psi:g} psi")
    xs = sorted({f for byf in groups.values() for f in byf}) or [1]
    for (act, psi), cots in sorted(flat.items()):
        ax.hlines(sum(cots) / len(cots), xs[0] - 0.3, xs[-1] + 0.3, linestyles="--",
                  colors="grey" if is_cylinder(act) else "k", label=f"{act} (no fibers), {psi:g} psi")
    ax.set_xticks(xs)
    ax.set_xlabel("fibers per bundle")
    ax.set_ylabel("cost of transport (supply)")
    ax.set_title("COT against fibers")
    if groups:
        ax.legend(fontsize=8)
    p = out_dir / "cot_vs_fibers.png"
    save_figure(fig, p)
    paths.append(p)
    # Pareto front: COT against mean tracking error, fallen runs marked and excluded from the front
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ok = [r for r in rows if not r["fell"] and r["tracking_rms_rad"] is not None]
    fell = [r for r in rows if r["fell"]]
    ax.scatter([r["tracking_rms_rad"] for r in ok], [r["cot"] for r in ok], s=18, label="runs")
    if fell:
        ax.scatter([r["tracking_rms_rad"] for r in fell], [r["cot"] for r in fell], marker="x", c="grey",
                   label="fell")
    if ok:
        xs, ys = [r["tracking_rms_rad"] for r in ok], [r["cot"] for r in ok]
        fr = pareto_front(xs, ys)
        ax.step([xs[i] for i in fr], [ys[i] for i in fr], "r-", where="post", label="Pareto front")
        ax.scatter([xs[i] for i in fr], [ys[i] for i in fr], c="r", s=30, zorder=3)
    ax.set_xlabel("tracking error, mean RMS over joints (rad)")
    ax.set_ylabel("cost of transport (supply)")
    ax.set_title("COT against tracking error")
    if rows:
        ax.legend(fontsize=8)
    p = out_dir / "pareto.png"
    save_figure(fig, p)
    paths.append(p)
    return paths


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
