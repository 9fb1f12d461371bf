"""Out-of-fold quality of candidate trends m(x) alone (docs/benchmarks/fragmentation.md §5.10): the resample
model's median error sits in the intact-to-pulverised transition, so regressors of the standardised outcomes z
were compared before any went into the model.

    .venv/bin/python benchmarks/trend_regressors.py --database TRAIN.h5 [--folds 5] [--seed 0]

Prints per regressor the count's MAE of exp(predicted mean log count) (all impacts and the transition, true
count 2.5-500), the RMSE of the log count, the MAE of m1^(1/3) (standardised) and the CPU seconds of its folds.
The trend alone, not the model: the neighbourhood median on top of it changes the ranking (§5.10).
"""
import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from sklearn.ensemble import HistGradientBoostingRegressor
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
from sklearn.model_selection import KFold
from sklearn.neural_network import MLPRegressor

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from fragmentation.distribution import TrendEnsemble, model_features, to_z  # noqa: E402
from fragmentation.train import read_datasets  # noqa: E402


class PerOutput:
    """One single-output regressor per column (the lead outputs only)."""

    def __init__(self, make):
        self.make = make

    def fit(self, U, Y):
        self.models = [self.make().fit(U, Y[:, j]) for j in range(Y.shape[1])]
        return self

    def predict(self, U):
        return np.column_stack([m.predict(U) for m in self.models])


class MeanOf(TrendEnsemble):
    """The plain mean of the members (no student): what the ensemble's cross-fitted trend is."""

    def fit(self, U, Y):
        return super().fit(U, Y, distill=False)


def mlp(hidden, alpha):
    return lambda: MLPRegressor(hidden, activation="tanh", solver="lbfgs", alpha=alpha, max_iter=3000, random_state=0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--database", type=Path, required=True, nargs="+")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0, help="fold split seed")
    a = ap.parse_args()
    warnings.simplefilter("ignore", ConvergenceWarning)
    ds = read_datasets(a.database, "--database")
    F = model_features(ds.inputs(ds.varies_ks_kn))
    U = (F - F.mean(0)) / F.std(0)
    Z = to_z(ds.n_fragments, ds.fractions, ds.v_local, ds.X[:, 5])
    Zs = (Z - Z.mean(0)) / Z.std(0)
    every, lead = list(range(Z.shape[1])), [0, 1]
    gp = ConstantKernel() * RBF(np.ones(U.shape[1]), (1e-2, 1e3)) + WhiteKernel(0.1)
    rows = [("one layer, 32 units, decay 0.1 (default)", mlp((32,), 0.1), every),
            ("one layer, 64 units", mlp((64,), 0.1), every),
            ("one layer, decay 1.0", mlp((32,), 1.0), every),
            ("two layers of 32", mlp((32, 32), 0.1), every),
            ("mean of 5 networks", lambda: MeanOf(32, 0.1, members=5), every),
            ("gradient boosting (count, m1)", lambda: PerOutput(lambda: HistGradientBoostingRegressor(
                max_iter=500, learning_rate=0.05, random_state=0)), lead),
            ("Gaussian process, ARD (count, m1)", lambda: PerOutput(lambda: GaussianProcessRegressor(
                gp, normalize_y=True, random_state=0)), lead)]
    folds = list(KFold(a.folds, shuffle=True, random_state=a.seed).split(U))
    transition = (ds.n_fragments > 2.5) & (ds.n_fragments <= 500)
    print(f"{len(U)} impacts, {a.folds} folds\n| trend | count MAE | in transition | log count RMSE | m1^(1/3) MAE "
          "(standardised) | CPU s |\n|---|---|---|---|---|---|")
    for name, make, cols in rows:
        P, t0 = np.empty((len(U), len(cols))), time.process_time()
        for fit, held in folds:
            P[held] = make().fit(U[fit], Zs[fit][:, cols]).predict(U[held]).reshape(len(held), -1)
        log_count = P[:, 0] * Z[:, 0].std() + Z[:, 0].mean()
        err = np.abs(np.clip(np.exp(log_count), 1, ds.n_fragments.max()) - ds.n_fragments)
        print(f"| {name} | {err.mean():.1f} | {err[transition].mean():.1f} | "
              f"{np.sqrt(((log_count - Z[:, 0]) ** 2).mean()):.3f} | {np.abs(P[:, 1] - Zs[:, 1]).mean():.3f} | "
              f"{time.process_time() - t0:.0f} |", flush=True)


if __name__ == "__main__":
    main()
