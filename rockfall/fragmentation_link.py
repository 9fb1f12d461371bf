"""Load the fragmentation model named in the run configuration; the real module is imported only here."""
from __future__ import annotations

import importlib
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
        raise RockfallInputError(f"fragmentation.model: model file '{fc.model}' not found "
                                 "(required when fragmentation.enabled = true)")
    mod = importlib.import_module("fragmentation")
    return mod.load_model(fc.model), mod.ImpactBatch
