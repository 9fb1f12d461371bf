"""On-disk cache of simulations keyed by (parameters, packing, seed, scene) and by what simulates them (the
simulator and its source version, `calibration.simulator.scene_version`): one JSON file per evaluation,
written atomically, so a killed calibration resumes without repeating finished work, and a changed bond
law or another simulator never answers from results it did not make."""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Callable

from rockfrag.files import write_json_atomic


def _canonical(obj: Any) -> Any:
    """Floats rounded to 12 significant digits so that equal parameters hash equally."""
    if isinstance(obj, float):
        return float(f"{obj:.12g}")
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in sorted(obj.items())}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if hasattr(obj, "item"):                 # numpy scalar
        return _canonical(obj.item())
    return obj


def cache_key(spec: dict, made_by: dict | None = None) -> str:
    """Hash of a simulation's inputs, and of `made_by` (simulator, source version) when given."""
    obj = _canonical(spec) if made_by is None else {"spec": _canonical(spec), "made_by": _canonical(made_by)}
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


class EvaluationCache:
    """Maps a spec dict (all inputs of one simulation) to its result dict; `made_by` (e.g.
    scene_version('yade')) is part of every key and stored with every entry."""

    def __init__(self, directory: str | os.PathLike, made_by: dict | None = None):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.made_by = None if made_by is None else dict(made_by)
        self.hits = 0
        self.misses = 0

    def path(self, spec: dict) -> Path:
        key = cache_key(spec, self.made_by)
        return self.dir / key[:2] / f"{key}.json"

    def get(self, spec: dict) -> dict | None:
        p = self.path(spec)
        if not p.exists():
            return None
        with open(p) as fh:
            return json.load(fh)["result"]

    def put(self, spec: dict, result: dict) -> None:
        p = self.path(spec)
        # atomic: a kill never leaves a half-written entry
        write_json_atomic(p, {"spec": _canonical(spec), "made_by": self.made_by, "result": result}, indent=None)

    def get_or_run(self, spec: dict, run: Callable[[dict], dict]) -> dict:
        hit = self.get(spec)
        if hit is not None:
            self.hits += 1
            return hit
        self.misses += 1
        result = run(spec)
        self.put(spec, result)
        return result
