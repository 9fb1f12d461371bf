"""The pipeline's own steps: the material at the database's resolution, the check that refuses a material the
fragmentation module cannot be asked about, provenance."""
from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from pipeline import steps
from pipeline.provenance import sidecar
from rockfrag.version import file_sha256
from rockfrag.validation import InputError

ROOT = Path(__file__).resolve().parents[2]
MODEL_META = json.loads((ROOT / "fragmentation/models/v1/nn.json").read_text())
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
    key = f"calibration/materials/{name}.toml"             # repository-relative: no machine's paths
    assert prov["inputs"] == {key: file_sha256(src), str(spec): file_sha256(spec)} and prov["particles"] == 250
    mtime = out.stat().st_mtime_ns
    assert not steps.material_at_resolution(src, spec, out) and out.stat().st_mtime_ns == mtime


def test_provenance_names_a_repository_file_alike_from_any_working_directory(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    target, src = tmp_path / "made.txt", ROOT / "Makefile"
    target.write_text("x")
    monkeypatch.chdir(ROOT)
    prov = steps.stamp(target, [Path("Makefile"), tmp_path / "made.txt"], command="make x")
    assert prov["inputs"] == {"Makefile": file_sha256(src), str(tmp_path / "made.txt"): file_sha256(target)}
    monkeypatch.chdir(tmp_path)
    assert steps.is_current(target, [src, Path("made.txt")])


def test_spec_without_one_resolution_is_refused(tmp_path: Path) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text("[varied.n_particles]\nlevels = [250, 600]\n")
    with pytest.raises(InputError, match="n_particles"):
        steps.material_at_resolution(ROOT / "calibration/materials/granite.toml", spec, tmp_path / "g.toml")


def test_todays_granite_is_refused_naming_each_reason() -> None:
    res = json.loads((ROOT / "calibration/results/granite_300/result_optuna-tpe.json").read_text())
    with pytest.raises(InputError) as err:
        steps.check_material(res, MODEL_META, SPEC, "granite", ks_kn_rtol=0.05)
    text = str(err.value)
    assert "friction_deg = 11.406 deg outside the model's range [30 deg, 80 deg]" in text
    assert "ks_kn = 0.223353 differs from the database's 0.15" in text
    assert "calibrated at 300 particles, the database's block has 250" in text


def test_material_inside_the_box_passes() -> None:
    res = {"micro_parameters": {"young_c": 59e9, "ks_kn": 0.152, "cohesion": 108.5e6, "friction_deg": 57.0,
                                "tensile": 26.2e6}, "scene": {"particles": 250}}
    assert steps.check_material(res, MODEL_META, SPEC, "sandstone", 0.05) == {
        "young_c": 59e9, "cohesion": 108.5e6, "friction_deg": 57.0, "tensile": 26.2e6, "ks_kn": 0.152}


def _calibrated(tmp_path: Path, particles: int = 250) -> Path:
    res = {"material": "sandstone", "micro_parameters": {"young_c": 59e9, "ks_kn": 0.15, "cohesion": 108.5e6,
           "friction_deg": 57.0, "tensile": 26.2e6}, "scene": {"particles": particles}, "converged": True}
    run = tmp_path / "run"
    run.mkdir()
    (run / "result_optuna-tpe.json").write_text(json.dumps(res))
    return run


def test_calibration_result_records_its_inputs_and_refuses_another_resolution(tmp_path: Path) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text("[fixed]\nn_particles = 250\n")
    src = ROOT / "calibration/materials/sandstone.toml"
    steps.material_at_resolution(src, spec, tmp_path / "m.toml")
    out = tmp_path / "results/sandstone/result.json"
    res = steps.calibration_result(_calibrated(tmp_path), tmp_path / "m.toml", src, out)
    assert json.loads(out.read_text())["pipeline"]["inputs"]["calibration/materials/sandstone.toml"] == file_sha256(src)
    assert res["pipeline"]["code_version"]
    from rockfrag.cli import IncompleteError
    other = tmp_path / "other"
    other.mkdir()
    with pytest.raises(IncompleteError, match="calibrated at 300 particles, the database needs 250"):
        steps.calibration_result(_calibrated(other, 300), tmp_path / "m.toml", src, tmp_path / "r.json")


def test_map_config_gives_rockfall_the_calibrated_material_and_the_model(tmp_path: Path) -> None:
    from rockfall.config import load_config
    from rockfall.scenes.quarry import make_scene
    paths = make_scene(tmp_path / "scene")
    res = tmp_path / "result.json"
    res.write_text((_calibrated(tmp_path) / "result_optuna-tpe.json").read_text())
    out = steps.map_config(paths["quarry_fragmentation"], res, ROOT / "fragmentation/models/v1/nn.joblib",
                           ROOT / "database/specs/reduced_grid_250.toml", tmp_path / "maps/quarry_with.toml", True)
    cfg = load_config(out)
    fc = cfg.fragmentation
    assert fc.enabled and fc.backend == "module" and fc.clamp
    assert Path(fc.model) == (ROOT / "fragmentation/models/v1/nn.joblib").resolve()
    assert (fc.young_c, fc.cohesion, fc.friction_deg, fc.tensile, fc.ks_kn) == (59e9, 108.5e6, 57.0, 26.2e6, 0.15)
    assert Path(cfg.dtm).resolve() == (tmp_path / "scene/dtm.asc").resolve()


def test_store_of_a_points_spec_records_its_points_file_and_sets_a_changed_one_aside(tmp_path: Path,
                                                                                    monkeypatch) -> None:
    """`pipeline store` on an adaptive batch (a points spec, stand-in impacts): the provenance holds the points
    file's sha256 beside the spec's; a batch whose points changed is another spec, so its old store is moved
    aside (not resumed into, not deleted) and the sweep starts anew."""
    from database.store import read_frame
    from tests.database.conftest import FAKE_CMD
    from tests.database.test_spec import POINTS_CSV, POINTS_SPEC
    monkeypatch.chdir(ROOT)                                   # `python -m database` of this checkout
    spec, points, out = tmp_path / "spec.json", tmp_path / "points.csv", tmp_path / "batch.h5"
    spec.write_text(json.dumps(POINTS_SPEC))
    points.write_text(POINTS_CSV)
    extra = ["--impact-cmd", FAKE_CMD, "--allow-dirty", "--quiet"]
    prov = steps.store(spec, out, 1, extra)
    assert prov["inputs"] == {str(spec): file_sha256(spec), str(points): file_sha256(points)}
    assert (prov["n_points"], prov["n_ok"], prov["n_failed"]) == (3, 3, 0)
    assert json.loads(sidecar(out).read_text()) == prov
    assert read_frame(out).seed.tolist() == [210000, 210001, 210002]
    points.write_text(POINTS_CSV.replace("45.25", "50.0"))
    again = steps.store(spec, out, 1, extra)
    assert again["spec_hash"] != prov["spec_hash"] and again["inputs"][str(points)] == file_sha256(points)
    assert read_frame(out).velocity.tolist() == [30.0, 50.0, 60.0]
    assert [p.name for p in tmp_path.glob("batch.h5.other-*")] == [f"batch.h5.other-{prov['spec_hash'][:12]}"]


def test_toml_writer_round_trips_nested_tables_lists_and_strings():
    import tomllib
    from rockfrag.tomlout import dumps
    data = {"name": 'a "quoted" \\ name', "n": 3, "on": True,
            "design": {"kind": "points", "points": "points.csv", "empty": {}},
            "varied": {"velocity": {"low": 1.0, "high": 60.0}, "ks_kn": {"levels": [0.1, 0.45]}},
            "model": {"bands": {"count": [2, 30]}, "labels": ["a", "b"]}}
    assert tomllib.loads(dumps(data, "header\ntwo lines")) == data
