"""The typed results (rockdem.results, database.runner.StoredImpact): JSON read back to the same JSON, key order
and every bit included; a result without a key, or with a value of the wrong type, is refused naming the key."""
import json
import subprocess
import sys

import pytest

from database.runner import StoredImpact, parse_result
from database.store import load_records
from rockdem.results import ImpactResult, lab_result_from_json
from rockfrag.records import RecordError
from tests.core import golden

FAKE = golden.ROOT / "tests/database/fake_impact.py"


@pytest.fixture(scope="module")
def scene_json(tmp_path_factory) -> dict:
    """An impact scene's JSON as the stand-in scene writes it (the keys a store needs, no diagnostics)."""
    out = tmp_path_factory.mktemp("impact") / "r.json"
    subprocess.run([sys.executable, str(FAKE), "--velocity", "30", "--incidence-deg", "60", "--young-c", "1e10",
                    "--cohesion", "1e8", "--friction-deg", "40", "--tensile", "1e7", "--ground-young", "1e10",
                    "--out", str(out)], check=True)
    return json.loads(out.read_text())


def test_the_golden_impacts_read_back_bit_for_bit():
    stored = load_records(golden.ROOT / golden.SOURCE_STORE)
    for e in golden.load()["impacts"]:
        rec = stored[e["row"]]["result"]
        typed = StoredImpact.from_json(rec)
        assert json.dumps(typed.to_json()) == json.dumps(rec)          # keys, order and values
        assert typed.fragments.mass[0] == rec["fragments"]["mass"][0] and typed.n_fragments > 0


def test_a_stored_impact_without_a_key_or_with_a_wrong_value_names_it():
    result = golden.load()["impacts"][0]["result"]                     # the golden keep no wall time
    with pytest.raises(RecordError, match=r"^wall_time_s: missing \(required in StoredImpact\)$"):
        StoredImpact.from_json(result)
    bad = result | {"wall_time_s": 1.0, "fragments": result["fragments"] | {"mass": [1.0, "heavy"]}}
    with pytest.raises(RecordError, match=r"^fragments\.mass\[1\]: not a number \('heavy'\)$"):
        StoredImpact.from_json(bad)
    with pytest.raises(RecordError, match=r"^steps: not an integer \(2\.5\)$"):
        StoredImpact.from_json(result | {"wall_time_s": 1.0, "steps": 2.5})


def test_the_scene_json_reads_back_and_becomes_the_stored_impact(scene_json):
    typed = ImpactResult.from_json(scene_json)
    assert json.dumps(typed.to_json()) == json.dumps(scene_json)
    assert typed.energy.final.total == scene_json["energy"]["final"]["total"] and typed.monitor is None
    stored, version = parse_result(scene_json)
    assert StoredImpact.from_json(stored).to_json() == stored and version == "fake-1"
    assert stored["fragments"]["velocity"][2] == scene_json["fragments"][2]["velocity"]


@pytest.mark.parametrize("edit, message", [
    (lambda js: js.pop("energy"), r"^energy: missing \(required in ImpactResult\)$"),
    (lambda js: js["energy"]["final"].pop("cracking"), r"^energy\.final\.cracking: missing \(required in EnergyTerms\)$"),
    (lambda js: js["fragments"][1].update(n_particles=True), r"^fragments\[1\]\.n_particles: not an integer \(True\)$"),
    (lambda js: js.update(stop_reason=None), r"^stop_reason: not a string \(None\)$"),
    (lambda js: js.update(parameters=[]), r"^parameters: not a JSON object \(\[\]\)$"),
])
def test_a_scene_json_without_a_key_or_with_a_wrong_value_names_it(scene_json, edit, message):
    js = json.loads(json.dumps(scene_json))
    edit(js)
    with pytest.raises(RecordError, match=message):
        ImpactResult.from_json(js)


def test_a_lab_result_names_its_scene_and_a_missing_key():
    with pytest.raises(RecordError, match=r"^stop_reason: missing \(required in CompressionResult\)$"):
        lab_result_from_json({}, "triaxial")
    with pytest.raises(ValueError, match=r"^scene = 'bend': must be one of brazilian, dynamic, senb, shpb"):
        lab_result_from_json({}, "bend")
