"""Bonded-sphere rock model on YADE: packing, cohesive-frictional bonds, ground, impact scene.

The reference is the dissertation mapped in ../shared/SPEC.md; section and equation numbers are its own.
"""
from pathlib import Path

from rockfrag.version import code_version  # noqa: F401  (recorded with every result)

ROOT = Path(__file__).resolve().parents[1]
YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-double/py"
