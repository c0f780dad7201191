"""api/runs.py's docstrings describe what its objects hold (they are the Python API's reference)."""
from __future__ import annotations

import dataclasses
import inspect
import re

from mckibben_biped import runs
from mckibben_biped.robot.run import RunConfig
from mckibben_biped.robot.run_config import SCHEMES
from mckibben_biped.tools import walking

WORDS = {2: "two", 3: "three", 4: "four", 5: "five"}


def test_compare_result_doc_names_every_scheme_and_says_how_many():
    doc = runs.CompareResult.__doc__
    assert doc.splitlines()[0] == f"The {WORDS[len(SCHEMES)]} schemes on one gait."
    for s in SCHEMES:
        assert f'``"{s}"``' in doc, s
    # every saving the summary holds (tools/walking.py: one per reference scheme, and the best cylinder's)
    src = inspect.getsource(walking)
    for key in sorted(set(re.findall(r'"(bundle_saving_vs_\w+|best_cylinder)"', src))):
        assert f"``{key}``" in doc, key


def test_walk_doc_states_the_supply_field_in_its_unit():
    doc = runs.walk.__doc__
    assert "supply_Pa" in {f.name for f in dataclasses.fields(RunConfig)}
    assert "supply pressure in psi" not in doc and "``supply_Pa`` in Pa" in doc
