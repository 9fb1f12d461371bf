"""Load the fragmentation model named in the run configuration; the real module is imported only here."""
from __future__ import annotations

import importlib
import pickle
from pathlib import Path
from typing import Any

from .config import FragmentationConfig
from .errors import RockfallInputError


def load_fragmentation(fc: FragmentationConfig) -> tuple[Any, Any]:
    """(model, ImpactBatch class), or (None, None) when fragmentation is off."""
    if not fc.enabled:
        return None, None
    if fc.backend == "test-double":
        from . import fragmentation_double as mod
        return mod.load_model(None), mod.ImpactBatch
    if not fc.model or not Path(fc.model).is_file():
        raise RockfallInputError(f"[fragmentation] model: model file '{fc.model}' not found "
                                 "(required when fragmentation.enabled = true)")
    mod = importlib.import_module("fragmentation")
    try:
        model = mod.load_model(fc.model)
    except (ValueError, OSError, KeyError, TypeError, EOFError, pickle.UnpicklingError) as e:
        raise RockfallInputError(f"[fragmentation] model = '{fc.model}': cannot be loaded as a fragmentation "
                                 f"model ({type(e).__name__}: {e}); give a model file written by "
                                 "`python -m fragmentation train`") from None
    if not callable(getattr(model, "predict", None)):
        raise RockfallInputError(f"[fragmentation] model = '{fc.model}': the file holds a "
                                 f"{type(model).__name__}, not a fragmentation model with predict()")
    return model, mod.ImpactBatch
