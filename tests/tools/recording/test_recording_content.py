"""What a recording holds: its entities, series, ledger, transforms, muscles and forces, read back
with rerun's own reader and checked against the run's log and MuJoCo."""
from __future__ import annotations

import pytest

rr = pytest.importorskip("rerun")
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402
from rrd_files import LEGS, at  # noqa: E402

from mckibben_biped.gaits import JOINTS  # noqa: E402
from mckibben_biped.robot import layout as L, results  # noqa: E402
from mckibben_biped.robot.run import RunConfig  # noqa: E402
from mckibben_biped.tools import walking  # noqa: E402
from mckibben_biped.tools.recording import content as recording_data  # noqa: E402
from mckibben_biped.tools.recording import rrd as recording  # noqa: E402
from mckibben_biped.tools.recording import snapshot as recording_snapshot  # noqa: E402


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
                np.testing.assert_allclose(at(temporal, f"/joints/{leg}", "Scalars:scalars", t[k])[two],
                                           [cols[f"{jn}.angle_rad"][k], cols[f"{jn}.ref_angle_rad"][k]])
                np.testing.assert_allclose(at(temporal, f"/muscles/{leg}/pressure", "Scalars:scalars", t[k])[two],
                                           [cols[f"{jn}.flexor.pressure_Pa"][k], cols[f"{jn}.extensor.pressure_Pa"][k]])
                np.testing.assert_allclose(
                    at(temporal, f"/muscles/{leg}/active_fibers", "Scalars:scalars", t[k])[two],
                    [cols[f"{jn}.flexor.active_fibers"][k], cols[f"{jn}.extensor.active_fibers"][k]])
                np.testing.assert_allclose(at(temporal, f"/power/{leg}", "Scalars:scalars", t[k])[three],
                                           [cols[f"{jn}.supply_power_W"][k], cols[f"{jn}.throttling_power_W"][k],
                                            cols[f"{jn}.mechanical_power_W"][k]], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(at(temporal, "/ledger", "Scalars:scalars", t[k]),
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
            pos = at(temporal, ent, "Transform3D:translation", row[L.L_TIME]).reshape(3)
            quat = at(temporal, ent, "Transform3D:quaternion", row[L.L_TIME]).reshape(4)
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


def test_grf_arrows_are_the_forces_at_their_rows(run_and_rrd):
    """The recorded arrows are content.grf() at the 25 Hz rows, computed there on its own (the
    recording takes the feet's poses from its 50 Hz frames instead): the same float32 values,
    bit for bit, at the same times, in the file written in one piece (run_and_rrd)."""
    res, path, _, temporal, _ = run_and_rrd
    rows = slice(0, len(res.log), 40)
    force, point = recording_data.grf(res, rows)
    gone = np.isnan(point)
    want_origin = np.where(gone, 0.0, point).astype(np.float32)
    want_vec = np.where(gone, 0.0, force * recording_data.GRF_SCALE_M_PER_N).astype(np.float32)
    t = results.time_s(res.log)[rows]
    assert np.any(gone) and not np.all(gone)
    g = temporal["/world/grf"]
    np.testing.assert_allclose(g["t"], t, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(np.asarray(g["Arrows3D:origins"], dtype=np.float32), want_origin)
    np.testing.assert_array_equal(np.asarray(g["Arrows3D:vectors"], dtype=np.float32), want_vec)
    np.testing.assert_array_equal(np.asarray(temporal["/grf/vertical"]["Scalars:scalars"]), force[:, :, 2])


def test_run_property_is_the_config(run_and_rrd, tmp_path):
    """The `run` property (made once per configuration) holds this run's config as JSON, in a
    second recording of the same config as in the first, and not another config's."""
    import json
    from rrd_files import read
    res, path, _, _, static = run_and_rrd

    def run_property(st):
        (ent,) = [e for e in st if e.endswith("/run") and "propert" in e]
        return {c.split(":")[-1]: v for c, v in st[ent].items()}
    first = run_property(static)
    assert json.loads(first["config_json"][0][0])["duration_s"] == 2.0
    recording.write_rrd(res, tmp_path / "again.rrd")
    assert {c: str(v) for c, v in run_property(read(tmp_path / "again.rrd")[1]).items()} == \
        {c: str(v) for c, v in first.items()}
    other = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=1.0))
    recording.write_rrd(other, tmp_path / "other.rrd")
    assert json.loads(run_property(read(tmp_path / "other.rrd")[1])["config_json"][0][0])["duration_s"] == 1.0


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
