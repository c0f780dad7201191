"""Robot runs with effects outside the candidate list: an `unexplained` verdict, localised.

The "real" runs come from robot_blind.make_real_run with MjSpec edits of the MJCF (a return
spring at a knee, a shorter shank), with sensor noise on the log; nothing in the diagnosis is
told what was changed. The inverse-dynamics test uses a library effect (friction loss at one
ankle) as the known answer for the localisation alone.
"""
from __future__ import annotations

import json

import pytest

from mckibben_biped.robot import model as RM
from mckibben_biped.tools.diagnosis.robot import diagnose as C
from mckibben_biped.tools.diagnosis.robot import run_folder as D
from mckibben_biped.tools.diagnosis.robot import inverse_dynamics as RID
from mckibben_biped.tools.diagnosis.robot import stance_kinematics as SK
from mckibben_biped.tools.diagnosis.robot.blind_benchmark import make_real_run
from mckibben_biped.tools.diagnosis.robot.effects import Setup


@pytest.mark.slow
def test_inverse_dynamics_residual_finds_the_joint(tmp_path):
    """Friction loss 1.5 N m at ankle_l: the swing residual is at ankle_l and nowhere else."""
    d = make_real_run(tmp_path / "fric", {"joint": "ankle_l", "friction": 1.5}, 9.0, noise_seed=5)
    log = D.load_log(d)
    pb = C.BinnedRunGap(log, None, 8)
    _, _, cols = pb.features(Setup())
    r = RID.localise(log, RM.default_model_path(), pb.n_cycles, cols)
    assert r["joint"] == "ankle_l" and r["segment"] is None
    pj = r["per_joint"]["ankle_l"]
    assert pj["rms_Nm"] == pytest.approx(1.5, rel=0.25)      # friction loss of 1.5 N m, sliding all swing
    assert pj["energy_J"] < 0                                 # it dissipates
    others = [v["chi2"] for k, v in r["per_joint"].items() if k != "ankle_l" and v["chi2"] is not None]
    assert max(others) < r["per_joint"]["ankle_l"]["chi2"] / 100


@pytest.mark.slow
def test_knee_spring_is_unexplained_at_the_knee(tmp_path):
    """A 30 N m/rad return spring at knee_l: not `none`, `unexplained` at knee_l.

    Issue 15's case was 40 N m/rad. Since the torso's pitch is free (balance in the step) and the
    retargeted gaits crouch deeper, a return spring that stiff fells the robot: 40 falls at 3.7 s,
    33 at 5.8 s (three to five cycles, the swing phases no longer repeat), 30 walks the 9 s. A
    fallen run is another question than this test's; the run's walking is checked here first."""
    d = make_real_run(tmp_path / "spring", {"spring": ("knee_l", 30.0)}, 9.0, noise_seed=5)
    assert not json.loads((d / "summary.json").read_text())["fell"]
    r = C.diagnose_run(d)
    v = r["verdict"]
    assert v != "none"
    assert v["effect"] == "unexplained" and v["joint"] == "knee_l", v
    assert r["noise_floor"]["nominal_gap_over_floor"] > 10
    assert all((c["gap_closed"] or 0) < C.EXPLAIN_MIN for c in v["best_candidates"])
    assert any(x["params_interval_95"] for x in r["ranking"] if x["fit"] == "optimised")


def _id(per):
    """A localise()-shaped block from {joint: (bins, residuals, standard errors)}."""
    return {"available": True, "per_joint": {
        jn: {"chi2": 1.0, "bins": list(b), "residual_Nm": list(x), "se_bins_Nm": list(s)} for jn, (b, x, s) in per.items()}}


def test_consistency_contradicts_a_candidate_that_needs_torque_the_log_lacks():
    """A log clean in swing (residual at its scatter) against a candidate whose replay needs 1 N m at
    knee_l: contradicted at knee_l. The same candidate against a log that needs that torque: not."""
    import numpy as np
    b = range(12)
    se = [0.25] * 12
    rng = np.random.default_rng(0)
    clean = _id({"knee_l": (b, rng.normal(0, 0.25, 12), se), "hip_l": (b, rng.normal(0, 0.25, 12), se)})
    wave = np.sin(np.linspace(0, 3, 12))
    cand = _id({"knee_l": (b, 1.0 * np.sign(wave + 0.1), se), "hip_l": (b, np.zeros(12), se)})
    c = RID.consistency(clean, cand)
    assert c["contradicted"] and c["joint"] == "knee_l"
    assert c["per_joint"]["knee_l"]["mismatch_chi2"] >= RID.ID_CHI2_MIN > c["per_joint"]["hip_l"]["mismatch_chi2"]
    needs = _id({"knee_l": (b, 1.0 * np.sign(wave + 0.1) + rng.normal(0, 0.25, 12), se),
                 "hip_l": (b, rng.normal(0, 0.25, 12), se)})
    assert not RID.consistency(needs, cand)["contradicted"]
    # no inverse dynamics (no torque columns): nothing checked, nothing contradicted
    assert RID.consistency({"available": False, "reason": "x"}, cand) == {"checked": False, "contradicted": False,
                                                                          "reason": "x"}


def test_every_in_library_case_maps_to_a_candidate_inside_its_bounds():
    """The benchmark's truth ceiling replays each generated library effect as its candidate: every
    in-library draw must name a registered candidate with values inside the candidate's bounds."""
    from mckibben_biped.tools.diagnosis.robot.blind_benchmark import cases, truth_as_candidate
    from mckibben_biped.tools.diagnosis.robot.effects import REGISTRY
    seen = set()
    for truth, kw in cases(small=False, seeds=2) + cases(small=True):
        tc = truth_as_candidate(truth, kw)
        if truth["effect"] in ("none", "unexplained"):
            assert tc is None
            continue
        eid, tgt, vals = tc
        assert eid == truth["effect"]
        REGISTRY[eid].apply(Setup(), tgt, vals)   # raises outside the bounds
        seen.add(eid)
    assert seen == set(REGISTRY)


@pytest.mark.slow
def test_longer_sole_is_unexplained_at_the_foot(tmp_path):
    """The left sole 1.28x longer, heel further back (the full benchmark's first outside-list draw
    of foot geometry, with the outside-list benchmark's noise seed for it). Library candidates
    mimic part of the gait change it makes (before the inverse-dynamics and train checks it was
    named joint_friction at knee_l, closing 0.36): it must come out `unexplained`, and since the
    inverse dynamics judges every joint's swing and finds nothing there, at the foot."""
    d = make_real_run(tmp_path / "sole", {"foot": ("l", 1.279585216915491)}, 9.0, noise_seed=1003)
    assert not json.loads((d / "summary.json").read_text())["fell"]
    r = C.diagnose_run(d)
    v = r["verdict"]
    assert v != "none" and v["effect"] == "unexplained", v
    assert v.get("segment") == "foot_l" and v["joint"] is None, v
    per = r["inverse_dynamics"]["per_joint"]
    assert all(e["chi2"] is not None and e["chi2"] < RID.ID_CHI2_MIN for e in per.values())


def _unexplained_at_segment(folder, effect, noise_seed, segment):
    """A 9 s walk of a modified model that does not fall, diagnosed: `unexplained`, placed at
    `segment` (not at a joint). Returns the diagnosis."""
    d = make_real_run(folder, effect, 9.0, noise_seed=noise_seed)
    assert not json.loads((d / "summary.json").read_text())["fell"]
    r = C.diagnose_run(d)
    v = r["verdict"]
    assert v != "none" and v["effect"] == "unexplained", v
    assert v.get("segment") == segment and v["joint"] is None, v
    return r


@pytest.mark.slow
def test_sole_moved_heelwards_is_not_explained_by_the_ground(tmp_path):
    """The left sole moved 2.2 cm heelwards (a development draw, not a benchmark case: the benchmark's
    is 3.1 cm with its own noise). `ground_compliance` closes ~0.7 of the held-out gap (it was named
    before the stance kinematics), but only the left foot's centre of pressure moved against the
    replay's: a ground effect acts on both feet alike, so `unexplained`, at foot_l."""
    r = _unexplained_at_segment(tmp_path / "sole", {"foot": ("l", 1.0, -0.022)}, 3001, "foot_l")
    cop = r["stance"]["centre_of_pressure"]
    assert cop["leg"] == "l" and cop["ratio"] >= SK.COP_RATIO_MIN
    # the list's best account passes every other check and is rejected by the stance alone
    top = r["ranking"][0]
    assert top["effect"] == "ground_compliance" and top["gap_closed"] >= C.EXPLAIN_MIN and top["significant"]
    assert top["distinct_from_nominal"]["distinct"] and not top["inverse_dynamics_check"]["contradicted"]
    assert top["stance_kinematics_check"]["contradicted"] and top["stance_kinematics_check"]["segment"] == "foot_l"


@pytest.mark.slow
def test_walking_short_shank_is_placed_at_the_shank(tmp_path):
    """shank_r 1.5 cm short walks the 9 s; its swing residual at knee_r stays under the scatter, so
    before the stance kinematics it was named `ground_compliance` (friction at its bound 0.2). The
    nominal MJCF puts the right sole ~12 mm under the floor through the right stance: `unexplained`
    at shank_r. A development draw (noise seed 3013), not a benchmark case."""
    r = _unexplained_at_segment(tmp_path / "shank", {"shorten": ("shank_r", 0.015)}, 3013, "shank_r")
    h = r["stance"]["heights"]
    assert h["leg"] == "r" and h["form"] == "length" and h["per_foot"]["r"]["mean_m"] < -0.008
    top = r["ranking"][0]
    assert top["stance_kinematics_check"]["contradicted"] and top["stance_kinematics_check"]["segment"] == "shank_r"
