"""Rerun recordings (.rrd) of a walk: `mckibben walk --rerun`, `mckibben compare --rerun`.

On the `sim_time` timeline a recording holds:

* world/robot/<body>/<geom>: every body's geoms from the compiled model, static, in body
  coordinates; world/robot/<body> carries the body's pose (Transform3D) per 3D frame, as
  MuJoCo computed it (recording_data.fk; wxyz turned into rerun's xyzw here).
* world/muscles: one segment per muscle between two attachment points, coloured by pressure
  from 0 (blue) to the supply pressure (red); world/grf: ground reaction force arrows.
* time series, one entity per leg and quantity (series named "<joint> <signal>"):
  joints/<leg> (angle, reference), muscles/<leg>/pressure and /active_fibers (flexor,
  extensor) or cylinders/<leg>/pressure, power/<leg> (supply, throttling, mechanical);
  and ledger (cumulative J), cot/so_far, grf/vertical. <leg> is right or left.
* a default blueprint: the 3D view beside tabs of time-series panels.

What is drawn is computed in tools/recording/content.py; tools/recording/columns.py turns
log rows into rerun component columns, tools/recording/static_content.py makes what every
recording holds alike (once per process), and this module writes them, all through
`send_columns` over numpy arrays (tools/recording/cpu_sharing.py: how the writing threads
share the CPUs with the run). A `Recording` opened before a run writes the
static part and then the run's rows while the run goes on (MuJoCo releases the GIL while it
steps, so this runs on the second core); only the run's last chunk of rows, the file's
footer and the rename are left when the run ends (docs/recording.md has the figures). The file
is written atomically.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from mckibben_biped.actuators.lru_store import LruStore
from mckibben_biped.actuators.units import Pa_to_psi
from mckibben_biped.robot.run import CHUNK_STEPS, RunResult
from mckibben_biped.tools.recording import content as D
from mckibben_biped.tools.recording.columns import (FRAME_HZ, SCALAR_HZ, TIMELINE, Rows,  # noqa: F401
                                                    _rows, _stride, _xyzw)
from mckibben_biped.tools.recording.cpu_sharing import SWITCH_S, _FastSwitching, _no_wakeup_preemption  # noqa: F401
from mckibben_biped.tools.recording.static_content import APP_ID, _once, _save, _static_chunks, blueprint  # noqa: F401
from mckibben_biped.tools.recording.streams import release_closed_recordings

# While the run goes on, rows are sent in pieces of at least this much sim time. Each piece
# costs one send_columns per entity (~20, about 60 us each with rerun's own threads' work on
# the chunk it makes), whatever its length, and a piece that runs into a chunk's end makes the
# run wait for the GIL: so few pieces (a 10 s walk: at 5 s, at 9.5 s and the last chunk).
BATCH_S = 5.0


class Recording:
    """A recording written while its run goes on.

    `Recording(path, robot, config)` opens the file (a temporary name beside `path`) and
    starts a writer thread. Pass `feed` as the run's `on_chunk` (robot.run.Runner.run).
    `finish(res)` sends what is left, closes the file and renames it into place; `abort()`
    removes it. `write_rrd` opens and finishes at once, for a run that is already over.

    `release_streams=True` (off by default) sweeps rerun's list of streams as the recording
    opens, so that the threads of the recordings closed before end (tools/recording/streams.py).
    The sweep flushes, and can block on, every live stream in the process, the caller's own
    included: it is for a process the project owns (`mckibben walk/compare --rerun`, the
    bench's walk figures), not for a library caller's.

    Why the writer works the way it does: MuJoCo releases the GIL while it steps a chunk
    (~5 ms for 0.5 s of sim on the development machine), so Python on the second core is
    free then, but when the chunk ends the run's thread needs the GIL back at once. So the
    writer does one short piece of work per chunk, started by feed() just as the next chunk
    begins: the static content (blueprint, geometry, styles; made once per process), or the rows logged so
    far once there are BATCH_S of them. While a recording is open the interpreter's switch
    interval is SWITCH_S (0.1 ms) instead of 5 ms (_FastSwitching): a piece that runs past the chunk's
    end then holds the run's thread up for at most that. Knowing how long the run is
    (config.duration_s), the writer sends everything but the last chunk before the run ends,
    and leaves the last feed alone (the run's thread is still wrapping up then): when the
    run ends only its last chunk of rows, the file's footer and the rename are left.
    """

    def __init__(self, path, robot, config, every_n: int | None = None, scalar_every: int | None = None,
                 chunk_steps: int = CHUNK_STEPS, release_streams: bool = False):
        from mckibben_biped.tools.io.files import atomic_path

        self.path = Path(path)
        self.robot, self.config = robot, config
        dt = robot.model.opt.timestep
        self.every_n = every_n or _stride(dt, FRAME_HZ)
        self.scalar_every = scalar_every or _stride(dt, SCALAR_HZ)
        self.batch_rows = max(1, round(BATCH_S / dt))
        # the run's log rows, when its length is known: the writer plans its pieces by it
        self.total_rows = int(round(config.duration_s / dt)) if config.duration_s else None
        self._ctx = atomic_path(self.path, ".rrd")
        self._tmp = self._ctx.__enter__()
        self._rec = None
        self._rows = None         # Rows, made in the writer thread
        self._error = None
        self._fed = None          # the run's log so far (rows final), set by feed()
        self._final = None        # the finished run, set by finish()
        self._stop = False        # set by abort()
        self._sent = 0            # log rows sent so far
        self._chunk = chunk_steps  # log rows per chunk of the run (robot.run.Runner.chunk_steps)
        self._release_streams = release_streams
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._write, name="rrd-writer", daemon=True)
        self._switching = _FastSwitching()
        try:
            self._thread.start()
        except BaseException as e:
            self._switching.release()
            try:
                self._ctx.__exit__(type(e), e, e.__traceback__)   # removes the temporary file
            except BaseException:
                pass
            raise

    def feed(self, log_so_far: np.ndarray):
        """The run's log so far (called in the run's thread; it only hands the rows over)."""
        self._fed = log_so_far
        self._wake.set()

    def _write(self):
        _no_wakeup_preemption()   # before rerun starts its threads here: they inherit the policy
        import rerun as rr
        try:
            opening = self._opening(rr)
            while True:
                self._wake.wait()
                self._wake.clear()
                if self._stop:
                    return
                final = self._final
                if final is not None:
                    for _ in opening:
                        pass
                    self._send(rr, final.log)
                    return
                if next(opening, False):
                    continue          # one piece per chunk: this one was the opening
                log = self._fed
                if log is not None and self._due(len(log)):
                    self._send(rr, log)
                    if self.total_rows is not None and self.total_rows - self._sent <= self._chunk:
                        # only the last chunk is left: rerun encodes and writes what it holds
                        # now, while that chunk steps, so that finish() flushes one piece
                        self._rec.flush()
        except BaseException as e:   # re-raised in finish(), in the caller's thread
            self._error = e

    def _due(self, n: int) -> bool:
        """Whether to send the rows logged so far (n of them) now."""
        if n <= self._sent:
            return False
        if self.total_rows is not None:
            if n >= self.total_rows:
                return False      # the run's last feed: its thread is finishing the run; finish() sends them
            if self.total_rows - n <= self._chunk:
                return True       # one chunk to go: send the rest now, so that only that chunk is left
        return n - self._sent >= self.batch_rows

    def _opening(self, rr):
        """The static content: stream, blueprint, properties, geometry, names and styles
        (about 1 ms, most of it made once per process), after the threads of the recordings
        closed before are let go (with release_streams)."""
        if self._release_streams:
            release_closed_recordings(rr)
        rec = rr.RecordingStream(APP_ID, send_properties=False)
        _save(rec, self._tmp, self.config.actuation)
        _send_properties(rec, rr, self.config)
        rec.send_chunks(_static_chunks(rr, self.robot, self.config.actuation))
        self._rec = rec
        rec.flush()   # out of rerun's batcher now, not at the end
        yield True

    def _send(self, rr, log):
        if len(log) > self._sent:
            if self._rows is None:
                key = ("rows", id(self.robot), self.config.actuation, self.every_n, self.scalar_every)
                self._rows = _once(key, lambda: (self.robot, Rows(rr, self.robot, self.config.actuation, self.every_n,
                                                                  self.scalar_every)))
            self._rows.send(self._rec, D.LogView(self.robot, self.config, log), self._sent, len(log))
            self._sent = len(log)

    def finish(self, res: RunResult) -> Path:
        """Send the rest of the run, close the file and put it in place. Returns the path."""
        try:
            if (res.robot is not self.robot or res.config.actuation != self.config.actuation
                    or res.config.supply_Pa != self.config.supply_Pa):
                raise ValueError("Recording.finish: the run is not the one the recording was opened for")
            self._final = res
            self._wake.set()
            self._thread.join()
            if self._error is not None:
                raise self._error
            # disconnect() flushes the file sink; a separate flush() would block twice
            self._rec.disconnect()
        except BaseException as e:
            self._close(e)
            raise
        finally:
            self._switching.release()
        self._ctx.__exit__(None, None, None)
        return self.path

    def abort(self):
        """Drop the recording: no file is left behind."""
        self._close(RuntimeError("recording aborted"))

    def _close(self, exc):
        self._stop = True
        self._wake.set()
        self._thread.join()
        self._switching.release()
        if self._rec is not None:
            self._rec.disconnect()
        try:
            self._ctx.__exit__(type(exc), exc, None)
        except BaseException:
            pass


def _send_properties(rec, rr, config):
    """What run this is, readable in the viewer's recording panel and by `rr.dataframe`:
    a recording name ("walk bundle 4 fibers 300 psi") and a `run` property holding the run's
    gait, scheme, fibers, supply and its whole RunConfig as JSON (docs/formats.md). The
    property's values are made once per configuration (a RunConfig is frozen; its repr is the key): building them
    (the config as JSON, rerun's parsing of each value) was ~0.7 ms of the writer's Python per
    recording, sending them ~0.1 ms."""
    fibers = f" {config.fibers} fibers" if config.actuation == "bundle" else ""
    rec.send_recording_name(f"{config.gait} {config.actuation}{fibers} {Pa_to_psi(config.supply_Pa):g} psi")
    key = repr(config)   # not the config itself: equal configs can differ in repr (1 and 1.0, -0.0 and 0.0) and so in JSON
    prop = _PROPERTIES.get(key)
    if prop is None:
        prop = _run_property(rr, config)
        _PROPERTIES.put(key, prop, max_items=8)
    rec.send_property("run", prop)


# the `run` property's values per RunConfig, apart from static_content's store, so that
# processes that record many configurations do not push the static content out
_PROPERTIES = LruStore()


def _run_property(rr, config):
    import dataclasses
    import json

    from mckibben_biped.tools.io.run_dir import FORMAT_VERSION
    return rr.AnyValues(
        gait=str(config.gait), actuation=config.actuation, fibers=int(config.fibers),
        supply_psi=float(Pa_to_psi(config.supply_Pa)), format_version=int(FORMAT_VERSION),
        config_json=json.dumps(dataclasses.asdict(config), default=str))


def write_rrd(res: RunResult, path, every_n: int | None = None, scalar_every: int | None = None,
              release_streams: bool = False) -> Path:
    """Write a finished run as a rerun recording at `path` (atomically). Returns the path.
    every_n: log steps per 3D frame (default: FRAME_HZ); scalar_every: per time-series sample
    (default: SCALAR_HZ); release_streams: see Recording."""
    return Recording(path, res.robot, res.config, every_n, scalar_every,
                     release_streams=release_streams).finish(res)


def walk_recorded(cfg, path, progress: bool = False, release_streams: bool = False):
    """A walk with its recording written as it runs (`mckibben walk --rerun`). Returns the
    RunResult; on an error no file is left behind. release_streams: see Recording."""
    from mckibben_biped.tools import walking
    # the duration filled in as walk() fills it, so that the recording knows how long the run is
    cfg, cycle = walking.resolve(cfg)
    runner = walking.runner(cfg.model, cfg.compiled)
    rec = Recording(path, runner.robot, cfg, chunk_steps=runner.chunk_steps, release_streams=release_streams)
    try:
        res = walking.walk(cfg, progress=progress, on_chunk=rec.feed, resolved=(cfg, cycle))
    except BaseException:
        rec.abort()
        raise
    rec.finish(res)
    return res


def overhead_ratio(duration_s: float = 10.0, repeats: int = 5, gait: str = "walk",
                   actuation: str = "bundle") -> float:
    """Wall time of `walk_recorded` (what `mckibben walk --rerun` runs) over `walking.walk`,
    best of `repeats` each, alternating, in one process."""
    import tempfile

    from mckibben_biped.robot.run import RunConfig
    from mckibben_biped.tools import walking

    cfg = RunConfig(gait=gait, actuation=actuation, duration_s=duration_s)
    with tempfile.TemporaryDirectory() as d:
        walk_recorded(cfg, Path(d) / "warm.rrd", release_streams=True)   # warm: compile callbacks, import rerun
        walk_t, both_t = [], []
        for i in range(repeats):
            t0 = time.perf_counter()
            walking.walk(cfg)
            walk_t.append(time.perf_counter() - t0)
            out = Path(d) / f"bench{i}.rrd"   # a new file, as `walk --rerun` writes (see tools/bench/speed.py)
            t0 = time.perf_counter()
            walk_recorded(cfg, out, release_streams=True)
            both_t.append(time.perf_counter() - t0)
            out.unlink()
    return min(both_t) / min(walk_t)
