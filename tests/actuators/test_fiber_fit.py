"""`fiber fit` on synthetic tester data made from the model with known parameters, and `fiber plots`."""
import json
import math

import pytest

from mckibben_biped.actuators.fiber import FiberParams
from mckibben_biped.tools.rig import fiber_tests
from mckibben_biped.tools.rig import fiber_synth
from mckibben_biped.tools.cli.main import main
from mckibben_biped.tools.diagnosis.dyno.trial_set import load_rig

TRUE = FiberParams()   # the preset fiber: the truth every synthetic set is made from
TRUTH = {"blocked_force_fit.c0": 0.0, "blocked_force_fit.c1": TRUE.blocked_force_fit.coef[1],
         "free_strain_fit.c0": TRUE.free_strain_fit.coef[0], "free_strain_fit.c1": TRUE.free_strain_fit.coef[1],
         "alpha0_deg": TRUE.alpha0_deg, "r0_m": TRUE.r0_m, "friction_slip_m_s": TRUE.friction_slip_m_s}
ZERO_NOISE = {"force_fs": 0.0, "pressure_fs": 0.0, "contraction_m": 0.0, "flow_peak": 0.0}


def _fit(folder):
    out, tests, notices = fiber_tests.fit_folder(folder)
    return out


def test_noise_free_isobaric_tests_give_the_truth(tmp_path):
    # Without noise the model is exact: every parameter back to 1e-5 relative (the blocked-force
    # intercept, truly 0, to 1e-3 N), alpha0 and r0 through the flow and the loop about virtual work,
    # the friction's slip speed from the loop's width at two sweep speeds.
    out = _fit(fiber_synth.paper_isobaric_set(tmp_path, TRUE, noise=ZERO_NOISE))
    p = out["fit"]["parameters"]
    for k, v in TRUTH.items():
        if k == "blocked_force_fit.c0":
            assert abs(p[k]["value"]) < 1e-3
        else:
            assert p[k]["value"] == pytest.approx(v, rel=1e-5), k
    assert out["fit"]["unidentifiable"] == [] and out["fit"]["held_fixed"] == {}


def test_isobaric_fit_recovers_truth_within_intervals(tmp_path):
    # Ten noisy sets (15, 45, 75 psi, the paper's levels), seven parameters each: 70 intervals at 95 %.
    # Expected misses 3.5; P(more than 9 | true coverage 95 %) = 0.4 %. No estimate may be off by 4 sd.
    # The interval must also be informative: alpha0 to +-1 deg, r0 to +-2 %.
    misses = 0
    for seed in range(10):
        out = _fit(fiber_synth.paper_isobaric_set(tmp_path / f"s{seed}", TRUE, seed=seed))
        assert out["fiber"] is not None and out["fit"]["unidentifiable"] == []
        p = out["fit"]["parameters"]
        for k, v in TRUTH.items():
            lo, hi = p[k]["ci95"]
            misses += not (lo <= v <= hi)
            assert abs(p[k]["value"] - v) < 4 * p[k]["sd"], (seed, k)
        assert p["alpha0_deg"]["ci95"][1] - p["alpha0_deg"]["ci95"][0] < 2.0
        assert (p["r0_m"]["ci95"][1] - p["r0_m"]["ci95"][0]) / TRUE.r0_m < 0.04
    assert misses <= 9


def test_stated_value_outside_the_interval_is_reported(tmp_path):
    folder = fiber_synth.paper_isobaric_set(tmp_path, TRUE, seed=3, stated=("l0_m", "alpha0_deg"))
    spec = json.loads((folder / "specimen.json").read_text())
    spec["alpha0_deg"] = 30.0   # the sheet is wrong; the data say 25
    (folder / "specimen.json").write_text(json.dumps(spec))
    a = _fit(folder)["fit"]["parameters"]["alpha0_deg"]
    assert a["source"] == "fitted" and a["stated"] == 30.0 and a["stated_within_ci95"] is False
    assert a["value"] == pytest.approx(25.0, abs=1.0)


def test_isometric_tests_flag_alpha0_and_r0(tmp_path):
    # Blocked-force test (contraction 0) and one held contraction, pressure swept: alpha0 sits in a
    # near-null direction with the free-strain fit, and no volume changes so nothing sees r0.
    folder = fiber_synth.isometric_set(tmp_path, TRUE, strain_fracs=(0.0, 0.4), seed=1)
    out = _fit(folder)
    flagged = {u["parameter"]: u for u in out["fit"]["unidentifiable"]}
    assert set(flagged) == {"alpha0_deg", "r0_m", "friction_slip_m_s"}   # nothing moves: no friction seen
    assert flagged["alpha0_deg"]["used"] == flagged["r0_m"]["used"] == "the specimen's stated value"
    assert out["fit"]["parameters"]["alpha0_deg"]["source"] == "specimen"
    # conditional on the stated alpha0 the fits are identified and right (within 4 sd)
    p = out["fit"]["parameters"]
    for k in ("blocked_force_fit.c1", "free_strain_fit.c0"):
        assert abs(p[k]["value"] - TRUTH[k]) < 4 * p[k]["sd"]
    # the block is accepted by diagnose's own trial-set reader
    rig = tmp_path / "rig"
    rig.mkdir()
    (rig / "rig.json").write_text(json.dumps({"fiber": out["fiber"], "n_fibers": 4, "supply_pressure_Pa": 6e5,
                                              "trials": []}))
    _, fiber, _ = load_rig(rig)
    assert fiber.alpha0_deg == TRUE.alpha0_deg


def test_the_verdict_comes_from_the_data_not_the_test_type(tmp_path):
    # Four held contractions spanning the stroke pin the force-strain curvature, and with it alpha0
    # (to about +-1 deg on this noise); r0 still cannot be seen without flow.
    out = _fit(fiber_synth.isometric_set(tmp_path, TRUE, strain_fracs=(0.0, 0.2, 0.4, 0.6), seed=2))
    flagged = {u["parameter"] for u in out["fit"]["unidentifiable"]}
    assert flagged == {"r0_m", "friction_slip_m_s"}
    a = out["fit"]["parameters"]["alpha0_deg"]
    assert a["source"] == "fitted" and a["ci95"][1] - a["ci95"][0] < 4.0
    assert abs(a["value"] - 25.0) < 4 * a["sd"]


def test_cli_fit_writes_block_plots_and_refuses_to_overwrite(tmp_path, capsys):
    folder = fiber_synth.paper_isobaric_set(tmp_path / "tests", TRUE, seed=5)
    js, plots = tmp_path / "fiber.json", tmp_path / "plots"
    assert main(["fiber", "fit", str(folder), "--json", str(js), "--plots", str(plots)]) == 0
    out = json.loads(js.read_text())
    assert set(out) == {"fiber", "fit"} and out["fiber"]["l0_m"] == TRUE.l0_m
    for name in ("fig4_blocked_free.png", "fig5_isobaric.png"):
        assert (plots / name).stat().st_size > 10000
    before = js.read_bytes()
    assert main(["fiber", "fit", str(folder), "--json", str(js)]) == 2
    assert js.read_bytes() == before and "--force" in capsys.readouterr().err
    # the written JSON feeds `fiber plots` (parsed by the trial-set reader)
    assert main(["fiber", "plots", "--fiber", str(js), "--out", str(tmp_path / "figs")]) == 0


def test_cli_no_block_when_alpha0_is_neither_identified_nor_stated(tmp_path, capsys):
    folder = fiber_synth.isometric_set(tmp_path / "t", TRUE, seed=1, stated=("l0_m",))
    js = tmp_path / "f.json"
    assert main(["fiber", "fit", str(folder), "--json", str(js)]) == 1
    out = json.loads(js.read_text())
    assert out["fiber"] is None and set(out["fit"]["incomplete"]) == {"alpha0_deg", "r0_m"}
    assert "no fiber block written" in capsys.readouterr().out


def test_fiber_plots_default_preset(tmp_path):
    assert main(["fiber", "plots", "--out", str(tmp_path)]) == 0
    for name in ("fig4_blocked_free.png", "fig5_isobaric.png"):
        assert (tmp_path / name).stat().st_size > 10000


def _one_line_exit_2(capsys, argv, *words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for w in words:
        assert w in err[0]


def test_bad_inputs_one_line_exit_2(tmp_path, capsys):
    folder = fiber_synth.paper_isobaric_set(tmp_path / "ok", TRUE, seed=0)
    _one_line_exit_2(capsys, ["fiber", "fit", str(tmp_path / "nope")], "TESTS")
    empty = tmp_path / "empty"
    empty.mkdir()
    _one_line_exit_2(capsys, ["fiber", "fit", str(empty)], "specimen.json")
    (empty / "specimen.json").write_text('{"l0_m": -1}')
    _one_line_exit_2(capsys, ["fiber", "fit", str(empty)], "l0_m", "(0, 5] m")
    (empty / "specimen.json").write_text('{"l0_m": 0.39}')
    _one_line_exit_2(capsys, ["fiber", "fit", str(empty)], "tests", "CSV")
    csv = folder / "isobaric_45psi.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join([lines[0]] + [lines[1].replace(lines[1].split(",")[2], "nan", 1)] + lines[2:]) + "\n")
    _one_line_exit_2(capsys, ["fiber", "fit", str(folder)], "isobaric_45psi.csv", "force_N", "row 2")
    hdr = lines[0].replace("pressure_Pa", "pressure_psi")
    csv.write_text("\n".join([hdr] + lines[1:]) + "\n")
    _one_line_exit_2(capsys, ["fiber", "fit", str(folder)], "pressure_Pa", "missing")
    _one_line_exit_2(capsys, ["fiber", "fit", str(folder), "--degree", "5"], "--degree")
    bad = tmp_path / "bad.json"
    bad.write_text('{"fiber": {"r0_m": 0.01}}')
    _one_line_exit_2(capsys, ["fiber", "plots", "--fiber", str(bad), "--out", str(tmp_path / "x")], "bad.json", "l0_m")


def test_fitted_block_closes_the_calibration_gap_in_diagnose(tmp_path):
    # The paper's workflow end to end: characterize the rig's real fiber on the tester (isobaric at
    # 0.25, 0.55, 0.85 of the rig's supply), put the fitted block in rig.json, and diagnose dyno trials
    # made with that real fiber: nothing is left to explain. Declaring the fit 12 % strong instead
    # must leave a calibration gap (so the check can fail).
    import numpy as np

    from mckibben_biped.tools.diagnosis import diagnose
    from mckibben_biped.tools.diagnosis.dyno import synthetic_trials as synth
    from mckibben_biped.tools.diagnosis.dyno.trial_set import write_dataset
    rng = np.random.default_rng(4)
    rig = synth.random_rig(rng)
    real = rig.fiber
    ps = rig.supply_Pa
    tests = {f"iso_{f:.2f}.csv": fiber_synth.isobaric(real, f * ps, rng, fs_force=float(real.blocked_force_fit(0.85 * ps)),
                                                    fs_p=0.85 * ps) for f in (0.25, 0.55, 0.85)}
    folder = fiber_synth.write_tests(tmp_path / "tests", real, tests, stated=("l0_m", "fit_min_Pa", "rating_Pa"))
    out = _fit(folder)
    assert out["fit"]["unidentifiable"] == []
    trials, _ = synth.simulate(rig, synth.design_trials(rig, rng), {}, "library", rng)
    verdicts = {}
    for name, gain in (("fitted", 1.0), ("wrong", 1.12)):
        block = dict(out["fiber"])
        block["blocked_force_fit"] = {"kind": "poly", "coef": [c * gain for c in block["blocked_force_fit"]["coef"]]}
        write_dataset(tmp_path / name, dict(rig.rig_json(), fiber=block), trials)
        verdicts[name] = diagnose(tmp_path / name)["verdict"]
    assert verdicts == {"fitted": "none", "wrong": "calibration_only"}


def test_covariance_of_a_rank_deficient_jacobian():
    # Columns: a, b, 2b (a pair the data cannot tell apart), c, and 0 (a parameter the residuals
    # ignore). The pair and the ignored parameter have no finite variance: +inf, and NaN covariances
    # (the identifiability rules then flag them). The parameters of a and c are estimable: their
    # block is the sandwich covariance of the model X = [a, b, c], whose column space is the same,
    # in closed form G X^T diag(f^2) X G n/(n - k) with G = (X^T X)^-1 and k = 3 = the rank of the
    # full Jacobian (the residuals' degrees of freedom are n - rank, not n - 5).
    import types
    import warnings

    import numpy as np

    from mckibben_biped.actuators.fiber_fit_intervals import covariance
    rng = np.random.default_rng(0)
    n = 40
    a, b, c, fun = (rng.normal(size=n) for _ in range(4))
    full = types.SimpleNamespace(jac=np.column_stack([a, b, 2.0 * b, c, np.zeros(n)]), fun=fun)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cov = covariance(full)[0]
    X = np.column_stack([a, b, c])
    G = np.linalg.inv(X.T @ X)
    ref = G @ X.T @ np.diag(fun ** 2) @ X @ G * n / (n - X.shape[1])
    est, in_ref = [0, 3], [0, 2]   # a and c in the full model and in X
    np.testing.assert_allclose(cov[np.ix_(est, est)], ref[np.ix_(in_ref, in_ref)], rtol=1e-9)
    assert ref[0, 2] != 0.0   # the off-diagonal entry compared is not trivially zero
    assert np.all(np.isinf(np.diag(cov)[[1, 2, 4]]))
    undefined = np.zeros((5, 5), dtype=bool)
    blind = [1, 2, 4]
    undefined[blind, :] = undefined[:, blind] = True
    np.fill_diagonal(undefined, False)
    assert np.array_equal(np.isnan(cov), undefined)


def test_degenerate_fit_reports_reasons_not_intervals(tmp_path, capsys):
    # Found by tests/tools/cli/test_fuzz.py: one test's contraction with its sign flipped (l - l0
    # logged instead of l0 - l). The refit conditional on the placeholder alpha0 predicts a force that
    # no parameter moves (a zero Jacobian); its covariance used to be 0/0 (NaN sd, RuntimeWarnings).
    # Only what holds for any rounding is asserted. In the refit two or three samples carry all of
    # the Jacobian, and one of them lies within ~1e-9 of the edge past which the tuned force is
    # clipped to zero: its finite-difference row is 0 for a step that raises eps_max and ~57 for one
    # that lowers it, and least_squares steps each parameter along its own sign (+ for the strain
    # fit's c0, - for its c1). Whether that row exists, and so whether the strain coefficients are
    # resolved, depends on which side of the edge the refit lands; the covariance rule itself is not
    # at stake (the null direction's load on a coefficient that row pins is ~1e-17, on one it does not
    # ~0.7; NULL_LOAD_TOL is 1e-8).
    import warnings

    folder = fiber_synth.paper_isobaric_set(tmp_path / "tests", TRUE, seed=1)
    csv = folder / "isobaric_45psi.csv"
    lines = csv.read_text().splitlines()
    col = lines[0].split(",").index("contraction_m")
    rows = [ln.split(",") for ln in lines[1:]]
    for row in rows:
        row[col] = repr(-float(row[col]))
    csv.write_text("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n")
    js = tmp_path / "f.json"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["fiber", "fit", str(folder), "--json", str(js), "--plots", str(tmp_path / "plots")]) == 1
    out = json.loads(js.read_text())
    assert out["fiber"] is None
    p = out["fit"]["parameters"]
    for k, v in p.items():   # an interval, finite and positive, or none with a reason: never NaN
        if v.get("sd") is None:   # (alpha0, r0, v_slip are held here: a reason and a source, no sd)
            assert v.get("ci95") is None and v["reason"], (k, v)
        else:
            assert math.isfinite(v["sd"]) and v["sd"] > 0 and v["ci95"] is not None, (k, v)
            assert v["ci95"][0] < v["value"] < v["ci95"][1], (k, v)
    # the blocked force's coefficients are moved only by two samples with near-parallel rows (the
    # strain fit's columns resolve the difference), so they share a null direction in any rounding
    for k in ("blocked_force_fit.c0", "blocked_force_fit.c1"):
        assert p[k]["sd"] is None and p[k]["reason"], (k, p[k])
    assert any(p[f"free_strain_fit.c{i}"]["sd"] is None for i in (0, 1))   # 4 parameters, <= 3 samples
    curves = _fit(folder)["fit"]["curves"]
    for key, curve in (("blocked_force_fit", "blocked_force_N"), ("free_strain_fit", "free_strain")):
        unseen = [i for i in (0, 1) if p[f"{key}.c{i}"]["sd"] is None]
        if unseen:   # c0 enters at every pressure, c1 at every nonzero one: unbounded over the grid
            assert key in out["fit"]["incomplete"]
            assert all(math.isinf(h) for h in curves[curve]["ci95_half"]), key
