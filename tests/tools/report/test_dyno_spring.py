"""The paper's spring example on the simulated dynamometer, and the dyno CLI."""
import dataclasses
import json

import numpy as np
import pytest

from mckibben_biped.actuators import dyno, presets
from mckibben_biped.actuators.bundle import Bundle
from mckibben_biped.tools.report import dyno as dyno_report
from mckibben_biped.tools.cli.main import main


@pytest.fixture(scope="module")
def spring():
    return dyno_report.spring()


def test_ab_ratio_doubles(spring):
    # Paper: "the efficiency doubles" from A to B. Issue band 1.6-2.5.
    assert 1.6 <= spring["ab_efficiency_ratio"] <= 2.5
    # Regression: 1.8585 measured with the parameters of actuators/presets.py and the shared
    # circuit defaults (15 psi charged return, hysteretic fiber, 10 ms valves, prompt
    # recruitment; 1.867 with the standard rule, test_prompt_rule_recruits_earlier_on_the_stroke;
    # 2.172 with free vented fibers and no braid friction). Tolerance 1e-3: the dynamometer is
    # deterministic arithmetic, only summation order can move it.
    assert spring["ab_efficiency_ratio"] == pytest.approx(1.8585, abs=1e-3)


def test_ledgers_close_and_efficiency_bounded(spring):
    assert spring["ledger_closure_rel"] < 1e-9
    assert spring["mechanical_closure_rel"] < 1e-9
    assert spring["max_efficiency"] <= 1.0
    for k in ("single", "bundle"):
        t = spring[k]["totals"]
        assert t["efficiency"] <= 1.0
        assert t["supply_J"] >= t["delivered_J"] >= t["mechanical_positive_J"] > 0


def test_same_work_less_supply(spring):
    s, b = spring["single"]["totals"], spring["bundle"]["totals"]
    # the tension follows the demand through the 10 ms pressure lag, so the work differs a little
    assert b["mechanical_positive_J"] == pytest.approx(s["mechanical_positive_J"], rel=0.01)
    assert b["supply_J"] < s["supply_J"]
    # Regression (J): single 110.550, bundle 63.773 from this run (prompt recruitment, the
    # default; the standard rule's 63.354 is checked below); same arithmetic tolerance.
    assert s["supply_J"] == pytest.approx(110.550, rel=1e-4)
    assert b["supply_J"] == pytest.approx(63.773, rel=1e-4)


def _spring_bundle(**fields):
    t, x, F = presets.SpringExample().profile()
    prm = dataclasses.replace(presets.bundle_params(), **fields)
    r = dyno.run_profile(Bundle(prm), x, F, t, presets.SUPPLY)
    n = r.series["active_fibers"]
    return r, r.series["time_s"][1:][np.diff(n) != 0]


def test_prompt_rule_recruits_earlier_on_the_stroke():
    """Why the prompt rule's bundle draws 0.42 J (0.66 %) more on the spring than the standard
    rule, a consequence of the rule and not a defect of it: on a monotone stroke the demand only rises, so its envelope is the demand itself and
    each fiber is recruited when the demand reaches the level's capacity, where the standard
    rule waits for its 30 ms low-pass to get there (10-16 ms later). The per-valve dwell plays
    no part (the switches are 0.4-0.8 s apart): the prompt rule is, to the last bit, the
    standard rule with no demand filter. Recruited earlier, the new fiber carries the tension
    with more area at a lower manifold pressure for those milliseconds, which draws more oil
    through the proportional valve; the recruited fibers stay below the supply pressure under
    either rule, so here the later recruitment delivers the same force (on the robot it did
    not: README, speed table)."""
    prompt, t_prompt = _spring_bundle(prompt_recruitment=1)
    std, t_std = _spring_bundle(prompt_recruitment=0)
    unfiltered, t_unf = _spring_bundle(prompt_recruitment=0, demand_filter_s=0.0)
    assert prompt.totals == unfiltered.totals and np.array_equal(t_prompt, t_unf)
    assert len(t_prompt) == len(t_std) == 3
    lag = t_std - t_prompt
    assert np.all((lag > 0.005) & (lag < 0.03)), lag
    # the standard rule's own regression (J, same arithmetic tolerance as above)
    assert std.totals["supply"] == pytest.approx(63.354, rel=1e-4)
    assert prompt.totals["supply"] > std.totals["supply"]
    # the extra supply is throttled in the proportional valve: more area in at a lower manifold
    # pressure draws more oil for the same tension (0.416 of the 0.419 J); the work and the
    # delivered force are the same to 0.1 %
    extra = prompt.totals["supply"] - std.totals["supply"]
    assert extra == pytest.approx(prompt.totals["meter_in_throttling"] - std.totals["meter_in_throttling"],
                                  rel=0.02)
    assert prompt.totals["mechanical_positive"] == pytest.approx(std.totals["mechanical_positive"], rel=1e-3)
    short = [np.max(r.series["demand_N"] - r.series["force_N"]) for r in (prompt, std)]
    assert short[0] == pytest.approx(short[1], rel=0.01)
    for r in (prompt, std):
        assert np.max(r.series["pressure_Pa"]) < presets.SUPPLY.supply_Pa


def test_bundle_efficiency_is_a_sawtooth(spring):
    """Each recruitment after the first spreads the load over one more fiber, so the
    pressure, and with it the efficiency, falls (through the 10 ms pressure lag, 20
    samples); in between it rises with the spring force."""
    eff = np.asarray(spring["bundle"]["series"]["efficiency"])
    n = np.asarray(spring["bundle"]["series"]["active_fibers"])
    switch = np.flatnonzero(np.diff(n) != 0)
    assert n[0] == 1                       # fiber 0 is on the proportional valve from the start
    assert list(n[switch + 1]) == [2, 3, 4]
    assert spring["bundle_switches"] == 3
    for i in switch:                       # a drop of more than 0.1 once the pressure has settled
        assert eff[i + 60] < eff[i - 1] - 0.1
    for a, b in zip(switch, list(switch[1:]) + [eff.size - 1]):
        assert eff[b - 1] > eff[a + 60]    # and rising again before the next
    single = np.asarray(spring["single"]["series"]["efficiency"])
    assert np.all(np.diff(single)[40:] > -1e-9)  # the single muscle's curve has no teeth


def test_cli_spring_json(tmp_path):
    out = tmp_path / "out.json"
    assert main(["dyno", "spring", "--json", str(out), "--plots", str(tmp_path / "spring")]) == 0
    d = json.loads(out.read_text())
    for key in ("single", "bundle", "ab_efficiency_ratio", "ledger_closure_rel", "max_efficiency", "bundle_switches"):
        assert key in d
    assert (tmp_path / "spring_fig7.png").stat().st_size > 10000
    assert (tmp_path / "spring_fig8.png").stat().st_size > 10000


def test_cli_profile_and_bad_profile(tmp_path, capsys):
    good = tmp_path / "p.csv"
    x = np.linspace(0, 0.05, 200)
    good.write_text("time_s,stroke_m,force_N\n" + "\n".join(f"{i*0.01},{xi},{300 + 8000 * xi}" for i, xi in enumerate(x)))
    assert main(["dyno", "profile", str(good), "--json", str(tmp_path / "p.json")]) == 0
    assert json.loads((tmp_path / "p.json").read_text())["ledger_closure_rel"] < 1e-9
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,stroke_m\n0,0\n1,0.01\n")
    assert main(["dyno", "profile", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "force_N" in err[0] and "bad.csv" in err[0]
    nan = tmp_path / "nan.csv"
    nan.write_text("time_s,stroke_m,force_N\n0,0,1\n1,nan,2\n2,0.02,3\n")
    assert main(["dyno", "profile", str(nan)]) == 2
    assert "NaN" in capsys.readouterr().err
