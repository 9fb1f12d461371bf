"""Package versions recorded with every model file and result (the code version is rockfrag.code_version)."""
from __future__ import annotations

import platform

import joblib
import numpy
import scipy
import sklearn


def package_versions() -> dict[str, str]:
    return {"python": platform.python_version(), "numpy": numpy.__version__, "scipy": scipy.__version__,
            "scikit-learn": sklearn.__version__, "joblib": joblib.__version__}
