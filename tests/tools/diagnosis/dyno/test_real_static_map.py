"""Real measured data: the static force map of a Festo DMSP-10-250 (Martens & Boblan, Actuators
2017, 6(4), 33, Appendix A2), packaged inside mckibben_biped, diagnosed as static points.

What is checked could fail: the data load from the installed package (not from ../shared or
the test tree), the set is accepted as pneumatic static points, every rate-dependent candidate is
untestable and none is ranked, the verdict is not `none` on a gap far above the floor, and
no time-series bin (speed, direction, frequency) appears in `where`.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import mckibben_biped
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.tools.diagnosis.dyno import martens_boblan as MB
from mckibben_biped.tools.diagnosis.dyno.diagnose import diagnose

RATE_EFFECTS = {"braid_friction", "viscous_damping", "sensor_delay", "fluid_compressibility", "valve_dynamics"}


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    d = tmp_path_factory.mktemp("dmsp") / "set"
    MB.write_trial_set(d)
    return diagnose(d), d


def test_map_is_packaged_inside_the_package():
    """The map is package data of mckibben_biped.tools.diagnosis.dyno (importlib.resources finds it
    there, and pyproject's package-data, which decides what a wheel carries, names it in its data
    folder's entry), and the loader reads that file, not a copy under ../shared or tests/."""
    import fnmatch
    import importlib.resources
    import tomllib
    rel = "data/martens_boblan_2017/dmsp_10_250_force_map.csv"
    res = importlib.resources.files("mckibben_biped.tools.diagnosis.dyno").joinpath(rel)
    assert res.is_file()
    assert Path(str(res)).resolve() == MB.DATA.resolve()
    assert "shared" not in MB.DATA.parts and "tests" not in MB.DATA.parts
    pyproject = Path(__file__).resolve().parents[4] / "pyproject.toml"
    # the data folder is a package of its own for setuptools (pyproject lists it)
    pats = tomllib.loads(pyproject.read_text())["tool"]["setuptools"]["package-data"][
        "mckibben_biped.tools.diagnosis.dyno.data.martens_boblan_2017"]
    assert any(fnmatch.fnmatch(Path(rel).name, p) for p in pats), pats
    assert any(fnmatch.fnmatch("README.md", p) for p in pats), pats
    m = MB.load_map()
    assert m["force_N"].size == 85
    assert len(np.unique(m["length_m"])) == 5 and len(np.unique(m["pressure_Pa"])) == 17
    # a measured map: force rises with pressure at every held length
    for length in np.unique(m["length_m"]):
        k = m["length_m"] == length
        f = m["force_N"][k][np.argsort(m["pressure_Pa"][k])]
        assert np.all(np.diff(f) >= 0)


def test_real_static_map_is_accepted_and_not_none(result):
    res, d = result
    rig = json.loads((d / "rig.json").read_text())
    assert rig["fluid"] == "pneumatic" and res["fluid"] == "pneumatic"
    assert res["static_points"] is True
    assert res["verdict"] != "none"
    # the gap is far above the declared floor on both splits, and it is reported
    assert res["gap_by_split"]["force"]["heldout"] and res["gap_by_split"]["force"]["train"]
    # no candidate of the list explains it (docs/diagnosis_dyno.md): unexplained, placed, described
    assert res["verdict"] == "unexplained"
    u = res["unexplained"][0]
    assert u["gap"]["heldout_over_floor"] > 3.0
    assert u["where"]["bins"] and u["points_to"]
    assert all(b["points"] > 0 for b in u["where"]["bins"])


def test_rate_dependent_candidates_are_untestable_not_ranked(result):
    res, _ = result
    untest = {u["effect"]: u["reason"] for u in res["untestable"]}
    assert RATE_EFFECTS <= set(untest)
    assert all("static points: no time axis / no motion" in untest[e] for e in RATE_EFFECTS)
    ranked = {r["effect"] for r in res["ranking"]}
    assert not ranked & RATE_EFFECTS
    assert "calibration_only" in ranked and "bladder_elasticity" in ranked


def test_no_bin_from_round_off(result):
    res, _ = result
    w = res["where"][0]
    assert "regimes" not in w and "frequency" not in w and "hysteresis" not in w
    bands = {b["pressure_band"] for b in w["bins"]}
    assert bands <= {"P < 0.33 Ps", "0.33-0.67 Ps", "P > 0.67 Ps"}


def test_static_set_refuses_a_time_column(tmp_path):
    d = tmp_path / "set"
    MB.write_trial_set(d)
    f = d / "l250mm.csv"
    lines = f.read_text().splitlines()
    f.write_text("\n".join(["time_s," + lines[0]] + [f"{i * 0.1:g}," + ln for i, ln in enumerate(lines[1:])]) + "\n")
    with pytest.raises(InputError) as e:
        diagnose(d)
    assert e.value.field == "time_s"


def _synthetic_static(tmp_path, g_block, g_free, noise_n, seed=0):
    """The packaged map's grid and rig, with forces from the nominal model itself (gains g_*) plus
    white noise at the declared floor: a control for the static path's verdicts."""
    from mckibben_biped.tools.diagnosis.dyno import nominal_model as M
    from mckibben_biped.tools.diagnosis.dyno.static_points import build_static_inputs
    from mckibben_biped.tools.diagnosis.dyno.trial_set import load_dataset, write_dataset
    d = tmp_path / "real"
    MB.write_trial_set(d)
    ds = load_dataset(d)
    rig = json.loads((d / "rig.json").read_text())
    rig["static_points"]["force_floor_N"] = noise_n
    rng = np.random.default_rng(seed)
    trials = []
    for t in ds.trials:
        inp = build_static_inputs(ds.rig, [t])
        f = M.nominal(inp, {"g_blocked_force": g_block, "g_free_strain": g_free}, ("force",))["force"]
        trials.append({"file": t["name"], "split": t["split"], "contraction_m": t["contraction_m"],
                       "pressure_Pa": t["pressure_Pa"], "force_N": f + rng.normal(0.0, noise_n, f.size),
                       "active_fibers": t["active_fibers"]})
    out = tmp_path / "synthetic"
    write_dataset(out, {k: v for k, v in rig.items() if k != "trials"}, trials)
    return diagnose(out)


def test_static_control_without_gap_gives_none(tmp_path):
    res = _synthetic_static(tmp_path, 1.0, 1.0, 2.0)
    assert res["verdict"] == "none"
    assert not res["unexplained"]


def test_static_control_with_wrong_gains_gives_calibration_only(tmp_path):
    res = _synthetic_static(tmp_path, 0.85, 0.9, 2.0)
    assert res["verdict"] == "calibration_only"
    det = res["verdict_detail"]
    assert det["gap_closed"] > 0.9
    assert det["heldout_nrmse_after"] < 3.0 * det["floor_nrmse"]


def test_real_map_is_wrong_in_form(result):
    res, _ = result
    form = res["unexplained"][0]["character"]["static_map"]
    assert form["wrong_form"]
    assert form["gains_on_all_points_over_floor"] > 3.0
    assert form["all_points_excess_removed_by_surface"] >= 0.5


@pytest.mark.parametrize("case", ["file", "not_empty", "under_a_file"])
def test_writer_refuses_a_bad_out_in_one_line(tmp_path, capsys, case):
    f = tmp_path / "a_file"
    f.write_text("x")
    out = {"file": f, "not_empty": tmp_path, "under_a_file": f / "set"}[case]
    assert MB.main([str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(out) in err and "Traceback" not in err


@pytest.mark.parametrize("how", ["negated", "kilo"])
def test_static_set_refuses_a_negated_or_rescaled_force(tmp_path, how):
    """A static-points CSV passes the same sign and scale checks as a time series: a negated force
    column, or forces 1000x too large (mN logged as N), is bad input naming file and field."""
    d = tmp_path / "set"
    MB.write_trial_set(d)
    f = d / "l250mm.csv"
    lines = f.read_text().splitlines()
    j = lines[0].split(",").index("force_N")
    rows = []
    for ln in lines[1:]:
        c = ln.split(",")
        c[j] = repr(-float(c[j]) if how == "negated" else 1000.0 * float(c[j]))
        rows.append(",".join(c))
    f.write_text("\n".join([lines[0]] + rows) + "\n")
    with pytest.raises(InputError) as e:
        diagnose(d)
    assert e.value.field == "force_N" and e.value.source.endswith("l250mm.csv")


def test_wrong_form_needs_a_smooth_map_not_scatter(tmp_path):
    """static_map_form on the packaged map's grid: residuals that are white scatter at the floor are
    not a wrong form; a smooth bend in pressure and strain at 20x the floor is."""
    from mckibben_biped.tools.diagnosis.dyno.static_points import build_static_inputs, static_map_form
    from mckibben_biped.tools.diagnosis.dyno.trial_set import load_dataset
    d = tmp_path / "set"
    MB.write_trial_set(d)
    ds = load_dataset(d)
    tr = [t for t in ds.trials if t["split"] == "train"]
    ho = [t for t in ds.trials if t["split"] == "heldout"]
    inp = {k: build_static_inputs(ds.rig, v) for k, v in (("tr", tr), ("ho", ho), ("all", tr + ho))}
    sigma, rng = 2.0, np.random.default_rng(0)
    emax = float(np.max(np.abs(inp["all"].eps)))
    noise = {k: rng.normal(0.0, sigma, v.p.size) for k, v in inp.items()}
    bend = {k: 20 * sigma * (v.p / ds.rig.supply_Pa) * (v.eps / emax) ** 2 + noise[k] for k, v in inp.items()}
    for res, wrong in ((noise, False), (bend, True)):
        form = static_map_form(inp["tr"], inp["ho"], res["tr"], res["ho"], sigma, inp["all"], res["all"])
        assert form["wrong_form"] is wrong, form
