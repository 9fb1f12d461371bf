"""Impact database: resumable sweeps of yade_scripts/impact.py into one HDF5 file (see database/README.md).

In pandas, one call: ``database.read_frame("DB.h5")`` -> one row per impact (docs/INTERFACES.md §2).
"""
from .spec import SpecError, SweepSpec, load_spec
from .store import StoreError, read_frame, read_fragments, verify_store

__all__ = ["SpecError", "StoreError", "SweepSpec", "load_spec", "read_frame", "read_fragments", "verify_store"]
