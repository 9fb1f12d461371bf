"""The block material of a rockfall case: the pipeline's calibration result (checked inside the model's box
and at the database's resolution by pipeline.steps.check_material) or the case file's stand-in, flagged."""
from __future__ import annotations

import json
import tomllib
from pathlib import Path

from fragmentation.material import BLOCK_MATERIAL, material_problems
from pipeline.steps import check_material
from rockfrag.validation import InputError

from .common import ROOT


def material_for_model(case: dict, model: Path) -> dict:
    spec = case["material"]
    meta = json.loads(model.with_suffix(".json").read_text())
    res_path = ROOT / spec["calibration"]
    if res_path.is_file():
        res = json.loads(res_path.read_text())
        db_spec = tomllib.loads((ROOT / spec["database_spec"]).read_text())
        mp = check_material(res, meta, db_spec, spec["name"], spec.get("ks_kn_rtol", 0.05))
        return {"name": spec["name"], "source": spec["calibration"], "calibrated": True, **mp}
    mp = {k: float(spec["stand_in"][k]) for k in BLOCK_MATERIAL}
    bad = material_problems(mp, meta, spec.get("ks_kn_rtol", 0.05))
    if bad:
        raise InputError("material.stand_in: " + "; ".join(bad))
    return {"name": spec["name"], "source": spec["stand_in_source"], "calibrated": False, **mp}
