"""The committed database v2 stores can be resumed and extended by this checkout: a sweep refuses a store of
another simulator version (database/versions.py), so a commit that changes rockdem/ or yade_scripts/ (even a
lab-scene file: the version hashes both trees) would leave `make database models` failing on a fresh clone."""
from __future__ import annotations

from pathlib import Path

import pytest

from database.store import check_store
from rockfrag.version import is_dirty, source_version

ROOT = Path(__file__).resolve().parents[2]
STORES = sorted((ROOT / "database/data/v2").glob("*.h5"))


@pytest.mark.skipif(not STORES, reason="no committed database v2 stores")
def test_committed_stores_hold_this_checkouts_simulator() -> None:
    current = source_version()
    if current == "unknown" or is_dirty(current):
        pytest.skip(f"simulator version {current!r}: not a clean checkout")
    held = {p.name: check_store(p).provenance.version for p in STORES}
    assert set(held.values()) == {current}, (
        f"committed stores {held} were made by another simulator than this checkout's {current}: a change under "
        "rockdem/ or yade_scripts/ needs new stores (or a sweep with --allow-mixed), not a silent new version")
