"""Code and package versions recorded with every model file and result."""
from __future__ import annotations

import platform
import subprocess
from pathlib import Path

import joblib
import numpy
import scipy
import sklearn


def code_version() -> str:
    """`git describe --always --dirty` of the repository holding this package, or 'unknown'."""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=Path(__file__).parent,
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def package_versions() -> dict[str, str]:
    return {"python": platform.python_version(), "numpy": numpy.__version__, "scipy": scipy.__version__,
            "scikit-learn": sklearn.__version__, "joblib": joblib.__version__}
