"""Impact database: resumable sweeps of yade_scripts/impact.py into one HDF5 file (see database/README.md)."""
from .spec import SpecError, SweepSpec, load_spec
from .store import StoreError, read_frame, read_fragments

__all__ = ["SpecError", "StoreError", "SweepSpec", "load_spec", "read_frame", "read_fragments"]
