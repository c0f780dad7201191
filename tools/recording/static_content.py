"""What every recording holds alike, made once per process: the view coordinates, the model's
geoms, every temporal entity's names and styles (`_static_chunks`), and the default blueprint
(`blueprint`, sent through `_save`). tools/recording/rrd.py sends them to each recording.

Building rerun's archetype and blueprint objects is ~7 ms of Python per recording; sending the
finished chunks ~0.3 ms (docs/recording.md, Cost). They depend only on the robot and the
scheme, so they are built once and kept (a small least-recently-used store).
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mckibben_biped.actuators.lru_store import LruStore
from mckibben_biped.robot import results
from mckibben_biped.robot.run import is_cylinder
from mckibben_biped.tools.recording import content as D
from mckibben_biped.tools.recording.columns import _xyzw

APP_ID = "mckibben-biped"


def _static_geometry(rr, m):
    """(entity path, archetype) of every geom of the compiled model, in body coordinates."""
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        gname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
        size, pos, quat = m.geom_size[g], m.geom_pos[g], _xyzw(m.geom_quat[g])
        color = (np.asarray(m.geom_rgba[g]) * 255).round().astype(np.uint8)
        typ = m.geom_type[g]
        path = f"world/robot/{bname}/{gname}" if b > 0 else f"world/{gname}"
        rot = rr.Quaternion(xyzw=quat)
        if typ == mujoco.mjtGeom.mjGEOM_PLANE:
            hx, hy = (size[0] or 50.0), (size[1] or 50.0)
            yield path, rr.Boxes3D(half_sizes=[[hx, hy, 0.001]], centers=[pos - [0, 0, 0.001]], colors=[color],
                                   fill_mode="solid")
        elif typ == mujoco.mjtGeom.mjGEOM_BOX:
            yield path, rr.Boxes3D(half_sizes=[size], centers=[pos], quaternions=[rot], colors=[color],
                                   fill_mode="solid")
        elif typ == mujoco.mjtGeom.mjGEOM_CAPSULE or typ == mujoco.mjtGeom.mjGEOM_CYLINDER:
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, m.geom_quat[g])
            axis = R.reshape(3, 3)[:, 2]
            yield path, rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[pos - size[1] * axis],
                                      quaternions=[rot], colors=[color])
        elif typ == mujoco.mjtGeom.mjGEOM_SPHERE:
            yield path, rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], centers=[pos], colors=[color], fill_mode="solid")
        elif typ == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            yield path, rr.Ellipsoids3D(half_sizes=[size], centers=[pos], quaternions=[rot], colors=[color],
                                        fill_mode="solid")


def blueprint(actuation: str):
    """The 3D view beside tabs of time series; each tab a right-leg and a left-leg panel."""
    import rerun.blueprint as rrb

    def legs(title, path, unit):
        return [rrb.TimeSeriesView(origin=path.format(leg), name=f"{title} {leg} ({unit})") for leg, _ in D.LEGS]

    if is_cylinder(actuation):
        pressure = [rrb.Vertical(*legs("cylinder pressure", "cylinders/{}/pressure", "Pa"), name="pressure")]
    else:
        pressure = [rrb.Vertical(*legs("muscle pressure", "muscles/{}/pressure", "Pa"), name="pressure"),
                    rrb.Vertical(*legs("active fibers", "muscles/{}/active_fibers", "-"), name="fibers")]
    tabs = [rrb.Vertical(*legs("joint angle", "joints/{}", "rad"), name="joints"), *pressure,
            rrb.Vertical(*legs("power", "power/{}", "W"), name="power"),
            rrb.Vertical(rrb.TimeSeriesView(origin="ledger", name="ledger (J, cumulative)"),
                         rrb.TimeSeriesView(origin="cot", name="COT so far"),
                         rrb.TimeSeriesView(origin="grf", name="vertical GRF (N)"), name="ledger")]
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Spatial3DView(origin="world", name="robot"), rrb.Tabs(*tabs), column_shares=[1, 1]),
        collapse_panels=True)


def _static_styles(rr, robot, actuation: str):
    """(entity path, archetype): names, colours and plot styles of every temporal entity."""
    if not is_cylinder(actuation):
        yield "world/muscles", rr.LineStrips3D.from_fields(
            radii=[0.012], labels=[n for _, n in results.labels_for(robot, actuation)], show_labels=False)
    yield "world/grf", rr.Arrows3D.from_fields(colors=[[20, 160, 60]], radii=[0.01], labels=["foot_r", "foot_l"],
                                               show_labels=False)
    yield "grf/vertical", rr.SeriesLines(names=["foot_r", "foot_l"])
    for ent, (names, _, step) in D.series_layout(robot, actuation).items():
        yield ent, rr.SeriesLines(names=names, interpolation_mode="StepAfter" if step else "Linear")


# What a recording holds whatever the run, made once per process and sent to every recording
# as it is (docs/recording.md, Cost): building rerun's archetypes and blueprint objects is
# Python work of ~7 ms per recording, sending the finished chunks ~0.3 ms.
_MADE = LruStore()


def _once(key, make):
    hit = _MADE.get(key)
    if hit is None:
        hit = make()
        _MADE.put(key, hit, max_items=16)
    return hit[1]


def _static_chunks(rr, robot, actuation: str) -> list:
    """The static content as rerun chunks: view coordinates, the model's geoms, the names and
    styles of every temporal entity (one static row each, as `log(..., static=True)` writes)."""
    from rerun.chunk import Chunk

    def make():
        parts = [("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP), *_static_geometry(rr, robot.model),
                 *_static_styles(rr, robot, actuation)]
        return robot, [Chunk.from_columns(path, indexes=[], columns=[
            b.partition([len(b.as_arrow_array())]) for b in arch.as_component_batches()]) for path, arch in parts]
    return _once(("static", id(robot), actuation), make)


def _blueprint_chunks(actuation: str) -> list:
    """blueprint(actuation) as the blueprint store's chunks (rerun's own .rbl writer, read back)."""
    import tempfile

    from rerun.chunk import RrdReader

    def make():
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "blueprint.rbl"
            blueprint(actuation).save(APP_ID, path)
            reader = RrdReader(path)
            return None, [c._internal for c in reader.stream(store=reader.blueprints()[0]).to_chunks()]
    return _once(("blueprint", actuation), make)


def _save(rec, path, actuation: str):
    """rec.save(path, default_blueprint=blueprint(actuation)) with the blueprint's chunks made
    once per process: the same calls rerun's save() makes (a blueprint stream into memory, handed
    to the file sink as the default blueprint), its rows sent as made instead of built anew.
    These binding calls are not rerun's public API (rerun-sdk is pinned to 0.41.*, whose
    internals they are): where one is missing (looked up before anything is made) or its
    signature changed (a TypeError in argument binding, before anything is written to `path`),
    rerun's public save() writes the same file at the old cost.

    The blueprint stream is disconnected once the file sink has its rows: its memory sink holds
    the stream itself, so without that the stream, and its batcher and forwarding threads, lived
    as long as the process (rerun's own save() leaves them so; the sweep of
    release_closed_recordings in tools/recording/streams.py, where it is on, then ends them). It is
    disconnected too when a call after it fails and the public save() takes over."""
    try:
        import rerun_bindings as bindings
        calls = (bindings.new_blueprint, bindings.memory_recording, bindings.send_chunks, bindings.save,
                 bindings.disconnect)
    except (ImportError, AttributeError):
        calls = None
    if calls is not None:
        new_blueprint, memory_recording, send_chunks, save, disconnect = calls
        bp = None
        try:
            chunks = _blueprint_chunks(actuation)
            bp = new_blueprint(application_id=APP_ID, make_default=False, make_thread_default=False,
                               default_enabled=True)
            storage = memory_recording(recording=bp)
            send_chunks(chunks, recording=bp)
            save(path=str(path), default_blueprint=storage, recording=rec.to_native(), write_footer=True)
        except (AttributeError, TypeError):   # internals changed: nothing is written to `path` yet
            pass
        else:
            return
        finally:
            if bp is not None:   # made, whether the file sink took its rows or a call after it failed
                try:
                    disconnect(recording=bp)
                except (AttributeError, TypeError):   # changed internals must not lose the recording: its threads stay
                    pass
    rec.save(path, default_blueprint=blueprint(actuation))
