"""Bonded-sphere rock model on YADE: packing, cohesive-frictional bonds, ground, impact scene.

The reference is the dissertation mapped in ../shared/SPEC.md; section and equation numbers are its own.
"""
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-double/py"


def code_version() -> str:
    """Git description of the checkout that produced a result ('unknown' outside a checkout)."""
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"
