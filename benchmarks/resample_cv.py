"""K-fold cross-validation of the resample model on a training store alone (docs/benchmarks/fragmentation.md
§5.8): the held-out store stays unseen while the model's options are developed.

    .venv/bin/python benchmarks/resample_cv.py --database TRAIN.h5 [--folds 5] [--options '{"trend_members": 10}']

Each fold's impacts are predicted by a model trained on the other folds (its own choices made inside, by its
leave-one-out CRPS). Prints, for the count and the three largest mass fractions, the error of the median, the
CRPS of the k-member ensemble and the 10-90 % coverage of single outcomes (one seed per training impact, so
no seed MAD here), then the median errors by band of the true count: where the error sits.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from sklearn.model_selection import KFold

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from fragmentation.distribution import ResamplingEstimator, covered, crps_ensemble, from_z  # noqa: E402
from fragmentation.train import read_datasets  # noqa: E402

BANDS = ((0, 2.5), (2.5, 100), (100, 500), (500, np.inf))     # intact, transition, pulverised


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--database", type=Path, required=True)
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1, help="fold split seed")
    ap.add_argument("--options", default="{}", help="JSON of ResamplingEstimator options")
    a = ap.parse_args()
    ds = read_datasets([a.database], "--database")
    opts = json.loads(a.options)
    n = len(ds.X)
    median, crps, cover = np.empty((n, 4)), np.empty((n, 4)), np.empty((n, 4), bool)
    y = np.column_stack([ds.n_fragments, ds.fractions[:, :3]])
    t0 = time.process_time()
    for train, held in KFold(a.folds, shuffle=True, random_state=a.seed).split(ds.X):
        est = ResamplingEstimator(ds.subset(train), use_ks_kn=ds.varies_ks_kn, **opts)
        Xq = ds.inputs_for(8 if est.use_ks_kn else 7)[held]
        E = est.ensemble(Xq) * est.z_std + est.z_mean                    # (m, k, 41) moved neighbours
        count, fractions, _ = from_z(E, Xq[:, 5])
        ens = np.concatenate([count[..., None], fractions[..., :3]], axis=-1)
        median[held] = np.median(ens, axis=1)
        crps[held] = crps_ensemble(np.moveaxis(ens, 1, 2), y[held])
        lo, hi = np.quantile(ens, [0.1, 0.9], axis=1)
        cover[held] = covered(y[held], lo, hi)
        print(f"fold: k {est.k}, metric {est.metric}, decay {est.selection['alpha']:g}, "
              f"{int(est.shift.sum())} outputs shifted", file=sys.stderr, flush=True)
    err = np.abs(median - y)
    print(f"{n} impacts, {a.folds} folds, options {opts}: {time.process_time() - t0:.0f} s CPU")
    print("| output | median MAE | CRPS | 10-90 % coverage |\n|---|---|---|---|")
    for j, name in enumerate(("count", "m1", "m2", "m3")):
        print(f"| {name} | {err[:, j].mean():.4g} | {crps[:, j].mean():.4g} | {cover[:, j].mean():.3f} |")
    for lo, hi in BANDS:
        s = (ds.n_fragments > lo) & (ds.n_fragments <= hi)
        print(f"true count in ({lo:g}, {hi:g}]: {s.sum()} impacts, median MAE count {err[s, 0].mean():.1f}, "
              f"m1 {err[s, 1].mean():.3f}; coverage count {cover[s, 0].mean():.2f}, m1 {cover[s, 1].mean():.2f}")


if __name__ == "__main__":
    main()
