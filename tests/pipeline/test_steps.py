"""The pipeline's own steps: the material at the database's resolution, the check that refuses a material the
fragmentation module cannot be asked about, provenance."""
from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from pipeline import steps
from pipeline.provenance import sha256, sidecar
from rockfrag.validation import InputError

ROOT = Path(__file__).resolve().parents[2]
MODEL_META = json.loads((ROOT / "fragmentation/models/nn.json").read_text())
SPEC = {"fixed": {"ks_kn": 0.15, "n_particles": 250}}


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "calibration/materials").glob("*.toml")))
def test_material_is_set_to_the_database_resolution_and_records_its_source(tmp_path: Path, name: str) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text("[fixed]\nn_particles = 250\n")
    src, out = ROOT / f"calibration/materials/{name}.toml", tmp_path / f"250/{name}.toml"
    assert steps.material_at_resolution(src, spec, out)
    derived, original = tomllib.loads(out.read_text()), tomllib.loads(src.read_text())
    assert derived["specimen"]["particles"] == 250
    derived["specimen"].pop("particles"), original["specimen"].pop("particles")
    assert derived == original                                  # nothing else changed
    prov = json.loads(sidecar(out).read_text())
    assert prov["inputs"][str(src)] == sha256(src) and prov["particles"] == 250
    mtime = out.stat().st_mtime_ns
    assert not steps.material_at_resolution(src, spec, out) and out.stat().st_mtime_ns == mtime


def test_spec_without_one_resolution_is_refused(tmp_path: Path) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text("[varied.n_particles]\nlevels = [250, 600]\n")
    with pytest.raises(InputError, match="n_particles"):
        steps.material_at_resolution(ROOT / "calibration/materials/granite.toml", spec, tmp_path / "g.toml")


def test_todays_granite_is_refused_naming_each_reason() -> None:
    res = json.loads((ROOT / "calibration/results/granite/result_optuna-tpe.json").read_text())
    with pytest.raises(InputError) as err:
        steps.check_material(res, MODEL_META, SPEC, "granite", ks_kn_rtol=0.05)
    text = str(err.value)
    assert "friction_deg = 11.406 outside the model's training range [30, 80]" in text
    assert "ks_kn = 0.223353 differs from the database's 0.15" in text
    assert "calibrated at 300 particles, the database's block has 250" in text


def test_material_inside_the_box_passes() -> None:
    res = {"micro_parameters": {"young_c": 59e9, "ks_kn": 0.152, "cohesion": 108.5e6, "friction_deg": 57.0,
                                "tensile": 26.2e6}, "scene": {"particles": 250}}
    assert steps.check_material(res, MODEL_META, SPEC, "sandstone", 0.05) == {
        "young_c": 59e9, "cohesion": 108.5e6, "friction_deg": 57.0, "tensile": 26.2e6}
