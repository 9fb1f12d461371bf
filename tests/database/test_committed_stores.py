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
