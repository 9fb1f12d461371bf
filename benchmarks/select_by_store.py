"""`fragmentation select`'s out-of-fold forecasts split by the training store they were made for
(docs/benchmarks/fragmentation.md §5.15): the space-filling store against the adaptive batches, which sit where
the design model was most uncertain.

    .venv/bin/python benchmarks/select_by_store.py --select SELECT_DIR --database TRAIN.h5 BATCH_1.h5 ...

SELECT_DIR is a finished `select --out` (options.json and its cv/ folds); the stores are given as they were to
`select`, in the same order. Nothing is refitted: the folds' arrays are read back (the cache key of each candidate
from its options, the data and the fragmentation sources options.json records). Per store: the out-of-fold
10-90 % coverage of the 13 outputs (min … max, and the leading ones) and the median error of the leading outputs.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from fragmentation.heldout import OUTPUT_NAMES, outputs13  # noqa: E402
from fragmentation.selection import _key  # noqa: E402
from fragmentation.dataset import concatenate  # noqa: E402
from fragmentation.train import read_stores  # noqa: E402

LEAD = ("n_fragments", "m1", "v1z")


def out_of_fold(cv: Path, n: int, folds: int) -> dict[str, np.ndarray]:
    arrays = {"median": np.empty((n, 13)), "covered": np.empty((n, 13), bool)}
    for j in range(folds):
        with np.load(cv / f"fold_{j}.npz") as f:
            for k, a in arrays.items():
                a[f["held"]] = f[k]
    return arrays


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--select", type=Path, required=True, help="a finished `fragmentation select --out` directory")
    ap.add_argument("--database", type=Path, nargs="+", required=True, help="the stores given to select, in order")
    a = ap.parse_args()
    doc = json.loads((a.select / "options.json").read_text())
    stores = read_stores(a.database, "--database")
    ds = concatenate(stores)
    if ds.content_sha256 != doc["data_content_sha256"]:
        sys.exit(f"--database: not the data {a.select / 'options.json'} was chosen on")
    sizes = [len(s.X) for s in stores]
    parts = np.repeat(np.arange(len(sizes)), sizes)
    y = outputs13(ds.n_fragments, ds.fractions, ds.v_local)
    lead = [OUTPUT_NAMES.index(o) for o in LEAD]
    print("| candidate | store | impacts | coverage, 13 outputs (min … max) | coverage " + ", ".join(LEAD)
          + " | median error " + ", ".join(LEAD) + " |")
    print("|---|---|---|---|---|---|")
    for r in doc["results"]:
        cv = a.select / "cv" / _key(ds, r["options"], r["folds"], r["split_seed"], doc["fragmentation_source"])
        oof = out_of_fold(cv, len(ds.X), r["folds"])
        for i, path in enumerate(a.database):
            s = parts == i
            cover = oof["covered"][s].mean(axis=0)
            err = np.abs(oof["median"][s] - y[s]).mean(axis=0)
            print(f"| `{json.dumps(r['options'])}` | {path.name} | {s.sum()} | {cover.min():.3f} … {cover.max():.3f} | "
                  + ", ".join(f"{cover[j]:.3f}" for j in lead) + " | " + ", ".join(f"{err[j]:.4g}" for j in lead) + " |")


if __name__ == "__main__":
    main()
