"""The Python API: one walk, or the three-scheme comparison, as calls that return results.

`walk()` and `compare()` call the same library functions as `mckibben walk` and
`mckibben compare` (tools/walking.py) and wrap what they return so that a user reads a
run by name: `res.summary` (the dict `summary.json` holds), `res.time` and
`res.series("knee_r.angle_rad")` (the columns `timeseries.parquet` holds, docs/formats.md).
Nothing here steps the simulation a second time: saving, recording and video all read
the run's one log.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
from pathlib import Path

import numpy as np

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.robot import results
from mckibben_biped.robot.run import RunConfig, RunResult


class WalkResult:
    """One finished run, read by name.

    Attributes
    ----------
    run : robot.run.RunResult
        The raw result (log array, ledger accumulators, model); other library functions
        (`tools.io.run_dir.write_run`, `tools.recording.rrd.write_rrd`, `tools.recording.video.write_video`)
        take it.
    config : RunConfig
        The configuration the run used, defaults filled in (duration, speed scale).
    """

    def __init__(self, run: RunResult):
        self.run = run
        self.config = run.config

    @functools.cached_property
    def summary(self) -> dict:
        """Totals and figures of merit, as in `summary.json` (docs/formats.md).

        Energies in J (``supply_J``, ``throttling_J``, ``delivered_J``,
        ``mechanical_positive_J``, ...), ``distance_m`` (m), ``cot`` (supply energy over
        m g d, dimensionless), ``fell`` (bool), ``ledger_closure_rel``, ``per_joint``,
        ``tracking_rms_rad``.
        """
        return results.summary(self.run)

    @functools.cached_property
    def _columns(self) -> dict:
        return results.timeseries(self.run)

    @property
    def columns(self) -> list[str]:
        """Names of every logged series, ``<thing>.<signal>_<unit>`` (SI units)."""
        return list(self._columns)

    @property
    def time(self) -> np.ndarray:
        """Simulation time of each logged row, s (one row per 1 ms physics step)."""
        return self._columns["time_s"]

    def series(self, name: str) -> np.ndarray:
        """One logged series by name, e.g. ``"knee_r.angle_rad"`` or ``"knee_r.flexor.pressure_Pa"``.

        Parameters
        ----------
        name : str
            A name from `columns`; the suffix is the SI unit (rad, rad_s, Pa, N, W, m3_s, ...).

        Returns
        -------
        numpy.ndarray
            float64, one value per row of `time`.

        Raises
        ------
        InputError
            When no series has that name (the message suggests the nearest names).
        """
        cols = self._columns
        if name not in cols:
            near = difflib.get_close_matches(name, cols, n=3)
            raise InputError("series", name, "a name in WalkResult.columns",
                             hint=f"did you mean {', '.join(near)}?" if near else "")
        return cols[name]

    def save(self, out_dir) -> Path:
        """Write the run folder (`run.json`, `timeseries.parquet`, `summary.json`); returns it."""
        from mckibben_biped.tools.io import run_dir as run_io
        return run_io.write_run(self.run, out_dir)

    def save_rerun(self, path) -> Path:
        """Write a rerun recording (.rrd) of the run (docs/recording.md)."""
        from mckibben_biped.tools.recording import rrd as recording
        return recording.write_rrd(self.run, path)

    def save_video(self, path, fps: float = 25.0, width: int = 640, height: int = 480) -> Path:
        """Render the run offscreen to an MP4 (tools/recording/video.py), from the logged poses."""
        from mckibben_biped.tools.recording import video
        return video.write_video(self.run, path, fps=fps, width=width, height=height)

    def __repr__(self):
        s = self.summary
        return (f"WalkResult({self.config.gait!r}, {self.config.actuation!r}: {s['distance_m']:.2f} m in "
                f"{s['duration_s']:.1f} s, supply {s['supply_J']:.0f} J, COT {s['cot']:.3f}, fell={s['fell']})")


class CompareResult:
    """The four schemes on one gait.

    Attributes
    ----------
    summary : dict
        What `compare.json` holds: ``schemes`` (one `WalkResult.summary` per scheme),
        ``bundle_saving_vs_cylinder_pct``, ``bundle_saving_vs_best_cylinder_pct`` (against
        ``best_cylinder``, the cylinder circuit of least supply energy) and
        ``bundle_saving_vs_single_pct`` (percent of supply energy; None unless both runs walked
        their gait: ``all_valid``, ``invalid_runs``), ``gait``, ``fibers``, ``supply_psi``,
        ``tank_Pa``, ``duration_s``.
    runs : dict[str, WalkResult]
        One result per scheme (``"cylinder"``, ``"cylinder_independent"``, ``"single"``,
        ``"bundle"``).
    """

    def __init__(self, runs: dict, summary: dict):
        self.runs = {s: WalkResult(r) for s, r in runs.items()}
        self.summary = summary

    def __getitem__(self, scheme: str) -> WalkResult:
        return self.runs[scheme]

    def __repr__(self):
        cot = ", ".join(f"{s} {r['cot']:.2f}" for s, r in self.summary["schemes"].items())
        return f"CompareResult({self.summary['gait']!r}: COT {cot})"


def _config(config: RunConfig | None, overrides: dict) -> RunConfig:
    cfg = config if config is not None else RunConfig()
    if not isinstance(cfg, RunConfig):
        raise InputError("config", type(cfg).__name__, "a RunConfig")
    bad = [k for k in overrides if k not in {f.name for f in dataclasses.fields(RunConfig)}]
    if bad:
        raise InputError("RunConfig field", bad[0], ", ".join(f.name for f in dataclasses.fields(RunConfig)))
    return dataclasses.replace(cfg, **overrides)


def walk(config: RunConfig | None = None, *, progress: bool = False, **overrides) -> WalkResult:
    """Simulate one walk: a gait played on the robot under one actuation scheme.

    Parameters
    ----------
    config : RunConfig, optional
        What to run (gait, actuation, fibers, supply pressure ``supply_Pa`` in Pa, duration in s, ...);
        the default is ``RunConfig()``: the ``walk`` gait on 4-fiber bundles at 300 psi.
    progress : bool
        Show a progress bar on a terminal.
    **overrides
        RunConfig fields replacing those of `config`, e.g. ``walk(actuation="cylinder")``.

    Returns
    -------
    WalkResult
        ``.summary`` (J, m, COT), ``.time`` (s) and ``.series(name)``.

    Raises
    ------
    InputError
        A field out of range (the message names it and the accepted range).

    Notes
    -----
    The first call in a process compiles the callbacks (about 2 s); later runs on the same
    model reuse them. MuJoCo's callbacks are process-global, so run walks in parallel in
    processes, never threads (`mckibben sweep` does).
    """
    from mckibben_biped.tools import walking
    return WalkResult(walking.walk(_config(config, overrides), progress=progress))


def compare(config: RunConfig | None = None, *, progress: bool = False, **overrides) -> CompareResult:
    """Run the gait under the cylinder, the single muscle and the bundle; compare their energy.

    Parameters
    ----------
    config : RunConfig, optional
        The base configuration; its ``actuation`` is replaced by each scheme in turn.
    progress : bool
        Show a progress bar on a terminal.
    **overrides
        RunConfig fields replacing those of `config`.

    Returns
    -------
    CompareResult
        ``.summary`` (what `compare.json` holds: per-scheme supply J and COT, savings in %)
        and ``.runs`` (one WalkResult per scheme).
    """
    from mckibben_biped.tools import walking
    runs, out = walking.compare(_config(config, overrides), progress=progress)
    return CompareResult(runs, out)
