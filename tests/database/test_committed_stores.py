"""The committed stores each hold one declared model version: a sweep refuses a store of another model version
(database/versions.py), so a physics change (a MODEL_VERSION bump) needs new stores. Database v2 stays on the
model it was made by (dem-2: the committed module is trained on it) until database v3, made by this checkout's
version, replaces it."""
from __future__ import annotations

from pathlib import Path

import pytest

from database.store import check_store
from rockfrag.model_version import MODEL_VERSION

ROOT = Path(__file__).resolve().parents[2]
MADE_BY = {"v2": "dem-2", "v3": MODEL_VERSION}     # each database's model version
STORES = sorted(p for db in MADE_BY for p in (ROOT / "database/data" / db).glob("*.h5"))


@pytest.mark.skipif(not STORES, reason="no committed database stores")
def test_committed_stores_hold_their_databases_model_version() -> None:
    for p in STORES:
        made_by = MADE_BY[p.parent.name]
        held = check_store(p).provenance.version
        assert held == made_by, f"committed store {p.name} was made by {held}, its database by {made_by}"


def test_every_committed_store_is_verified_by_its_manifest_or_its_recorded_digest(capsys) -> None:
    """A committed store without a manifest (written before stores had one) is known by its whole-file sha256:
    read without a warning, and `verify` passes; one changed byte makes it damaged."""
    from database.store import KNOWN, MANIFEST, integrity, verify_store
    stores = sorted((ROOT / "database/data").rglob("*.h5"))
    assert {integrity(p) for p in stores} <= {KNOWN, MANIFEST}
    assert verify_store(ROOT / "database/data/v2/v2_test.h5") == []
    assert "warning" not in capsys.readouterr().err


def test_the_v3_box_holds_every_material_calibrated_on_this_model_version() -> None:
    """Database v3 is asked about the committed materials: each calibrated micro-parameter of this model version
    lies inside the training box, and the held-out sets share that box."""
    import json

    from database import load_spec
    specs = [load_spec(ROOT / f"database/specs/v3_{s}.toml") for s in ("train", "test", "test_b")]
    box = {a.name: (a.low, a.high) for a in specs[0].axes}
    assert all({a.name: (a.low, a.high) for a in s.axes} == box for s in specs[1:])
    results = [json.loads(p.read_text()) for p in sorted((ROOT / "calibration/results").glob("*/result.json"))]
    mine = [r for r in results if r.get("made_by", {}).get("source") == MODEL_VERSION]
    assert len(mine) >= 6
    for r in mine:
        mp = r["micro_parameters"]
        outside = {k: mp[k] for k, (lo, hi) in box.items() if k in mp and not lo <= mp[k] <= hi}
        assert not outside, f"{r['material']}: {outside} outside the v3 box {box}"
        assert mp["interaction_range"] == specs[0].fixed["interaction_range"]
