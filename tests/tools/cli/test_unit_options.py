"""psi, L/min and L options are checked at the edge: the error names the flag and states the value
and the range in the flag's own unit (tools/cli/run_options.py), never an SI field name."""
from __future__ import annotations

import argparse

import pytest

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.tools.cli.run_options import add_run_options, config_from_args


def _config(argv):
    p = argparse.ArgumentParser()
    add_run_options(p)
    return config_from_args(p.parse_args([str(a) for a in argv]), "bundle")


def _refusal(argv) -> str:
    with pytest.raises(InputError) as e:
        _config(argv)
    return str(e.value)


@pytest.mark.parametrize("argv, flag, shown, unit", [
    (("--tank-psi", -5), "--tank-psi", "-5", "psi"),
    (("--tank-psi", 150), "--tank-psi", "150", "psi"),
    (("--pump-lpm", -1), "--pump-lpm", "-1", "L/min"),
    (("--accumulator-l", 0), "--accumulator-l", "0", "L"),
])
def test_unit_option_refusal_names_the_flag_in_its_unit(argv, flag, shown, unit):
    line = _refusal(argv)
    assert line.startswith(f"{flag} = {shown}") and (f"] {unit}" in line or f") {unit}" in line), line
    for si in ("_Pa", "m^3", "_m3", " Pa"):
        assert si not in line, line


def test_supply_below_the_default_tank_names_both_flags_in_psi():
    line = _refusal(["--supply-psi", 12])
    assert line.startswith("--supply-psi = 12") and "--tank-psi, 15 psi" in line, line
    assert "Pa" not in line.replace("psi", "")
    line = _refusal(["--supply-psi", 50, "--tank-psi", 60])
    assert line.startswith("--tank-psi = 60") and "--supply-psi, 50 psi" in line, line


def test_the_advertised_ranges_are_the_real_ones():
    p = argparse.ArgumentParser()
    add_run_options(p)
    helps = {a.option_strings[0]: a.help for a in p._actions if a.option_strings}
    assert "[10, 400] psi and above --tank-psi" in helps["--supply-psi"]
    assert "[0, 100] psi and below --supply-psi" in helps["--tank-psi"]
    assert "(0, 6000] L/min" in helps["--pump-lpm"] and "(0, 1000] L" in helps["--accumulator-l"]


def test_values_inside_the_ranges_pass():
    cfg = _config(["--supply-psi", 12, "--tank-psi", 0, "--pump-lpm", 20, "--accumulator-l", 0.5])
    assert cfg.tank_Pa == 0.0 and cfg.accumulator_m3 == pytest.approx(5e-4)
