"""The DEM model's declared version: what every stored impact, lab result and cache key says made it.

A result depends on the physics of `rockdem/` and `yade_scripts/` (bond law, packing, ground, scenes, stop
rules), not on their text. So the model carries a version that is changed by hand when the physics changes,
and a regression test holds it to that: `tests/core/test_golden_impacts.py` re-runs a few committed impacts
(their seeds and inputs) and fails when any stored output changes by a bit. A refactor that keeps the golden
impacts identical keeps MODEL_VERSION, and with it every store and cache.

To change the physics: bump MODEL_VERSION, then re-record the golden impacts on the committed tree with
`python -m tests.core.golden --record` (it re-runs them and rewrites `tests/core/golden_impacts.json`), and make
new stores (a store refuses results of another version: database/versions.py).

Results made before the version was declared recorded a hash of the simulator sources instead
(`rockfrag.version.source_version`); LEGACY_SOURCE_HASHES names the version each such hash is. The entry for the
database v2 stores is backed by the golden impacts: they are rows of those stores, re-run to the bit.
"""
from __future__ import annotations

from pathlib import Path

from .version import ROOT, SIMULATOR_PATHS, _git

MODEL_VERSION = "dem-3"   # dem-2 -> dem-3: packing porosity 0.4 -> 0.3, rigid free flight (D-084)

#: source hashes recorded before MODEL_VERSION existed -> the model version they are
LEGACY_SOURCE_HASHES = {
    "bdb23e5ffeb0": "dem-2",      # rockdem/ + yade_scripts/ of database v2 (golden impacts: its rows)
    "73f016007d1d": "dem-2",      # the lab-scene sources of the committed calibrations (same bond law and scenes)
}

DIRTY = "-dirty"


def canonical(recorded: str) -> str:
    """A recorded simulator version as a model version (legacy source hashes mapped; '-dirty' kept)."""
    base, dirty = (recorded[:-len(DIRTY)], DIRTY) if recorded.endswith(DIRTY) else (recorded, "")
    return LEGACY_SOURCE_HASHES.get(base, base) + dirty


def sources_dirty(paths: tuple[str, ...] = SIMULATOR_PATHS, root: Path = ROOT) -> bool | None:
    """Whether `paths` have uncommitted or untracked changes; None outside a git checkout."""
    status = _git("status", "--porcelain", "--untracked-files=normal", "--", *paths, root=root)
    return None if status is None else bool(status)


def model_version(root: Path = ROOT) -> str:
    """MODEL_VERSION, with '-dirty' when the model's sources have uncommitted changes or cannot be checked
    (the declared version then may not describe them)."""
    return MODEL_VERSION + (DIRTY if sources_dirty(root=root) is not False else "")
