"""A quantity declared once (actuators/params.param) and used again elsewhere: param_from keeps
its unit and doc, narrows its range; check_value and range_text state it in the user's unit."""
from __future__ import annotations

import dataclasses

import pytest

from mckibben_biped.actuators.bundle import BundleParams
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.fiber import FiberParams
from mckibben_biped.actuators.params import check_value, default_of, param_from, range_text, spec
from mckibben_biped.actuators.units import Pa_to_psi, psi_to_Pa
from mckibben_biped.actuators.valve import SupplyParams
from mckibben_biped.robot.run import RunConfig


def test_param_from_keeps_unit_and_doc_and_narrows_the_range():
    @dataclasses.dataclass(frozen=True)
    class Rig:
        supply_Pa: float = param_from(SupplyParams, "supply_Pa", default=1e6, hi=2e6)
    md, base = spec(Rig, "supply_Pa"), spec(SupplyParams, "supply_Pa")
    assert (md["unit"], md["doc"], md["lo"], md["lo_open"]) == (base["unit"], base["doc"], base["lo"], True)
    assert (md["hi"], md["hi_open"]) == (2e6, False)
    assert Rig().supply_Pa == 1e6
    assert base["hi"] is None                     # the declaration itself is untouched


def test_robot_supply_and_fibers_come_from_the_component_declarations():
    assert RunConfig().fibers == default_of(BundleParams, "n_fibers")
    md = spec(RunConfig, "supply_Pa")
    assert md["unit"] == spec(SupplyParams, "supply_Pa")["unit"] == "Pa"
    assert md["hi"] == default_of(FiberParams, "rating_Pa")
    assert range_text(RunConfig, "supply_Pa", Pa_to_psi, "psi") == "[10, 400] psi"
    assert range_text(BundleParams, "n_fibers") == "[1, 16] fibers"


def test_check_value_names_the_flag_in_the_users_unit():
    assert check_value(RunConfig, "supply_Pa", psi_to_Pa(400.0), "--supply-psi", Pa_to_psi, "psi") == psi_to_Pa(400.0)
    with pytest.raises(InputError) as e:
        check_value(RunConfig, "supply_Pa", psi_to_Pa(401.0), "--supply-psi", Pa_to_psi, "psi")
    assert e.value.field == "--supply-psi" and e.value.value == pytest.approx(401.0)
    assert "[10, 400] psi" in str(e.value)
    with pytest.raises(InputError):
        check_value(RunConfig, "supply_Pa", float("nan"), "supply_Pa")
    with pytest.raises(InputError):
        RunConfig(fibers=17).validate()


def test_version_one_run_records_still_make_a_config():
    from mckibben_biped.robot.run import config_kwargs
    kw = config_kwargs({"gait": "walk", "actuation": "bundle", "supply_psi": 250.0, "seed": 3, "fibers": 2})
    assert kw == {"gait": "walk", "actuation": "bundle", "supply_Pa": psi_to_Pa(250.0), "fibers": 2}
    assert RunConfig(**kw).validate().supply().supply_Pa == psi_to_Pa(250.0)
