"""`dyno profile --from-run`: a joint's requirement from a walking run, on the rig; rig = robot."""
import json

import numpy as np
import pytest

from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot.run import RunConfig
from mckibben_biped.tools.rig import dyno_from_run as D
from mckibben_biped.tools import walking
from mckibben_biped.tools.io import run_dir as run_io
from mckibben_biped.tools.cli.main import main


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs")
    out = {}
    for name, cfg in (("bundle", RunConfig(actuation="bundle", duration_s=3.0)),
                      ("cylinder", RunConfig(actuation="cylinder", duration_s=3.0)),
                      ("single", RunConfig(actuation="single", duration_s=3.0)),
                      ("backlash", RunConfig(actuation="bundle", duration_s=3.0,
                                             joint_backlash_rad=(0.0, 0.03, 0.0, 0.0, 0.0, 0.0)))):
        out[name] = run_io.write_run(walking.walk(cfg), base / name)
    return out


def test_cylinder_run_force_split_by_sign(runs):
    _, cols = run_io.read_run(runs["cylinder"])
    fl = D.extract(runs["cylinder"], "knee_r", "flexor")
    ex = D.extract(runs["cylinder"], "knee_r", "extensor")
    assert fl.source == "cylinder load cell"
    assert np.all(fl.force_N * ex.force_N == 0) and np.all(fl.force_N >= 0) and np.all(ex.force_N >= 0)
    np.testing.assert_array_equal(fl.force_N - ex.force_N, cols["knee_r.cylinder.tension_N"])
    # the two muscles of a pair: one shortens as the other lengthens, by the same stroke
    np.testing.assert_allclose(np.diff(fl.stroke_m), -np.diff(ex.stroke_m), atol=1e-12)


def test_cli_from_cylinder_run(runs, tmp_path):
    js = tmp_path / "k.json"
    assert main(["dyno", "profile", "--from-run", str(runs["cylinder"]), "--joint", "hip_l",
                 "--json", str(js), "--plots", str(tmp_path / "hip")]) == 0
    out = json.loads(js.read_text())
    assert out["actuation"] == "cylinder" and set(out["sides"]) == {"flexor", "extensor"}
    for e in out["sides"].values():
        assert "robot" not in e                      # a cylinder run has no muscle ledger to compare
        assert e["bundle_n_fibers"] == 4 and e["single"]["mechanical_positive_J"] > 0
        for k in ("single", "bundle"):
            t = e[k]
            # both closures compare independent sums (ledger.py); the rig's work is load cell x stroke rate
            assert t["ledger_closure_rel"] < 1e-9 and t["mechanical_closure_rel"] < 1e-9
            assert 0 < t["mechanical_positive_J"] < t["supply_J"] and 0 < t["efficiency"] < 1
    assert (tmp_path / "hip_fig9.png").stat().st_size > 10000


@pytest.mark.parametrize("joint", JOINTS)
def test_rig_equals_robot(runs, joint):
    # The run's muscle on the rig, commanded as the robot commanded it (torque demand / arm), with the
    # same fibers, supply, return line, valves and recruitment settings: its ledger is the robot's,
    # within 1 % (measured: below 2e-14 relative, rounding: the same component step, fed the same).
    # Both from the muscle's own logged inputs and from the encoder (strain through the geometry,
    # demand rebuilt from the allocation).
    summary = json.loads((runs["bundle"] / "summary.json").read_text())
    supply = 0.0
    for side in D.SIDES:
        for inputs in ("log", "encoder"):
            r = D.same_steps_replay(runs["bundle"], joint, side, inputs=inputs)
            assert r["inputs"] == inputs and r["run_effects_not_on_rig"] == {}
            for k, v in r["rel_diff"].items():
                assert v < 0.01, (side, inputs, k, v)
            assert r["rig"]["switches"] == r["robot"]["switches"]
            assert r["tension_max_abs_diff_N"] < 1e-6
        supply += r["rig"]["supply_J"]
    # and the per-muscle log, integrated, is the step's own ledger accumulator (summary.json)
    assert supply == pytest.approx(summary["per_joint"][joint]["supply_J"], rel=1e-9)


def test_rig_equals_robot_single_muscle_run(runs):
    # the single equivalent muscle is the one-fiber bundle: the same check holds with N = 1
    for joint in ("hip_r", "ankle_l"):
        for side in D.SIDES:
            r = D.same_steps_replay(runs["single"], joint, side)
            assert max(r["rel_diff"].values()) < 0.01 and r["rig"]["switches"] == r["robot"]["switches"]


def test_rig_equals_robot_fails_where_the_run_had_play(runs):
    # Backlash of 0.03 rad at knee_r: the encoder angle lags the joint the muscle sat on. From the
    # encoder the check must miss that joint (and say why); the other joints still agree, and the
    # muscle's own logged strain and speed still give its ledger.
    r = D.same_steps_replay(runs["backlash"], "knee_r", "extensor", inputs="encoder")
    assert "joint_backlash_rad" in r["run_effects_not_on_rig"]
    assert max(r["rel_diff"].values()) > 0.01
    assert max(D.same_steps_replay(runs["backlash"], "hip_r", "flexor", inputs="encoder")["rel_diff"].values()) < 0.01
    assert max(D.same_steps_replay(runs["backlash"], "knee_r", "extensor", inputs="log")["rel_diff"].values()) < 0.01


def test_from_run_bad_inputs(runs, tmp_path, capsys):
    def one_line(argv, *words):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        for w in words:
            assert w in err[0]
    one_line(["dyno", "profile", "--from-run", str(tmp_path / "none"), "--joint", "knee_r"], "--from-run")
    one_line(["dyno", "profile", "--from-run", str(runs["bundle"]), "--joint", "elbow"], "--joint", "knee_r")
    one_line(["dyno", "profile", "--from-run", str(runs["bundle"])], "--joint")
    one_line(["dyno", "profile", "x.csv", "--from-run", str(runs["bundle"]), "--joint", "knee_r"], "not both")
    one_line(["dyno", "profile"], "--from-run")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "run.json").write_text('{"config": {"actuation": "bundle"}}')
    (broken / "timeseries.csv").write_text("time_s,knee_r.angle_rad\n0,0\n")
    one_line(["dyno", "profile", "--from-run", str(broken), "--joint", "knee_r"], "supply_Pa")


def test_cli_all_joints_table(runs, tmp_path, capsys):
    js = tmp_path / "all.json"
    assert main(["dyno", "profile", "--from-run", str(runs["bundle"]), "--joint", "all", "--json", str(js)]) == 0
    rows = [ln for ln in capsys.readouterr().out.splitlines() if ln.split()[:1] and ln.split()[0] in JOINTS]
    assert len(rows) == 12
    out = json.loads(js.read_text())
    assert set(out["joints"]) == set(JOINTS)
    for o in out["joints"].values():
        for e in o["sides"].values():
            assert "series" not in e and max(e["rig_same_steps"]["rel_diff_vs_robot"].values()) < 0.01
