"""The one check of a block material against a model's metadata (pipeline, cases, rockfall demo and runs)."""
from __future__ import annotations

import doctest

import pytest

import fragmentation.material as material_mod
from fragmentation.material import material_problems
from fragmentation.schema import INPUTS

V2 = {"inputs": list(INPUTS) + ["ks_kn"],
      "input_ranges": {"young_c": [5e9, 200e9], "cohesion": [20e6, 500e6], "friction_deg": [10.0, 80.0],
                       "tensile": [4e6, 150e6], "ks_kn": [0.1, 0.45]}}
FIXED = {"inputs": list(INPUTS), "input_ranges": V2["input_ranges"], "fixed_inputs": {"ks_kn": 0.15}}
OLD = {"input_ranges": V2["input_ranges"]}          # a model of before database v2: says nothing of K_s/K_n
SANDSTONE = {"young_c": 20.1e9, "cohesion": 30.2e6, "friction_deg": 40.0, "tensile": 5.46e6, "ks_kn": 0.29}


def test_docstring_examples_hold() -> None:
    assert doctest.testmod(material_mod).failed == 0


def test_a_material_inside_every_range_passes() -> None:
    assert material_problems(SANDSTONE, V2) == []


@pytest.mark.parametrize("key, value, message", [
    ("friction_deg", 8.0, "friction_deg = 8 deg outside the model's range [10 deg, 80 deg]"),
    ("tensile", 151e6, "tensile = 1.51e+08 Pa outside the model's range [4e+06 Pa, 1.5e+08 Pa]"),
    ("ks_kn", 0.5, "ks_kn = 0.5 outside the model's range [0.1, 0.45]"),
    ("ks_kn", None, "ks_kn is an input of this model (range [0.1, 0.45]); it is not given"),
])
def test_each_material_input_outside_the_model_is_named(key, value, message) -> None:
    assert material_problems(SANDSTONE | {key: value}, V2) == [message]


def test_ks_kn_against_a_model_trained_at_one_value() -> None:
    assert material_problems(SANDSTONE | {"ks_kn": 0.155}, FIXED) == []          # within 5 %
    assert material_problems(SANDSTONE | {"ks_kn": None}, FIXED) == []           # not known: the model's own
    (text,) = material_problems(SANDSTONE, FIXED)
    assert text.startswith("ks_kn = 0.29: this model was trained at K_s/K_n = 0.15 only (allowed within 5%)")
    assert material_problems(SANDSTONE, OLD) == []           # the pipeline then checks the database spec's


def test_a_case_stand_in_outside_the_model_is_refused(tmp_path) -> None:
    import json
    from cases.steps_material import material_for_model
    from rockfrag.validation import InputError
    model = tmp_path / "m.joblib"
    model.with_suffix(".json").write_text(json.dumps(V2))
    case = {"material": {"name": "sandstone", "calibration": "no/such/result.json", "stand_in_source": "Table 6-1",
                         "stand_in": SANDSTONE | {"ks_kn": 0.6}}}
    with pytest.raises(InputError, match=r"material.stand_in: ks_kn = 0.6 outside the model's range \[0.1, 0.45\]"):
        material_for_model(case, model)
    assert material_for_model({"material": case["material"] | {"stand_in": SANDSTONE}}, model)["ks_kn"] == 0.29
