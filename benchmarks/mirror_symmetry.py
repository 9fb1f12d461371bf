"""Would the impact's mirror symmetry help the lateral velocities? (docs/benchmarks/fragmentation.md §5.12)

    .venv/bin/python benchmarks/mirror_symmetry.py --database TRAIN.h5 [--folds 5]

The ground is flat and isotropic and gravity and the approach lie in the x-z plane of the local impact frame,
so an outcome and its mirror image in y (every fragment's v_y negated) are equally likely. K-fold CV on a training
store: each held-out impact against the model's k moved neighbours, and against those plus their mirror images
(2k members); CRPS, median error and 10-90 % coverage of the y components (and of some others, unchanged).
"""
import argparse
import sys
from pathlib import Path

import numpy as np
from sklearn.model_selection import KFold

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from fragmentation.distribution import ResamplingEstimator, covered, crps_ensemble  # noqa: E402
from fragmentation.heldout import OUTPUT_NAMES, outputs13  # noqa: E402
from fragmentation.selection import ensemble_outputs  # noqa: E402
from fragmentation.train import read_datasets  # noqa: E402

LATERAL = [i for i, o in enumerate(OUTPUT_NAMES) if o.endswith("y")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--database", type=Path, nargs="+", required=True)
    ap.add_argument("--folds", type=int, default=5)
    a = ap.parse_args()
    ds = read_datasets(a.database, "--database")
    y = outputs13(ds.n_fragments, ds.fractions, ds.v_local)
    scores = {name: {s: np.empty_like(y) for s in ("crps", "median error", "coverage")} for name in ("k", "2k")}
    for train, held in KFold(a.folds, shuffle=True, random_state=1).split(ds.X):
        est = ResamplingEstimator(ds.subset(train), use_ks_kn=ds.varies_ks_kn)     # the inputs `train` gives it
        ens = ensemble_outputs(est, ds.inputs(est.use_ks_kn)[held])  # (m, 13, k)
        mirrored = ens.copy()
        mirrored[:, LATERAL] *= -1.0
        for name, e in (("k", ens), ("2k", np.concatenate([ens, mirrored], axis=-1))):
            lo, hi = np.quantile(e, [0.1, 0.9], axis=-1)
            scores[name]["crps"][held] = crps_ensemble(e, y[held])
            scores[name]["median error"][held] = np.abs(np.median(e, axis=-1) - y[held])
            scores[name]["coverage"][held] = covered(y[held], lo, hi)
    print(f"{len(ds.X)} training impacts, {a.folds}-fold CV: the k neighbours | with their mirror images (2k)")
    for j in LATERAL + [0, 1, 4, 6]:
        print(f"  {OUTPUT_NAMES[j]:12s} " + " | ".join(
            ", ".join(f"{s} {v[:, j].mean():.4g}" for s, v in scores[name].items()) for name in ("k", "2k")))


if __name__ == "__main__":
    main()
