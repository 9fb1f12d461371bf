"""The training command: database → model files (nn, interp) + evaluation report on the off-grid set.

A model already in the output directory that was trained on the same data with the same options is
reused, so a killed run resumes where it stopped (use --force to re-train).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .dataset import Dataset, from_frame, read_database
from .evaluate import write_report
from .model import FragmentationModel, load_model, stored_options, train_model


def _log(msg: str) -> None:
    print(f"[fragmentation] {msg}", file=sys.stderr, flush=True)


def _overlap(train: Dataset, test: Dataset) -> int:
    """Test impacts whose 7 inputs coincide with a training impact (they must be off-grid)."""
    a = {tuple(np.round(x, 9)) for x in train.X}
    return sum(tuple(np.round(x, 9)) in a for x in test.X)


def run_train(database: Path, test_database: Path, out: Path, methods: list[str], threshold: float,
              nn_options: dict, scattered: bool, force: bool) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    train = from_frame(read_database(database))
    test = from_frame(read_database(test_database))
    _log(f"training set {database.name}: {len(train.X)} usable impacts; test set {test_database.name}: "
         f"{len(test.X)}")
    notes = []
    if len(test.X) < 40:
        notes.append(f"the test set has {len(test.X)} impacts; the issue asks for at least 40")
    shared = _overlap(train, test)
    if shared:
        notes.append(f"{shared} test impacts coincide with training impacts (not off-grid)")
    models: dict[str, FragmentationModel] = {}
    for method in methods:
        path = out / f"{method}.joblib"
        options = dict(nn_options) if method == "nn" else {"scattered": scattered}
        if path.is_file() and not force:
            old = load_model(path)
            same = (old.metadata["database"]["content_sha256"] == train.content_sha256
                    and old.metadata["fragmented_threshold"] == threshold
                    and old.metadata["options"] == stored_options(options))
            if same:
                _log(f"{method}: reusing {path} (same data and options; --force re-trains)")
                models[method] = old
                continue
        _log(f"{method}: training ...")
        try:
            model = train_model(train, method, database_file=database, threshold=threshold, **options)
        except ValueError as exc:
            notes.append(f"{method} not trained: {exc}")
            _log(f"{method} NOT trained: {exc}")
            continue
        model.save(path)
        _log(f"{method}: {model.metadata['description']} → {path}")
        models[method] = model
    report = write_report(models, test, out, notes)
    _log(f"evaluation → {out / 'evaluation.md'}, {out / 'evaluation.json'}, {out / 'parity.png'}")
    return report

