"""The rerun recording, read back with rerun's own reader (rerun.chunk.RrdReader)."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from mckibben_biped.gaits import JOINTS  # noqa: E402
from mckibben_biped.robot import layout as L, results  # noqa: E402
from mckibben_biped.robot.run import RunConfig  # noqa: E402
from mckibben_biped.tools import walking  # noqa: E402
from mckibben_biped.tools.recording import rrd as recording
from mckibben_biped.tools.recording import content as recording_data
from mckibben_biped.tools.recording import snapshot as recording_snapshot


def _read(path):
    """({entity: {component: values in time order, 't': seconds}}, {entity: static components})."""
    temporal, static = {}, {}
    for ch in RrdReader(str(path)).store().stream():
        rb = ch.to_record_batch()
        ent = str(ch.entity_path)
        cols = {n: (rb.column(n).cast("int64").to_pylist() if n == "sim_time" else rb.column(n).to_pylist())
                for n in rb.schema.names if n != "rerun.controls.RowId"}
        into = static if ch.is_static else temporal
        dst = into.setdefault(ent, {})
        for n, v in cols.items():
            dst.setdefault(n, []).extend(v)
    for ent, cols in temporal.items():   # chunks may come out of order: sort by time
        t = np.array(cols["sim_time"], dtype=float) / 1e9
        order = np.argsort(t, kind="stable")
        temporal[ent] = {n: [v[i] for i in order] for n, v in cols.items()}
        temporal[ent]["t"] = t[order]
    return temporal, static


@pytest.fixture(scope="module")
def run_and_rrd(tmp_path_factory):
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=2.0))
    path = tmp_path_factory.mktemp("rrd") / "walk.rrd"
    recording.write_rrd(res, path)
    temporal, static = _read(path)
    return res, path, RrdReader(str(path)), temporal, static


LEGS = ("right", "left")


def _at(temporal, ent, comp, t):
    e = temporal[ent]
    i = int(np.argmin(np.abs(e["t"] - t)))
    assert abs(e["t"][i] - t) < 1e-9, (ent, t, e["t"][i])
    return np.asarray(e[comp][i], dtype=float)


def test_entity_paths(run_and_rrd):
    res, _, _, temporal, static = run_and_rrd
    want = [f"/world/robot/{b}" for b in ("torso", "thigh_r", "shank_r", "foot_r", "thigh_l", "shank_l", "foot_l")]
    want += ["/world/muscles", "/world/grf", "/ledger", "/cot/so_far", "/grf/vertical"]
    want += [f"/joints/{leg}" for leg in LEGS] + [f"/power/{leg}" for leg in LEGS]
    want += [f"/muscles/{leg}/{s}" for leg in LEGS for s in ("pressure", "active_fibers")]
    for ent in want:
        assert ent in temporal, ent
    for g in ("torso_box", "thigh_r_geom", "foot_l_geom"):
        assert any(e.endswith("/" + g) for e in static), g
    assert "/world/floor" in static
    assert static["/muscles/right/active_fibers"]["SeriesLines:interpolation_mode"]


def test_blueprint_present(run_and_rrd):
    _, _, reader, _, _ = run_and_rrd
    assert len(reader.blueprints()) == 1
    assert reader.recordings()[0].application_id == recording.APP_ID


def test_series_equal_timeseries(run_and_rrd):
    res, _, _, temporal, _ = run_and_rrd
    cols = results.timeseries(res)
    t = cols["time_s"]
    led = recording_data.ledger_series(res)
    n = recording._stride(res.dt, recording.SCALAR_HZ)   # log steps per recorded sample
    for k in (0, 137 * n, len(t) // 2 // n * n, (len(t) - 1) // n * n):
        for leg in LEGS:
            leg_joints = [jn for jn in JOINTS if jn.endswith("_" + leg[0])]   # hip, knee, ankle
            for i, jn in enumerate(leg_joints):
                two, three = slice(2 * i, 2 * i + 2), slice(3 * i, 3 * i + 3)
                np.testing.assert_allclose(_at(temporal, f"/joints/{leg}", "Scalars:scalars", t[k])[two],
                                           [cols[f"{jn}.angle_rad"][k], cols[f"{jn}.ref_angle_rad"][k]])
                np.testing.assert_allclose(_at(temporal, f"/muscles/{leg}/pressure", "Scalars:scalars", t[k])[two],
                                           [cols[f"{jn}.flexor.pressure_Pa"][k], cols[f"{jn}.extensor.pressure_Pa"][k]])
                np.testing.assert_allclose(
                    _at(temporal, f"/muscles/{leg}/active_fibers", "Scalars:scalars", t[k])[two],
                    [cols[f"{jn}.flexor.active_fibers"][k], cols[f"{jn}.extensor.active_fibers"][k]])
                np.testing.assert_allclose(_at(temporal, f"/power/{leg}", "Scalars:scalars", t[k])[three],
                                           [cols[f"{jn}.supply_power_W"][k], cols[f"{jn}.throttling_power_W"][k],
                                            cols[f"{jn}.mechanical_power_W"][k]], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(_at(temporal, "/ledger", "Scalars:scalars", t[k]),
                                   [led[n][k] for n in ("supply", "throttling", "delivered", "mechanical_positive")])


def test_ledger_ends_at_the_run_totals(run_and_rrd):
    res = run_and_rrd[0]
    led = recording_data.ledger_series(res)
    acc = res.acc[res.active]
    for n, c in (("supply", L.A_SUPPLY), ("throttling", L.A_THROTTLING), ("delivered", L.A_DELIVERED),
                 ("mechanical_positive", L.A_MECH_POS)):
        np.testing.assert_allclose(led[n][-1], acc[:, c].sum(), rtol=1e-9, atol=1e-9)
    cot = recording_data.cot_so_far(res)
    dist = res.log[:, L.L_X] - res.log[0, L.L_X]
    assert np.all(np.isnan(cot[dist < 0.5]))


def test_foot_transform_equals_mujoco(run_and_rrd):
    res, _, _, temporal, _ = run_and_rrd
    m = res.robot.model
    d = mujoco.MjData(m)
    n = recording._stride(res.dt, recording.FRAME_HZ)     # log steps per 3D frame
    for k in (0, 37 * n, 88 * n):
        row = res.log[k]
        d.qpos[:] = 0.0
        d.qpos[0], d.qpos[1] = row[L.L_X], row[L.L_Z]
        d.qpos[2] = row[L.l_balance(res.robot.nact, m.nbody) + L.LB_PITCH]   # the torso's free pitch (rooty)
        d.qpos[res.robot.joint_qadr] = row[L.L_Q:L.L_Q + 6]
        mujoco.mj_kinematics(m, d)
        for foot in ("foot_r", "foot_l"):
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, foot)
            ent = f"/world/robot/{foot}"
            pos = _at(temporal, ent, "Transform3D:translation", row[L.L_TIME]).reshape(3)
            quat = _at(temporal, ent, "Transform3D:quaternion", row[L.L_TIME]).reshape(4)
            np.testing.assert_allclose(pos, d.xpos[b], atol=1e-6)      # stored as float32
            wxyz = d.xquat[b]
            xyzw = np.array([wxyz[1], wxyz[2], wxyz[3], wxyz[0]])
            if np.dot(quat, xyzw) < 0:
                quat = -quat
            np.testing.assert_allclose(quat, xyzw, atol=1e-6)


def test_muscles_and_grf(run_and_rrd):
    res, _, _, temporal, _ = run_and_rrd
    mus = temporal["/world/muscles"]
    assert len(mus["LineStrips3D:strips"][0]) == 12
    assert len(mus["LineStrips3D:colors"][0]) == 12
    force, point = recording_data.grf(res, slice(0, len(res.log), 40))
    # the replayed contact solve carries the robot's weight on average
    assert abs(np.mean(force[:, :, 2].sum(axis=1)) / (res.robot.mass_kg * 9.81) - 1.0) < 0.1
    assert np.all(force[:, :, 2] > -1e-6)


def test_cylinder_scheme_records(tmp_path):
    res = walking.walk(RunConfig(gait="walk", actuation="cylinder", duration_s=0.5))
    path = recording.write_rrd(res, tmp_path / "cyl.rrd")
    ents = {str(ch.entity_path) for ch in RrdReader(str(path)).store().stream()}
    assert "/cylinders/right/pressure" in ents and "/world/muscles" not in ents
    assert not list(tmp_path.glob(".cyl.rrd.*"))  # no temporary left behind


def test_snapshot_png(run_and_rrd, tmp_path):
    res = run_and_rrd[0]
    p = recording_snapshot.snapshot_png(res, 1.2, tmp_path / "snap.png")
    assert p.stat().st_size > 10_000


def _same_content(a, b):
    (ta, sa), (tb, sb) = _read(a), _read(b)
    assert set(ta) == set(tb) and set(sa) == set(sb)
    for ent, cols in tb.items():
        assert set(ta[ent]) == set(cols), ent
        for comp, v in cols.items():
            if comp != "sim_time":   # NaN (COT before 0.5 m) counts as equal
                np.testing.assert_array_equal(np.asarray(ta[ent][comp], dtype=float),
                                              np.asarray(v, dtype=float), err_msg=f"{ent} {comp}")
    return ta


def test_rows_sent_in_pieces_equal_rows_sent_at_once(run_and_rrd, tmp_path):
    res = run_and_rrd[0]
    n = len(res.log)
    for name, edges in (("whole", [0, n]), ("pieces", [0, 3, 777, 1000, 1001, n])):
        rec = rr.RecordingStream(recording.APP_ID)
        rec.save(tmp_path / f"{name}.rrd")
        for a, b in zip(edges[:-1], edges[1:]):
            recording.Rows(rr, res.robot, res.config.actuation, 20, 10).send(rec, res, a, b)
        rec.disconnect()
    got = _same_content(tmp_path / "pieces.rrd", tmp_path / "whole.rrd")
    assert len(got["/world/robot/foot_r"]["t"]) == n // 20


def test_recorded_during_the_run_equals_recorded_after(tmp_path):
    """`walk --rerun` sends the rows in pieces while the run goes on; the file holds exactly
    what one write of the finished run holds (same entities, times and values)."""
    cfg = RunConfig(gait="walk", actuation="single", duration_s=4.7)   # pieces of 2 s and a rest
    res = recording.walk_recorded(cfg, tmp_path / "during.rrd")
    assert res.config.actuation == "single"
    recording.write_rrd(res, tmp_path / "after.rrd")
    during = _same_content(tmp_path / "during.rrd", tmp_path / "after.rrd")
    assert len(RrdReader(str(tmp_path / "during.rrd")).blueprints()) == 1
    assert len(during["/joints/right"]["t"]) == round(4.7 * recording.SCALAR_HZ)


def test_rows_of_pieces_are_the_rows_of_the_whole():
    for stride in (1, 7, 10, 20):
        whole = list(range(10_000))[recording._rows(0, 10_000, stride)]
        edges = [0, 3, 500, 1999, 2000, 6001, 10_000]
        pieces = [i for a, b in zip(edges[:-1], edges[1:]) for i in range(10_000)[recording._rows(a, b, stride)]]
        assert pieces == whole


def test_abort_leaves_nothing(tmp_path):
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=1.0)
    rec = recording.Recording(tmp_path / "gone.rrd", walking.runner(None).robot, cfg)
    rec.feed(np.zeros((0, 1)))
    rec.abort()
    assert list(tmp_path.iterdir()) == []


def test_an_error_in_the_run_leaves_no_file(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("the run failed")
    monkeypatch.setattr(walking, "walk", boom)
    with pytest.raises(RuntimeError, match="the run failed"):
        recording.walk_recorded(RunConfig(gait="walk", actuation="bundle", duration_s=1.0), tmp_path / "x.rrd")
    assert list(tmp_path.iterdir()) == []


def _pieces_planned(total_rows, feeds):
    """Where a recording of a run of `total_rows` log rows would send rows, fed after each of
    `feeds` (log lengths), if every feed found the writer idle."""
    rec = recording.Recording.__new__(recording.Recording)
    rec.total_rows, rec.batch_rows = total_rows, 2000
    rec._sent, rec._chunk = 0, 500
    sent = []
    for n in feeds:
        if rec._due(n):
            sent.append(n)
            rec._sent = n
    return sent


def test_only_the_last_chunk_is_left_for_the_end_of_the_run():
    # 10 s at 1 kHz in chunks of 500: pieces of 2 s, everything but the last chunk one chunk
    # before the end, and nothing at the run's last feed (finish() sends that chunk)
    assert _pieces_planned(10_000, range(0, 10_001, 500)) == [2000, 4000, 6000, 8000, 9500]
    # a run that ends on a shorter chunk, and one whose length is not known
    assert _pieces_planned(4700, [0, 500, 1000, 1500, 2000, 2500, 3000, 3500, 4000, 4500, 4700]) == \
        [2000, 4000, 4500]
    assert _pieces_planned(None, range(0, 10_001, 500)) == [2000, 4000, 6000, 8000, 10_000]
    # feeds the writer missed (busy) change nothing: the chunk's length is the runner's
    assert _pieces_planned(10_000, [0, 500, 2000, 4000, 6000, 8000, 8500, 9000, 9500, 10_000]) == \
        [2000, 4000, 6000, 8000, 9500]


def test_switch_interval_short_while_a_recording_is_open_and_restored(tmp_path):
    import sys
    before = sys.getswitchinterval()
    seen = []
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=1.0)
    rec = recording.Recording(tmp_path / "a.rrd", walking.runner(None).robot, cfg)
    other = recording.Recording(tmp_path / "b.rrd", walking.runner(None).robot, cfg)

    def feed(log):
        seen.append(sys.getswitchinterval())
        rec.feed(log)
    rec.finish(walking.walk(cfg, on_chunk=feed))
    assert max(seen) <= recording.SWITCH_S < before
    assert sys.getswitchinterval() <= recording.SWITCH_S     # `other` is still open
    other.abort()
    assert sys.getswitchinterval() == before
    assert [p.name for p in tmp_path.iterdir()] == ["a.rrd"]


def test_the_recording_plans_by_the_runners_chunk_length(tmp_path, monkeypatch):
    """walk_recorded hands the recording the runner's chunk length (robot.run.Runner.chunk_steps),
    which _due plans the last piece by: a runner stepping other chunks is planned by its own."""
    r = walking.runner(None)
    seen = []
    real = recording.Recording.__init__

    def init(self, *a, **k):
        real(self, *a, **k)
        seen.append(self._chunk)
    monkeypatch.setattr(recording.Recording, "__init__", init)
    monkeypatch.setattr(r, "chunk_steps", 250)
    recording.walk_recorded(RunConfig(gait="walk", actuation="bundle", duration_s=0.6), tmp_path / "c.rrd")
    assert seen == [250]
    rec = recording.Recording.__new__(recording.Recording)
    rec.total_rows, rec.batch_rows, rec._sent, rec._chunk = 10_000, 20_000, 0, 250   # no piece by length
    assert [n for n in (9500, 9750) if rec._due(n)] == [9750]   # one 250-row chunk to go, not 500


def test_a_walk_recorded_in_pieces_passes_reruns_own_verify(tmp_path):
    """rerun's own checker reads the file a recording writes while its run goes on (opening,
    5 s pieces, the flush before the last chunk, the footer) and finds it sound."""
    import subprocess
    import sys
    out = recording.walk_recorded(RunConfig(gait="walk", actuation="bundle", duration_s=6.0), tmp_path / "v.rrd")
    assert not out.fell
    done = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(tmp_path / "v.rrd")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "verified without error" in done.stdout + done.stderr


@pytest.mark.skipif(not hasattr(__import__("os"), "SCHED_BATCH"), reason="SCHED_BATCH is Linux's")
def test_recording_threads_under_sched_batch_and_the_run_thread_not(tmp_path):
    """The writer thread, and rerun's file writer that it starts, run under SCHED_BATCH (they
    never preempt the run's thread on waking); the caller's thread keeps its policy."""
    import os
    import time as _time
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=1.0)
    before = os.sched_getscheduler(0)
    rec = recording.Recording(tmp_path / "a.rrd", walking.runner(None).robot, cfg)
    policies = {}

    def file_writers():
        for tid in os.listdir("/proc/self/task"):
            try:
                with open(f"/proc/self/task/{tid}/comm") as fh:
                    if fh.read().strip() == "file_writer":
                        yield int(tid)
            except FileNotFoundError:   # a thread that ended meanwhile
                pass

    def feed(log):
        rec.feed(log)
        if len(log) and not policies:
            # the writer opens the stream (and rerun starts the file sink) in its first piece of
            # work: wait for that here, the run waits meanwhile
            t_end = _time.monotonic() + 30.0
            while not list(file_writers()) and _time.monotonic() < t_end:
                _time.sleep(0.01)
            policies["writer"] = os.sched_getscheduler(rec._thread.native_id)
            policies["file_writer"] = {os.sched_getscheduler(t) for t in file_writers()}
    rec.finish(walking.walk(cfg, on_chunk=feed))
    assert policies.get("writer") == os.SCHED_BATCH
    assert policies.get("file_writer") == {os.SCHED_BATCH}
    assert os.sched_getscheduler(0) == before != os.SCHED_BATCH


def _blueprint_content(path):
    """The blueprint store of a file: sorted (kind of entity, component, value) with the ids
    that rerun draws anew for every blueprint object (views', containers') taken out."""
    import re
    reader = RrdReader(str(path))
    uuid = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
    out = []
    for ch in reader.stream(store=reader.blueprints()[0]):
        rb = ch.to_record_batch()
        kind = uuid.sub("ID", str(ch.entity_path))
        for n in rb.schema.names:
            if ":" in n and not n.endswith(("contents", "root_container")):   # those hold the ids
                out.append((kind, n, str(rb.column(n).to_pylist())))
    return sorted(out)


def test_static_content_made_once_is_what_each_recording_holds(tmp_path):
    """The blueprint, geometry and styles are made once per process and sent to every
    recording as made: a second and a third recording in the process hold the same static
    entities and the same blueprint as a file written by rerun's own save() with the blueprint
    built for it."""
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=0.6))
    for name in ("first", "second", "third"):
        recording.write_rrd(res, tmp_path / f"{name}.rrd")
    ref = rr.RecordingStream(recording.APP_ID, send_properties=False)
    ref.save(tmp_path / "ref.rrd", default_blueprint=recording.blueprint("bundle"))
    ref.disconnect()
    want = _blueprint_content(tmp_path / "ref.rrd")
    assert len(want) > 30 and any("display_name" in c and "joint angle right" in v for _, c, v in want)
    static = [_read(tmp_path / f"{name}.rrd")[1] for name in ("first", "second", "third")]
    # the static entities as rerun's log(..., static=True) writes the same archetypes, built anew
    from mckibben_biped.tools.recording import static_content as sc
    logged = rr.RecordingStream(recording.APP_ID, send_properties=False)
    logged.save(tmp_path / "logged.rrd")
    logged.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for path, arch in [*sc._static_geometry(rr, res.robot.model), *sc._static_styles(rr, res.robot, "bundle")]:
        logged.log(path, arch, static=True)
    logged.disconnect()
    ref_static = _read(tmp_path / "logged.rrd")[1]
    assert len(ref_static) > 20
    for ent, cols in ref_static.items():
        assert {c: str(v) for c, v in static[0][ent].items()} == {c: str(v) for c, v in cols.items()}, ent
    for name, st in zip(("second", "third"), static[1:]):
        assert _blueprint_content(tmp_path / f"{name}.rrd") == want, name
        assert st.keys() == static[0].keys(), name
        for ent, cols in static[0].items():
            assert {c: str(v) for c, v in st[ent].items()} == {c: str(v) for c, v in cols.items()}, (name, ent)
    assert "/world/floor" in static[2] and "/world/robot/torso/torso_box" in static[2]


def test_recording_without_rerun_internals_falls_back_to_public_save(tmp_path, monkeypatch):
    """Where rerun-sdk lacks the binding calls the cached blueprint goes through, rerun's public
    save() writes the blueprint: the file holds the same blueprint as with the cached path."""
    from mckibben_biped.tools.recording import static_content as sc
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=0.3))
    recording.write_rrd(res, tmp_path / "cached.rrd")
    want = _blueprint_content(tmp_path / "cached.rrd")
    assert len(want) > 30
    calls = []
    with monkeypatch.context() as mp:   # the bindings missing: the cached chunks are not asked for
        mp.setattr(sc, "_internals_present", lambda: False)
        mp.setattr(sc, "_blueprint_chunks", lambda a: calls.append(a))
        recording.write_rrd(res, tmp_path / "public.rrd")
    assert calls == []

    def changed(a):   # the internals there but changed (Chunk._internal gone)
        raise AttributeError("'Chunk' object has no attribute '_internal'")
    with monkeypatch.context() as mp:
        mp.setattr(sc, "_blueprint_chunks", changed)
        recording.write_rrd(res, tmp_path / "changed.rrd")
    for name in ("public", "changed"):
        assert _blueprint_content(tmp_path / f"{name}.rrd") == want, name
        assert _read(tmp_path / f"{name}.rrd")[1].keys() == _read(tmp_path / "cached.rrd")[1].keys(), name
