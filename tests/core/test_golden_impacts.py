"""The declared DEM model version holds: the golden impacts (inputs and seeds of committed database rows, the
outputs of this model version: tests/core/golden.py) re-run to the bit. A failure means the physics changed: bump rockfrag.model_version.MODEL_VERSION and re-record
(`python -m tests.core.golden --record`), or undo the change."""
from __future__ import annotations

import json
import shutil

import pytest

from database.store import check_store, load_records
from rockfrag.model_version import MODEL_VERSION, canonical
from tests.core import golden

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="YADE not installed")


def test_golden_impacts_are_rows_of_their_store() -> None:
    """The golden inputs are the committed store's; where the store is of this model version its outputs are the
    golden ones too (so a pass re-proves the store)."""
    data = golden.load()
    assert data["model_version"] == MODEL_VERSION
    for e in data["impacts"]:
        store = golden.ROOT / e["store"]
        stored = load_records(store)[e["row"]]
        assert (stored["seed"], stored["inputs"]) == (e["seed"], e["inputs"])
        if check_store(store).provenance.version == MODEL_VERSION:
            assert golden.comparable(stored["result"]) == e["result"], f"row {e['row']}"


def test_golden_impacts_rerun_identically() -> None:
    entries = golden.load()["impacts"]
    for e, rec in zip(entries, golden.run(entries)):
        assert rec["status"] == "ok", rec["error"]
        want = e["result"]
        got = golden.comparable(rec["result"], json.loads(want["parameters"]))
        changed = sorted(k for k in want if got.get(k) != want[k])
        assert not changed, (f"row {e['row']} ({want['n_fragments']} fragments): {changed} changed "
                             f"(n_fragments {want['n_fragments']} -> {got['n_fragments']}); the physics changed: "
                             f"bump MODEL_VERSION ({MODEL_VERSION}) and re-record, or undo the change")


def test_legacy_hashes_read_as_model_versions() -> None:
    assert canonical("bdb23e5ffeb0") == canonical("bdb23e5ffeb0-dirty")[:-len("-dirty")] == "dem-2"
    assert canonical("0123abcd") == "0123abcd"        # an unknown hash stays itself: another model
